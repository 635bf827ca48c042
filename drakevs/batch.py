"""The batch engine: B free-camera tasks stepped together by one compiled loop over the same control step as the
diagram (drakevs.core.step), with the diagram's measurement, stop rule and metrics (core.faults, core.status,
core.metrics). What is left here is the free camera itself: X ← X·exp(hV), the latency buffer and the hand-eye map.
drakevs.arm_batch steps the kinematic iiwa through the same loop (it moves the camera itself: `_advance`).

Same discrete-time semantics as the Drake diagram (docs/conventions.md, "Time"): at t_k the stop rule looks at the
state (core.status), then the twist V_k is computed from the state at t_k and applied over [t_k, t_k + h): X_{k+1} =
X_k · exp(h V_k); step k is logged as the state at t_k with V_k. Only the diagram's free camera with ideal vision
and ground-truth poses is reproduced, with its estimation errors and every fault of drakevs.config.Faults (noise of
(seed, step), border fade, occlusions, NaN; latency as the DiscreteTimeDelay does it; hand-eye error as
core.faults.twist_adjoint), and the depth models true, desired and fixed (estimation.depth). Tasks with the same
number of points and intrinsics share a batch.

Metrics are accumulated step by step (memory O(B), not O(B·T)); `keep_logs=True` also returns the full RunLog of
each task, and then its metrics come from drakevs.runner.compute_run_metrics on that log, as for a diagram run.
`threads=2` cuts the tasks into chunks that shrink towards the end (`task_chunks`), each a batch of its own (set-up,
loop, results), which two threads take in turn: the compiled loop releases the GIL, so one chunk's Python runs
beside another's loop, and no more threads run than were asked for.
"""
from __future__ import annotations

import contextlib
import gc
import math
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from drakevs.builders import controller_goal
from drakevs.config import MAX_SEED, RunConfig, check_integer, check_run
from drakevs.errors import BadInput, shown
from drakevs.core.camera import in_image_one, view, view_into
from drakevs.core.faults import FADE_BAND_PX, fault_noise, measured_view_into, occlusion_mask, twist_adjoint
from drakevs.core.jit import njit_uncounted
from drakevs.core.metrics import SETTLED_PIXEL_ERROR_PX, MetricsAccumulator, accumulate_one, pixel_error_one
from drakevs.core.se3 import compose_into, exp_twist_into, inverse, pose_from_row, transform_points
from drakevs.core.features import interaction_code
from drakevs.core.stability import (QUANTITIES, STABILITY_METRIC_NAMES, StabilityAccumulator, measurement_gains,
                                    scratch, stability_goal, stability_step_one)
from drakevs.core.status import REASON_STATUS, RUNNING, final_status, required_points, stop_message, stop_reason
from drakevs.core.constraints import report_columns
from drakevs.core.qp import QP_RELAXED
from drakevs.core.step import ControlStep, _law_one, _weights_one, work_shape
from drakevs.runner import (NOT_ESTIMATED_REASON, Result, RunLog, analyse_run, compute_run_metrics,
                            estimated_settings, finite_prefix, result_notes, stability_metrics)
from drakevs.scenarios.tasks import Task

DEFAULT_MAX_BATCH = 10_000
# With threads, guided chunks: each holds 1/(GUIDED_SHARE · threads) of the tasks not yet cut, at least CHUNK_TASKS
# (a batch's set-up and results cost ~0.4 ms besides their ~7 µs a task; examples/measurements/one_step.md).
GUIDED_SHARE, CHUNK_TASKS = 2, 256


def check_batch_config(config: RunConfig) -> None:
    """The batch engine reproduces only the free camera with ideal vision and ground-truth poses (any faults)."""
    if config.robot != "free" or config.vision != "ideal" or config.pose != "ground-truth":
        raise BadInput("the batch engine runs the free camera with ideal vision and ground-truth poses only; "
                         f"got robot={config.robot!r}, vision={config.vision!r}, pose={config.pose!r} "
                         "(use the diagram engine)")
    if config.depth_model == "pnp":
        raise BadInput("the batch engine has no PnP depth estimate (estimation.depth: pnp); use the diagram engine")


def evaluate_batch(tasks: list[Task], config: RunConfig, keep_logs: bool = False, stability: bool = True,
                   max_batch: int = DEFAULT_MAX_BATCH, noise_seeds=None, threads: int = 1) -> list[Result]:
    """Run every task under `config` on the free camera; one Result per task, in the order of `tasks`.

    noise_seeds: one Faults.seed per task (as if each ran with config.faults.seed replaced by it); None: every
    task uses config.faults.seed.

    Results carry status, metrics (docs/metrics.md), sim_time_s and scale like drakevs.runner.run;
    wall_time_s is the task's share of its batch's wall time; `log` is set only with keep_logs.
    stability=False leaves the stability metrics None (they cost a pseudo-inverse and an eigen-decomposition per
    task and step). threads: how many threads take the batches in turn (with more than one, chunks that shrink
    towards the end, `task_chunks`); the results are the one-thread ones to the bit.
    """
    with _collector_paused():
        return _evaluate_batch(tasks, config, keep_logs, stability, max_batch, noise_seeds, threads)


def task_chunks(groups: list[list[int]], count: int, max_batch: int, threads: int) -> list[list[int]]:
    """The batches the tasks run in, in the order the threads take them: each group (task indices) cut into chunks
    of at most max_batch. With threads, the first chunk holds CHUNK_TASKS, so that a compiled loop starts soon and
    the next chunk's set-up runs beside it; then each holds ceil(left / (GUIDED_SHARE · threads)) of the `left`
    tasks not yet cut, at least CHUNK_TASKS: the chunks shrink towards the end, so that the threads finish together
    whatever a chunk costs, and consecutive ones differ, so that the threads' Python alternates."""
    chunks, left = [], count
    for indices in groups:
        a = 0
        while a < len(indices):
            size = max_batch if threads == 1 else min(max_batch, CHUNK_TASKS if not chunks else max(
                CHUNK_TASKS, -(-left // (GUIDED_SHARE * threads))))
            chunks.append(indices[a:a + size])
            a += len(chunks[-1])
            left -= len(chunks[-1])
    return chunks


@contextlib.contextmanager
def _collector_paused():
    """Python's cyclic garbage collector off while a batch runs: it makes a few objects per task (arrays, dicts,
    Results), none of them cyclic, and with 10⁴ tasks alive each full collection walks all of them."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _evaluate_batch(tasks, config, keep_logs, stability, max_batch, noise_seeds, threads):
    if not isinstance(config, RunConfig):
        raise BadInput(f"config must be a drakevs RunConfig, got {type(config).__name__}")
    check_batch_config(config)
    if not isinstance(tasks, (list, tuple)):
        raise BadInput(f"tasks must be a list of drakevs Tasks, got {type(tasks).__name__}")
    max_batch, threads = check_integer("max_batch", max_batch, 1), check_integer("threads", threads, 1)
    for name, flag in (("keep_logs", keep_logs), ("stability", stability)):
        if not isinstance(flag, (bool, np.bool_)):
            raise BadInput(f"{name} must be True or False, got {shown(flag)}")
    for task in tasks:
        if not isinstance(task, Task):
            raise BadInput(f"tasks must be drakevs Tasks, got a {type(task).__name__}: {shown(task)}")
        if task.target_motion is not None:
            raise BadInput(f"task {task.name}: the batch engine has no moving targets (target_motion); use the "
                           "diagram engine")
    if noise_seeds is not None:
        seeds = np.asarray(noise_seeds)
        if seeds.shape != (len(tasks),):
            raise BadInput(f"noise_seeds: one seed per task expected ({len(tasks)}), got shape {seeds.shape}")
        noise_seeds = np.array([check_integer(f"noise_seeds[{i}]", seed, 0, MAX_SEED)
                                for i, seed in enumerate(seeds.tolist())], dtype=np.int64)
    groups: dict[tuple, list[int]] = {}
    for i, task in enumerate(tasks):  # keyed by plain numbers: hashing and comparing Intrinsics costs more
        c = task.intrinsics
        groups.setdefault((task.points_O.shape[0], c.fx, c.fy, c.cx, c.cy, c.width, c.height), []).append(i)
    for indices in groups.values():  # the diagram's checks of a run (they read the points' count and the camera)
        check_run(tasks[indices[0]], config)
    # With threads, chunks of the groups, which the threads take in turn (each chunk a batch of its own): one
    # thread's Python (set-up and results, under the GIL) runs beside the other's compiled loop.
    chunks = task_chunks(list(groups.values()), len(tasks), max_batch, threads)
    results: list[Result | None] = [None] * len(tasks)

    def evaluate(chunk):
        seeds = None if noise_seeds is None else noise_seeds[chunk]
        loop = _FreeCameraBatch([tasks[i] for i in chunk], config, keep_logs, stability, seeds)
        loop.advance()
        for i, result in zip(chunk, loop.results()):
            results[i] = result

    if threads == 1:
        for chunk in chunks:
            evaluate(chunk)
        return results
    pool = ThreadPoolExecutor(threads)
    try:
        for future in [pool.submit(evaluate, chunk) for chunk in chunks]:
            future.result()
    finally:  # after an error, the chunks queued behind it do not run
        pool.shutdown(cancel_futures=True)
    return results


def _free_camera_steps(k0, k1, final, plan, shared, task, camera, estimate, points_W, X, X_CdesW,
                       V_previous, V_history, hand_eye, noise, hidden, nan_now, stop, acc, pixels_des, Z_des, joints,
                       joint_limits, move, work, qp_shared, bounds, qp_joints, P, qp_joint_limits, warm, qp_work,
                       constraint_steps, out_pixels, out_depths, out_measured, out_visibility, out_xy, out_Z,
                       out_X_CdesC, out_weights, out_law, out_report, out_applied, stability_state,
                       stability_params, stability_goal, stability_goal_true, stability_gains, stability_M, scale,
                       interaction, stability_q, stability_work, stability_rows, loop_work):
    """Control instants k0..k1-1 of every task, task by task (each task's state stays in cache): at each instant
    the stop rule, then, while the task runs (stop[b, 0] == RUNNING), the step and with `move` the
    camera's motion (else out_applied holds the twist for the caller to apply, and k1 = k0 + 1). `final`: after
    instant k1 - 1 the stop rule once more at t = k1·h, without a step (the end of the run).
    camera = [fx, fy, cx, cy, W, H, needed, needs_reference, reference, h, band]; estimate = [f̂x, f̂y, ĉx, ĉy,
    depth scale, constant depths (1: Z_des, the goal's, as the diagram's constant depth source)]; noise
    (T or 1, B or 1, N, 2), hidden (T, N) and nan_now (T,) are the faults of instants k0.. (T = k1 - k0; one
    noise row: the same at every instant or for every task); joints (B, nq) and joint_limits (2, nq) on a robot
    (nq = 0 on the free camera). stop[b] = [reason, step, points seen]. work, qp_*: the step's scratch and the
    constrained laws' arguments (ControlStep's; qp_joints and P (B, nq, 6) empty off a robot);
    constraint_steps[b] += [a constraint active or relaxed, relaxed] at each step. stability_*: each step with a
    finite twist folded into the task's row of stability_state (core.stability.stability_step_one, the runner's
    analysis of a log's finite prefix); stability_state with no rows: none. loop_work (5, 6): the loop's own
    scratch (the exp map, the hand-eye-mapped twist): it allocates nothing."""
    fx, fy, cx, cy, width, height = camera[0], camera[1], camera[2], camera[3], camera[4], camera[5]
    needed, needs_reference, reference, h, band = int(camera[6]), camera[7] > 0, int(camera[8]), camera[9], camera[10]
    n = points_W.shape[1]
    size = out_weights.shape[1] - 2
    latency = V_history.shape[1]
    E, mapped = loop_work[0:4, 0:4], loop_work[4]
    constant_depth = estimate[5] > 0.0
    for b in range(X.shape[0]):
        for k in range(k0, k1 + 1 if final else k1):
            if stop[b, 0] != RUNNING:
                break
            j = k - k0
            noise_k = noise[0 if noise.shape[0] == 1 else j]
            pixels, Z = out_pixels[b], out_depths[b]
            view_into(X[b], points_W[b], fx, fy, cx, cy, pixels, Z)
            measured, visibility = out_measured[b], out_visibility[b]
            for i in range(n):  # the camera's visibility, then the faults' measurement (in place)
                visibility[i] = 1.0 if in_image_one(pixels[i, 0], pixels[i, 1], Z[i], width, height) else 0.0
            measured_view_into(pixels, visibility, noise_k[0 if noise_k.shape[0] == 1 else b], hidden[j],
                               nan_now[j], width, height, band, measured, visibility)
            reason, seen = stop_reason(V_previous[b], X[b], pixels, Z, visibility, needed, needs_reference,
                                       reference)
            if reason != RUNNING:
                stop[b, 0], stop[b, 1], stop[b, 2] = reason, k, seen
                break
            if k == k1:  # the stop rule alone
                break
            xy, Z_hat = out_xy[b], out_Z[b]
            for i in range(n):  # the feature extractor: normalised with the estimated intrinsics, scaled depths
                xy[i, 0] = (measured[i, 0] - estimate[2]) / estimate[0]
                xy[i, 1] = (measured[i, 1] - estimate[3]) / estimate[1]
                Z_hat[i] = Z_des[b, i] if constant_depth else estimate[4] * Z[i]
            X_CdesC = out_X_CdesC[b]
            compose_into(X_CdesW[b], X[b], X_CdesC)
            w = out_weights[b]
            w[size], w[size + 1] = _weights_one(plan, shared, task[b], measured, visibility, X_CdesC[:3, 3],
                                                joints[b], joint_limits, w[:size])
            law = out_law[b]
            report = out_report[b]
            report[:] = 0.0
            status, law[6] = _law_one(plan, shared, task[b], xy, Z_hat, X_CdesC, w[:size], work, law[:6],
                                      qp_shared, visibility, bounds[b], qp_joints[b], P[b], qp_joint_limits,
                                      warm[b], qp_work, report)
            law[7] = status
            if report[2] == report[2]:  # the constrained laws' report (core.constraints.constraint_step_counts)
                relaxed = (int(report[2]) & QP_RELAXED) != 0
                constraint_steps[b, 0] += 1.0 if (report[0] > 0 or relaxed) else 0.0
                constraint_steps[b, 1] += 1.0 if relaxed else 0.0
            V = law[:6]
            accumulate_one(acc[b], k, X[b], pixels, pixels_des[b], V, joints[b], joint_limits, width, height)
            applied = out_applied[b]
            for c in range(6):
                V_previous[b, c] = V[c]
                applied[c] = V[c]
            if latency:  # slot k % latency holds V_(k - latency): zero before the start (the delay's initial state)
                slot = k % latency
                for c in range(6):
                    applied[c] = V_history[b, slot, c]
                    V_history[b, slot, c] = V[c]
            if hand_eye.shape[0]:  # the mount error's adjoint, as the diagram's MatrixGain
                for r in range(6):
                    mapped[r] = 0.0
                    for c in range(6):
                        mapped[r] += hand_eye[r, c] * applied[c]
                for c in range(6):
                    applied[c] = mapped[c]
            if stability_state.shape[0]:  # (no rows: stability off)
                if math.isfinite(V[0] + V[1] + V[2] + V[3] + V[4] + V[5]):
                    unsettled = not pixel_error_one(pixels, pixels_des[b]) < SETTLED_PIXEL_ERROR_PX
                    stability_step_one(k * h, unsettled, interaction, xy, Z_hat, X_CdesC, w[:size], applied, X[b],
                                       stability_M, stability_goal[b], points_W[b], X_CdesW[b],
                                       stability_goal_true[b], scale[b], stability_gains, stability_params,
                                       stability_state[b], stability_q, stability_work, stability_rows)
            if move:
                exp_twist_into(applied, E, h)
                compose_into(X[b], E, X[b])


# Compiled without numba's reference counting (core.jit.njit_uncounted: a view costs nothing). One specialisation
# serves the runs with and without the stability evaluation (the arguments' types are the same).
_steps = njit_uncounted(_free_camera_steps)


class _FreeCameraBatch:
    """One batch of tasks sharing N and the intrinsics. A robot's batch (drakevs.arm_batch) passes its joint
    limits and initial camera poses, sets `move = False` and moves the camera in `_advance`."""

    move = True  # the compiled loop applies X ← X·exp(hV) itself

    def __init__(self, tasks: list[Task], config: RunConfig, keep_logs: bool, stability: bool, seeds,
                 joint_limits=None, X_WC_initial=None, joint_velocity_limits=None):
        self.tasks, self.config, self.keep_logs, self.stability = tasks, config, keep_logs, stability
        B, n = len(tasks), tasks[0].n_points
        self.B, self.n = B, n
        intr = tasks[0].intrinsics
        self.intrinsics = intr
        est = config.estimation
        self.intrinsics_estimate = intr.with_errors(est.focal_scale, est.principal_offset_px)
        self.X = np.array([t.X_WC_initial for t in tasks], dtype=float) if X_WC_initial is None else \
            np.array(X_WC_initial, dtype=float)
        self.points_W = np.ascontiguousarray(transform_points(np.array([t.X_WO for t in tasks]),
                                                              np.array([t.points_O for t in tasks])), dtype=float)
        self.X_WCdes = np.array([t.X_WC_desired for t in tasks], dtype=float)
        self.X_CdesW = np.ascontiguousarray(inverse(self.X_WCdes))
        self.scale = np.array([t.scale for t in tasks], dtype=float)
        # The goal, as builders.desired_features gives it with ideal vision. The depth estimates: the true ones,
        # or the goal's (desired Z*, or fixed) as the diagram's constant depth source gives them; every one times
        # depth_scale.
        self.pixels_des, depths_des = view(self.X_WCdes, self.points_W, intr)
        self.xy_des, self.Z_des = controller_goal(self.pixels_des, depths_des, intr, config)
        self.joint_limits = np.zeros((2, 0)) if joint_limits is None else np.array(joint_limits, dtype=float)
        self.joints = np.zeros((B, self.joint_limits.shape[1]))  # a robot's q at the current instant
        self.step = ControlStep(config.method, self.xy_des, self.Z_des, intrinsics=self.intrinsics_estimate,
                                params=config.weights, gain=config.gain, interaction=config.interaction,
                                reference_point=config.reference_point,
                                segment_start=(self.X_CdesW @ self.X)[:, :3, 3], length_scale=self.scale,
                                joint_limits=joint_limits, constraints=config.constraints, period=config.period,
                                joint_velocity_limits=joint_velocity_limits)
        # The constrained laws on a robot read q and P(q) = J⁺ (systems.JointVelocityMap's map; the robot's
        # _advance keeps self.P); elsewhere both are empty.
        nq_qp = self.step.qp_q_limits.shape[1]
        self.qp_joints = self.joints if nq_qp else np.zeros((B, 0))
        self.joint_velocity_map = np.zeros((B, nq_qp, 6))
        self.constraint_steps = np.zeros((B, 2))
        needed, needs_reference = required_points(config.method, config.robot, config.pose)
        self.camera = np.array([intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height, needed,
                                float(needs_reference), config.reference_point, config.period, FADE_BAND_PX])
        e = self.intrinsics_estimate
        self.estimate = np.array([e.fx, e.fy, e.cx, e.cy, est.depth_scale, float(config.depth_model != "true")])
        f = config.faults
        self.faults = f
        self.seeds = f.seed if seeds is None else np.asarray(seeds)
        self.V_previous = np.zeros((B, 6))
        self.V_history = np.zeros((B, f.latency_steps, 6))
        self.hand_eye = (twist_adjoint(pose_from_row(f.hand_eye)) if any(f.hand_eye) else np.zeros((0, 6)))
        self.stop = np.zeros((B, 3), dtype=np.int64)
        self.metrics = MetricsAccumulator(self.X_WCdes[:, :3, 3], self.X_WCdes[:, :3, :3], self.pixels_des, intr,
                                          self.scale, config.period, joint_limits=joint_limits)
        size = self.step.size
        self.out = dict(pixels=np.zeros((B, n, 2)), depths=np.zeros((B, n)), measured=np.zeros((B, n, 2)),
                        visibility=np.zeros((B, n)), xy=np.zeros((B, n, 2)), Z=np.zeros((B, n)),
                        X_CdesC=np.zeros((B, 4, 4)), weights=np.zeros((B, size + 2)), law=np.zeros((B, 8)),
                        report=np.zeros((B, 3)), applied=np.zeros((B, 6)))
        # The loop's scratch, the law's (the per-task state is in the step).
        self.loop_work, self.work = np.zeros((5, 6)), np.zeros(work_shape(len(self.step.rows)))
        estimated = estimated_settings(config)
        # The stability analysis streamed with the runner's definitions (runner.analyse_run), its metrics only
        # (full=False: not the summary's rows range and loop radius): O(B·rows) memory.
        self.stability_acc = StabilityAccumulator(
            B, config.gain, config.period, f.latency_steps, keep_series=False, applicable=bool(estimated),
            reason=None if estimated else NOT_ESTIMATED_REASON, full=False) if stability else None
        # The compiled loop folds each step into it (with keep_logs the runner analyses each log instead).
        self._stability = None
        if stability and not keep_logs:
            goal, _, _, goal_true = stability_goal(self.xy_des, self.Z_des, self.points_W, self.X_WCdes)
            gains = measurement_gains(n, intr, self.intrinsics_estimate)
            M = np.eye(6) if self.hand_eye.shape[0] == 0 else self.hand_eye  # the executed map, every task's
            acc = self.stability_acc
            acc._ready(len(gains), 1)  # sizes its state rows
            self._stability = (acc.state, acc.params, goal, goal_true, gains, M, self.scale,
                               interaction_code(config.interaction), np.zeros(QUANTITIES)) + scratch(len(gains))
        else:  # the compiled loop's stability_* arguments when off: empty arrays of the same types
            row, rows = np.zeros(0), np.zeros((0, 0))
            self._stability = (rows, row, rows, rows, row, rows, self.scale, 0, row, row, rows)

    def _instants(self, k0: int, k1: int, final: bool) -> None:
        """Control instants k0..k1-1 for every running task, then with `final` the stop rule at k1 alone."""
        f, n = self.faults, self.n
        instants = range(k0, k1 + final)
        if f.pixel_noise_px == 0.0:
            noise = np.zeros((1, 1, n, 2))
        else:
            noise = np.stack([fault_noise(self.seeds, k, self.B, n, f.pixel_noise_px) for k in instants])
        times = [k * self.config.period for k in instants]
        hidden = np.array([occlusion_mask(n, f.occlusions, t) for t in times]).reshape(len(times), n)
        nan_now = np.array([f.nan_from_s is not None and t >= f.nan_from_s for t in times])
        o = self.out
        s = self.step
        _steps(k0, k1, final, s.plan, s.shared, s.task, self.camera, self.estimate, self.points_W, self.X,
               self.X_CdesW, self.V_previous, self.V_history, self.hand_eye, noise, hidden, nan_now, self.stop,
               self.metrics.acc, self.pixels_des, self.Z_des, self.joints, self.joint_limits, self.move, self.work,
               s.qp_shared if s.constrained else None, s.bounds, self.qp_joints, self.joint_velocity_map,
               s.qp_q_limits, s.warm, s.qp_work, self.constraint_steps, o["pixels"], o["depths"], o["measured"],
               o["visibility"], o["xy"], o["Z"], o["X_CdesC"], o["weights"], o["law"], o["report"], o["applied"],
               *self._stability, self.loop_work)

    def run(self) -> list[Result]:
        self.advance()
        return self.results()

    def advance(self) -> None:
        """Every control instant of the run (the compiled loop; Python between instants only for logs or a
        robot's motion)."""
        wall0 = time.perf_counter()
        cfg = self.config
        h = cfg.period
        n_steps = self.n_steps = int(round(cfg.duration / h)) + 1
        logs = self.logs = [[] for _ in range(self.B)] if self.keep_logs else None
        # Whatever Python does between instants (logs, stability, a robot's motion) needs one instant a call;
        # otherwise the compiled loop runs whole chunks of instants, task by task (a chunk's noise held at once).
        per_instant = logs is not None or not self.move
        noise_floats = 2 * self.n * (1 if np.ndim(self.seeds) == 0 else self.B)
        chunk = 1 if per_instant else n_steps if self.faults.pixel_noise_px == 0.0 else \
            max(1, min(n_steps, 4_000_000 // noise_floats))
        # The check at each t_k, then the step; the last check sees X at t = n_steps·h, one period after the last
        # logged step (as the runner's loop: one AdvanceTo per period, the monitor before each).
        for k0 in range(0, n_steps, chunk):
            k1 = min(k0 + chunk, n_steps)
            running = self.stop[:, 0] == RUNNING
            if not np.any(running):
                break
            if not per_instant:
                self._instants(k0, k1, k1 == n_steps)
                continue
            X_before = self.X[running].copy() if logs is not None else None
            self._instants(k0, k1, False)
            stepped = running & (self.stop[:, 0] == RUNNING)
            if logs is not None:
                self._log(logs, k0 * h, stepped, X_before[stepped[running]])
            if not self.move and np.any(stepped):
                self._advance(stepped)
        if per_instant:
            self._instants(n_steps, n_steps, True)
        self.wall = time.perf_counter() - wall0

    def results(self) -> list[Result]:
        """One Result per task, after `advance`."""
        cfg, h, n_steps, logs, wall = self.config, self.config.period, self.n_steps, self.logs, self.wall
        results = []
        accumulated = self.metrics.metrics_of(range(self.B), None if self.stability else dict.fromkeys(
            STABILITY_METRIC_NAMES)) if logs is None else None
        stops, constraint_steps = self.stop.tolist(), self.constraint_steps.astype(np.int64).tolist()
        notes = result_notes(cfg, self.stability_acc.applicable if self.stability else None)  # every task's
        for i, task in enumerate(self.tasks):
            reason, stop_step, seen = stops[i]
            steps = stop_step if reason != RUNNING else n_steps
            if logs is not None:
                log = _to_run_log(logs[i], self.n, cfg.faults.latency_steps > 0 or self.hand_eye.shape[0] > 0,
                                  self.step.constrained)
                metrics = compute_run_metrics(task, cfg, log)
                if self.stability:
                    metrics.update(stability_metrics(analyse_run(task, cfg, finite_prefix(log), keep_series=False)))
            else:
                log = None
                metrics = accumulated[i]
                if self.stability:
                    metrics.update(self.stability_acc.metrics(i))
                if self.step.constrained:
                    metrics["constraint_active_steps"], metrics["constraint_relaxed_steps"] = constraint_steps[i]
            if reason != RUNNING:
                status, message = REASON_STATUS[reason], stop_message(reason, seen, steps * h)
            else:
                status, message = final_status(metrics), ""
            # (positional: keywords cost twice as much per Result) task, method, robot, status, metrics,
            # wall_time_s, sim_time_s, scale, message, log, loop, notes
            results.append(Result(task.name, cfg.method, cfg.robot, status, metrics, wall / self.B,
                                  float(min(steps * h, cfg.duration)), task.scale, message, log, None, list(notes)))
        return results

    def _advance(self, stepped: np.ndarray) -> None:
        """A robot's hook (move = False): the tasks `stepped` one period on under out["applied"] (their camera
        poses self.X and their joints self.joints at the next instant)."""
        raise NotImplementedError

    def _log(self, logs, t, stepped, X_before):
        o = self.out
        for j, i in enumerate(np.flatnonzero(stepped)):
            X = o["X_CdesC"][i]
            logs[i].append(dict(t=t, p=X_before[j, :3, 3].copy(), R=X_before[j, :3, :3].copy(),
                                pixels=o["pixels"][i].copy(), V=o["law"][i, :6].copy(),
                                lambdas=o["weights"][i, -2:].copy(), error_norm=o["law"][i, 6],
                                features=o["xy"][i].copy(), depths=o["Z"][i].copy(),
                                visible=o["visibility"][i] > 0.0, w=o["weights"][i, :-2].copy(),
                                X_CdesC=np.concatenate([X[:3, 3], X[:3, :3].ravel()]),
                                V_applied=o["applied"][i].copy(),
                                report=o["report"][i].copy() if self.step.constrained else None))


def _to_run_log(rows: list, n: int, applied: bool, constrained: bool) -> RunLog:
    # With latency or hand-eye error the diagram logs what the robot got (runner.EXTRA_SIGNALS).
    col = lambda name, shape: np.array([r[name] for r in rows], dtype=float).reshape((len(rows),) + shape)
    V = col("V_applied", (6,))
    extra = {f"{c}_applied": V[:, j] for j, c in enumerate(("vx", "vy", "vz", "wx", "wy", "wz"))} if applied else {}
    if constrained:  # the constrained laws' per-step report, as the diagram logs it
        extra.update(report_columns(col("report", (3,))))
    return RunLog(extra=extra, t=col("t", ()), p_WC=col("p", (3,)), R_WC=col("R", (3, 3)), pixels=col("pixels", (n, 2)),
                  V_C=col("V", (6,)), lambdas=col("lambdas", (2,)), error_norm=col("error_norm", ()),
                  features=col("features", (n, 2)), depth_estimates=col("depths", (n,)),
                  visible=np.array([r["visible"] for r in rows], dtype=bool).reshape(len(rows), n),
                  row_weights=col("w", (3 * n + 6,)), X_CdesC_estimate=col("X_CdesC", (12,)))
