"""weight_computer: the method's row weights from the image, the straight path and (on a robot) the joints."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem, NumericParameterIndex, ValueProducer
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform

from drakevs.core.camera import Intrinsics
from drakevs.core.features import RowLayout
from drakevs.core.law import METHODS, Method
from drakevs.core.step import ControlStep
from drakevs.core.weights import WeightParams
from drakevs.errors import check_array
from drakevs.systems.ports import as_method, check_instance, check_intrinsics, check_n_points, pose_value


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
      n_points: N (an integer, at least 1). intrinsics_estimate: the controller's Intrinsics. params: WeightParams.
      Every argument is checked (the rest by ControlStep): BadInput (a ValueError) names the one that is not of
      its type, shape or range.

    Parameters (one numeric parameter vector in the context, read once per evaluation): [σ_d (px), σ_r (m, times
    path_scale), method] (defaults: params' sigmas and 0; method is an index into `method_names()`, 0 = the
    constructor's method, as in HybridController). `set_sigmas` and `set_method` write them into a context (a
    live view tunes a running loop so).
    """

    def __init__(self, method: Method | str, n_points: int, intrinsics_estimate: Intrinsics, params: WeightParams,
                 segment_start: np.ndarray, path_scale: float = 1.0, reference_point: int = 0,
                 joint_limits: tuple | None = None):
        method = as_method(method)
        n = check_n_points("n_points", n_points)
        intrinsics_estimate = check_intrinsics("intrinsics_estimate", intrinsics_estimate)
        params = check_instance("params", params, WeightParams)
        if isinstance(segment_start, RigidTransform):
            segment_start = segment_start.translation()
        segment_start = check_array("segment_start", segment_start, (3,))
        super().__init__()
        # The weights half of the compiled control step, B = 1 (the goal features are the law's business).
        # One step per method the `method` parameter can select, the constructor's first.
        self._methods = (method,) + tuple(m for m in METHODS.values() if m.name != method.name)
        self._steps = [ControlStep(m, np.zeros((1, n, 2)), np.ones((1, n)), intrinsics=intrinsics_estimate,
                                   params=params, reference_point=reference_point,
                                   segment_start=segment_start,
                                   length_scale=path_scale, joint_limits=joint_limits)
                       for m in self._methods]
        self._default_sigmas = (float(params.sigma_d), float(params.sigma_r))
        self._parameters = self.DeclareNumericParameter(BasicVector([*self._default_sigmas, 0.0]))
        self._pixels = self.DeclareVectorInputPort("pixels", 2 * n)
        self._visible = self.DeclareVectorInputPort("visible", n)
        self._X_CdesC = self.DeclareAbstractInputPort("X_CdesC", pose_value())
        prerequisites = {self._pixels.ticket(), self._visible.ticket(), self._X_CdesC.ticket(),
                         self.numeric_parameter_ticket(NumericParameterIndex(self._parameters))}
        self._q = None
        if joint_limits is not None:
            self._q = self.DeclareVectorInputPort("joint_positions", len(joint_limits[0]))
            prerequisites.add(self._q.ticket())
        self._size = RowLayout(n).size
        # [row weights, λ1, λ2], written in place by the compiled step (each context owns its copy).
        self._weights = self.DeclareCacheEntry(
            "weights", ValueProducer(allocate=AbstractValue.Make(np.zeros(self._size + 2)).Clone,
                                     calc=self._calc_weights), prerequisites)
        self.DeclareVectorOutputPort("row_weights", RowLayout(n).size, self._calc_row_weights,
                                     {self._weights.ticket()})
        self.DeclareVectorOutputPort("lambdas", 2, self._calc_lambdas, {self._weights.ticket()})

    def method_names(self) -> list[str]:
        """The methods the `method` parameter selects, by index."""
        return [m.name for m in self._methods]

    def set_method(self, context, name: str) -> None:
        context.get_mutable_numeric_parameter(self._parameters).SetAtIndex(2, float(self.method_names().index(name)))

    def set_sigmas(self, context, sigma_d: float, sigma_r: float) -> None:
        if not (np.isfinite(sigma_d) and sigma_d > 0 and np.isfinite(sigma_r) and sigma_r > 0):
            raise ValueError(f"sigma_d and sigma_r must be positive finite numbers, got {sigma_d}, {sigma_r}")
        parameters = context.get_mutable_numeric_parameter(self._parameters)
        parameters.SetAtIndex(0, float(sigma_d))
        parameters.SetAtIndex(1, float(sigma_r))

    def sigmas(self, context) -> tuple[float, float]:
        """(σ_d px, σ_r m) in the context."""
        v = context.get_numeric_parameter(self._parameters).get_value()
        return float(v[0]), float(v[1])

    def _calc_weights(self, context, value):
        sigma_d, sigma_r, method = context.get_numeric_parameter(self._parameters).get_value().tolist()
        self._steps[int(method)].weights_one(
            self._pixels.Eval(context),
            self._visible.Eval(context),  # a fading point is still seen, at its weight
            self._X_CdesC.EvalAbstract(context).get_value().translation(),
            None if self._q is None else self._q.Eval(context),
            value.get_mutable_value(),
            None if sigma_d == self._default_sigmas[0] else sigma_d,
            None if sigma_r == self._default_sigmas[1] else sigma_r)

    def _calc_row_weights(self, context, output):
        output.SetFromVector(self._weights.EvalAbstract(context).get_value()[:self._size])

    def _calc_lambdas(self, context, output):
        output.SetFromVector(self._weights.EvalAbstract(context).get_value()[self._size:])
