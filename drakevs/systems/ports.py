"""Port conventions shared by the systems: poses travel as RigidTransform values, vectors as numpy arrays.

Constructors take a pose as a RigidTransform or a 4x4 rigid array (`as_pose_matrix`) and a method as its name or a
`drakevs.core.law.Method` (`as_method`). Every constructor checks its arguments with the checkers here (and
drakevs.errors'): BadInput (a ValueError) names the argument and the value, before any port is declared.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform

from drakevs.errors import BadInput, check_array, check_instance, check_integer, check_real, shown


def pose_value() -> AbstractValue:
    return AbstractValue.Make(RigidTransform())


def to_matrix(X: RigidTransform) -> np.ndarray:
    return X.GetAsMatrix4()


def to_rigid_transform(X: np.ndarray) -> RigidTransform:
    # Our 4x4 poses come from exact rigid-motion maths: skip the orthonormality check (a tenth of the cost).
    return RigidTransform.MakeUnchecked(X[:3])


def as_pose_matrix(X, name: str = "pose") -> np.ndarray:
    """A RigidTransform or a 4x4 array as a 4x4 float array (a copy); BadInput naming `name` if the array is not a
    finite rigid transform (drakevs.scenarios.tasks.check_pose: the rotation block orthonormal with determinant 1
    and the bottom row [0, 0, 0, 1], within RIGID_TOLERANCE, as a task's poses)."""
    if isinstance(X, RigidTransform):
        return X.GetAsMatrix4()
    from drakevs.scenarios.tasks import check_pose
    M = check_array(name, X, finite=False)
    if M.shape != (4, 4):
        raise BadInput(f"{name} must be a RigidTransform or a 4x4 array, got shape {M.shape}")
    check_pose(name, M)
    return M


def check_n_points(where: str, value) -> int:
    """A number of points N as an int, at least 1; BadInput naming `where` otherwise."""
    return check_integer(where, value, 1)


def check_points(where: str, value, n_points: int | None = None) -> np.ndarray:
    """(N, 3) finite points (m) as a float array (a copy), N >= 1 (N = n_points when given); BadInput naming
    `where` otherwise (a flat list of 3N numbers is not taken for points)."""
    points = check_array(where, value, finite=False)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
        raise BadInput(f"{where} must be (N, 3) points with N >= 1, got shape {points.shape}")
    if n_points is not None and points.shape[0] != n_points:
        raise BadInput(f"{where} must have n_points = {n_points} points, got {points.shape[0]}")
    if not np.all(np.isfinite(points)):
        raise BadInput(f"{where} must be finite, got {shown(points.tolist())}")
    return points


def check_intrinsics(where: str, value):
    """value itself if it is a drakevs.core.camera.Intrinsics; BadInput naming `where` otherwise."""
    from drakevs.core.camera import Intrinsics
    return check_instance(where, value, Intrinsics)


def check_period(where: str, value) -> float:
    """A control period (s) as a float, positive and finite; BadInput naming `where` otherwise."""
    return check_real(where, value, 0.0, low_open=True)


def check_depth_scale(where: str, value) -> float:
    """A depth estimate's error factor as a float in drakevs.config.ESTIMATION_SCALE_RANGE (1: exact), as a run's
    estimation.depth_scale; BadInput naming `where` otherwise."""
    from drakevs.config import ESTIMATION_SCALE_RANGE
    return check_real(where, value, *ESTIMATION_SCALE_RANGE)


def as_method(method):
    """A method name ("hybrid", "pbvs", ...) or a drakevs.core.law.Method, as a Method."""
    from drakevs.core.law import Method, get_method
    if isinstance(method, Method):
        return method
    if isinstance(method, str):
        return get_method(method)
    raise BadInput(f"method must be a method name or a drakevs.core.law.Method, got {type(method).__name__}")
