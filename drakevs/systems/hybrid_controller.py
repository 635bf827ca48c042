"""hybrid_controller: the weighted law V_C = −μ (ΛJ)⁺ Λe, in a periodic discrete update (state output V_C)."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drakevs.core.law import METHODS, Method
from drakevs.core.step import LAW_COLUMNS, LAW_COLUMNS_CONSTRAINED, ControlStep
from drakevs.errors import BadInput, check_array
from drakevs.systems.ports import as_method, pose_value

# Indices into a 4x4 pose raveled row-major: p, then R row by row (drakevs.systems.pose_vector's layout).
_POSE_VECTOR = np.array([3, 7, 11, 0, 1, 2, 4, 5, 6, 8, 9, 10])


class HybridController(LeafSystem):
    """V_C = −μ (ΛJ)⁺ Λe over the method's rows (docs: the law); every method is this block with other weights.

    .. pydrake_system::

        name: hybrid_controller
        input_ports:
        - features
        - depth_estimates
        - X_CdesC
        - row_weights
        - visible
        - joint_positions
        - joint_velocity_map
        output_ports:
        - V_C
        - error_norm
        - X_CdesC_held
        - constraint_report

    (visible, constraint_report: the constrained laws only; joint_positions, joint_velocity_map: those on a robot.)

    Inputs:
      features         2N: normalised (x, y) of each point (feature_extractor's).
      depth_estimates  N: estimated depth Z of each point in the camera frame (m).
      X_CdesC          AbstractValue[RigidTransform]: the camera C in the desired camera frame C* (m).
      row_weights      3N+6: Λ, one weight per row (weight_computer's layout).
      The constrained laws (`qp`, `hybrid-qp`, docs/qp.md) also read:
      visible          N: > 0 where the point is seen (feature_extractor's): only seen points are constrained.
      joint_positions  nq (rad), robot runs (joint_limits given): the arm's q.
      joint_velocity_map  6 nq: P row-major, q̇ = P V_C (systems.JointVelocityMap), robot runs.
    Outputs (discrete state, updated every `period` s and held in between: zero-order hold):
      V_C              6: the commanded camera twist [v; ω] in C (m/s, rad/s).
      error_norm       1: ‖e‖ over the rows with a non-zero weight, weights not applied (normalised image units
                       and metres / length_scale, radians).
      X_CdesC_held     12: the X_CdesC input the last update read, as [p (m); R row-major] (zeros before the
                       first update): what the law used, for a vector log sink.
      constraint_report  3 (constrained laws only): [active constraint rows, relaxation (px, or 0.01 rad on joint
                       rows), core.qp status bits (1: relaxed)].

    Args:
      method: a method name or a drakevs.core.law.Method. features_desired (N, 2) and depths_desired (N,): the
        goal as the controller's own camera model sees it. gain: μ (1/s). period: control period (s).
      interaction: "current", "desired" or "mean" interaction matrix. length_scale: the task's scale s (the
        translation rows are t/s). reference_point: the point of 2.5d (0-based).
      Constrained laws: intrinsics (the controller's camera model, for the pixel bounds), constraints
        (core.constraints.ConstraintParams), joint_limits (lower, upper) and joint_velocity_limits (rad, rad/s)
        on a robot.

    The law is the compiled control step's (drakevs.core.step.ControlStep.law, B = 1). Every argument is checked
    (features_desired (N, 2) with N >= 1, depths_desired (N,), the rest by ControlStep): BadInput (a ValueError)
    names the one that is not of its type, shape or range.

    Parameters (one numeric parameter vector in the context; the next update reads it): [gain, method]: μ (1/s,
    default the constructor's) and an index into `method_names()` (0 = the constructor's method; the other
    methods of drakevs.core.law.METHODS follow, the constrained ones only on a constrained controller).
    `set_gain`, `set_method` write them into a context: a live view tunes a running loop so (the weight computer
    has the matching `method` parameter).
    """

    def __init__(self, method: Method | str, features_desired: np.ndarray, depths_desired: np.ndarray,
                 gain: float, period: float, interaction: str = "current", length_scale: float = 1.0,
                 reference_point: int = 0, intrinsics=None, constraints=None, joint_limits=None,
                 joint_velocity_limits=None):
        method = as_method(method)
        xy_des = check_array("features_desired", features_desired, finite=False)
        if xy_des.ndim != 2 or xy_des.shape[1] != 2 or xy_des.shape[0] == 0:
            raise BadInput(f"features_desired must be (N, 2) points with N >= 1, got shape {xy_des.shape}")
        n = xy_des.shape[0]
        Z_des = check_array("depths_desired", depths_desired, finite=False)
        if Z_des.shape != (n,):
            raise BadInput(f"depths_desired must have shape ({n},), one per point of features_desired, got "
                           f"{Z_des.shape}")
        xy_des, Z_des = xy_des[None], Z_des[None]
        super().__init__()
        self._constrained = method.constrained
        self._out = np.zeros((1, LAW_COLUMNS_CONSTRAINED if self._constrained else LAW_COLUMNS))
        # The law half of the compiled control step, B = 1 (the weights come in on row_weights): one step per
        # method the `method` parameter can select, the constructor's first. A constrained law needs the
        # `visible` (and on a robot the joint) ports, which only a constrained controller declares: an
        # unconstrained one selects among the unconstrained methods.
        self._methods = (method,) + tuple(m for m in METHODS.values() if m.name != method.name
                                          and (self._constrained or not m.constrained))
        self._steps = [ControlStep(m, xy_des, Z_des, gain=gain, interaction=interaction,
                                   reference_point=reference_point, length_scale=length_scale,
                                   intrinsics=intrinsics, constraints=constraints if m.constrained else None,
                                   period=period, joint_limits=joint_limits if m.constrained else None,
                                   joint_velocity_limits=joint_velocity_limits)
                       for m in self._methods]
        self._default_gain = float(gain)
        self._parameters = self.DeclareNumericParameter(BasicVector([float(gain), 0.0]))
        self._features = self.DeclareVectorInputPort("features", 2 * n)
        self._depths = self.DeclareVectorInputPort("depth_estimates", n)
        self._X_CdesC = self.DeclareAbstractInputPort("X_CdesC", pose_value())
        self._weights = self.DeclareVectorInputPort("row_weights", 3 * n + 6)
        V, error = self.DeclareDiscreteState(6), self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("V_C", V)
        self.DeclareStateOutputPort("error_norm", error)
        X_CdesC_held = self.DeclareDiscreteState(12)
        self.DeclareStateOutputPort("X_CdesC_held", X_CdesC_held)
        # plain ints: pydrake converts them faster than the indices
        self._V, self._error, self._X_CdesC_held = int(V), int(error), int(X_CdesC_held)
        self._visible = self._q = self._P = None
        if self._constrained:
            self._visible = self.DeclareVectorInputPort("visible", n)
            if joint_limits is not None:
                nq = len(joint_limits[0])
                self._q = self.DeclareVectorInputPort("joint_positions", nq)
                self._P = self.DeclareVectorInputPort("joint_velocity_map", 6 * nq)
            report = self.DeclareDiscreteState(3)
            self.DeclareStateOutputPort("constraint_report", report)
            self._report = int(report)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def method_names(self) -> list[str]:
        """The methods the `method` parameter selects, by index."""
        return [m.name for m in self._methods]

    def set_method(self, context, name: str) -> None:
        context.get_mutable_numeric_parameter(self._parameters).SetAtIndex(1, float(self.method_names().index(name)))

    def method_name(self, context) -> str:
        return self._methods[int(context.get_numeric_parameter(self._parameters).GetAtIndex(1))].name

    def set_gain(self, context, gain: float) -> None:
        if not (np.isfinite(gain) and gain > 0):
            raise ValueError(f"gain must be a positive finite number, got {gain}")
        context.get_mutable_numeric_parameter(self._parameters).SetAtIndex(0, float(gain))

    def gain(self, context) -> float:
        return context.get_numeric_parameter(self._parameters).GetAtIndex(0)

    def _update(self, context, discrete_state):
        gain, method = context.get_numeric_parameter(self._parameters).get_value().tolist()
        step = self._steps[int(method)]
        gain = None if gain == self._default_gain else gain
        X_CdesC = self._X_CdesC.EvalAbstract(context).get_value().GetAsMatrix4()
        discrete_state.set_value(self._X_CdesC_held, X_CdesC.ravel()[_POSE_VECTOR])
        if not self._constrained:  # V, ‖e‖, status in the step's own array; copied into the state at once
            out = step.law_one(self._features.Eval(context), self._depths.Eval(context), X_CdesC,
                               self._weights.Eval(context), gain)
            discrete_state.set_value(self._V, out[:6])
            discrete_state.set_value(self._error, out[6:7])
            return
        out = self._out  # V, ‖e‖, status and the constrained laws' report
        extra = {}
        if step.constrained:
            extra["visibility"] = self._visible.Eval(context).reshape(1, -1)
            if self._q is not None:
                q = self._q.Eval(context)
                extra["joint_positions"] = q.reshape(1, -1)
                extra["joint_velocity_map"] = self._P.Eval(context).reshape(1, q.size, 6)
        step.law_into(self._features.Eval(context).reshape(1, -1, 2),
                      self._depths.Eval(context).reshape(1, -1),
                      X_CdesC[None], self._weights.Eval(context).reshape(1, -1),
                      out, gain=gain, **extra)
        discrete_state.set_value(self._V, out[0, :6])
        discrete_state.set_value(self._error, out[0, 6:7])
        if self._constrained:
            discrete_state.set_value(self._report, out[0, LAW_COLUMNS:LAW_COLUMNS_CONSTRAINED])
