"""Camera twist -> joint velocities, once per control period, through Drake's differential IK."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from drakevs.core.jit import njit
from drakevs.core.linalg import cholesky_factor, cholesky_solve
from drakevs.core.se3 import exp_twist_into, theta_u_into


# Row orders: this project's twists are [v; w], Drake's Jacobians [w; v].
_WV = np.array([3, 4, 5, 0, 1, 2])
_VW = _WV


class _Kinematics:
    """Per-context scratch: a plant context, the camera Jacobian and pose at the sampled q.

    Lives in a cache entry value, so every system Context owns its own copy.
    """

    def __init__(self, plant_context: Context, nv: int):
        self.plant_context = plant_context
        self.J_wv = np.zeros((6, nv))  # rows [w; v]: Drake's order, for DiffIK
        self.X = RigidTransform()  # measured camera pose X_WC(q_k)
        self.q = np.zeros(nv)  # the sampled q and q_free (copies of the discrete state)
        self.q_free = np.zeros(nv)
        # Sampled q and q_free at least one period's full speed inside the position limits: then
        # any |q_dot| <= v_limit keeps q + h q_dot (and q_free + G q_dot, G <= h) within them.
        self.inner = False
        # Scratch for the kernels (no state: rewritten by every solve).
        self.L = np.zeros((6, 6))
        self.E = np.zeros((4, 4))
        self.err = np.zeros(6)
        self.dq = np.zeros(nv)

    def __deepcopy__(self, memo):
        clone = _Kinematics(self.plant_context.Clone(), self.J_wv.shape[1])
        clone.J_wv[:] = self.J_wv
        clone.X = RigidTransform(self.X)
        clone.q[:] = self.q
        clone.q_free[:] = self.q_free
        clone.inner = self.inner
        return clone


class _Command:
    """Per-context result of one solve."""

    def __init__(self, nv: int):
        self.v = np.zeros(nv)
        self.scale = np.zeros(1)
        self.corrected = np.zeros(1)  # 1 if the exact step replaced DiffIK's q_dot

    def __deepcopy__(self, memo):
        clone = _Command(self.v.size)
        clone.v[:] = self.v
        clone.scale[:] = self.scale
        clone.corrected[:] = self.corrected
        return clone


@njit
def _pose_residual(D, E, err):
    """err = [theta u; p] of the pose D E (D 3x4, E 4x4 or 3x4; se3.theta_u_into), in Drake's [w; v]
    order; returns max |err|."""
    R = np.empty((3, 3))
    p = np.empty(3)
    for i in range(3):
        for j in range(3):
            R[i, j] = D[i, 0] * E[0, j] + D[i, 1] * E[1, j] + D[i, 2] * E[2, j]
        p[i] = D[i, 0] * E[0, 3] + D[i, 1] * E[1, 3] + D[i, 2] * E[2, 3] + D[i, 3]
    theta_u_into(R, err[0:3])
    err[3], err[4], err[5] = p[0], p[1], p[2]
    worst = 0.0
    for i in range(6):
        worst = max(worst, abs(err[i]))
    return worst


@njit
def _cholesky_jjt(J, L):
    """L L^T = J J^T (6 x 6, lower; core.linalg); False if J J^T is not positive definite."""
    m, n = J.shape
    A = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for k in range(n):
                acc += J[i, k] * J[j, k]
            A[i, j] = acc
    return cholesky_factor(A, L)


@njit
def _min_norm_solve(J, L, rhs, out):
    """out = J^T (J J^T)^-1 rhs, with L from _cholesky_jjt; returns max |out|."""
    m, n = J.shape
    y = np.empty(m)
    cholesky_solve(L, rhs, y)
    worst = 0.0
    for j in range(n):
        acc = 0.0
        for i in range(m):
            acc += J[i, j] * y[i]
        out[j] = acc
        worst = max(worst, abs(acc))
    return worst


@njit
def _within_limits(q, v, scale, period, v_limit, q_lower, q_upper, inner):
    """|scale v| <= v_limit and, unless ``inner``, q + period scale v within [q_lower, q_upper]."""
    for j in range(q.shape[0]):
        vj = scale * v[j]
        if abs(vj) > v_limit[j]:
            return False
        if not inner:
            qj = q[j] + period * vj
            if qj < q_lower[j] or qj > q_upper[j]:
                return False
    return True


@njit
def _between(q, lower, upper):
    """lower <= q <= upper, every entry."""
    for j in range(q.shape[0]):
        if q[j] < lower[j] or q[j] > upper[j]:
            return False
    return True


def _warm_up_kernels():
    """Compiles (or loads from numba's cache) every kernel at import, not in a run's first step."""
    J = np.eye(6, 7)
    L = np.zeros((6, 6))
    E = np.zeros((4, 4))
    err = np.zeros(6)
    out = np.zeros(7)
    exp_twist_into(np.zeros(6), E)
    _pose_residual(E, E, err)
    _cholesky_jjt(J, L)
    _min_norm_solve(J, L, err, out)
    _within_limits(out, out, 1.0, 0.02, np.ones(7), -np.ones(7), np.ones(7), False)
    _between(out, -np.ones(7), np.ones(7))


_warm_up_kernels()


class TwistToJoints(LeafSystem):
    """Maps the camera twist V_C = [v; w] (expressed in the camera frame C) to joint velocities.

    .. pydrake_system::

        name: twist_to_joints
        input_ports:
        - V_C
        - joint_state
        - q_desired (optional)
        output_ports:
        - joint_velocity_command
        - twist_scale

    Inputs:  ``V_C`` (6, m/s and rad/s), ``joint_state`` (2 nv: [q; v], rad, rad/s), ``q_desired`` (nv, rad, optional: where the
    joint loop's position reference q_d will be one period from now if the command from now on were
    zero; for a joint loop that integrates the held command, q_d itself; see ``command_gain``).
    Outputs: ``joint_velocity_command`` (nv, rad/s), ``twist_scale`` (1, in [0, 1]).

    Timing: a periodic discrete update samples [q; v] and q_d every ``period`` s (and once at
    initialization). Both outputs depend only on that sample and on ``V_C``, so they are
    recomputed once per period (when V_C or the sample changes), never at plant steps, and a
    V_C produced by a controller's discrete update at the same instant is used at once.

    The solve is ``DoDifferentialInverseKinematics`` with the camera Jacobian, time step
    ``period``, joint position and velocity limits. If a limit binds DiffIK shrinks the twist,
    keeping its direction: ``twist_scale`` is the achieved fraction alpha (J q_dot = alpha V_C),
    1 when nothing binds. Any status other than success (no solution, or "stuck": alpha below
    the parameters' 0.01) gives zero velocity and scale 0.

    Exact step (when nothing binds): DiffIK's q_dot is first order, so holding it over the period
    misses the ideal camera's X_C(q_k) exp(h V_C) by O(h^2). The command is instead
    (q_target - q_free,k) / G, with q_target from Gauss-Newton on the camera pose starting at
    q_free,k + G q_dot_DiffIK, where q_free,k is the sampled ``q_desired`` and G = ``command_gain``
    (s): the joint loop's reference then ends the period, q_d(t_k + h) = q_free,k + G v, exactly
    at a configuration whose camera pose is the target (based on the *measured* pose, as the free
    camera's step is based on its current pose), and any tracking lag is taken out too. For a
    reference that integrates the held command, q_free,k = q_d,k and G = h (the default); a
    reference that ramps commands in (``iiwa.joint_reference``) still carries the previous command
    into the period (in q_free,k) and reaches less than h v (G < h). Without a connected
    ``q_desired`` the sampled q stands for q_free,k. If the corrected command would break a
    velocity or position limit, DiffIK's own q_dot is kept.

    ``plant`` must have the robot's joints as its only degrees of freedom (nq == nv).
    """

    # Gauss-Newton on the camera pose: stop below this error (m, rad). From the O(h^2) start one
    # step usually reaches it and the second evaluation confirms.
    CORRECTION_TOLERANCE = 1e-10
    CORRECTION_MAX_STEPS = 4
    # ... or after a Gauss-Newton step dq below this (rad, each joint), without evaluating the
    # pose again: the residual left is second order in dq, at most ~0.5 * 7^2 * 1.4 m * |dq|^2
    # (seven joints, second derivatives of the camera pose bounded by the arm's 1.4 m reach),
    # i.e. < 4e-11. In the slow phase of a run (~70 % of the steps) this saves one of two poses.
    CORRECTION_STEP_TOLERANCE = 1e-6
    # DiffIK's alpha counts as "nothing binds" within this of 1 (its QP is solved to ~1e-12).
    UNSCALED_TOLERANCE = 1e-6
    # J+ V is used without DiffIK's QP when 1/(1 - margin) times it is within every limit.
    FAST_PATH_MARGIN = 0.01

    def __init__(
        self,
        plant: MultibodyPlant,
        camera_frame: Frame,
        period: float = 0.02,
        *,
        q_lower=None,
        q_upper=None,
        v_limit=None,
        exact_step: bool = True,
        command_gain: float | None = None,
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
        self._exact_step = bool(exact_step)
        self._command_gain = self._period if command_gain is None else float(command_gain)
        if not 0.0 < self._command_gain <= self._period * (1.0 + 1e-12):
            raise ValueError(f"command_gain {command_gain} must be in (0, period]")

        q_lower = plant.GetPositionLowerLimits() if q_lower is None else np.asarray(q_lower, float)
        q_upper = plant.GetPositionUpperLimits() if q_upper is None else np.asarray(q_upper, float)
        v_limit = plant.GetVelocityUpperLimits() if v_limit is None else np.asarray(v_limit, float)
        self._q_lower, self._q_upper, self._v_limit = q_lower, q_upper, v_limit
        params = DifferentialInverseKinematicsParameters(nq, nv)
        params.set_time_step(self._period)
        params.set_joint_position_limits((q_lower, q_upper))
        params.set_joint_velocity_limits((-v_limit, v_limit))
        self._params = params
        self._zero3 = np.zeros(3)
        self._fast_path_factor = 1.0 / (1.0 - self.FAST_PATH_MARGIN)
        self._inner_lower = q_lower + self._period * v_limit
        self._inner_upper = q_upper - self._period * v_limit

        self._V_C = self.DeclareVectorInputPort("V_C", 6)
        self._joint_state = self.DeclareVectorInputPort("joint_state", 2 * nv)
        self._q_desired = self.DeclareVectorInputPort("q_desired", nv)
        self._xd_index = self.DeclareDiscreteState(2 * nv)
        self._qd_index = self.DeclareDiscreteState(nv)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)

        sample_tickets = {
            self.discrete_state_ticket(self._xd_index),
            self.discrete_state_ticket(self._qd_index),
        }
        self._kinematics = self.DeclareCacheEntry(
            "camera_jacobian",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(
                    _Kinematics(plant.CreateDefaultContext(), nv)
                ),
                calc=self._calc_kinematics,
            ),
            sample_tickets,
        )
        self._command = self.DeclareCacheEntry(
            "diff_ik",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_Command(nv)), calc=self._calc_command
            ),
            {
                self._kinematics.ticket(),
                self.discrete_state_ticket(self._qd_index),
                self.input_port_ticket(self._V_C.get_index()),
            },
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

    @property
    def command_gain(self) -> float:
        return self._command_gain

    def set_sampled_state(self, context: Context, q, v=None, q_desired=None) -> None:
        """Overwrites the sampled [q; v] and q_d (default q) (only needed outside a Simulator)."""
        value = np.zeros(2 * self._nv)
        value[: self._nv] = q
        if v is not None:
            value[self._nv :] = v
        context.SetDiscreteState(self._xd_index, value)
        context.SetDiscreteState(self._qd_index, q if q_desired is None else q_desired)

    def camera_jacobian(self, context: Context) -> np.ndarray:
        """The 6 x nv Jacobian of V_C = [v; w] (in C) at the sampled q."""
        return self._kinematics.Eval(context).J_wv[_VW]

    def exact_step_used(self, context: Context) -> bool:
        """Whether the command is the exact step (else DiffIK's own q_dot, or zero)."""
        return bool(self._command.Eval(context).corrected[0])

    def _sample(self, context: Context, discrete_state) -> None:
        x = self._joint_state.Eval(context)
        discrete_state.set_value(self._xd_index, x)
        if self._q_desired.HasValue(context):
            discrete_state.set_value(self._qd_index, self._q_desired.Eval(context))
        else:
            discrete_state.set_value(self._qd_index, x[: self._nv])

    def _calc_kinematics(self, context: Context, value: AbstractValue) -> None:
        kin = value.get_mutable_value()
        q, q_free = kin.q, kin.q_free
        q[:] = context.get_discrete_state(self._xd_index).value()[: self._nv]
        q_free[:] = context.get_discrete_state(self._qd_index).value()
        ctx = kin.plant_context
        self._plant.SetPositions(ctx, q)
        kin.J_wv[:] = self._plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, self._frame, self._zero3, self._world, self._frame
        )
        kin.X = self._frame.CalcPoseInWorld(ctx)
        lo, hi = self._inner_lower, self._inner_upper
        kin.inner = _between(q, lo, hi) and _between(q_free, lo, hi)

    def _calc_command(self, context: Context, value: AbstractValue) -> None:
        cmd = value.get_mutable_value()
        kin = self._kinematics.Eval(context)
        q = kin.q
        V = self._V_C.Eval(context)
        V_wv = V[_WV]
        J = kin.J_wv
        cmd.corrected[0] = 0.0
        # Fast path: with J (6 x nv) of full row rank, DiffIK's answer is the minimum-norm J+ V
        # whenever that respects every limit (alpha = 1 is feasible and the null-space cost is
        # zero there), so its QP is only needed near a limit. Within FAST_PATH_MARGIN of one,
        # DiffIK's solver tolerance makes it return alpha ~ 0.999 instead: leave those to it.
        v = cmd.v
        fast = _cholesky_jjt(J, kin.L)
        if fast:
            _min_norm_solve(J, kin.L, V_wv, v)
            fast = _within_limits(q, v, self._fast_path_factor, self._period, self._v_limit,
                                  self._q_lower, self._q_upper, kin.inner)
        if fast:
            cmd.scale[0] = 1.0
        else:
            x = context.get_discrete_state(self._xd_index).value()
            result = DoDifferentialInverseKinematics(q, x[self._nv :], V_wv, J, self._params)
            if result.status != DifferentialInverseKinematicsStatus.kSolutionFound:
                cmd.v[:] = 0.0
                cmd.scale[0] = 0.0
                return
            cmd.v[:] = result.joint_velocities
            VV = float(V @ V)
            # Achieved fraction of the twist: J v = alpha V, so alpha = <J v, V> / |V|^2.
            cmd.scale[0] = float((J @ cmd.v) @ V_wv) / VV if VV > 0.0 else 1.0
        if self._exact_step and abs(cmd.scale[0] - 1.0) <= self.UNSCALED_TOLERANCE:
            self._exact_step_command(kin, V, cmd)

    def _exact_step_command(self, kin: _Kinematics, V, cmd: _Command) -> None:
        h, G = self._period, self._command_gain
        q_free = kin.q_free
        # Target: the measured pose moved by E = exp(h V), as the free camera moves. The pose
        # error at q is that of X_C(q)^-1 X_C(q_k) E: D = X_C(q)^-1 X_C(q_k) from Drake, times E.
        E, err, dq, L = kin.E, kin.err, kin.dq, kin.L
        exp_twist_into(h * V, E)
        X_k = kin.X
        q = q_free + G * cmd.v
        plant, ctx, frame, world, zero3 = self._plant, kin.plant_context, self._frame, self._world, self._zero3
        tolerance, step_tolerance = self.CORRECTION_TOLERANCE, self.CORRECTION_STEP_TOLERANCE
        J = None
        for _ in range(self.CORRECTION_MAX_STEPS):
            plant.SetPositions(ctx, q)
            D = frame.CalcPoseInWorld(ctx).InvertAndCompose(X_k).GetAsMatrix34()
            # In C, in Drake's [w; v] order to match its Jacobian's rows.
            if _pose_residual(D, E, err) < tolerance:
                break
            if J is None:
                # One Jacobian, at the first iterate (a chord method): a later step's extra
                # error, |J(q_i) - J(q_1)| |dq_i|, is ~1e-4 of a residual that is itself second
                # order in the first step.
                J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, frame, zero3, world, frame)
                if not _cholesky_jjt(J, L):
                    return  # singular: keep DiffIK's q_dot
            # Minimum-norm Gauss-Newton step: keeps DiffIK's null-space choice.
            step = _min_norm_solve(J, L, err, dq)
            q += dq
            if step < step_tolerance:
                break  # the residual is second order in the step: below the tolerance
        else:
            return  # not converged (far from the DiffIK start): keep DiffIK's q_dot
        v = (q - q_free) * (1.0 / G)
        # q = q_free + G v must stay within the position limits (0 * v: only |v| is checked
        # when ``inner``; otherwise q itself is checked, with a zero step).
        if _within_limits(q, v, 1.0, 0.0, self._v_limit, self._q_lower, self._q_upper, kin.inner):
            cmd.v[:] = v
            cmd.corrected[0] = 1.0

    def _output_velocity(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._command.Eval(context).v)

    def _output_scale(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._command.Eval(context).scale)
