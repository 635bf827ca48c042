"""A positioning task: the scene (object, camera poses, intrinsics) and its placement on a robot."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from drakevs.core.camera import Intrinsics, in_image, view
from drakevs.core.se3 import inverse, pose_from_row, transform_points
from drakevs.scenarios.target_motion import TargetMotion

# SPEC §1: the seed scene (paper Tables 1 and 2).
SEED_OBJECT_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, -1.57)
SEED_OBJECT_POINTS = (
    (0.0, 0.0, 0.0), (0.25, 0.25, 0.0), (-0.25, 0.25, 0.0),
    (-0.25, -0.25, 0.0), (-0.25, 0.25, -0.2), (-0.2, -0.2, 0.1),
)
SEED_CAMERA_ROWS = {
    "seed1": ((0.0, -1.7, 0.0, 0.0, 0.0, -1.57), (0.0, -1.7, 0.0, 0.0, 0.78, -1.57)),
    "seed2": ((2.15, -2.09, 0.0, 0.8, -0.6, -1.57), (0.0, -1.5, 0.0, 0.0, 0.0, -1.57)),
}
SEED_DESCRIPTIONS = {
    "seed1": "camera retreat: pure rotation of 0.78 rad about the optical axis",
    "seed2": "Cartesian path: general motion in which PBVS loses a point",
}


@dataclass(frozen=True)
class Task:
    """A positioning task in its scene frame W (the seed's world frame).

    X_WC_initial / X_WC_desired / X_WO: 4x4 poses; points_O: (N, 3) object points in O. `scale` is the factor the
    scene was scaled by about the object (1 for the full-size scene); `X_RW` places the scene frame in a robot's
    world (identity on the free camera).
    """

    name: str
    X_WC_initial: np.ndarray
    X_WC_desired: np.ndarray
    X_WO: np.ndarray
    points_O: np.ndarray
    intrinsics: Intrinsics = field(default_factory=Intrinsics)
    scale: float = 1.0
    X_RW: np.ndarray = field(default_factory=lambda: np.eye(4))
    description: str = ""
    target_motion: TargetMotion | None = None  # a moving object (X_WO is then its pose at t = 0)

    def __post_init__(self):
        check_task(self)

    @property
    def n_points(self) -> int:
        return self.points_O.shape[0]

    @property
    def points_W(self) -> np.ndarray:
        return transform_points(self.X_WO, self.points_O)

    def view(self, X_WC: np.ndarray):
        """(pixels (N, 2), depths (N,)) of the object seen from camera pose X_WC."""
        return view(X_WC, self.points_W, self.intrinsics)

    @property
    def X_CdesC_initial(self) -> np.ndarray:
        return inverse(self.X_WC_desired) @ self.X_WC_initial

    def scaled(self, s: float, X_RW: np.ndarray | None = None) -> "Task":
        """The same task on the scene scaled by s about the object origin (SPEC §1), optionally placed at X_RW."""
        if not (np.isfinite(s) and s > 0):
            raise ValueError(f"scale must be a positive finite number, got {s}")
        o = self.X_WO[:3, 3]

        def scale_pose(X):
            Y = X.copy()
            Y[:3, 3] = o + s * (X[:3, 3] - o)
            return Y

        return replace(self, X_WC_initial=scale_pose(self.X_WC_initial), X_WC_desired=scale_pose(self.X_WC_desired),
                       points_O=self.points_O * s, scale=self.scale * s,
                       target_motion=None if self.target_motion is None else self.target_motion.scaled(s),
                       X_RW=self.X_RW if X_RW is None else np.asarray(X_RW, dtype=float))


def check_task(task: Task) -> None:
    """Reject a task whose geometry the methods cannot start from, naming the problem."""
    P = np.asarray(task.points_O)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"object_points must be a list of [x, y, z] points, got shape {P.shape}")
    if P.shape[0] < 4:
        raise ValueError(f"object_points has {P.shape[0]} points; every method needs at least 4")
    for name in ("X_WC_initial", "X_WC_desired", "X_WO", "X_RW", "points_O"):
        if not np.all(np.isfinite(getattr(task, name))):
            raise ValueError(f"{name} has a non-finite value")
    d = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=-1) + np.eye(P.shape[0])
    if np.min(d) < 1e-6:
        i, j = np.unravel_index(np.argmin(d), d.shape)
        raise ValueError(f"object points {i + 1} and {j + 1} coincide")
    for which in ("initial", "desired"):
        X = getattr(task, f"X_WC_{which}")
        pixels, depths = task.view(X)
        behind = np.flatnonzero(~(depths > 0))
        if behind.size:
            raise ValueError(f"object point {behind[0] + 1} is behind the camera at the {which} pose")
        outside = np.flatnonzero(~in_image(pixels, depths, task.intrinsics))
        if outside.size:
            raise ValueError(f"object point {outside[0] + 1} is outside the image at the {which} pose "
                             f"(pixel {np.round(pixels[outside[0]], 1).tolist()})")


def task_from_rows(name: str, initial_row, desired_row, object_row=SEED_OBJECT_POSE, points=SEED_OBJECT_POINTS,
                   intrinsics: Intrinsics | None = None, description: str = "") -> Task:
    return Task(name=name, X_WC_initial=pose_from_row(initial_row), X_WC_desired=pose_from_row(desired_row),
                X_WO=pose_from_row(object_row), points_O=np.asarray(points, dtype=float),
                intrinsics=intrinsics or Intrinsics(), description=description)


def seed_task(name: str) -> Task:
    initial, desired = SEED_CAMERA_ROWS[name]
    return task_from_rows(name, initial, desired, description=SEED_DESCRIPTIONS[name])


SEED_TASKS = tuple(SEED_CAMERA_ROWS)


def get_task(name: str) -> Task:
    """A task by name (seed1, seed2) or from a YAML task file (path ending in .yaml / .yml)."""
    if name in SEED_CAMERA_ROWS:
        return seed_task(name)
    if name.endswith((".yaml", ".yml")):
        from drakevs.scenarios.files import load_task_file
        return load_task_file(name)
    raise ValueError(f"unknown task {name!r}; expected seed1, seed2 or a .yaml task file")
