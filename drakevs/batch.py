"""Vectorised batch evaluator: B free-camera tasks stepped together through drakevs.core's batch functions.

Same discrete-time semantics as the Drake diagram (docs/conventions.md, "Time"): at t_k the twist V_k is
computed from the state at
t_k and applied over [t_k, t_k + h): X_{k+1} = X_k · exp(h V_k). Step k is logged as the state at t_k with V_k; a
run stops after logging the step at which the twist is non-finite (`diverged`) or too few points are visible
(`features_lost`, same rule as drakevs.runner.min_visible_points), exactly where the diagram's monitor stops.

Only the diagram's free camera with ideal vision and ground-truth poses is reproduced, with its estimation
errors and every fault of drakevs.config.Faults, applied by the functions the diagram's blocks call
(core.faults.measured_view: noise of (seed, step), border fade, occlusions, NaN; latency as the
DiscreteTimeDelay does it; hand-eye error as core.faults.twist_adjoint). Tasks with the same number of points and intrinsics share a batch; within a batch, a task that stops is
dropped from the working arrays so the others go on at full width.

Metrics are accumulated step by step (memory O(B), not O(B·T)); `keep_logs=True` also returns the full RunLog of
each task, and then its metrics come from drakevs.runner.compute_run_metrics on that log, as for a diagram run.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from drakevs.config import RunConfig
from drakevs.errors import BadInput
from drakevs.core.camera import border_distance, in_image, normalize, points_in_camera, project
from drakevs.core.constraints import report_columns
from drakevs.core.faults import measured_view, twist_adjoint
from drakevs.core.law import Points, get_method
from drakevs.core.metrics import (PIXEL_TOL_PX, POSITION_TOL_M, ROTATION_TOL_RAD, SETTLED_PIXEL_ERROR_PX,
                                  pixel_errors)
from drakevs.core.se3 import exp_twist, inverse, pose_from_row, rotation_distance
from drakevs.core.stability import STABILITY_METRIC_NAMES, StabilityAccumulator, measurement_gains, true_stack
from drakevs.core.step import ControlStep, stack
from drakevs.core.weights import distance_to_segment
from drakevs.runner import (NOT_ESTIMATED_REASON, Result, RunLog, analyse_run, compute_run_metrics,
                            estimated_settings, finite_prefix, min_visible_points, stability_metrics)
from drakevs.scenarios.tasks import Task

DEFAULT_MAX_BATCH = 10_000


def check_batch_config(config: RunConfig) -> None:
    """The batch engine reproduces only the free camera with ideal vision and ground-truth poses (any faults)."""
    if config.robot != "free" or config.vision != "ideal" or config.pose != "ground-truth":
        raise BadInput("the batch engine runs the free camera with ideal vision and ground-truth poses only; "
                         f"got robot={config.robot!r}, vision={config.vision!r}, pose={config.pose!r} "
                         "(use the diagram engine)")
    if config.depth_model == "pnp":
        raise BadInput("the batch engine has no PnP depth estimate (estimation.depth: pnp); use the diagram engine")


def evaluate_batch(tasks: list[Task], config: RunConfig, keep_logs: bool = False, stability: bool = True,
                   max_batch: int = DEFAULT_MAX_BATCH, noise_seeds=None) -> list[Result]:
    """Run every task under `config` on the free camera; one Result per task, in the order of `tasks`.

    noise_seeds: one Faults.seed per task (as if each ran with config.faults.seed replaced by it); None: every
    task uses config.faults.seed.

    Results carry status, metrics (docs/metrics.md), sim_time_s and scale like drakevs.runner.run;
    wall_time_s is the task's share of its batch's wall time; `log` is set only with keep_logs.
    stability=False leaves the stability metrics None and saves about a third of the time (a pinv per step).
    """
    check_batch_config(config)
    moving = [t.name for t in tasks if t.target_motion is not None]
    if moving:
        raise ValueError(f"task {moving[0]}: the batch engine has no moving targets (target_motion); use the "
                         "diagram engine")
    for point, _, _ in config.faults.occlusions:
        for task in tasks:
            if point >= task.n_points:  # as the diagram's FaultInjector refuses it
                raise BadInput(f"faults: occluded point {point} (0-based) does not exist (the task has "
                               f"{task.n_points})")
    if noise_seeds is not None:
        noise_seeds = np.asarray(noise_seeds, dtype=np.int64)
        if noise_seeds.shape != (len(tasks),):
            raise ValueError(f"noise_seeds: one seed per task expected, got shape {noise_seeds.shape}")
    groups: dict[tuple, list[int]] = {}
    for i, task in enumerate(tasks):
        groups.setdefault((task.n_points, task.intrinsics), []).append(i)
    results: list[Result | None] = [None] * len(tasks)
    for indices in groups.values():
        for start in range(0, len(indices), max_batch):
            chunk = indices[start:start + max_batch]
            seeds = None if noise_seeds is None else noise_seeds[chunk]
            for i, result in zip(chunk, _BatchLoop([tasks[i] for i in chunk], config, keep_logs, stability,
                                                   seeds).run()):
                results[i] = result
    return results


@dataclass
class _Accumulators:
    """Running docs/metrics.md quantities, one entry per task (see drakevs.core.metrics.compute_metrics)."""

    path_length: np.ndarray
    max_deviation: np.ndarray
    max_retreat: np.ndarray
    max_abs_vz: np.ndarray
    min_border: np.ndarray
    last_unsettled: np.ndarray  # last step whose mean pixel error was not below 1 px (-1: none)
    last_px_error: np.ndarray
    last_p: np.ndarray
    last_R: np.ndarray
    # The constrained laws: steps with a constraint active, and with the constraints relaxed.
    constraint_active_steps: np.ndarray
    constraint_relaxed_steps: np.ndarray


class _BatchLoop:
    def __init__(self, tasks: list[Task], config: RunConfig, keep_logs: bool, stability: bool, seeds=None):
        self.tasks = tasks
        self.stability = stability
        self.config = config
        self.keep_logs = keep_logs
        self.method = get_method(config.method)
        self.needed = min_visible_points(config)
        self.n = tasks[0].n_points
        self.intrinsics = tasks[0].intrinsics
        est = config.estimation
        self.intrinsics_estimate = self.intrinsics.with_errors(est.focal_scale, est.principal_offset_px)
        B = len(tasks)
        self.X = np.stack([t.X_WC_initial for t in tasks]).astype(float)
        self.points_W = np.stack([t.points_W for t in tasks])
        X_WCdes = np.stack([t.X_WC_desired for t in tasks])
        self.X_WCdes = X_WCdes
        self.X_CdesW = inverse(X_WCdes)
        self.p_des, self.R_des = X_WCdes[:, :3, 3], X_WCdes[:, :3, :3]
        self.segment_start = (self.X_CdesW @ self.X)[:, :3, 3]  # each task's X_CdesC_initial, batched
        self.scale = np.array([t.scale for t in tasks], dtype=float)
        # loop.desired_features of ideal vision for the whole batch: the desired view through the estimated model.
        self.pixels_des, depths_des = project(points_in_camera(X_WCdes, self.points_W), self.intrinsics)
        self.xy_des = normalize(self.pixels_des, self.intrinsics_estimate)
        if config.depth_model == "fixed":
            depths_des = np.full_like(depths_des, est.fixed_depth_m)
        self.Z_des = est.depth_scale * depths_des
        self.p0 = self.X[:, :3, 3].copy()
        self.z0 = self.X[:, :3, 2].copy()
        self.ids = np.arange(B)  # task index of each working row
        self.gains = measurement_gains(self.n, self.intrinsics, self.intrinsics_estimate)
        self.step = ControlStep(self.method, self.xy_des, self.Z_des, intrinsics=self.intrinsics_estimate,
                                params=config.weights, gain=config.gain, interaction=config.interaction,
                                reference_point=config.reference_point, segment_start=self.segment_start,
                                length_scale=self.scale, constraints=config.constraints, period=config.period)
        f = config.faults
        self.faults = f
        self.seeds = f.seed if seeds is None else np.asarray(seeds)
        self.latency = f.latency_steps
        # Ring buffer of the last `latency` commands: slot k % latency holds V_(k - latency), zero before the start.
        self.V_hist = np.zeros((B, self.latency, 6)) if self.latency else None
        self.hand_eye = twist_adjoint(pose_from_row(f.hand_eye)).T if any(f.hand_eye) else None
        estimated = estimated_settings(config)
        # The stability analysis streamed with the runner's definitions (runner.analyse_run): O(B·rows) memory.
        self.stability_acc = StabilityAccumulator(
            B, config.gain, config.period, self.latency, keep_series=False, applicable=bool(estimated),
            reason=None if estimated else NOT_ESTIMATED_REASON) if stability else None

    def _view(self, k: int):
        """True pixels and depths of the working rows at step k, and what the fault injector reports:
        measured pixels and visibility in [0, 1] (a point counts as seen while above 0)."""
        pixels, Z = project(points_in_camera(self.X, self.points_W), self.intrinsics)
        f = self.faults
        measured, visibility = measured_view(pixels, in_image(pixels, Z, self.intrinsics), self.intrinsics,
                                             k * self.config.period, k, self.seeds, f.pixel_noise_px, f.occlusions,
                                             f.nan_from_s)
        return pixels, Z, measured, visibility

    def _step_quantities(self, pixels, Z, measured, visibility):
        """Everything the diagram computes at one control instant, for the working rows: the compiled step."""
        cfg = self.config
        xy = normalize(measured, self.intrinsics_estimate)
        # Depth estimates (config.depth_model): the true ones, or the goal's (desired Z*, or fixed) as the diagram's
        # constant depth source gives them; every one times depth_scale, as self.Z_des.
        Z_hat = cfg.estimation.depth_scale * Z if cfg.depth_model == "true" else self.Z_des
        X_CdesC = self.X_CdesW @ self.X
        w, lambdas = self.step.weights(measured, visibility, np.ascontiguousarray(X_CdesC[:, :3, 3]),
                                       self._joint_positions())
        V, error_norm, _ = self.step.law(xy, Z_hat, X_CdesC, w, visibility=visibility,
                                         **self._joint_constraint_inputs())
        # The constrained laws' report per task: [active constraint rows, relaxation, core.qp bits].
        report = self.step.report if self.step.constrained else None
        return dict(pixels=pixels, Z_hat=Z_hat, visible=visibility > 0.0, xy=xy, X_CdesC=X_CdesC, w=w, V=V,
                    lambdas=lambdas, error_norm=error_norm, report=report)

    def _stability(self, ids, k, q, V_applied, finite):
        """Step k of the tasks with a finite twist into the stability accumulator (the runner analyses the log's
        finite prefix): the controller's stack, the true one, the executed twist and map (runner.analyse_run)."""
        keep = slice(None) if np.all(finite) else finite
        if not np.all(finite):
            ids, V_applied = ids[finite], V_applied[finite]
            q = {key: q[key][finite] for key in ("w", "xy", "Z_hat", "X_CdesC", "pixels")}
        if ids.size == 0:
            return
        scale = self.scale[keep]
        with np.errstate(divide="ignore", invalid="ignore"):
            e_hat, J_hat = stack(q["xy"], q["Z_hat"], self.xy_des[keep], self.Z_des[keep], q["X_CdesC"],
                                 self.config.interaction, scale)
            e_true, J_true = true_stack(self.X[keep], self.points_W[keep], self.X_WCdes[keep], self.intrinsics,
                                        scale)
        M = None if self.hand_eye is None else np.broadcast_to(self.hand_eye.T, (ids.size, 6, 6))
        unsettled = ~(pixel_errors(q["pixels"], self.pixels_des[ids]) < SETTLED_PIXEL_ERROR_PX)
        self.stability_acc.add(ids, np.full(ids.size, k * self.config.period), e_hat, J_hat,
                               J_true * self.gains[:, None], q["w"], V_applied, M, e_true, unsettled)

    def run(self) -> list[Result]:
        wall0 = time.perf_counter()
        cfg = self.config
        h = cfg.period
        n_steps = int(round(cfg.duration / h)) + 1
        B = len(self.tasks)
        acc = _Accumulators(path_length=np.zeros(B), max_deviation=np.zeros(B), max_retreat=np.zeros(B),
                            max_abs_vz=np.zeros(B), min_border=np.full(B, np.inf), last_unsettled=np.full(B, -1),
                            last_px_error=np.zeros(B), last_p=self.p0.copy(), last_R=self.X[:, :3, :3].copy(),
                            constraint_active_steps=np.zeros(B, dtype=int),
                            constraint_relaxed_steps=np.zeros(B, dtype=int))
        steps = np.full(B, n_steps)
        status = np.array([""] * B, dtype=object)
        message = [""] * B
        logs = [dict(t=[], p=[], R=[], pixels=[], V=[], lambdas=[], error_norm=[], features=[], depths=[],
                     visible=[], w=[], X_CdesC=[], V_applied=[]) for _ in range(B)] if self.keep_logs else None
        reference = cfg.reference_point

        # The diagram's monitor runs at each t_k before that instant's update: it stops on too few visible
        # points at X_k (step k not logged, clock at t_k) or on a non-finite V_{k-1} (step k-1 logged, clock at
        # t_k); the last check sees X at t = n_steps·h, one period after the last logged step.
        for k in range(n_steps + 1):
            view = self._view(k)
            seen = view[3] > 0.0
            n_visible = np.count_nonzero(seen, axis=-1)
            lost = n_visible < self.needed
            if self.method.points == Points.REFERENCE:
                lost |= ~seen[:, reference]
            if np.any(lost):
                for j in np.flatnonzero(lost):
                    i = self.ids[j]
                    steps[i], status[i] = k, "features_lost"
                    message[i] = f"{int(n_visible[j])} points visible at t = {k * h:.2f} s"
                view = tuple(a[~lost] for a in view)
                self._compact(~lost)
            if self.ids.size == 0 or k == n_steps:
                break
            q = self._step_quantities(*view)
            ids = self.ids
            p = self.X[:, :3, 3]
            R = self.X[:, :3, :3]
            self._accumulate(acc, ids, k, p, R, q)
            finite = np.all(np.isfinite(q["V"]), axis=-1)
            V_applied = self._applied(q["V"], k)
            if self.stability:
                self._stability(ids, k, q, V_applied, finite)
            if logs is not None:
                self._log(logs, ids, k * h, p, R, q, V_applied)
            if not np.all(finite):
                for j in np.flatnonzero(~finite):
                    i = ids[j]
                    steps[i], status[i] = k + 1, "diverged"
                    message[i] = f"non-finite twist at t = {(k + 1) * h:.2f} s"
                self._compact(finite)
                V_applied = V_applied[finite]
            self._advance(V_applied, h)

        wall = time.perf_counter() - wall0
        results = []
        final_errors = (np.linalg.norm(acc.last_p - self.p_des, axis=-1), rotation_distance(acc.last_R, self.R_des))
        for i, task in enumerate(self.tasks):
            if logs is not None:
                log = _to_run_log(logs[i], self.n, bool(self.latency) or self.hand_eye is not None)
                metrics = compute_run_metrics(task, cfg, log)
                if self.stability:
                    metrics.update(stability_metrics(analyse_run(task, cfg, finite_prefix(log), keep_series=False)))
            else:
                log = None
                metrics = self._metrics(acc, i, steps[i], final_errors)
            st = status[i] or ("converged" if metrics["converged"] else self._unconverged_status(metrics))
            sim_time = min(steps[i] * h, cfg.duration)  # where the diagram's clock stops (see above)
            results.append(Result(task=task.name, method=cfg.method, robot=cfg.robot, status=st, metrics=metrics,
                                  wall_time_s=wall / B, sim_time_s=float(sim_time), scale=task.scale,
                                  message=message[i], log=log))
            if cfg.method == "hybrid-ibvs" and cfg.robot == "free":
                results[-1].notes.append("hybrid-ibvs on the free camera: no joint limits, so lambda2 = 0 "
                                         "(pure IBVS)")
        return results

    # Hooks of a robot's batch loop (drakevs.robots.iiwa.batch): the camera moves by the twist; no joints.
    def _advance(self, V_applied: np.ndarray, h: float) -> None:
        """The working rows' camera poses one period on: X_{k+1} = X_k · exp(h V_k)."""
        self.X = self.X @ exp_twist(V_applied, h)

    def _joint_positions(self):
        return None

    def _joint_constraint_inputs(self) -> dict:
        """The constrained laws' joint inputs (ControlStep.law's joint_positions, joint_velocity_map): none here."""
        return {}

    def _unconverged_status(self, metrics: dict) -> str:
        return "timeout"

    def _compact(self, keep: np.ndarray) -> None:
        for name in ("X", "points_W", "X_WCdes", "X_CdesW", "segment_start", "scale", "xy_des", "Z_des", "ids"):
            setattr(self, name, getattr(self, name)[keep])
        self.step.select(keep)
        if self.V_hist is not None:
            self.V_hist = self.V_hist[keep]
        if np.ndim(self.seeds):
            self.seeds = self.seeds[keep]

    def _applied(self, V: np.ndarray, k: int) -> np.ndarray:
        """The twist the camera executes over [t_k, t_k+1): the command of step k - latency (zero before the
        start, as the delay's initial state), mapped by the hand-eye adjoint as the diagram's MatrixGain does."""
        if self.latency:
            slot = k % self.latency
            V_applied = self.V_hist[:, slot].copy()
            self.V_hist[:, slot] = V
        else:
            V_applied = V
        return V_applied if self.hand_eye is None else V_applied @ self.hand_eye

    def _accumulate(self, acc: _Accumulators, ids, k, p, R, q):
        if k > 0:
            acc.path_length[ids] += np.linalg.norm(p - acc.last_p[ids], axis=-1)
        acc.last_p[ids] = p
        acc.last_R[ids] = R
        p0, z0 = self.p0[ids], self.z0[ids]
        acc.max_deviation[ids] = np.maximum(acc.max_deviation[ids],
                                            distance_to_segment(p, p0, self.p_des[ids]))
        acc.max_retreat[ids] = np.maximum(acc.max_retreat[ids],
                                          np.maximum(0.0, -np.einsum("bi,bi->b", p - p0, z0)))
        acc.max_abs_vz[ids] = np.maximum(acc.max_abs_vz[ids], np.abs(q["V"][:, 2]))
        acc.min_border[ids] = np.minimum(acc.min_border[ids],
                                         border_distance(q["pixels"], self.intrinsics).min(axis=-1))
        px_err = pixel_errors(q["pixels"], self.pixels_des[ids])
        acc.last_px_error[ids] = px_err
        unsettled = ~(px_err < SETTLED_PIXEL_ERROR_PX)
        acc.last_unsettled[ids[unsettled]] = k
        if q["report"] is not None:
            columns = report_columns(q["report"])
            relaxed = columns["constraint_relaxed"] > 0
            acc.constraint_active_steps[ids] += (columns["constraint_active_rows"] > 0) | relaxed
            acc.constraint_relaxed_steps[ids] += relaxed

    def _metrics(self, acc: _Accumulators, i: int, steps: int, final_errors) -> dict:
        """compute_metrics of drakevs.core.metrics from the accumulators (same definitions)."""
        h = self.config.period
        pos_err, rot_err = float(final_errors[0][i]), float(final_errors[1][i])
        final_px = float(acc.last_px_error[i])
        last = int(acc.last_unsettled[i])
        settle = None if last == steps - 1 else float(0.0 if last < 0 else (last + 1) * h)
        return {
            "converged": bool(pos_err < POSITION_TOL_M * self.tasks[i].scale and rot_err < ROTATION_TOL_RAD
                              and final_px < PIXEL_TOL_PX),
            "convergence_time_s": settle,
            "final_position_error_m": pos_err,
            "final_rotation_error_rad": rot_err,
            "final_pixel_error_px": final_px,
            "path_length_m": float(acc.path_length[i]),
            "straight_line_distance_m": float(np.linalg.norm(self.p_des[i] - self.p0[i])),
            "max_path_deviation_m": float(acc.max_deviation[i]),
            "camera_retreat_m": float(acc.max_retreat[i]),
            "max_abs_vz": float(acc.max_abs_vz[i]),
            "min_border_distance_px": float(acc.min_border[i]),
            "features_left_image": bool(acc.min_border[i] < 0),
            "min_joint_margin_rad": None,
            "max_tracking_error_rad": None,
            **(self.stability_acc.metrics(i) if self.stability else
               dict.fromkeys(STABILITY_METRIC_NAMES)),
            "constraint_active_steps": int(acc.constraint_active_steps[i]) if self.step.constrained else None,
            "constraint_relaxed_steps": int(acc.constraint_relaxed_steps[i]) if self.step.constrained else None,
        }

    def _log(self, logs, ids, t, p, R, q, V_applied):
        for j, i in enumerate(ids):
            L = logs[i]
            L["t"].append(t)
            L["p"].append(p[j].copy())
            L["R"].append(R[j].copy())
            L["pixels"].append(q["pixels"][j])
            L["V"].append(q["V"][j])
            L["lambdas"].append(q["lambdas"][j])
            L["error_norm"].append(q["error_norm"][j])
            L["features"].append(q["xy"][j])
            L["depths"].append(q["Z_hat"][j])
            L["visible"].append(q["visible"][j])
            L["w"].append(q["w"][j])
            X = q["X_CdesC"][j]
            L["X_CdesC"].append(np.concatenate([X[:3, 3], X[:3, :3].ravel()]))
            L["V_applied"].append(V_applied[j])
            if q["report"] is not None:
                L.setdefault("report", []).append(q["report"][j].copy())


def _to_run_log(L: dict, n: int, applied: bool) -> RunLog:
    # With latency or hand-eye error the diagram logs what the robot got (runner.EXTRA_SIGNALS).
    V = np.array(L["V_applied"]).reshape(-1, 6)
    extra = {f"{c}_applied": V[:, j] for j, c in enumerate(("vx", "vy", "vz", "wx", "wy", "wz"))} if applied else {}
    if "report" in L:  # the constrained laws' per-step report, as the diagram logs it
        extra.update(report_columns(np.array(L["report"])))
    return RunLog(extra=extra, t=np.array(L["t"]), p_WC=np.array(L["p"]), R_WC=np.array(L["R"]),
                  pixels=np.array(L["pixels"]).reshape(-1, n, 2), V_C=np.array(L["V"]),
                  lambdas=np.array(L["lambdas"]), error_norm=np.array(L["error_norm"]),
                  features=np.array(L["features"]).reshape(-1, n, 2), depth_estimates=np.array(L["depths"]),
                  visible=np.array(L["visible"]), row_weights=np.array(L["w"]),
                  X_CdesC_estimate=np.array(L["X_CdesC"]))
