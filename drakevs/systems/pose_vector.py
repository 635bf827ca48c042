"""pose_vector: a RigidTransform port as a 12-vector [p; R row-major], so Drake's vector log sinks can record it."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from drakevs.systems.ports import pose_value, to_matrix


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
        X = to_matrix(self._X.Eval(context))
        output.SetFromVector(np.concatenate([X[:3, 3], X[:3, :3].ravel()]))


def poses_from_vectors(data: np.ndarray):
    """(positions (T, 3), rotations (T, 3, 3)) from logged pose vectors (T, 12)."""
    return data[:, :3], data[:, 3:].reshape(-1, 3, 3)
