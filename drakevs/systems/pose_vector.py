"""pose_vector: a RigidTransform port as a 12-vector [p; R row-major], so Drake's vector log sinks can record it."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from drakevs.systems.ports import pose_value

# Indices into a 3x4 [R | p] raveled column-major: p, then R row by row.
_ORDER = np.array([9, 10, 11, 0, 3, 6, 1, 4, 7, 2, 5, 8])


class PoseVector(LeafSystem):
    """A pose as a vector a VectorLogSink records.

    .. pydrake_system::

        name: pose_vector
        input_ports:
        - X
        output_ports:
        - pose_vector

    Inputs:  X (AbstractValue[RigidTransform], any frames: X_AB).
    Outputs: pose_vector (12: [p_AB (m); R_AB row-major]).
    """

    def __init__(self):
        super().__init__()
        self._X = self.DeclareAbstractInputPort("X", pose_value())
        self.DeclareVectorOutputPort("pose_vector", 12, self._calc)

    def _calc(self, context, output):
        # [p; R row-major] picked from the 3x4 [R | p] in column-major order (no arithmetic: the same numbers).
        output.SetFromVector(self._X.EvalAbstract(context).get_value().GetAsMatrix34().ravel("F")[_ORDER])


def poses_from_vectors(data: np.ndarray):
    """(positions (T, 3), rotations (T, 3, 3)) from logged pose vectors (T, 12)."""
    return data[:, :3], data[:, 3:].reshape(-1, 3, 3)
