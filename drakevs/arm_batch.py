"""Batch engine on the iiwa: B tasks stepped together on a kinematic arm, through the free camera's control step.

The diagram's joint loop tracks its reference q_d to ~1e-14 rad (examples/measurements/speed.md), so the arm is
modelled by its reference alone: per joint the LinearSystem state s of drakevs.robots.iiwa.joint_reference, with
q = q_d = Cq s. At each control instant t_k, as the diagram's blocks do:

1. the camera pose X_WC = X_WR · X_RC(q_k) (compiled forward kinematics, drakevs.core.kinematics);
2. the control step (drakevs.core.step, the weights with q_k for hybrid-ibvs) gives V_C;
3. TwistToJoints' command: J⁺V when it is within the joint velocity and position limits (its fast path), else
   Drake's DoDifferentialInverseKinematics with the same parameters (its scaling when a limit binds); when
   nothing binds, the exact step (Gauss-Newton so that q_d lands at the next instant where the camera pose is
   X_RC(q_k) · exp(h V)). Its numerics are TwistToJoints' own compiled kernels;
4. the reference over the period: one plant step with the held command, then N - 1 with the new one.

Statuses, stop rule and metrics are the diagram's (drakevs.core.status, drakevs.core.metrics): `joint_limit` when an
unconverged run ends within 1e-2 rad of a limit, min_joint_margin_rad over the control steps; max_tracking_error_rad
is not simulated (None). Ideal vision, ground-truth poses, every fault of the free-camera batch engine; the 1 ms (or
any discrete) plant's reference, not the continuous plant.
"""
from __future__ import annotations

import numpy as np

from drakevs.batch import _FreeCameraBatch
from drakevs.config import RunConfig
from drakevs.core.jit import njit
from drakevs.core.kinematics import camera_kinematics, camera_kinematics_one
from drakevs.core.se3 import exp_twist_into, inverse
from drakevs.errors import BadInput
from drakevs.robots.twist_to_joints import (TwistToJoints, _between, _cholesky_jjt, _min_norm_solve,
                                            _pose_residual, _within_limits)
from drakevs.runner import Result
from drakevs.scenarios.placement import place_for_iiwa
from drakevs.scenarios.tasks import Task

_WV = np.array([3, 4, 5, 0, 1, 2])  # [v; w] <-> Drake's [w; v]


def check_arm_batch_config(config: RunConfig) -> None:
    if config.robot != "iiwa" or config.vision != "ideal" or config.pose != "ground-truth":
        raise BadInput("the iiwa batch engine runs ideal vision and ground-truth poses only; got "
                       f"vision={config.vision!r}, pose={config.pose!r} (use the diagram engine)")
    if config.plant_time_step <= 0.0:
        raise BadInput("the iiwa batch engine models the discrete plant's joint reference; plant_time_step 0 "
                       "(continuous) needs the diagram engine")


_IK_CACHE: dict = {}


def initial_joints(task: Task) -> tuple[np.ndarray, np.ndarray]:
    """(q_initial, q_desired) of a placed task, as drakevs.loop builds them (IK seeded as there); cached."""
    from pydrake.math import RigidTransform

    from drakevs.robots.iiwa import Q_HOME, solve_camera_ik
    key = (np.asarray(task.X_RW).tobytes(), np.asarray(task.X_WC_initial).tobytes(),
           np.asarray(task.X_WC_desired).tobytes())
    if key not in _IK_CACHE:
        q_desired = solve_camera_ik(RigidTransform(task.X_RW @ task.X_WC_desired), Q_HOME)
        q_initial = solve_camera_ik(RigidTransform(task.X_RW @ task.X_WC_initial), q_desired)
        _IK_CACHE[key] = (q_initial, q_desired)
    return _IK_CACHE[key]


def evaluate_arm_batch(tasks: list[Task], config: RunConfig, keep_logs: bool = False, stability: bool = True,
                       noise_seeds=None, traces: list | None = None) -> list[Result]:
    """Run every task under `config` on the kinematic iiwa; one Result per task, in order (see the module).

    traces: a list to receive, per task, {"pixels": (steps, N, 2) true pixels, "q": (steps, 7)} at the control steps.
    """
    check_arm_batch_config(config)
    if keep_logs:
        raise ValueError("the iiwa batch engine accumulates metrics; keep_logs is the free camera's")
    placed = [place_for_iiwa(t) for t in tasks]
    results: list[Result | None] = [None] * len(tasks)
    trace_of: dict = {}
    groups: dict[tuple, list[int]] = {}
    for i, task in enumerate(placed):
        try:
            initial_joints(task)
        except ValueError as err:  # a start or goal the arm cannot reach: this task's error, as a diagram run's
            results[i] = Result(task=task.name, method=config.method, robot=config.robot, status="error",
                                metrics={}, wall_time_s=0.0, sim_time_s=0.0, scale=task.scale,
                                message=f"{type(err).__name__}: {str(err).splitlines()[0]}")
            trace_of[i] = None
            continue
        groups.setdefault((task.n_points, task.intrinsics), []).append(i)
    for indices in groups.values():
        seeds = None if noise_seeds is None else np.asarray(noise_seeds)[indices]
        loop = _ArmBatchLoop([placed[i] for i in indices], config, stability, seeds, trace=traces is not None)
        for i, result in zip(indices, loop.run()):
            results[i] = result
        if traces is not None:
            for i, trace in zip(indices, loop.traces):
                trace_of[i] = {key: np.array(value) for key, value in trace.items()}
    if traces is not None:
        traces[:] = [trace_of[i] for i in range(len(tasks))]
    return results


@njit
def _exact_step(links, axes, X_k, q_free, V, h, G, v, v_limit, q_lower, q_upper, inner, tolerance, step_tolerance,
                max_steps, work):
    """TwistToJoints._exact_step_command on one arm: v (in: the command, out: corrected when that works) so that
    q_free + G v puts the camera at X_k · exp(h V) (X_k: X_RC at the sampled q). Returns whether it corrected."""
    n = v.shape[0]
    Xt = np.empty((4, 4))
    J = np.empty((6, n))
    Jwv = np.empty((6, n))
    L = np.empty((6, 6))
    E = np.empty((4, 4))
    D = np.empty((3, 4))
    err = np.empty(6)
    dq = np.empty(n)
    qt = np.empty(n)
    hV = np.empty(6)
    for r in range(6):
        hV[r] = h * V[r]
    exp_twist_into(hV, E)
    for j in range(n):
        qt[j] = q_free[j] + G * v[j]
    have_J = False
    converged = False
    for _ in range(max_steps):
        camera_kinematics_one(links, axes, qt, Xt, J, work)
        for r in range(3):  # D = X(qt)^-1 X_k, 3x4
            for c in range(4):
                acc = Xt[0, r] * X_k[0, c] + Xt[1, r] * X_k[1, c] + Xt[2, r] * X_k[2, c]
                if c == 3:
                    acc -= Xt[0, r] * Xt[0, 3] + Xt[1, r] * Xt[1, 3] + Xt[2, r] * Xt[2, 3]
                D[r, c] = acc
        if _pose_residual(D, E, err) < tolerance:
            converged = True
            break
        if not have_J:  # one Jacobian, at the first iterate (TwistToJoints' chord method)
            for r in range(3):
                for c in range(n):
                    Jwv[r, c] = J[3 + r, c]
                    Jwv[3 + r, c] = J[r, c]
            if not _cholesky_jjt(Jwv, L):
                return False
            have_J = True
        step = _min_norm_solve(Jwv, L, err, dq)
        for j in range(n):
            qt[j] += dq[j]
        if step < step_tolerance:
            converged = True
            break
    if not converged:
        return False
    for j in range(n):
        dq[j] = (qt[j] - q_free[j]) / G
    if _within_limits(qt, dq, 1.0, 0.0, v_limit, q_lower, q_upper, inner):
        for j in range(n):
            v[j] = dq[j]
        return True
    return False


@njit
def _commands(links, axes, q, q_free, V, h, G, v_limit, q_lower, q_upper, inner_lower, inner_upper, factor,
              tolerance, step_tolerance, max_steps, v_out, scale_out, needs_qp, X_out, inner_out, work):
    """TwistToJoints' command for every row: the fast path, then the exact step; rows whose J⁺V breaks a limit
    (or a singular J) are flagged in needs_qp for Drake's DiffIK. X_out, inner_out: each row's X_RC and inner
    flag (for the DiffIK rows' exact step)."""
    B, n = q.shape
    J = np.empty((6, n))
    Jwv = np.empty((6, n))
    L = np.empty((6, 6))
    Vwv = np.empty(6)
    v = np.empty(n)
    for b in range(B):
        camera_kinematics_one(links, axes, q[b], X_out[b], J, work)
        for r in range(3):
            Vwv[r] = V[b, 3 + r]
            Vwv[3 + r] = V[b, r]
            for c in range(n):
                Jwv[r, c] = J[3 + r, c]
                Jwv[3 + r, c] = J[r, c]
        inner = _between(q[b], inner_lower, inner_upper) and _between(q_free[b], inner_lower, inner_upper)
        inner_out[b] = inner
        fast = _cholesky_jjt(Jwv, L)
        if fast:
            _min_norm_solve(Jwv, L, Vwv, v)
            fast = _within_limits(q[b], v, factor, h, v_limit, q_lower, q_upper, inner)
        needs_qp[b] = not fast
        if not fast:
            continue
        scale_out[b] = 1.0
        _exact_step(links, axes, X_out[b], q_free[b], V[b], h, G, v, v_limit, q_lower, q_upper, inner, tolerance,
                    step_tolerance, max_steps, work)
        for j in range(n):
            v_out[b, j] = v[j]


class _ArmBatchLoop(_FreeCameraBatch):
    move = False  # the arm moves the camera: _advance

    def __init__(self, tasks: list[Task], config: RunConfig, stability: bool, seeds=None, trace: bool = False):
        from drakevs.robots.iiwa import IIWA14, Q_LOWER, Q_UPPER, V_LIMIT, joint_reference

        h = config.period
        self.chain = IIWA14.chain()
        q0 = np.array([initial_joints(t)[0] for t in tasks])
        X_WR = inverse(np.stack([t.X_RW for t in tasks]))
        X_RC, J = camera_kinematics(self.chain, q0)
        super().__init__(tasks, config, False, stability, seeds, joint_limits=(Q_LOWER, Q_UPPER),
                         X_WC_initial=X_WR @ X_RC, joint_velocity_limits=V_LIMIT)
        self.X_WR = X_WR
        self.joints[:] = q0
        self._update_joint_velocity_map(np.arange(len(tasks)), J)
        self.ref = ref = joint_reference(config.plant_time_step, h)
        n = IIWA14.num_joints
        self.q_lower, self.q_upper, self.v_limit = Q_LOWER, Q_UPPER, V_LIMIT
        self.inner_lower, self.inner_upper = Q_LOWER + h * V_LIMIT, Q_UPPER - h * V_LIMIT
        # The reference over one period, per joint: s' = P s + Ph u_held + Pn u_new (u: commands).
        N = max(2, int(round(h / config.plant_time_step)))
        A, Bm = ref.A, ref.B[:, 0]
        self.P = np.linalg.matrix_power(A, N)
        AN1 = np.linalg.matrix_power(A, N - 1)
        self.Ph = AN1 @ Bm
        self.Pn = sum(np.linalg.matrix_power(A, j) @ Bm for j in range(N - 1))
        self.free_C, self.free_D = ref.free_C[0], ref.free_D[0, 0]
        self.G = ref.command_gain
        self.Cq = ref.Cq[0]
        self.s = np.einsum("m,bj->bjm", ref.rest_state(1.0), q0)  # (B, joints, states): at rest at q0
        self.u_held = np.zeros((len(tasks), n))
        self.qp_steps = 0
        self._work = np.empty((n + 3, 4, 4))
        self._diffik = None
        # trace=True: each task's true pixels and q at every control step (tests compare them with the diagram).
        self.traces = [dict(pixels=[], q=[]) for _ in tasks] if trace else None

    def _advance(self, stepped: np.ndarray) -> None:
        """The stepped arms one period on: TwistToJoints' command from the applied twist, the joint reference
        over the period, the camera pose from the new q."""
        rows = np.flatnonzero(stepped)
        if self.traces is not None:
            for i in rows:
                self.traces[i]["pixels"].append(self.out["pixels"][i].copy())
                self.traces[i]["q"].append(self.joints[i].copy())
        h = self.config.period
        q = np.ascontiguousarray(self.joints[rows])
        s, u_held = self.s[rows], self.u_held[rows]
        B, n = q.shape
        q_free = np.ascontiguousarray(np.einsum("m,bjm->bj", self.free_C, s) + self.free_D * u_held)
        v = np.zeros((B, n))
        scale = np.zeros(B)
        needs_qp = np.zeros(B, dtype=np.bool_)
        V = np.ascontiguousarray(self.out["applied"][rows], dtype=float)
        finite = np.all(np.isfinite(V), axis=-1)  # a non-finite twist ends the run at the next instant
        V = np.where(finite[:, None], V, 0.0)
        tt = TwistToJoints
        X_RC = np.empty((B, 4, 4))
        inner = np.zeros(B, dtype=np.bool_)
        _commands(self.chain.links, self.chain.axes, q, q_free, V, h, self.G, self.v_limit, self.q_lower,
                  self.q_upper, self.inner_lower, self.inner_upper, 1.0 / (1.0 - tt.FAST_PATH_MARGIN),
                  tt.CORRECTION_TOLERANCE, tt.CORRECTION_STEP_TOLERANCE, tt.CORRECTION_MAX_STEPS, v, scale,
                  needs_qp, X_RC, inner, self._work)
        for b in np.flatnonzero(needs_qp):
            v[b], scale[b] = self._diffik_command(q[b], q_free[b], V[b], h, X_RC[b], bool(inner[b]))
        # Over the period: the held command for one plant step, the new one for the N - 1 after it.
        s = (np.einsum("lm,bjm->bjl", self.P, s) + self.Ph[None, None, :] * u_held[..., None]
             + self.Pn[None, None, :] * v[..., None])
        self.s[rows], self.u_held[rows] = s, v
        q_next = np.einsum("m,bjm->bj", self.Cq, s)
        self.joints[rows] = q_next
        X_RC, J = camera_kinematics(self.chain, q_next)
        self.X[rows] = self.X_WR[rows] @ X_RC
        self._update_joint_velocity_map(rows, J)

    def _update_joint_velocity_map(self, rows, J) -> None:
        """P(q) = J⁺ of the camera twist at the rows' q (systems.JointVelocityMap's map, from the compiled camera
        Jacobian J (rows, 6, 7)): what the constrained laws read; nothing for the other methods."""
        if self.joint_velocity_map.shape[1]:
            Jt = np.swapaxes(J, 1, 2)
            self.joint_velocity_map[rows] = Jt @ np.linalg.inv(J @ Jt)

    def _diffik_command(self, q, q_free, V, h, X_RC, inner):
        """Drake's DiffIK with TwistToJoints' parameters, then the exact step if nothing binds (as the diagram)."""
        from pydrake.multibody.inverse_kinematics import (DifferentialInverseKinematicsParameters,
                                                          DifferentialInverseKinematicsStatus,
                                                          DoDifferentialInverseKinematics)
        self.qp_steps += 1
        n = q.size
        if self._diffik is None:
            params = DifferentialInverseKinematicsParameters(n, n)
            params.set_time_step(h)
            params.set_joint_position_limits((self.q_lower, self.q_upper))
            params.set_joint_velocity_limits((-self.v_limit, self.v_limit))
            self._diffik = params
        _, J = camera_kinematics(self.chain, q)
        Jwv = J[_WV]
        result = DoDifferentialInverseKinematics(q, np.zeros(n), V[_WV], Jwv, self._diffik)
        if result.status != DifferentialInverseKinematicsStatus.kSolutionFound:
            return np.zeros(n), 0.0
        v = np.array(result.joint_velocities, dtype=float)
        VV = float(V @ V)
        scale = float((Jwv @ v) @ V[_WV]) / VV if VV > 0.0 else 1.0
        if abs(scale - 1.0) <= TwistToJoints.UNSCALED_TOLERANCE:
            tt = TwistToJoints
            _exact_step(self.chain.links, self.chain.axes, X_RC, q_free, V, h, self.G, v, self.v_limit,
                        self.q_lower, self.q_upper, inner, tt.CORRECTION_TOLERANCE, tt.CORRECTION_STEP_TOLERANCE,
                        tt.CORRECTION_MAX_STEPS, self._work)
        return v, scale
