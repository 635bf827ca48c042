"""Sweeps: every (task, method) pair, run on local processes or a Dask cluster, into a resumable runs.csv.

    run_sweep(tasks, methods, robot="free", out_dir="sweep", workers=1, scheduler=None, progress=True,
              engine="diagram", config=None) -> list of per-method summary rows

Arguments (the `drakevs sweep` CLI maps onto them one to one):
  tasks      a task-set spec ('canonical', 'seed', 'random:N', 'random:N:SEED', a .yaml file, or several joined
             by commas; drakevs.scenarios.benchmarks.get_task_set) or a list of Task objects. A task file's
             `run:` section must agree with the sweep's options and a `robot:` section is refused, as a sweep
             would ignore them (check_task_file_sections).
  methods    method names (list, or a comma-separated string; 'all' for every method of drakevs.core.law).
  robot      'free', 'iiwa', 'ur5e' or a robot file (drakevs.robots.arms).
  out_dir    holds runs.csv (one row per finished run, flushed row by row), summary.csv and summary.md.
  workers    K local processes (concurrent.futures.ProcessPoolExecutor); 1 runs in this process.
  scheduler  address of a running Dask distributed scheduler ('tcp://host:8786'), or a distributed.Client:
             the runs go to that cluster instead of local processes. Results do not depend on the executor.
  engine     'diagram' (drakevs.runner.run, the Drake diagram, any robot) or 'batch' (drakevs.batch, the
             vectorised free-camera evaluator, or on the iiwa drakevs.arm_batch's kinematic arm: the same
             trajectories, for 10^4-task sweeps; chunks of
             `batch_chunk` tasks per work unit; the two stability metrics are left empty there).
  config     base RunConfig (method and robot are set per run); default RunConfig().

A rerun with the same out_dir skips the (task, method, robot) triples already in runs.csv, so an interrupted
sweep is completed by running it again; a half-written last line (interrupted mid-write) is dropped. A rerun may
add tasks, methods and robots, but it must run with the options the rows were computed with: out_dir/sweep.json
records them (the engine, the RunConfig but its method and robot, a digest of each task's contents and of each
robot file's and its model file's), and a rerun with another engine, another option, a task of the same name and
other contents or an edited robot file is refused (BadInput) before any work. A runs.csv with rows and no
sweep.json (an older drakevs) is refused too: its options are unknown.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from drakevs.config import ROBOTS, RunConfig, check_run
from drakevs.core.law import METHODS
from drakevs.core.metrics import METRIC_NAMES
from drakevs.errors import BadInput, one_line, shown, shown_path

ENGINES = ("diagram", "batch")
RUNS_FILE = "runs.csv"
SETUP_FILE = "sweep.json"  # what the rows of runs.csv were computed with (sweep_setup); kept like runs.csv
SWEEP_FILES = (RUNS_FILE, SETUP_FILE, "summary.csv", "summary.md")  # what a sweep writes into out_dir
SHOWN_DIFFERENCES = 6  # a refused resume names this many of the options that differ
RUN_FIELDS = ("task", "method", "robot", "engine", "status", *METRIC_NAMES, "path_length_ratio", "sim_time_s",
              "wall_time_s", "scale", "message")
SUMMARY_FIELDS = ("method", "runs", "converged_pct", "converged_clean_pct", "converged_visibility_loss_pct",
                  "features_left_image_pct", "features_lost_pct", "joint_limit_pct", "timeout_pct",
                  "diverged_or_error_pct", "median_convergence_time_s", "median_path_length_ratio")
# A convergence during which a point left the image: counted apart from clean convergence in every table.
VISIBILITY_LOSS_STATUS = "converged_with_visibility_loss"
DEFAULT_BATCH_CHUNK = 1000
# Shorter than this, the straight line is a point (pure rotations): the path-length ratio is undefined.
MIN_STRAIGHT_LINE_M = 1e-6


def run_sweep(tasks, methods, robot: str = "free", out_dir="sweep", workers: int = 1, scheduler=None,
              progress: bool = True, engine: str = "diagram", config: RunConfig | None = None,
              batch_chunk: int = DEFAULT_BATCH_CHUNK) -> list[dict]:
    """Run the missing (task, method) pairs, append them to out_dir/runs.csv, write and return the summary."""
    from drakevs.outputs import check_output_directory
    check_output_directory(out_dir, "out_dir")
    tasks, sections = _resolve_tasks(tasks)
    methods = _resolve_methods(methods)
    if engine not in ENGINES:
        raise BadInput(f"unknown engine {shown(engine)}; expected one of {', '.join(ENGINES)}")
    base = (config or RunConfig()).replace(robot=robot)
    check_task_file_sections(sections, base)
    if workers < 1:
        raise BadInput(f"workers must be at least 1, got {workers}")
    if scheduler is not None and workers != 1:
        raise BadInput(f"workers ({shown(workers)}) is only used without a scheduler: the Dask cluster's workers run "
                       "the sweep")
    if scheduler is not None:
        _require_dask()
        if isinstance(scheduler, str):
            check_scheduler_reachable(scheduler)
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        raise BadInput("the sweep's tasks must have distinct names (runs.csv is keyed by task name)")
    check_sweep_runs(tasks, methods, base, engine)

    out_dir = Path(out_dir)
    setup = resumed_setup(out_dir, sweep_setup(tasks, base, engine))  # a resume with other options: BadInput
    out_dir.mkdir(parents=True, exist_ok=True)
    write_setup_file(setup, out_dir)
    runs_path = out_dir / RUNS_FILE
    done = {(r["task"], r["method"], r["robot"]) for r in read_runs(runs_path)}
    todo = [(t, m) for m in methods for t in tasks if (t.name, m, robot) not in done]
    units = _work_units(todo, base, engine, batch_chunk)
    total, finished = len(todo), 0
    if progress:
        print(f"sweep: {len(tasks)} tasks x {len(methods)} methods on {robot} ({engine} engine): "
              f"{len(tasks) * len(methods) - total} done already, {total} to run", file=sys.stderr)
    wall0 = time.perf_counter()
    with _RunsWriter(runs_path) as writer:
        for rows in _execute(units, workers, scheduler):
            writer.write(rows)
            finished += len(rows)
            if progress:
                _report(rows, finished, total, time.perf_counter() - wall0)
    rows = [r for r in read_runs(runs_path) if r["robot"] == robot]
    wanted = set(names)
    summary = summarise([r for r in rows if r["task"] in wanted and r["method"] in methods], methods)
    write_summary(summary, out_dir, title=f"{len(tasks)} tasks on {robot}, {engine} engine")
    return summary


def check_sweep_runs(tasks, methods, base: RunConfig, engine: str) -> None:
    """BadInput, before any work, if `drakevs run` would refuse one of the sweep's (task, method) runs; the message
    names the task and the field. Checked: drakevs.config.check_run (point indices, the safe area, rendered
    vision), the batch engine's RunConfig and its lack of moving targets, and, with pose pnp and ideal vision,
    PnP on the desired view (analytic, so cheap), and on an arm the IK of its desired camera pose, where every
    task without a placement of its own has its goal (one solve). Not checked up front: whether an arm reaches each
    task's start (IK, up to 0.2 s a task), nor the rendered desired view; such a task gets an `error` row."""
    configs = [base.replace(method=m) for m in methods]
    if engine == "batch":
        if base.robot == "iiwa":
            from drakevs.arm_batch import check_arm_batch_config as check_batch_config
        else:
            from drakevs.batch import check_batch_config
        for config in configs:
            check_batch_config(config)
    for task in tasks:
        if engine == "batch" and task.target_motion is not None:
            raise BadInput(f"task {shown(task.name)}: the batch engine has no moving targets (target_motion); use "
                           "the diagram engine")
        for config in configs:
            try:
                check_run(task, config)
            except BadInput as err:
                raise BadInput(f"task {shown(task.name)}, method {config.method}: {err}") from None
        if base.pose == "pnp" and base.vision == "ideal":
            from drakevs.systems.rendered_vision import desired_view
            placed = task
            if base.robot != "free":  # the run's task: scaled and placed in the arm's workspace
                from drakevs.robots.arms import place_for_arm
                placed = place_for_arm(task, base.robot)
            try:
                desired_view(placed, configs[0])  # method-independent
            except BadInput as err:
                raise BadInput(f"task {shown(task.name)}, pose pnp: {err}") from None
    if base.robot != "free" and any(t.scale == 1.0 and np.allclose(t.X_RW, np.eye(4)) for t in tasks):
        _check_arm_goal(base.robot)  # drakevs.scenarios.placement.place_for_robot's test of a task's own placement


def _check_arm_goal(robot: str) -> None:
    """BadInput naming the robot if its desired camera pose (drakevs.robots.arms.Arm.X_RCdes, where
    drakevs.scenarios.placement.place_for_robot puts a task's goal) is out of its reach, IK seeded as a run's."""
    from pydrake.math import RigidTransform

    from drakevs.robots.arms import get_arm
    from drakevs.robots.iiwa import solve_camera_ik
    arm = get_arm(robot)
    try:
        solve_camera_ik(RigidTransform(np.asarray(arm.X_RCdes, dtype=float)), arm.model.q_home, arm=arm.model)
    except BadInput as err:
        raise BadInput(f"robot {shown_path(robot)}: its desired camera pose, where the sweep's tasks have their "
                       f"goal, is unreachable ({err})") from None


# ---------------------------------------------------------------- what a resume must match: sweep.json

def sweep_setup(tasks, base: RunConfig, engine: str) -> dict:
    """What decides a row besides its (task, method, robot) key, as JSON data: the engine, the RunConfig without
    its method and robot (set per run), a digest of a robot file's contents (robot_digest; none for the bundled
    robots) by robot name, and a digest of each task's contents by task name."""
    from drakevs.run_files import config_to_dict
    config = {k: v for k, v in config_to_dict(base).items() if k not in ("method", "robot")}
    robots = {} if base.robot in ROBOTS else {base.robot: robot_digest(base.robot)}
    return json.loads(json.dumps({"engine": engine, "config": config, "robots": robots,
                                  "tasks": {t.name: task_digest(t) for t in tasks}}))  # as read back from a file


def robot_digest(robot: str) -> str:
    """A digest of the files an arm of the user's is read from: its robot description (or the task file whose
    `robot:` section it is, for a key 'FILE#robot') and its model file. (Files the model itself includes, such
    as meshes, are not read.)"""
    from drakevs.robots.arms import get_arm
    described = Path(robot[:-len("#robot")] if robot.endswith("#robot") else robot)
    digest = hashlib.sha256()
    for path in dict.fromkeys([described.resolve(), Path(get_arm(robot).model.model_file).resolve()]):
        digest.update(str(path).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def task_digest(task) -> str:
    """A digest of what a task's runs depend on: its scene, points, camera and motion (not its description)."""
    from drakevs.run_files import task_to_dict
    contents = {k: v for k, v in task_to_dict(task).items() if k not in ("name", "description")}
    return hashlib.sha256(json.dumps(contents, sort_keys=True).encode()).hexdigest()[:16]


def resumed_setup(out_dir: Path, setup: dict) -> dict:
    """The setup to record in out_dir/sweep.json: `setup`, with the tasks recorded before that it does not name.

    BadInput naming --out if out_dir/runs.csv is not a sweep's, or holds rows computed with another setup (the
    options that differ, old -> new), or holds rows and no readable sweep.json (an older drakevs's sweep: its
    rows' options are unknown). A runs.csv without rows takes any setup."""
    runs_path, setup_path = out_dir / RUNS_FILE, out_dir / SETUP_FILE
    check_runs_header(runs_path)
    if not read_runs(runs_path):
        return setup
    if not setup_path.is_file():
        raise BadInput(f"--out {shown_path(out_dir)}: its {RUNS_FILE} has no {SETUP_FILE} beside it (a sweep of "
                       "an older drakevs), so the options of its rows are unknown; use a new --out")
    try:
        recorded = json.loads(setup_path.read_text())
        differences = setup_differences(recorded, setup)
    except (ValueError, KeyError, TypeError, AttributeError, OSError) as err:
        raise BadInput(f"--out {shown_path(setup_path)} is damaged ({type(err).__name__}: "
                       f"{one_line(str(err), 120)}); use a new --out") from None
    if differences:
        more = len(differences) - SHOWN_DIFFERENCES
        listed = ", ".join(differences[:SHOWN_DIFFERENCES]) + (f" and {more} more" if more > 0 else "")
        raise BadInput(f"--out {shown_path(runs_path)} was written with other options: {listed}; use a new --out")
    return {**setup, "robots": {**recorded.get("robots", {}), **setup["robots"]},
            "tasks": {**recorded["tasks"], **setup["tasks"]}}


def setup_differences(recorded: dict, setup: dict) -> list[str]:
    """'option old → new' for every engine or RunConfig field that differs, then 'robot NAME (...)' for every
    robot file of both whose contents differ, then 'task NAME (its contents)' for every task of both whose
    contents differ."""
    old, new = _flat({"engine": recorded["engine"], **recorded["config"]}), _flat({"engine": setup["engine"],
                                                                                   **setup["config"]})
    missing = "(none)"
    differences = [f"{k} {_option_text(old.get(k, missing))} → {_option_text(new.get(k, missing))}"
                   for k in dict.fromkeys([*old, *new]) if old.get(k, missing) != new.get(k, missing)]
    differences += [f"robot {shown(name)} (the contents of its files)" for name, digest in setup["robots"].items()
                    if recorded.get("robots", {}).get(name, digest) != digest]
    differences += [f"task {shown(name)} (its contents)" for name, digest in setup["tasks"].items()
                    if recorded["tasks"].get(name, digest) != digest]
    return differences


def _flat(data: dict, prefix: str = "") -> dict:
    """{'faults': {'seed': 0}} -> {'faults.seed': 0}."""
    out = {}
    for k, v in data.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _option_text(value) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str):
        return shown(value)[1:-1] if value.isprintable() else shown(value)
    return shown(value)


def write_setup_file(setup: dict, out_dir: Path) -> None:
    """out_dir/sweep.json, written to a .partial name first and renamed when whole; left as it is if unchanged."""
    path = out_dir / SETUP_FILE
    try:
        if json.loads(path.read_text()) == setup:
            return
    except (OSError, ValueError):
        pass
    tmp = out_dir / (SETUP_FILE + ".partial")
    tmp.write_text(json.dumps(setup, indent=1) + "\n")
    tmp.replace(path)


# ---------------------------------------------------------------- work units (picklable, top level)

def run_unit(tasks, config: RunConfig, engine: str) -> list[dict]:
    """Run one work unit in whatever process it lands in; failures become `error` rows, never exceptions."""
    if engine == "batch":
        if config.robot == "iiwa":
            from drakevs.arm_batch import evaluate_arm_batch as evaluate_batch
        else:
            from drakevs.batch import evaluate_batch
        try:
            return [result_row(r, engine) for r in evaluate_batch(list(tasks), config, stability=False)]
        except Exception as err:  # a broken chunk must not stop the sweep
            return [_error_row(t, config, engine, err) for t in tasks]
    from drakevs.runner import run
    rows = []
    for task in tasks:
        try:
            result = run(task, config)
            result.log = None  # do not ship the log back
            rows.append(result_row(result, engine))
        except Exception as err:
            rows.append(_error_row(task, config, engine, err))
    return rows


def _work_units(todo, base: RunConfig, engine: str, chunk: int):
    if engine == "diagram":
        return [([t], base.replace(method=m), engine) for t, m in todo]
    units = []
    for m in dict.fromkeys(m for _, m in todo):
        ts = [t for t, mm in todo if mm == m]
        units += [(ts[i:i + chunk], base.replace(method=m), engine) for i in range(0, len(ts), chunk)]
    return units


def _execute(units, workers: int, scheduler):
    """Yield each unit's rows as it finishes, from this process, a process pool or a Dask cluster."""
    if not units:
        return
    if scheduler is not None:
        yield from _execute_dask(units, scheduler)
    elif workers == 1:
        for unit in units:
            yield run_unit(*unit)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed
        # spawn, not fork: a forked Drake/BLAS process can inherit locked threads.
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(run_unit, *unit) for unit in units]
            try:
                for future in as_completed(futures):
                    yield future.result()
            except BaseException:
                for f in futures:
                    f.cancel()
                raise


def _require_dask() -> None:
    """Dask is the optional extra `drakevs[dask]`: say how to get it before any work starts."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise BadInput("--scheduler needs Dask, which is not installed: pip install 'drakevs[dask]'") from None


SCHEDULER_CONNECT_TIMEOUT_S = 5.0


def check_scheduler_reachable(address: str, timeout: float | None = None) -> None:
    """BadInput naming --scheduler, within about 2 x `timeout` seconds (None: SCHEDULER_CONNECT_TIMEOUT_S), unless
    a Dask scheduler answers at the address 'tcp://host:port' (or 'tls://...'): a malformed address, nothing
    listening there, or a server there that does not answer Dask's identity request in time (another kind of
    server) are all refused."""
    timeout = SCHEDULER_CONNECT_TIMEOUT_S if timeout is None else timeout
    import asyncio
    import socket
    from urllib.parse import urlsplit
    expected = f"--scheduler {shown(address)}: expected an address tcp://host:port"
    try:
        parts = urlsplit(address if "://" in address else f"tcp://{address}")
        scheme, host, port = parts.scheme, parts.hostname, parts.port
    except ValueError:  # an unclosed '[', a port out of range
        raise BadInput(expected) from None
    if scheme not in ("tcp", "tls") or not host or not port:
        raise BadInput(expected)
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as err:
        raise BadInput(f"--scheduler {shown(address)}: no scheduler reachable there "
                       f"({err.strerror or type(err).__name__})") from None
    try:
        identity = asyncio.run(asyncio.wait_for(_scheduler_identity(f"{scheme}://{parts.netloc}", timeout), timeout))
    except Exception as err:  # a timeout, a closed stream, an undecodable answer: not a Dask scheduler
        raise BadInput(f"--scheduler {shown(address)}: no Dask scheduler answers there within {timeout:g} s "
                       f"({type(err).__name__})") from None
    if not (isinstance(identity, dict) and identity.get("type") == "Scheduler"):
        raise BadInput(f"--scheduler {shown(address)}: the server there is not a Dask scheduler")


async def _scheduler_identity(address: str, timeout: float):
    """The answer of the Dask server at `address` to an identity request (a dict with type 'Scheduler')."""
    from distributed.comm import connect
    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _execute_dask(units, scheduler):
    from distributed import Client, as_completed
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        futures = [client.submit(run_unit, *unit, pure=False) for unit in units]
        try:
            for future in as_completed(futures):
                yield future.result()
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own:
            client.close()


# ---------------------------------------------------------------- rows and runs.csv

def result_row(result, engine: str) -> dict:
    m = result.metrics
    row = {"task": result.task, "method": result.method, "robot": result.robot, "engine": engine,
           "status": result.status}
    row.update({k: m.get(k) for k in METRIC_NAMES})
    row["path_length_ratio"] = path_length_ratio(m.get("path_length_m"), m.get("straight_line_distance_m"))
    row.update(sim_time_s=result.sim_time_s, wall_time_s=result.wall_time_s, scale=result.scale,
               message=result.message)
    return row


def path_length_ratio(path_length, straight):
    if path_length is None or straight is None or not straight > MIN_STRAIGHT_LINE_M:
        return None
    return path_length / straight


def _error_row(task, config: RunConfig, engine: str, err: Exception) -> dict:
    row = {k: None for k in RUN_FIELDS}
    row.update(task=task.name, method=config.method, robot=config.robot, engine=engine, status="error",
               scale=task.scale, message=f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}")
    return row


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)  # repr: full precision, so reruns compare exactly
    return str(v)


class _RunsWriter:
    """Appends rows to runs.csv, flushing each; drops a half-written last line left by an interruption."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self):
        new = not self.path.exists() or self.path.stat().st_size == 0
        if not new:
            _drop_partial_line(self.path)
            check_runs_header(self.path)
        self.file = open(self.path, "a", newline="")
        self.writer = csv.writer(self.file)
        if new:
            self.writer.writerow(RUN_FIELDS)
            self.file.flush()
        return self

    def write(self, rows):
        for row in rows:
            self.writer.writerow([_cell(row.get(k)) for k in RUN_FIELDS])
            self.file.flush()
        os.fsync(self.file.fileno())

    def __exit__(self, *exc):
        self.file.close()


def check_runs_header(path: Path) -> None:
    """BadInput naming --out unless `path` is missing, empty or a file with the columns of a sweep's runs.csv."""
    if not path.exists():
        return
    text = _runs_text(path)
    if not text:
        return
    header = next(csv.reader(io.StringIO(text, newline="")), None)
    if header != list(RUN_FIELDS):
        raise BadInput(f"--out {shown_path(path)} has other columns than a sweep's {RUNS_FILE}; use another --out")


def _runs_text(path: Path) -> str:
    """The text of a runs.csv file; BadInput naming --out if it is not a regular file or not UTF-8 (damaged)."""
    if not path.is_file():
        raise BadInput(f"--out {shown_path(path)} is not a file (a sweep's {RUNS_FILE} is); use another --out")
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise BadInput(f"--out {shown_path(path)} is damaged (not UTF-8 text at byte {err.start}); use another "
                       "--out") from None


def _complete_records(text: str) -> str:
    """The longest start of CSV text that ends at a record's end: a line end outside quotes (a quoted field may
    hold line ends; CSV doubles a quote inside a field, so outside quotes the count of '"' so far is even)."""
    end, quotes = len(text), text.count('"')  # quotes: the count in text[:end]
    while end > 0:
        if text[end - 1] == "\n" and quotes % 2 == 0:
            return text[:end]
        start = text.rfind("\n", 0, end - 1) + 1
        quotes -= text.count('"', start, end)
        end = start
    return ""


def _drop_partial_line(path: Path) -> None:
    """Cut a half-written last record (an interruption mid-write) off runs.csv."""
    text = _runs_text(path)
    complete = _complete_records(text)
    if complete != text:
        with open(path, "r+b") as f:
            f.truncate(len(complete.encode("utf-8")))


def read_runs(path) -> list[dict]:
    """The complete rows of a runs.csv (strings; empty for None); missing file: no rows. Records are parsed as
    CSV (a quoted task name may hold a line end); a half-written last record does not count. BadInput naming
    --out if the file is not a regular UTF-8 file or not CSV."""
    path = Path(path)
    if not path.exists():
        return []
    text = _complete_records(_runs_text(path))
    try:
        rows = list(csv.DictReader(io.StringIO(text, newline="")))
    except csv.Error as err:
        raise BadInput(f"--out {shown_path(path)} is damaged ({one_line(str(err), 120)}); use another --out") from None
    return [r for r in rows if r.get("status") and None not in r.values()]


# ---------------------------------------------------------------- the success table

def _float(s):
    try:
        return float(s) if s not in ("", None) else None
    except ValueError:
        return None


def summarise(rows: list[dict], methods) -> list[dict]:
    """Per method: % converged, % with a point ever outside the image, % per other status; medians over the
    converged runs of the convergence time and of path_length / straight_line_distance (pure rotations, whose
    straight line is a point, have no ratio)."""
    out = []
    for method in methods:
        rs = [r for r in rows if r["method"] == method]
        n = len(rs)

        def pct(pred):
            return 100.0 * sum(1 for r in rs if pred(r)) / n if n else None

        conv = [r for r in rs if _converged(r)]
        times = [x for x in (_float(r["convergence_time_s"]) for r in conv) if x is not None]
        ratios = [x for x in (_float(r["path_length_ratio"]) for r in conv) if x is not None]
        out.append({
            "method": method, "runs": n,
            "converged_pct": pct(_converged),
            "converged_clean_pct": pct(lambda r: _converged(r) and not _left_image(r)),
            "converged_visibility_loss_pct": pct(lambda r: _converged(r) and _left_image(r)),
            "features_left_image_pct": pct(_left_image),
            "features_lost_pct": pct(lambda r: r["status"] == "features_lost"),
            "joint_limit_pct": pct(lambda r: r["status"] == "joint_limit"),
            "timeout_pct": pct(lambda r: r["status"] == "timeout"),
            "diverged_or_error_pct": pct(lambda r: r["status"] in ("diverged", "error")),
            "median_convergence_time_s": float(np.median(times)) if times else None,
            "median_path_length_ratio": float(np.median(ratios)) if ratios else None,
        })
    return out


def _converged(row) -> bool:
    return row["status"] in ("converged", VISIBILITY_LOSS_STATUS)


def _left_image(row) -> bool:
    return row["status"] == VISIBILITY_LOSS_STATUS or row["features_left_image"] == "True"


def format_summary(summary: list[dict], title: str = "") -> str:
    head = ["method", "runs", "converged, clean %", "converged, a point left the image %", "features lost %",
            "joint limit %", "timeout %", "diverged/error %", "median conv. time (s)", "median path ratio"]
    lines = [f"# Sweep summary{': ' + title if title else ''}", "",
             "'clean': converged with every point inside the image throughout; 'a point left the image': "
             "converged, but some point was outside the image for a while. Medians over the converged runs; "
             "path ratio = path_length / straight_line_distance (undefined for pure rotations). "
             "summary.csv also has the total converged % and the % of runs of any status in which a point left "
             "the image.", "",
             "| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    shown = ("converged_clean_pct", "converged_visibility_loss_pct", "features_lost_pct", "joint_limit_pct",
             "timeout_pct", "diverged_or_error_pct")
    for s in summary:
        cells = [s["method"], str(s["runs"])] + [_fmt(s[k], 1) for k in shown]
        cells += [_fmt(s["median_convergence_time_s"], 2), _fmt(s["median_path_length_ratio"], 3)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _fmt(v, digits):
    return "–" if v is None else f"{v:.{digits}f}"


def write_summary(summary: list[dict], out_dir, title: str = "") -> None:
    """summary.csv and summary.md, each written to a .partial name first and renamed when whole."""
    out_dir = Path(out_dir)
    tmp = out_dir / "summary.csv.partial"
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(SUMMARY_FIELDS)
        for s in summary:
            w.writerow([_cell(s[k]) for k in SUMMARY_FIELDS])
    tmp.replace(out_dir / "summary.csv")
    tmp = out_dir / "summary.md.partial"
    tmp.write_text(format_summary(summary, title))
    tmp.replace(out_dir / "summary.md")


# ---------------------------------------------------------------- helpers

def _resolve_tasks(tasks):
    """(the Tasks of a task-set spec or a list of Tasks, {task name: (task file, its run overrides)} for the task
    files that give a `run:` or `robot:` section; see check_task_file_sections)."""
    sections: dict = {}
    if isinstance(tasks, str):
        from drakevs.scenarios.benchmarks import get_task_set
        return get_task_set(tasks, sections=sections), sections
    return list(tasks), sections


def check_task_file_sections(sections: dict, base: RunConfig) -> None:
    """BadInput naming the file, the section and the field for a task file whose `run:` section sets an option
    to another value than the sweep's, or that has a `robot:` section: a sweep runs every task with its own
    options (where `drakevs run` applies the file's), so the file's would be ignored. A run section's `method` is
    not compared: the sweep's methods are what it runs over."""
    for path, overrides in sections.values():
        robot = overrides.get("robot")
        if str(robot).endswith("#robot"):
            raise BadInput(f"task file {shown_path(path)}: a sweep does not apply a task file's robot: section; give "
                           "the arm as --robot (a robot description file) and remove the section")
        for name, value in overrides.items():
            swept = getattr(base, name)
            if name == "method" or swept == value:
                continue
            if dataclasses.is_dataclass(value):  # a run.weights / estimation / faults / constraints section
                name, value, swept = next((f"{name}.{f.name}", getattr(value, f.name), getattr(swept, f.name))
                                          for f in dataclasses.fields(value)
                                          if getattr(value, f.name) != getattr(swept, f.name))
            raise BadInput(f"task file {shown_path(path)}: run.{name} is {_option_text(value)}, but the sweep runs "
                           f"{_option_text(swept)}; a sweep does not apply a task file's run: section: give it as a "
                           "sweep option or remove it from the file")


def _resolve_methods(methods) -> list[str]:
    if isinstance(methods, str):
        methods = list(METHODS) if methods == "all" else [m.strip() for m in methods.split(",") if m.strip()]
    methods = list(dict.fromkeys(methods))
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise BadInput(f"unknown method(s) {shown(', '.join(unknown)) if unknown else '(none given)'}; expected some of "
                         f"{', '.join(METHODS)}")
    return methods


def _report(rows, finished: int, total: int, elapsed: float) -> None:
    rate = finished / elapsed * 60.0 if elapsed > 0 else float("nan")
    if len(rows) == 1:
        r = rows[0]
        print(f"[{finished}/{total}] {r['task']} {r['method']}: {r['status']} ({rate:.0f} runs/min)",
              file=sys.stderr)
    else:
        statuses = {}
        for r in rows:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        print(f"[{finished}/{total}] {rows[0]['method']}: {len(rows)} runs "
              f"({', '.join(f'{k} {v}' for k, v in sorted(statuses.items()))}; {rate:.0f} runs/min)",
              file=sys.stderr)
