"""Port conventions shared by the systems: poses travel as RigidTransform values, vectors as numpy arrays.

Constructors take a pose as a RigidTransform or a 4x4 array (`as_pose_matrix`) and a method as its name or a
`drakevs.core.law.Method` (`as_method`).
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform

from drakevs.errors import BadInput


def pose_value() -> AbstractValue:
    return AbstractValue.Make(RigidTransform())


def to_matrix(X: RigidTransform) -> np.ndarray:
    return X.GetAsMatrix4()


def to_rigid_transform(X: np.ndarray) -> RigidTransform:
    # Our 4x4 poses come from exact rigid-motion maths: skip the orthonormality check (a tenth of the cost).
    return RigidTransform.MakeUnchecked(X[:3])


def as_pose_matrix(X, name: str = "pose") -> np.ndarray:
    """A RigidTransform or a 4x4 array as a 4x4 float array (a copy)."""
    if isinstance(X, RigidTransform):
        return X.GetAsMatrix4()
    M = np.array(X, dtype=float)
    if M.shape != (4, 4):
        raise BadInput(f"{name} must be a RigidTransform or a 4x4 array, got shape {M.shape}")
    return M


def as_method(method):
    """A method name ("hybrid", "pbvs", ...) or a drakevs.core.law.Method, as a Method."""
    from drakevs.core.law import Method, get_method
    if isinstance(method, Method):
        return method
    if isinstance(method, str):
        return get_method(method)
    raise BadInput(f"method must be a method name or a drakevs.core.law.Method, got {type(method).__name__}")
