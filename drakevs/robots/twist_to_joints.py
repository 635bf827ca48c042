"""Camera twist -> joint velocities, once per control period, through Drake's differential IK."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer


class _Kinematics:
    """Per-context scratch: a plant context and the camera Jacobian at the sampled q.

    Lives in a cache entry value, so every system Context owns its own copy.
    """

    def __init__(self, plant_context: Context, nv: int):
        self.plant_context = plant_context
        self.J_wv = np.zeros((6, nv))  # rows [w; v]: Drake's order, for DiffIK
        self.J = np.zeros((6, nv))  # rows [v; w]: this project's twist order

    def __deepcopy__(self, memo):
        clone = _Kinematics(self.plant_context.Clone(), self.J.shape[1])
        clone.J_wv[:] = self.J_wv
        clone.J[:] = self.J
        return clone


class _Command:
    """Per-context result of one DiffIK solve."""

    def __init__(self, nv: int):
        self.v = np.zeros(nv)
        self.scale = np.zeros(1)
        self.V_wv = np.zeros(6)  # scratch: the twist reordered to Drake's [w; v]

    def __deepcopy__(self, memo):
        clone = _Command(self.v.size)
        clone.v[:] = self.v
        clone.scale[:] = self.scale
        return clone


class TwistToJoints(LeafSystem):
    """Maps the camera twist V_C = [v; w] (expressed in the camera frame C) to joint velocities.

    Inputs:  ``V_C`` (6), ``joint_state`` (2 nv: [q; v]).
    Outputs: ``joint_velocity_command`` (nv), ``twist_scale`` (1).

    Timing: a periodic discrete update samples [q; v] every ``period`` s (and once at
    initialization). Both outputs depend only on that sample and on ``V_C``, so they are
    recomputed once per period (when V_C or the sample changes), never at plant steps, and a
    V_C produced by a controller's discrete update at the same instant is used at once.

    The solve is ``DoDifferentialInverseKinematics`` with the camera Jacobian, time step
    ``period``, joint position and velocity limits. If a limit binds DiffIK shrinks the twist,
    keeping its direction: ``twist_scale`` is the achieved fraction alpha (J q_dot = alpha V_C),
    1 when nothing binds. Any status other than success (no solution, or "stuck": alpha below
    the parameters' 0.01) gives zero velocity and scale 0.

    ``plant`` must have the robot's joints as its only degrees of freedom (nq == nv).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        camera_frame: Frame,
        period: float = 0.02,
        *,
        q_lower=None,
        q_upper=None,
        v_limit=None,
    ):
        super().__init__()
        nq, nv = plant.num_positions(), plant.num_velocities()
        if nq != nv:
            raise ValueError("TwistToJoints needs a plant whose only joints are the robot's")
        self._plant = plant
        self._frame = camera_frame
        self._world = plant.world_frame()
        self._nv = nv
        self._period = float(period)

        q_lower = plant.GetPositionLowerLimits() if q_lower is None else np.asarray(q_lower, float)
        q_upper = plant.GetPositionUpperLimits() if q_upper is None else np.asarray(q_upper, float)
        v_limit = plant.GetVelocityUpperLimits() if v_limit is None else np.asarray(v_limit, float)
        params = DifferentialInverseKinematicsParameters(nq, nv)
        params.set_time_step(self._period)
        params.set_joint_position_limits((q_lower, q_upper))
        params.set_joint_velocity_limits((-v_limit, v_limit))
        self._params = params
        self._zero3 = np.zeros(3)

        self._V_C = self.DeclareVectorInputPort("V_C", 6)
        self._joint_state = self.DeclareVectorInputPort("joint_state", 2 * nv)
        self._xd_index = self.DeclareDiscreteState(2 * nv)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)

        xd_ticket = {self.discrete_state_ticket(self._xd_index)}
        self._kinematics = self.DeclareCacheEntry(
            "camera_jacobian",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(
                    _Kinematics(plant.CreateDefaultContext(), nv)
                ),
                calc=self._calc_kinematics,
            ),
            xd_ticket,
        )
        self._command = self.DeclareCacheEntry(
            "diff_ik",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_Command(nv)), calc=self._calc_command
            ),
            {self._kinematics.ticket(), self.input_port_ticket(self._V_C.get_index())},
        )
        command_ticket = {self._command.ticket()}
        self.DeclareVectorOutputPort(
            "joint_velocity_command", BasicVector(nv), self._output_velocity, command_ticket
        )
        self.DeclareVectorOutputPort(
            "twist_scale", BasicVector(1), self._output_scale, command_ticket
        )

    @property
    def period(self) -> float:
        return self._period

    def set_sampled_state(self, context: Context, q, v=None) -> None:
        """Overwrites the sampled [q; v] (only needed outside a Simulator, e.g. in tests)."""
        value = np.zeros(2 * self._nv)
        value[: self._nv] = q
        if v is not None:
            value[self._nv :] = v
        context.SetDiscreteState(self._xd_index, value)

    def camera_jacobian(self, context: Context) -> np.ndarray:
        """The 6 x nv Jacobian of V_C = [v; w] (in C) at the sampled q."""
        return self._kinematics.Eval(context).J

    def _sample(self, context: Context, discrete_state) -> None:
        discrete_state.set_value(self._xd_index, self._joint_state.Eval(context))

    def _calc_kinematics(self, context: Context, value: AbstractValue) -> None:
        kin = value.get_mutable_value()
        q = context.get_discrete_state(self._xd_index).value()[: self._nv]
        self._plant.SetPositions(kin.plant_context, q)
        kin.J_wv[:] = self._plant.CalcJacobianSpatialVelocity(
            kin.plant_context, JacobianWrtVariable.kV, self._frame, self._zero3,
            self._world, self._frame,
        )
        kin.J[:3] = kin.J_wv[3:]
        kin.J[3:] = kin.J_wv[:3]

    def _calc_command(self, context: Context, value: AbstractValue) -> None:
        cmd = value.get_mutable_value()
        kin = self._kinematics.Eval(context)
        x = context.get_discrete_state(self._xd_index).value()
        V = self._V_C.Eval(context)
        cmd.V_wv[:3] = V[3:]
        cmd.V_wv[3:] = V[:3]
        result = DoDifferentialInverseKinematics(
            x[: self._nv], x[self._nv :], cmd.V_wv, kin.J_wv, self._params
        )
        if result.status != DifferentialInverseKinematicsStatus.kSolutionFound:
            cmd.v[:] = 0.0
            cmd.scale[0] = 0.0
            return
        cmd.v[:] = result.joint_velocities
        VV = float(V @ V)
        # Achieved fraction of the twist: J v = alpha V, so alpha = <J v, V> / |V|^2.
        cmd.scale[0] = float((kin.J @ cmd.v) @ V) / VV if VV > 0.0 else 1.0

    def _output_velocity(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._command.Eval(context).v)

    def _output_scale(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._command.Eval(context).scale)
