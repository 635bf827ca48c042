"""Benchmark task sets: the canonical tests of Gans, Hutchinson & Corke (2003), the seed tasks, seeded random tasks.

Every canonical task is the seed object seen from a frontal desired pose and an initial pose given as a motion in
the desired camera frame C*: X_WC_initial = X_WC* · X_C*C. The desired pose is the seed2 one moved back to 2 m
(CANONICAL_DESIRED_ROW): at seed2's 1.5 m, point P5 leaves the 480 px image height when the view turns by 30° or
60° about the optical axis, so the rotation series could not start with every point visible.

`get_task_set(spec)` turns a spec string into a list of tasks:
  canonical | seed | random:N | random:N:SEED | FILE.yaml, and comma-separated combinations ('canonical,seed').
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from drakevs.core.se3 import make_pose, pose_from_row, rot_x, rot_y, rot_z, rotation_from_theta_u
from drakevs.errors import BadInput, shown
from drakevs.scenarios.tasks import (SEED_OBJECT_POINTS, SEED_OBJECT_POSE, SEED_TASKS, Task, check_task,
                                     seed_task)

CANONICAL_DESIRED_ROW = (0.0, -2.0, 0.0, 0.0, 0.0, -1.57)
OPTICAL_AXIS_ANGLES_DEG = (30, 60, 90, 120, 150, 180)
DEFAULT_RANDOM_SEED = 0


def _motion(R=np.eye(3), p=(0.0, 0.0, 0.0)) -> np.ndarray:
    return make_pose(np.asarray(R, dtype=float), np.asarray(p, dtype=float))


def _scene_task(name: str, X_CdesC: np.ndarray, description: str, desired_row=CANONICAL_DESIRED_ROW) -> Task:
    X_WCdes = pose_from_row(desired_row)
    return Task(name=name, X_WC_initial=X_WCdes @ X_CdesC, X_WC_desired=X_WCdes,
                X_WO=pose_from_row(SEED_OBJECT_POSE), points_O=np.asarray(SEED_OBJECT_POINTS, dtype=float),
                description=description)


def _object_centre_in_desired() -> np.ndarray:
    X_WCdes = pose_from_row(CANONICAL_DESIRED_ROW)
    p_WO = pose_from_row(SEED_OBJECT_POSE)[:3, 3]
    return X_WCdes[:3, :3].T @ (p_WO - X_WCdes[:3, 3])


def _orbit(R: np.ndarray) -> np.ndarray:
    """Camera motion R about an axis through the object origin: the camera keeps looking at the object."""
    c = _object_centre_in_desired()
    return _motion(p=c) @ _motion(R) @ _motion(p=-c)


def canonical_tasks() -> list[Task]:
    """Gans, Hutchinson & Corke (2003) performance tests on the seed object."""
    tasks = []
    for a in OPTICAL_AXIS_ANGLES_DEG:
        tasks.append(_scene_task(f"rotz-{a}", _motion(rot_z(np.deg2rad(a))),
                                 f"pure rotation of {a} deg about the optical axis"))
    # Along the optical axis: +z is towards the object (the camera looks along its z).
    tasks.append(_scene_task("transz-toward-0.5", _motion(p=(0, 0, -0.5)),
                             "pure translation along the optical axis: start 0.5 m farther, move towards"))
    tasks.append(_scene_task("transz-away-0.5", _motion(p=(0, 0, 0.5)),
                             "pure translation along the optical axis: start 0.5 m closer, move away"))
    # Rotation about the camera's own y axis (perpendicular to the optical axis): the image slides sideways.
    tasks.append(_scene_task("roty-5", _motion(rot_y(np.deg2rad(5))),
                             "pure rotation of 5 deg about the camera y axis (perpendicular to the optical axis)"))
    # Feature-plane rotation: the camera orbits the object about an axis perpendicular to the optical axis.
    for a in (30, 60):
        tasks.append(_scene_task(f"orbity-{a}", _orbit(rot_y(np.deg2rad(a))),
                                 f"camera orbits the object by {a} deg about an axis parallel to its y axis"))
    tasks.append(_scene_task("orbitx-30", _orbit(rot_x(np.deg2rad(30))),
                             "camera orbits the object by 30 deg about an axis parallel to its x axis"))
    tasks.append(_scene_task(
        "general", _orbit(rot_y(np.deg2rad(20)) @ rot_x(np.deg2rad(-15))) @ _motion(rot_z(np.deg2rad(100)),
                                                                                     (0.1, -0.05, -0.4)),
        "general motion: orbit 20 deg / -15 deg, roll 100 deg about the optical axis, back 0.4 m"))
    return tasks


def seed_tasks() -> list[Task]:
    return [seed_task(name) for name in SEED_TASKS]


def random_task(index: int, seed: int = DEFAULT_RANDOM_SEED, max_offset=(0.4, 0.4, 0.6),
                max_roll: float = np.pi, max_tilt: float = np.deg2rad(15.0), max_tries: int = 1000) -> Task:
    """Task `index` of the random family `seed`: a camera pose around the canonical desired pose.

    Position: uniform offset in the box ±max_offset (desired camera frame, metres); orientation: aimed at the
    object origin, then rolled about the optical axis by U(−max_roll, max_roll) and tilted by up to max_tilt about
    a random axis in the image plane. Poses from which a point is not visible are rejected and resampled. Each
    task draws from its own generator (seed, index), so random:N is a prefix of random:M for N < M.
    """
    rng = np.random.default_rng([int(seed), int(index)])
    c = _object_centre_in_desired()
    offset = np.asarray(max_offset, dtype=float)
    last = None
    for _ in range(max_tries):
        p = rng.uniform(-offset, offset)
        R_aim = _look_at(c - p)
        phi = rng.uniform(0.0, 2.0 * np.pi)
        axis = np.array([np.cos(phi), np.sin(phi), 0.0])
        tilt = rng.uniform(0.0, max_tilt)
        roll = rng.uniform(-max_roll, max_roll)
        R = R_aim @ _axis_angle(axis, tilt) @ rot_z(roll)
        try:  # Task checks visibility at both poses
            return _scene_task(f"random-{seed}-{index:05d}", _motion(R, p),
                               f"random task {index} of seed {seed}")
        except ValueError as err:
            last = err
    raise RuntimeError(f"random task {index} of seed {seed}: no visible start in {max_tries} tries ({last})")


def _look_at(direction: np.ndarray) -> np.ndarray:
    """Rotation (in C*) of a camera whose z points along `direction`, its x kept as close to C*'s x as possible."""
    z = direction / np.linalg.norm(direction)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    return rotation_from_theta_u(np.asarray(axis, dtype=float) * angle)


MAX_RANDOM_TASKS = 1_000_000  # random:N beyond this is a typo, not a campaign


def random_tasks(n: int, seed: int = DEFAULT_RANDOM_SEED, **kwargs) -> list[Task]:
    """n seeded random tasks with every point visible at the start (see random_task)."""
    if not 0 <= n <= MAX_RANDOM_TASKS:
        raise BadInput(f"the number of random tasks must be in [0, {MAX_RANDOM_TASKS}], got {shown(n)}")
    if not 0 <= seed < 2**63:
        raise BadInput(f"the seed of random tasks must be in [0, 2**63), got {shown(seed)}")
    return [random_task(i, seed, **kwargs) for i in range(n)]


def get_task_set(spec: str, _including=(), sections: dict | None = None) -> list[Task]:
    """Tasks named by `spec`: canonical | seed | random:N[:SEED] | a .yaml file, or several joined by commas.

    A YAML file either is a single task file (loaded by drakevs.scenarios.files.load_task_file) or holds
    `tasks: [...]`, each entry a spec string of its own (a task name, a set, or a task file path relative to
    the list file). A spec that is as a whole an existing .yaml file is that one file, commas in its path and all.
    A list that includes itself, directly or not, is refused (BadInput), as is any malformed list; both kinds of
    file are read by drakevs.scenarios.files.read_yaml (one parse, positions in errors).

    sections: a dict to receive, for each task file that gives a `run:` or `robot:` section, task name -> (the
    file's path, its run overrides as drakevs.scenarios.files.load_run_file returns them); a task set itself
    keeps only the tasks.
    """
    tasks: list[Task] = []
    whole = str(spec).strip()
    is_one_file = whole.endswith((".yaml", ".yml")) and Path(whole).is_file()  # a path with a comma in it
    for part in [whole] if is_one_file else (p.strip() for p in str(spec).split(",")):
        if not part:
            continue
        tasks.extend(_task_set_part(part, _including, sections))
    if not tasks:
        raise BadInput(f"task set {shown(spec)} names no task")
    names = [t.name for t in tasks]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise BadInput(f"task set {shown(spec)} names the same task twice: {shown(', '.join(dup))}")
    return tasks


def _task_set_part(part: str, including=(), sections=None) -> list[Task]:
    if part == "canonical":
        return canonical_tasks()
    if part == "seed":
        return seed_tasks()
    if part in SEED_TASKS:
        return [seed_task(part)]
    canonical = {t.name: t for t in canonical_tasks()} if not part.startswith("random") else {}
    if part in canonical:
        return [canonical[part]]
    if part.startswith("random:"):
        fields = part.split(":")
        try:
            n = int(fields[1])
            seed = int(fields[2]) if len(fields) > 2 else DEFAULT_RANDOM_SEED
            if len(fields) > 3:
                raise ValueError
        except (ValueError, IndexError):
            raise BadInput(f"random task set must read random:N or random:N:SEED, got {shown(part)}") from None
        return random_tasks(n, seed)
    if part.endswith((".yaml", ".yml")):
        return _load_yaml_set(Path(part), including, sections)
    raise BadInput(f"unknown task set {shown(part)}; expected canonical, seed, random:N[:SEED], a task name "
                   "or a .yaml file")


def _load_yaml_set(path: Path, including=(), sections=None) -> list[Task]:
    from drakevs.scenarios.files import load_task_data, read_yaml
    key = path.resolve()
    if key in including:
        raise BadInput(f"task list {path} includes itself")
    data = read_yaml(path, "task list")
    if isinstance(data, dict) and "tasks" in data:
        entries = data["tasks"]
        extra = [k for k in data if k != "tasks"]
        if extra:
            raise BadInput(f"task list {path}: unknown field {shown(extra[0])} (a list has only 'tasks')")
        if not isinstance(entries, list) or not entries:
            raise BadInput(f"task list {path}: 'tasks' must be a non-empty list of task names, sets or files")
        tasks = []
        for k, entry in enumerate(entries):
            if not isinstance(entry, str):
                raise BadInput(f"task list {path}: tasks[{k}] must be a task name, set or file, got {shown(entry)}")
            if entry.endswith((".yaml", ".yml")) and not Path(entry).is_absolute():
                entry = str(path.parent / entry)
            tasks.extend(get_task_set(entry, (*including, key), sections))
        return tasks
    task, overrides = load_task_data(data, path)
    if sections is not None and overrides:
        sections[task.name] = (path, overrides)
    return [task]
