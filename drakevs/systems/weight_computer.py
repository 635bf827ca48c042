"""weight_computer: the method's row weights from the image, the straight path and (on a robot) the joints."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform

from drakevs.core.camera import Intrinsics
from drakevs.core.features import RowLayout
from drakevs.core.law import Method
from drakevs.core.step import ControlStep
from drakevs.core.weights import WeightParams
from drakevs.systems.ports import as_method, pose_value, to_matrix


class WeightComputer(LeafSystem):
    """The method's row weights Λ (docs: the weights), from the image, the straight path and the joints.

    .. pydrake_system::

        name: weight_computer
        input_ports:
        - pixels
        - visible
        - X_CdesC
        - joint_positions (with joint_limits only)
        output_ports:
        - row_weights
        - lambdas

    Inputs:
      pixels           2N: measured (u, v) of each point (px).
      visible          N: visibility in [0, 1] (a fading point still counts, at its weight).
      X_CdesC          AbstractValue[RigidTransform]: the camera C in the desired camera frame C* (m); its origin
                       is the camera's position on the straight segment's frame.
      joint_positions  n_joints: the arm's q (rad); declared only when `joint_limits` is given.
    Outputs:
      row_weights      3N+6: one weight per row of the stack [x1, y1, ..., xN, yN, log Z1..N, t (3), θu (3)].
      lambdas          2: [λ1, λ2] as the log records them (for per-row methods: the mean over the point rows
                       and over the pose rows).

    Args:
      method: a method name ("hybrid", "pbvs", ...) or a drakevs.core.law.Method.
      segment_start: the camera origin at the start, in the desired camera frame (3, m); the segment ends at the
        desired origin. A RigidTransform X_C*C (the start pose) is accepted too.
      joint_limits: (lower, upper) in rad adds the `joint_positions` input (robot runs).
    """

    def __init__(self, method: Method | str, n_points: int, intrinsics_estimate: Intrinsics, params: WeightParams,
                 segment_start: np.ndarray, path_scale: float = 1.0, reference_point: int = 0,
                 joint_limits: tuple | None = None):
        super().__init__()
        method = as_method(method)
        if isinstance(segment_start, RigidTransform):
            segment_start = segment_start.translation()
        n = n_points
        # The weights half of the compiled control step, B = 1 (the goal features are the law's business).
        self._step = ControlStep(method, np.zeros((1, n, 2)), np.ones((1, n)), intrinsics=intrinsics_estimate,
                                 params=params, reference_point=reference_point,
                                 segment_start=np.asarray(segment_start, dtype=float)[None], length_scale=path_scale,
                                 joint_limits=joint_limits)
        self._pixels = self.DeclareVectorInputPort("pixels", 2 * n)
        self._visible = self.DeclareVectorInputPort("visible", n)
        self._X_CdesC = self.DeclareAbstractInputPort("X_CdesC", pose_value())
        prerequisites = {self._pixels.ticket(), self._visible.ticket(), self._X_CdesC.ticket()}
        self._q = None
        if joint_limits is not None:
            self._q = self.DeclareVectorInputPort("joint_positions", len(joint_limits[0]))
            prerequisites.add(self._q.ticket())
        self._size = RowLayout(n).size
        # [row weights, λ1, λ2], written in place by the compiled step (each context owns its copy).
        self._weights = self.DeclareCacheEntry(
            "weights", ValueProducer(allocate=AbstractValue.Make(np.zeros((1, self._size + 2))).Clone,
                                     calc=self._calc_weights), prerequisites)
        self.DeclareVectorOutputPort("row_weights", RowLayout(n).size, self._calc_row_weights,
                                     {self._weights.ticket()})
        self.DeclareVectorOutputPort("lambdas", 2, self._calc_lambdas, {self._weights.ticket()})

    def _calc_weights(self, context, value):
        self._step.weights_into(
            self._pixels.Eval(context).reshape(1, -1, 2),
            self._visible.Eval(context).reshape(1, -1),  # a fading point is still seen, at its weight
            to_matrix(self._X_CdesC.Eval(context))[None, :3, 3],
            None if self._q is None else self._q.Eval(context).reshape(1, -1),
            value.get_mutable_value())

    def _calc_row_weights(self, context, output):
        output.SetFromVector(self._weights.Eval(context)[0, :self._size])

    def _calc_lambdas(self, context, output):
        output.SetFromVector(self._weights.Eval(context)[0, self._size:])
