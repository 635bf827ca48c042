"""A finished run as files, and back: `log.csv`, `result.json` and `setup.json` (the task and the run configuration).

    run directory/
      log.csv       one row per control step (README, "Where results go")
      result.json   status, metrics, times (what `drakevs run --json` prints)
      setup.json    {"task": the scene as run (poses as 4x4 rows, metres), "config": the RunConfig}

`read_result(dir)` (also `drakevs.runner.Result.read`) gives back a Result whose log holds what log.csv holds; the
signals log.csv does not record (features, depth estimates, row weights, X_C*C estimates) are NaN, and `visible`
is the true visibility of the logged pixels.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from drakevs.core.camera import Intrinsics, in_image
from drakevs.core.se3 import rotation_from_theta_u
from drakevs.errors import BadInput, one_line, shown_path

SETUP_FILE = "setup.json"
RUN_FILES = ("log.csv", "result.json", SETUP_FILE)  # what a run directory holds (Result.write)


def task_to_dict(task) -> dict:
    motion = task.target_motion
    return {"name": task.name, "description": task.description,
            "X_WC_initial": task.X_WC_initial.tolist(), "X_WC_desired": task.X_WC_desired.tolist(),
            "X_WO": task.X_WO.tolist(), "points_O": task.points_O.tolist(),
            "intrinsics": {f.name: getattr(task.intrinsics, f.name) for f in dataclasses.fields(Intrinsics)},
            "scale": task.scale, "X_RW": task.X_RW.tolist(),
            "target_motion": None if motion is None else dataclasses.asdict(motion)}


def task_from_dict(data: dict):
    from drakevs.scenarios.target_motion import TargetMotion
    from drakevs.scenarios.tasks import Task
    motion = data.get("target_motion")
    return Task(name=data["name"], description=data.get("description", ""),
                X_WC_initial=np.array(data["X_WC_initial"], dtype=float),
                X_WC_desired=np.array(data["X_WC_desired"], dtype=float), X_WO=np.array(data["X_WO"], dtype=float),
                points_O=np.array(data["points_O"], dtype=float), intrinsics=Intrinsics(**data["intrinsics"]),
                scale=float(data["scale"]), X_RW=np.array(data["X_RW"], dtype=float),
                target_motion=None if motion is None else TargetMotion(**motion))


def config_to_dict(config) -> dict:
    return _plain(dataclasses.asdict(config))


def config_from_dict(data: dict):
    """A RunConfig from config_to_dict's output: nested sections rebuilt as their dataclasses, lists as tuples."""
    from drakevs.config import RunConfig
    defaults = RunConfig()
    values = {}
    for f in dataclasses.fields(RunConfig):
        if f.name not in data:
            continue
        value = data[f.name]
        default = getattr(defaults, f.name)
        if dataclasses.is_dataclass(default) and isinstance(value, dict):
            value = type(default)(**{k: _tuples(v) for k, v in value.items()})
        values[f.name] = _tuples(value)
    return RunConfig(**values)


def setup_text(task, config) -> str:
    """The text of setup.json: the task and the config, as read_setup reads them."""
    return json.dumps({"task": task_to_dict(task), "config": config_to_dict(config)}, indent=1) + "\n"


def write_setup(task, config, out_dir: Path) -> None:
    out_dir = Path(out_dir)
    tmp = out_dir / (SETUP_FILE + ".partial")
    tmp.write_text(setup_text(task, config))
    tmp.replace(out_dir / SETUP_FILE)


def read_setup(run_dir: Path):
    """(Task, RunConfig) of a run directory."""
    data = json.loads((Path(run_dir) / SETUP_FILE).read_text())
    return task_from_dict(data["task"]), config_from_dict(data["config"])


def is_run_dir(path) -> bool:
    path = Path(path)
    try:
        return all((path / name).is_file() for name in RUN_FILES)
    except OSError:  # a name too long to be a path, and the like: not a run directory
        return False


def read_log_csv(path: Path, n_points: int):
    """The RunLog of a log.csv (see the module docstring for what it cannot hold). ValueError if the file holds no
    control step (empty, or its header line only): every finished run logs at least its initial step."""
    from drakevs.runner import EXTRA_SIGNALS, RunLog
    with open(path, newline="") as f:
        reader = csv.reader(f)
        names = next(reader, None)
        rows = [[float(x) for x in row] for row in reader]
    if not names or not rows:
        raise ValueError(f"{Path(path).name} holds no control step ({'its header only' if names else 'empty'})")
    data = np.array(rows, dtype=float).reshape(len(rows), len(names))
    col = {name: k for k, name in enumerate(names)}

    def take(*keys):
        return data[:, [col[k] for k in keys]]

    steps, n = data.shape[0], n_points
    pixels = take(*[f"{c}{i + 1}" for i in range(n) for c in ("u", "v")]).reshape(steps, n, 2)
    joints = sorted((k for k in names if k[0] == "q" and k[1:].isdigit()), key=lambda k: int(k[1:]))
    extra_names = ("twist_scale",) + tuple(name for names_ in EXTRA_SIGNALS.values() for name in names_)
    nan = np.full
    return RunLog(
        t=data[:, col["t"]], p_WC=take("x", "y", "z"), R_WC=rotation_from_theta_u(take("tux", "tuy", "tuz")),
        pixels=pixels, V_C=take("vx", "vy", "vz", "wx", "wy", "wz"), lambdas=take("lambda1", "lambda2"),
        error_norm=data[:, col["error_norm"]], features=nan((steps, n, 2), math.nan),
        depth_estimates=nan((steps, n), math.nan), visible=None, row_weights=nan((steps, 3 * n + 6), math.nan),
        X_CdesC_estimate=nan((steps, 12), math.nan), joint_positions=take(*joints) if joints else None,
        extra={k: data[:, col[k]] for k in extra_names if k in col})


def read_result(run_dir: Path):
    """The Result of a run directory written by Result.write (log.csv, result.json, setup.json).

    Its `scene` and `config` are the task (as run) and the RunConfig of setup.json. BadInput, naming the directory,
    if a file is missing or damaged."""
    run_dir = Path(run_dir)
    for name in ("result.json", "log.csv", SETUP_FILE):
        if not (run_dir / name).is_file():
            raise BadInput(f"{run_dir} is not a run directory: no {name} (drakevs run --out writes one)")
    try:
        return _read_result(run_dir)
    except BadInput as err:
        raise BadInput(f"run directory {shown_path(run_dir)}: {err}") from None
    except (ValueError, KeyError, TypeError, AttributeError, IndexError, OSError) as err:  # a damaged file
        raise BadInput(f"run directory {shown_path(run_dir)} is damaged ({type(err).__name__}: "
                       f"{one_line(str(err), 160)})") from None


def _read_result(run_dir: Path):
    from drakevs.runner import Result
    task, config = read_setup(run_dir)
    info = json.loads((run_dir / "result.json").read_text())
    log = read_log_csv(run_dir / "log.csv", task.n_points)
    log.visible = in_image(log.pixels, _depths_of(task, log), task.intrinsics)
    metrics = dict(info["metrics"])  # non-finite numbers were written as null: they read back as None
    return Result(task=info["task"], method=info["method"], robot=info["robot"], status=info["status"],
                  metrics=metrics, wall_time_s=info["wall_time_s"], sim_time_s=info["sim_time_s"],
                  scale=info.get("scale", 1.0), message=info.get("message", ""), log=log,
                  notes=list(info.get("notes", [])), scene=task, config=config)


def _depths_of(task, log) -> np.ndarray:
    from drakevs.core.camera import points_in_camera
    X = np.zeros((log.n_steps, 4, 4))
    X[:, :3, :3], X[:, :3, 3], X[:, 3, 3] = log.R_WC, log.p_WC, 1.0
    points_W = task.points_W
    if task.target_motion is not None:
        from drakevs.core.se3 import transform_points
        points_W = transform_points(task.target_motion.object_pose(task.X_WO, log.t), task.points_O)
    return points_in_camera(X, points_W)[..., 2]


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def _tuples(value):
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value
