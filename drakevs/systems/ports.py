"""Port conventions shared by the systems: poses travel as RigidTransform values, vectors as numpy arrays."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix


def pose_value() -> AbstractValue:
    return AbstractValue.Make(RigidTransform())


def to_matrix(X: RigidTransform) -> np.ndarray:
    return X.GetAsMatrix4()


def to_rigid_transform(X: np.ndarray) -> RigidTransform:
    # Our 4x4 poses come from exact rigid-motion maths: skip the orthonormality check (half the cost).
    return RigidTransform(RotationMatrix.MakeUnchecked(X[:3, :3]), X[:3, 3])
