"""weight_computer: the method's row weights from the image, the straight path and (on a robot) the joints."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.common.value import AbstractValue

from drakevs.core.camera import Intrinsics
from drakevs.core.features import RowLayout
from drakevs.core.law import Method
from drakevs.core.step import StepWeights
from drakevs.core.weights import WeightParams
from drakevs.systems.ports import pose_value, to_matrix


class WeightComputer(LeafSystem):
    """Outputs `row_weights` (3N+6, SPEC §3 layout) and `lambdas` ([λ1, λ2] as the log records them).

    `segment_start` is the camera origin at the start, in the desired camera frame; the segment ends at the
    desired origin. `joint_limits` = (lower, upper) adds a `joint_positions` input (robot runs).
    """

    def __init__(self, method: Method, n_points: int, intrinsics_estimate: Intrinsics, params: WeightParams,
                 segment_start: np.ndarray, path_scale: float = 1.0, reference_point: int = 0,
                 joint_limits: tuple | None = None):
        super().__init__()
        self._weights_of = StepWeights(method, n_points, intrinsics_estimate, params, segment_start,
                                       reference_point=reference_point, path_scale=path_scale,
                                       joint_limits=joint_limits)
        n = n_points
        self._pixels = self.DeclareVectorInputPort("pixels", 2 * n)
        self._visible = self.DeclareVectorInputPort("visible", n)
        self._X_CdesC = self.DeclareAbstractInputPort("X_CdesC", pose_value())
        prerequisites = {self._pixels.ticket(), self._visible.ticket(), self._X_CdesC.ticket()}
        self._q = None
        if joint_limits is not None:
            self._q = self.DeclareVectorInputPort("joint_positions", len(joint_limits[0]))
            prerequisites.add(self._q.ticket())
        zeros = (np.zeros(RowLayout(n).size), np.zeros(2))
        self._weights = self.DeclareCacheEntry(
            "weights", ValueProducer(allocate=AbstractValue.Make(zeros).Clone, calc=self._calc_weights),
            prerequisites)
        self.DeclareVectorOutputPort("row_weights", RowLayout(n).size, self._calc_row_weights,
                                     {self._weights.ticket()})
        self.DeclareVectorOutputPort("lambdas", 2, self._calc_lambdas, {self._weights.ticket()})

    def _calc_weights(self, context, value):
        w, lam1, lam2 = self._weights_of(
            self._pixels.Eval(context).reshape(-1, 2),
            self._visible.Eval(context),  # a fading point is still seen, at its weight
            to_matrix(self._X_CdesC.Eval(context))[:3, 3],
            None if self._q is None else self._q.Eval(context))
        value.set_value((w, np.array([lam1, lam2])))

    def _calc_row_weights(self, context, output):
        output.SetFromVector(self._weights.Eval(context)[0])

    def _calc_lambdas(self, context, output):
        output.SetFromVector(self._weights.Eval(context)[1])
