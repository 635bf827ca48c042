"""A positioning task: the scene (object, camera poses, intrinsics) and its placement on a robot."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import math

import numpy as np

from drakevs.core.camera import (FOCAL_RANGE_PX, IMAGE_SIZE_RANGE_PX, MAX_PRINCIPAL_PX,  # noqa: F401 (re-exported)
                                 Intrinsics, in_image, view)
from drakevs.core.se3 import inverse, pose_from_row, transform_points
from drakevs.scenarios.target_motion import TargetMotion
from drakevs.errors import BadInput, check_real, shown

# Ranges a task's numbers are checked against (task files and the API): beyond them the projections and the
# weights under- or overflow in double precision.
MAX_LENGTH_M = 1e6           # any coordinate of a pose row or an object point
MAX_ANGLE_RAD = 1e4          # any angle of a pose row
SCALE_RANGE = (1e-6, 1e6)    # Task.scaled, a task file's `scale`
# FOCAL_RANGE_PX, MAX_PRINCIPAL_PX, IMAGE_SIZE_RANGE_PX: the intrinsics' ranges (drakevs.core.camera).
# Object points closer than this fraction of the object's extent are taken to coincide.
COINCIDENT_FRACTION = 1e-9
# A pose is rigid when its rotation block R has |RᵀR − I| and |det R − 1| within this, and its bottom row is
# [0, 0, 0, 1] within it.
RIGID_TOLERANCE = 1e-6
POSE_FIELDS = ("X_WC_initial", "X_WC_desired", "X_WO", "X_RW")

# docs/conventions.md: the seed scene (paper Tables 1 and 2).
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
        """Array-likes become float arrays (poses and points_O), then `check_task`."""
        for name in POSE_FIELDS + ("points_O",):
            object.__setattr__(self, name, _float_array(name, getattr(self, name)))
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
        """The same task on the scene scaled by s about the object origin (docs/conventions.md), optionally
        placed at X_RW."""
        s = check_scale("scale", s)
        o = self.X_WO[:3, 3]

        def scale_pose(X):
            Y = X.copy()
            Y[:3, 3] = o + s * (X[:3, 3] - o)
            return Y

        return replace(self, X_WC_initial=scale_pose(self.X_WC_initial), X_WC_desired=scale_pose(self.X_WC_desired),
                       points_O=self.points_O * s, scale=self.scale * s,
                       target_motion=None if self.target_motion is None else self.target_motion.scaled(s),
                       X_RW=self.X_RW if X_RW is None else X_RW)


def check_scale(where: str, s) -> float:
    return check_real(where, s, *SCALE_RANGE)


def check_pose_row(where: str, row) -> tuple:
    """A pose row (Tx, Ty, Tz, R, P, Y) with its lengths and angles in range, or BadInput naming `where`."""
    row = tuple(row)
    if len(row) != 6:
        raise BadInput(f"{where} must have 6 numbers (Tx, Ty, Tz, R, P, Y), got {len(row)}")
    return tuple(check_real(f"{where}[{k}]", x, -bound, bound)
                 for k, (x, bound) in enumerate(zip(row, (MAX_LENGTH_M,) * 3 + (MAX_ANGLE_RAD,) * 3)))


def check_intrinsics(cls, given: dict) -> Intrinsics:
    """Intrinsics from field values, each range-checked by Intrinsics itself (BadInput naming intrinsics.<field>)."""
    return cls(**given)


def _float_array(where: str, value) -> np.ndarray:
    """value as a float array, or BadInput naming `where` if it is not an array of numbers."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # a ragged list
        array = None
    if array is None or array.dtype.kind not in "iuf":  # also strings, None, booleans and objects
        got = f"an array of {value.dtype}" if isinstance(value, np.ndarray) else shown(value)  # (repr: lines)
        raise BadInput(f"{where} must be an array of numbers, got {got}")
    return array.astype(float, copy=False)


def check_pose(where: str, X: np.ndarray) -> None:
    """A 4x4 rigid transform (RIGID_TOLERANCE), finite and within MAX_LENGTH_M, or BadInput naming `where`."""
    if X.shape != (4, 4):
        raise BadInput(f"{where} must be a 4x4 pose, got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise BadInput(f"{where} has a non-finite value")
    if np.max(np.abs(X[:3, 3])) > MAX_LENGTH_M:
        raise BadInput(f"{where} has a value beyond {MAX_LENGTH_M:g} m ({np.max(np.abs(X[:3, 3])):.3g})")
    if np.max(np.abs(X[3] - (0.0, 0.0, 0.0, 1.0))) > RIGID_TOLERANCE:
        raise BadInput(f"{where} is not a rigid transform: its bottom row is {X[3].tolist()}, not [0, 0, 0, 1]")
    R = X[:3, :3]
    if (np.max(np.abs(R.T @ R - np.eye(3))) > RIGID_TOLERANCE
            or abs(np.linalg.det(R) - 1.0) > RIGID_TOLERANCE):
        raise BadInput(f"{where} is not a rigid transform: its rotation block is not orthonormal with determinant 1 "
                       f"(tolerance {RIGID_TOLERANCE:g})")


def check_name(where: str, name) -> str:
    """A name printed in one-line summaries and written in CSV rows: BadInput naming `where` unless it is a string
    that is not blank, not "." or "..", and holds no control character (tab, newline, NUL, ...) and no line or
    paragraph separator (U+0085, U+2028, U+2029)."""
    import unicodedata
    if not isinstance(name, str) or not name.strip():
        raise BadInput(f"{where} must be a non-blank string, got {shown(name)}")
    if name in (".", ".."):
        raise BadInput(f"{where} must be a name, not {name!r}")
    bad = [c for c in name if unicodedata.category(c) in ("Cc", "Zl", "Zp")]
    if bad:
        raise BadInput(f"{where} holds the control or line-separator character {bad[0]!r}: {shown(name)}")
    return name


def check_task(task: Task) -> None:
    """Reject a task the methods cannot start from, naming the problem (BadInput): name as `check_name` takes,
    intrinsics an Intrinsics, scale in SCALE_RANGE, the poses rigid 4x4 transforms (`check_pose`), points_O (N, 3)
    with N >= 4 distinct points, all in range, and every point in front of the camera and in the image at the
    initial and desired poses."""
    check_name("task name", task.name)
    if not isinstance(task.intrinsics, Intrinsics):
        raise BadInput(f"intrinsics must be a drakevs.core.camera.Intrinsics, got {type(task.intrinsics).__name__}")
    check_scale("scale", task.scale)
    if task.target_motion is not None and not isinstance(task.target_motion, TargetMotion):
        raise BadInput(f"target_motion must be a TargetMotion or None, got {type(task.target_motion).__name__}")
    for name in POSE_FIELDS:
        check_pose(name, getattr(task, name))
    P = task.points_O
    if P.ndim != 2 or P.shape[1] != 3:
        raise BadInput(f"object_points must be a list of [x, y, z] points, got shape {P.shape}")
    if P.shape[0] < 4:
        raise BadInput(f"object_points has {P.shape[0]} points; every method needs at least 4")
    if not np.all(np.isfinite(P)):
        raise BadInput("points_O has a non-finite value")
    if np.max(np.abs(P)) > MAX_LENGTH_M:
        raise BadInput(f"points_O has a value beyond {MAX_LENGTH_M:g} m ({np.max(np.abs(P)):.3g})")
    extent = float(np.max(np.ptp(P, axis=0)))
    from scipy.spatial import cKDTree  # nearest neighbours in O(N log N): a task may have 10^5 points
    distance, nearest = cKDTree(P).query(P, k=2)
    i = int(np.argmin(distance[:, 1]))
    if distance[i, 1] <= COINCIDENT_FRACTION * extent:
        j = int(nearest[i, 1]) if nearest[i, 1] != i else int(nearest[i, 0])  # two at distance 0: either order
        i, j = sorted((i, j))
        raise BadInput(f"object points {i} and {j} (0-based) coincide")
    for which in ("initial", "desired"):
        X = getattr(task, f"X_WC_{which}")
        pixels, depths = task.view(X)
        behind = np.flatnonzero(~(depths > 0))
        if behind.size:
            raise BadInput(f"object point {behind[0]} (0-based) is behind the camera at the {which} pose")
        outside = np.flatnonzero(~in_image(pixels, depths, task.intrinsics))
        if outside.size:
            raise BadInput(f"object point {outside[0]} (0-based) is outside the image at the {which} pose "
                           f"(pixel {np.round(pixels[outside[0]], 1).tolist()})")


def task_from_rows(name: str, initial_row, desired_row, object_row=SEED_OBJECT_POSE, points=SEED_OBJECT_POINTS,
                   intrinsics: Intrinsics | None = None, description: str = "", scale: float = 1.0,
                   placement_row=(0.0,) * 6, target_motion: TargetMotion | None = None) -> Task:
    """A task from pose rows (docs/conventions.md); scale != 1 or a placement row scales and places the scene (Task.scaled)."""
    rows = {where: check_pose_row(where, row) for where, row in
            (("initial_camera", initial_row), ("desired_camera", desired_row), ("object_pose", object_row),
             ("placement", placement_row))}
    task = Task(name=name, X_WC_initial=pose_from_row(rows["initial_camera"]),
                X_WC_desired=pose_from_row(rows["desired_camera"]), X_WO=pose_from_row(rows["object_pose"]),
                points_O=np.asarray(points, dtype=float), intrinsics=intrinsics or Intrinsics(),
                description=description, target_motion=target_motion)
    if scale != 1.0 or any(rows["placement"]):
        task = task.scaled(scale, X_RW=pose_from_row(rows["placement"]))
    return task


def seed_task(name: str) -> Task:
    initial, desired = SEED_CAMERA_ROWS[name]
    return task_from_rows(name, initial, desired, description=SEED_DESCRIPTIONS[name])


SEED_TASKS = tuple(SEED_CAMERA_ROWS)
