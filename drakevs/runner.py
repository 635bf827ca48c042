"""Simulate a closed loop and report it: status, metrics (docs/metrics.md) and the log (docs/conventions.md)."""
from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from drakevs.config import RunConfig, check_run
from drakevs.core.constraints import constraint_step_counts, report_columns
from drakevs.core.law import get_method
from drakevs.core.metrics import compute_metrics
from drakevs.core.se3 import theta_u
from drakevs.core.status import (REASON_STATUS, RUNNING, final_status, required_points, run_notes, stop_message,
                                 stop_reason)
from drakevs.errors import BadInput, shown
from drakevs.loop import ClosedLoop, build_closed_loop
from drakevs.scenarios.target_motion import desired_camera_at, tracking_metrics
from drakevs.scenarios.tasks import Task
from drakevs.systems.pose_vector import poses_from_vectors



@dataclass
class RunLog:
    """One row per control step k at t_k = k·period: the state before the twist computed at t_k is applied."""

    t: np.ndarray
    p_WC: np.ndarray
    R_WC: np.ndarray
    pixels: np.ndarray
    V_C: np.ndarray
    lambdas: np.ndarray
    error_norm: np.ndarray
    features: np.ndarray
    depth_estimates: np.ndarray
    visible: np.ndarray
    row_weights: np.ndarray
    X_CdesC_estimate: np.ndarray
    joint_positions: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return self.t.shape[0]

    def columns(self):
        n = self.pixels.shape[1]
        names = ["t", "x", "y", "z", "tux", "tuy", "tuz"]
        names += [f"{c}{i + 1}" for i in range(n) for c in ("u", "v")]
        names += ["vx", "vy", "vz", "wx", "wy", "wz", "lambda1", "lambda2", "error_norm"]
        data = np.column_stack([self.t, self.p_WC, theta_u(self.R_WC), self.pixels.reshape(self.n_steps, -1),
                                self.V_C, self.lambdas, self.error_norm])
        if self.joint_positions is not None:
            names += [f"q{j + 1}" for j in range(self.joint_positions.shape[1])]
            data = np.column_stack([data, self.joint_positions])
        for key, values in self.extra.items():
            names.append(key)
            data = np.column_stack([data, values])
        return names, data

    def write_csv(self, path: Path) -> None:
        names, data = self.columns()
        with open(path, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(names)
            writer.writerows(data.tolist())


@dataclass
class Result:
    task: str
    method: str
    robot: str
    status: str
    metrics: dict
    wall_time_s: float
    sim_time_s: float
    scale: float = 1.0
    message: str = ""
    log: RunLog | None = None
    loop: ClosedLoop | None = None
    notes: list = field(default_factory=list)
    simulation_wall_s: float | None = None  # wall time in the Simulator alone (wall_time_s adds build and analyses)
    scene: Task | None = None  # the task as run (placed in front of the robot on one): write() saves it
    config: RunConfig | None = None  # the run's configuration: write() saves it

    @classmethod
    def read(cls, run_dir) -> "Result":
        """The Result a run directory holds (Result.write's files); see drakevs.run_files.read_result."""
        from drakevs.run_files import read_result
        return read_result(run_dir)

    def to_json(self) -> dict:
        """The one JSON object of docs/conventions.md (non-finite numbers become null)."""
        out = {"task": self.task, "method": self.method, "robot": self.robot, "status": self.status,
               "metrics": {k: _finite_or_none(v) for k, v in self.metrics.items()},
               "wall_time_s": self.wall_time_s, "sim_time_s": self.sim_time_s, "scale": self.scale}
        if self.message:
            out["message"] = self.message
        if self.notes:
            out["notes"] = list(self.notes)
        return out

    def write(self, out_dir: Path) -> None:
        """log.csv, setup.json (the task and config, when known) and result.json into `out_dir`, a directory
        (created with its parents if missing).

        BadInput (one line naming the path), before anything is written, when out_dir is None, empty, not a path,
        or cannot be a writable directory: an existing file, below a file, without permission to write, holding a
        NUL byte, a name too long. Each file is written to a temporary `<name>.partial` first; they are renamed
        into place only once all are written, result.json last; an earlier run's log.csv or setup.json that this
        result has no counterpart of is removed (Result.read would read it as this run's). A failure part-way (a
        full disk, an interrupt) removes the temporaries and the directories this call made, and leaves the files
        of an earlier run in out_dir as they were."""
        from drakevs.outputs import PARTIAL_SUFFIX, OutputPlan
        from drakevs.run_files import SETUP_FILE, setup_text
        if out_dir is None or not isinstance(out_dir, (str, os.PathLike)):
            raise BadInput(f"out_dir must be a directory path (str or Path), got {shown(out_dir)}")
        plan = OutputPlan()
        out_dir = plan.directory(out_dir, "out_dir")
        writers, staged = [], []
        if self.log is not None:
            writers.append(("log.csv", self.log.write_csv))
        if self.scene is not None and self.config is not None:  # what Result.read needs besides the log
            writers.append((SETUP_FILE, lambda path: path.write_text(setup_text(self.scene, self.config))))
        writers.append(("result.json", lambda path: path.write_text(json.dumps(self.to_json(), indent=2) + "\n")))
        try:
            for name, write in writers:
                staged.append(out_dir / (name + PARTIAL_SUFFIX))
                write(staged[-1])
            for (name, _), tmp in zip(writers[:-1], staged):
                tmp.replace(out_dir / name)
            for name in ("log.csv", SETUP_FILE):  # an earlier run's, which Result.read would pair with this result
                if name not in {name for name, _ in writers}:
                    (out_dir / name).unlink(missing_ok=True)
            staged[-1].replace(out_dir / "result.json")
        except BaseException:
            for tmp in staged:
                tmp.unlink(missing_ok=True)
            plan.remove_created()
            raise


def _finite_or_none(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _as_matrix(X_WC) -> np.ndarray:
    """A pose port's value as a 4x4 array (a RigidTransform's, or the array itself)."""
    return X_WC.GetAsMatrix4() if hasattr(X_WC, "GetAsMatrix4") else np.asarray(X_WC, dtype=float)


def make_simulator(loop: ClosedLoop) -> Simulator:
    """A Simulator for a built loop: its integrator configured and the initial conditions set (not initialized)."""
    simulator = Simulator(loop.diagram)
    loop.configure(simulator)
    loop.set_initial_conditions(simulator.get_mutable_context())
    return simulator


def run(task: Task | str, config: RunConfig, keep_loop: bool = False, observer=None) -> Result:
    """Build, simulate for config.duration and report. A run that fails mid-way returns its status. task: a Task
    or a task name (drakevs.scenarios.get_task).

    observer (e.g. drakevs.live.LiveView): `observer.started(loop, context)` once the simulator is initialized,
    `observer.step(context)` after each control period; a True from `step` ends the run there (its status is
    then what the metrics say, with a message). An observer without callable `started` and `step` is BadInput
    (before any work); an exception raised by the observer's own methods propagates to the caller (it is not the
    run's failure, so it is not reported as status "error")."""
    wall0 = time.perf_counter()
    check_observer(observer)
    if isinstance(task, str):
        from drakevs.scenarios import get_task
        task = get_task(task)
    check_run(task, config)  # BadInput before any work
    if config.robot != "free":  # the scene scaled and placed in the arm's workspace
        from drakevs.robots.arms import place_for_arm
        task = place_for_arm(task, config.robot)
    loop = build_closed_loop(task, config)
    simulator = make_simulator(loop)
    context = simulator.get_mutable_context()
    period = config.period
    n_steps = int(round(config.duration / period)) + 1
    needed, needs_reference = required_points(config.method, config.robot, config.pose)
    reference = config.reference_point
    stop = {"reason": RUNNING, "seen": 0}
    ports = {name: (port, _port_context(loop, port, context))
             for name, port in loop.monitored.items() if name in ("V_C", "visible", "X_WC", "pixels", "depths")}

    def stopped(root_context) -> bool:
        """The stop rule at a control instant (core.status); records why the run stops, if it does."""
        value = {name: port.Eval(port_context) for name, (port, port_context) in ports.items()}
        reason, seen = stop_reason(value["V_C"], _as_matrix(value["X_WC"]), value["pixels"].reshape(-1, 2),
                                   value["depths"], value["visible"], needed, needs_reference, reference)
        stop.update(reason=reason, seen=seen, t=root_context.get_time())
        return reason != RUNNING

    simulation0 = time.perf_counter()
    simulator.Initialize()
    status, message = None, ""
    if observer is not None:
        observer.started(loop, context)
    try:
        # One control period per AdvanceTo, checked at each instant t_k (after its publishes, before its updates,
        # as a monitor would be): a Simulator monitor would call Python at every integrator or plant step.
        # One sample more than the steps: the held twist of the last step is logged at the next instant.
        k = 0
        while not stopped(context) and k < n_steps:
            k += 1
            simulator.AdvanceTo(k * period)
            if observer is not None and _observer_stops(observer, context):
                message = f"stopped by the observer at t = {context.get_time():.2f} s"
                break
    except RuntimeError as err:
        if isinstance(err, _ObserverError):
            raise err.__cause__ from None  # the user's own exception, as the observer raised it
        status, message = "error", str(err).splitlines()[0]
    simulation_wall = time.perf_counter() - simulation0
    log = collect_log(loop, context)
    sim_time = float(context.get_time())
    if stop["reason"] != RUNNING:
        status, message = REASON_STATUS[stop["reason"]], stop_message(stop["reason"], stop["seen"], stop["t"])
    metrics = compute_run_metrics(task, config, log)
    metrics.update(stability_metrics(analyse_run(task, config, finite_prefix(log), keep_series=False)))
    metrics["max_tracking_error_rad"] = loop.max_tracking_error(context)  # iiwa, discrete plant: every 1 ms step
    if "pose_fallbacks" in log.extra:  # PnP steps that reused the previous estimate
        metrics["pose_fallbacks"] = int(log.extra["pose_fallbacks"][-1]) if log.n_steps else 0
    if status is None:
        status = final_status(metrics)
    result = Result(task=task.name, method=config.method, robot=config.robot, status=status, metrics=metrics,
                    wall_time_s=time.perf_counter() - wall0, sim_time_s=min(sim_time, config.duration),
                    scale=task.scale, message=message, log=log, loop=loop if keep_loop else None,
                    simulation_wall_s=simulation_wall, scene=task, config=config,
                    notes=result_notes(config, metrics.get("stability_applicable")))
    return result


class _ObserverError(RuntimeError):
    """Carries an exception of the observer's `step` past run()'s handler of simulation errors (as __cause__)."""


def _observer_stops(observer, context) -> bool:
    try:
        return bool(observer.step(context))
    except Exception as err:
        raise _ObserverError() from err


def check_observer(observer) -> None:
    """BadInput unless observer is None or has callable `started(loop, context)` and `step(context)` (run's
    observer)."""
    if observer is None:
        return
    missing = [name for name in ("started", "step") if not callable(getattr(observer, name, None))]
    if missing:
        raise BadInput(f"observer must have methods started(loop, context) and step(context); "
                       f"{type(observer).__name__} has no {' or '.join(missing)}")


def result_notes(config: RunConfig, stability_applicable) -> list:
    """A run's Result.notes, in either engine: what a reader should know about the configuration itself
    (core.status.run_notes), and why min_stability_eig is None where the condition is not applicable."""
    notes = run_notes(config.method, config.robot)
    if stability_applicable is False:
        notes.append(f"min_stability_eig: not applicable, {NOT_ESTIMATED_REASON} (nothing is estimated and the camera "
                     "executes the commanded twist; docs/stability.md)")
    return notes


def finite_prefix(log: RunLog) -> RunLog:
    """The steps before the first non-finite twist (a diverged run keeps its whole log; this is for analyses);
    no steps at all when the first twist already is."""
    bad = np.flatnonzero(~np.all(np.isfinite(log.V_C), axis=1))
    if bad.size == 0:
        return log
    k = int(bad[0])
    cut = {f.name: getattr(log, f.name)[:k] for f in fields(log) if isinstance(getattr(log, f.name), np.ndarray)}
    return replace(log, **cut, extra={name: v[:k] for name, v in log.extra.items()})


def _port_context(loop: ClosedLoop, port, root_context):
    return port.get_system().GetMyContextFromRoot(root_context)


# Controller states: the sink at t_k holds the value computed at t_k-1 (sinks publish before the updates at t_k).
HELD_SIGNALS = ("V_C", "error_norm", "twist_scale", "V_applied", "pose_fallbacks", "constraint_report")


def collect_log(loop: ClosedLoop, context) -> RunLog:
    """Read the log sinks into one row per control step (docs/conventions.md).

    Sinks publish at t_k before that instant's updates: signals computed from the plant (pose, pixels,
    features, weights) are step k's, the controller's held states are step k-1's, so those shift by one.
    """
    logs = {}
    raw = {}
    for name, (sink, columns) in loop.loggers.items():
        if id(sink) not in logs:
            logs[id(sink)] = sink.FindLog(context).data().T
        raw[name] = logs[id(sink)][:, columns]
    held = HELD_SIGNALS + tuple(loop.held_signals)
    data = {k: (v[1:] if k in held else v) for k, v in raw.items()}
    steps = min(d.shape[0] for d in data.values())
    data = {k: v[:steps] for k, v in data.items()}
    n = loop.task.n_points
    p, R = poses_from_vectors(data["pose"])
    extra = {"twist_scale": data["twist_scale"][:, 0]} if "twist_scale" in data else {}
    extra.update(_extra_columns(data))
    return RunLog(
        t=np.arange(steps) * loop.config.period, p_WC=p, R_WC=R, pixels=data["pixels"].reshape(steps, n, 2),
        V_C=data["V_C"], lambdas=data["lambdas"], error_norm=data["error_norm"][:, 0],
        features=data["features"].reshape(steps, n, 2), depth_estimates=data["depth_estimates"],
        visible=data["visible"] > 0.0, row_weights=data["row_weights"], X_CdesC_estimate=data["X_CdesC_estimate"],
        joint_positions=data.get("joint_positions"), extra=extra)


# Logged signals beyond docs/conventions.md's columns, appended to log.csv under these names.
EXTRA_SIGNALS = {"V_applied": ("vx_applied", "vy_applied", "vz_applied", "wx_applied", "wy_applied", "wz_applied"),
                 "pose_fallbacks": ("pose_fallbacks",)}


def _extra_columns(data: dict) -> dict:
    columns = {name: data[signal][:, k] for signal, names in EXTRA_SIGNALS.items() if signal in data
               for k, name in enumerate(names)}
    if "constraint_report" in data:  # the constrained laws (core.constraints.REPORT_COLUMNS)
        columns.update(report_columns(data["constraint_report"]))
    return columns


def compute_run_metrics(task: Task, config: RunConfig, log: RunLog) -> dict:
    """The metrics (docs/metrics.md) of a logged run (core.metrics's accumulator fed its steps)."""
    pixels_desired, _ = task.view(task.X_WC_desired)
    limits = None
    if log.joint_positions is not None:
        from drakevs.robots.arms import get_arm
        arm = get_arm(config.robot).model
        limits = (arm.q_lower, arm.q_upper)
    # A moving target carries the goal with it: the final errors are against the goal at the end.
    X_WCdes = task.X_WC_desired if task.target_motion is None else desired_camera_at(task, log.t[-1])
    metrics = compute_metrics(config.period, log.p_WC, log.R_WC, log.pixels, log.V_C, X_WCdes[:3, 3],
                              X_WCdes[:3, :3], pixels_desired, task.intrinsics, scale=task.scale,
                              joint_positions=log.joint_positions, joint_limits=limits)
    if task.target_motion is not None:
        metrics.update(tracking_metrics(task, log.t, log.p_WC, log.pixels))
    metrics.update(constraint_step_counts(log.extra))  # the constrained laws' active and relaxed steps
    return metrics


# --- Stability along the run: the truth from the task, the estimates from what the controller logged, the executed
# twist from what the camera did (docs/stability.md).

NOT_ESTIMATED_REASON = "Ĵ = J by construction"


def _image_side_settings(config: RunConfig) -> list[str]:
    """The settings that change what the controller reads from the image: depths, intrinsics, detection, noise."""
    est, f = config.estimation, config.faults
    out = []
    model = config.depth_model
    if model == "desired":
        out.append("depths: each point's desired depth Z* (constant-depth IBVS)")
    elif model == "fixed":
        out.append(f"depths: fixed at {est.fixed_depth_m:g} m for every point")
    elif model == "pnp" and config.pose != "pnp":
        out.append("depths: from a PnP pose estimate")
    if est.depth_scale != 1.0:
        out.append(f"depth estimates x {est.depth_scale:g}")
    if est.focal_scale != 1.0:
        out.append(f"focal length x {est.focal_scale:g}")
    if any(est.principal_offset_px):
        out.append(f"principal point offset {tuple(est.principal_offset_px)} px")
    if config.vision != "ideal":
        out.append(f"{config.vision} vision (detected markers)")
    if f.pixel_noise_px:
        out.append(f"pixel noise σ = {f.pixel_noise_px:g} px (seed {f.seed})")
    return out


def _reaches_image_side(config: RunConfig) -> bool:
    """Whether image-side settings reach Ĵ_h: not for a method without image rows that reads the true pose."""
    return get_method(config.method).uses_points or config.pose != "ground-truth"


def estimated_settings(config: RunConfig) -> list[str]:
    """Every setting of a run that makes the controller's Ĵ_h or the executed map M differ from the truth, in words
    (empty: nothing is estimated, the stability condition is not applicable)."""
    f = config.faults
    out = _image_side_settings(config) if _reaches_image_side(config) else []
    if config.interaction != "current":
        out.append(f"interaction matrix `{config.interaction}`")
    if config.pose != "ground-truth":
        out.append(f"pose from {config.pose}")
    if any(f.hand_eye):
        out.append(f"hand-eye error {tuple(f.hand_eye)} (M = Ad(X_CM))")
    if f.latency_steps:
        out.append(f"latency {f.latency_steps} periods (the delayed command)")
    if config.robot != "free":
        out.append(f"robot {config.robot}: M is the realised camera twist (DiffIK scaling, joint tracking)")
    return out


def run_settings(config: RunConfig) -> list[str]:
    """Every fault and estimation setting of a run, in words, the estimated ones first (for reports)."""
    f = config.faults
    out = estimated_settings(config)
    if not _reaches_image_side(config):
        out += [f"{text} (does not reach Ĵ: {config.method} reads the true pose)"
                for text in _image_side_settings(config)]
    for point, t0, t1 in f.occlusions:
        out.append(f"point {point} (from 0) occluded for {t0:g} <= t < {t1:g} s")
    if f.nan_from_s is not None:
        out.append(f"point 0's pixel NaN from t = {f.nan_from_s:g} s")
    return out


def executed_motion(task: Task, config: RunConfig, log: RunLog):
    """(V_exec (T, 6), M (T, 6, 6) or one (6, 6) or None): the twist the camera executed over each period and the
    map from the commanded twist to it (docs/stability.md).

    Free camera: the twist it was given (the delayed command under latency, through Ad(X_CM) under a hand-eye
    error), M = Ad(X_CM). iiwa: the realised twist from consecutive camera poses, M = robot_map(given, realised)·Ad.
    """
    from drakevs.core.faults import twist_adjoint
    from drakevs.core.se3 import pose_from_row
    from drakevs.core.stability import executed_twists, robot_map

    names = [f"{c}_applied" for c in ("vx", "vy", "vz", "wx", "wy", "wz")]
    given = np.column_stack([log.extra[c] for c in names]) if names[0] in log.extra else log.V_C
    Ad = twist_adjoint(pose_from_row(config.faults.hand_eye)) if any(config.faults.hand_eye) else None
    if config.robot == "free" or log.n_steps < 2:
        return given, Ad
    X = np.zeros((log.n_steps, 4, 4))
    X[:, :3, :3], X[:, :3, 3], X[:, 3, 3] = log.R_WC, log.p_WC, 1.0
    realised = given.copy()
    realised[:-1] = executed_twists(X, config.period)
    M = robot_map(given, realised, task.scale, config.period)
    return realised, (M if Ad is None else M @ Ad)


def analyse_run(task: Task, config: RunConfig, log: RunLog, keep_series: bool = True):
    """The streamed StabilityAccumulator of a logged run (drakevs.core.stability); `task` as the run used it
    (placed, on a robot). keep_series=False: for its metrics only (not the summary's rank, condition number, rows
    range and loop radius: StabilityAccumulator full=False, ~10x cheaper; the metrics are the same numbers)."""
    from drakevs.core.metrics import SETTLED_PIXEL_ERROR_PX, pixel_errors
    from drakevs.core.stability import analyse_trajectory
    from drakevs.loop import desired_features

    xy_des, Z_des = desired_features(task, config)
    p, R = poses_from_vectors(log.X_CdesC_estimate)
    X_CdesC = np.zeros((log.n_steps, 4, 4))
    X_CdesC[:, :3, :3], X_CdesC[:, :3, 3], X_CdesC[:, 3, 3] = R, p, 1.0
    est = config.estimation
    V_exec, M = executed_motion(task, config, log)
    pixels_desired, _ = task.view(task.X_WC_desired)
    unsettled = ~(pixel_errors(log.pixels, pixels_desired) < SETTLED_PIXEL_ERROR_PX)
    estimated = estimated_settings(config)
    p_WC, R_WC = log.p_WC, log.R_WC
    if task.target_motion is not None:  # the truth relative to the object: the camera in its frame at t = 0
        X_WC = np.zeros((log.n_steps, 4, 4))
        X_WC[:, :3, :3], X_WC[:, :3, 3], X_WC[:, 3, 3] = R_WC, p_WC, 1.0
        X_WO = task.target_motion.object_pose(task.X_WO, log.t)
        X_WC = task.X_WO @ np.linalg.inv(X_WO) @ X_WC
        p_WC, R_WC = X_WC[:, :3, 3], X_WC[:, :3, :3]
    return analyse_trajectory(
        log.t, p_WC, R_WC, task.points_W, task.X_WC_desired, task.intrinsics, log.features,
        log.depth_estimates, X_CdesC, log.row_weights, V_exec, xy_des, Z_des, config.interaction,
        task.intrinsics.with_errors(est.focal_scale, est.principal_offset_px), length_scale=task.scale, M=M,
        gain=config.gain, period=config.period, latency_steps=config.faults.latency_steps, unsettled=unsettled,
        applicable=bool(estimated), reason=None if estimated else NOT_ESTIMATED_REASON, keep_series=keep_series,
        full=keep_series)


def stability_of(task: Task, config: RunConfig, log: RunLog):
    """drakevs.core.stability.StabilityAnalysis of a logged run (per-step series and summary)."""
    return analyse_run(task, config, log).analysis(0)


def stability_metrics(analysis) -> dict:
    """The stability metrics of a StabilityAnalysis or a StabilityAccumulator (run 0)."""
    if hasattr(analysis, "metrics") and callable(analysis.metrics):
        return analysis.metrics(0)
    return dict(analysis.metrics)
