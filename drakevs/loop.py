"""One function wires the closed loop for a task and a run configuration; `run` simulates it (SPEC §5, §7)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer, VectorLogSink

from drakevs.config import RunConfig
from drakevs.core.camera import normalize
from drakevs.core.law import get_method
from drakevs.core.se3 import inverse
from drakevs.robots.free_camera import FreeFlyingCamera
from drakevs.scenarios.tasks import Task
from drakevs.systems.camera_model import CameraModel
from drakevs.systems.feature_extractor import FeatureExtractor
from drakevs.systems.hybrid_controller import HybridController
from drakevs.systems.pose_estimator import GroundTruthPoseEstimator
from drakevs.systems.pose_vector import PoseVector
from drakevs.systems.weight_computer import WeightComputer

# Names of the blocks as the diagram shows them (ARCHITECTURE.md).
VISION_CHAIN = ("camera_model", "feature_extractor", "pose_estimator", "weight_computer", "hybrid_controller")


@dataclass
class ClosedLoop:
    """The built diagram with what a runner needs: log sinks, monitored ports and the robot's handles."""

    diagram: object
    task: Task
    config: RunConfig
    loggers: dict = field(default_factory=dict)
    monitored: dict = field(default_factory=dict)
    station: object = None
    q_initial: np.ndarray | None = None
    # Logged signals that are held states in this loop, beyond runner.HELD_SIGNALS (rendered vision: all that
    # derive from the image, which is searched in an update at t_k, after the sinks' t_k publish).
    held_signals: tuple = ()
    # On the iiwa (see build_closed_loop's tracking_log_period): a sink logging the joint loop's q - q_d.
    tracking_log: object = None

    def max_tracking_error(self, root_context) -> float | None:
        """Largest |q - q_d| (rad, any joint) over the logged samples; None without a tracking log."""
        if self.tracking_log is None:
            return None
        data = self.tracking_log.FindLog(root_context).data()
        return float(np.max(np.abs(data))) if data.size else 0.0

    def set_initial_conditions(self, root_context) -> None:
        if self.station is not None:
            from drakevs.robots.iiwa import set_initial_state
            set_initial_state(self.station, root_context, self.q_initial)

    def configure(self, simulator) -> None:
        if self.station is not None:
            from drakevs.robots.iiwa import configure_simulator
            configure_simulator(simulator)


def desired_features(task: Task, config: RunConfig):
    """What the controller stores as its goal: the desired view through its own (estimated) camera model."""
    if config.vision == "rendered" or config.pose == "pnp":  # issue 5: as the front end measures it
        from drakevs.systems.rendered_vision import desired_view
        view = desired_view(task, config)
        pixels, depths = view.pixels, view.depths
    else:
        pixels, depths = task.view(task.X_WC_desired)
    intrinsics_estimate = task.intrinsics.with_errors(config.estimation.focal_scale,
                                                      config.estimation.principal_offset_px)
    return normalize(pixels, intrinsics_estimate), config.estimation.depth_scale * depths


def build_closed_loop(task: Task, config: RunConfig, *, tracking_log_period: float | str | None = "plant_step"
                      ) -> ClosedLoop:
    """camera_model → feature_extractor → pose_estimator → weight_computer → hybrid_controller → robot.

    On the iiwa, `task` must already be placed (drakevs.scenarios.placement.place_for_iiwa): its X_RW puts the
    scene in the robot's world, and the initial joint configuration is the IK of the initial camera pose.
    `tracking_log_period` (iiwa only): also log the joint loop's q - q_d that often (s), for
    ClosedLoop.max_tracking_error. The default, "plant_step", logs at every step of a discrete plant (free:
    RTF 21.7 against 21.6 without, seed2 pbvs) and not on the continuous plant, where a 1 ms log would stop
    the error-controlled integrator every 1 ms (RTF 34 -> 10); None: no log.
    """
    method = get_method(config.method)
    n = task.n_points
    period = config.period
    intrinsics_estimate = task.intrinsics.with_errors(config.estimation.focal_scale,
                                                      config.estimation.principal_offset_px)
    builder = DiagramBuilder()
    station = q_initial = None
    joint_limits = None
    if config.robot == "free":
        plant = builder.AddNamedSystem("free_camera", FreeFlyingCamera(task.X_WC_initial, period))
        X_WC_port = plant.GetOutputPort("X_WC")
        twist_input = plant.GetInputPort("V_C")
    else:
        from drakevs.robots.iiwa import Q_HOME, Q_LOWER, Q_UPPER, add_iiwa_station, solve_camera_ik
        from drakevs.robots.twist_to_joints import TwistToJoints
        from pydrake.math import RigidTransform
        # Seed the start's IK from the goal's so both sit on the same branch of the arm's redundancy.
        q_desired = solve_camera_ik(RigidTransform(task.X_RW @ task.X_WC_desired), Q_HOME)
        q_initial = solve_camera_ik(RigidTransform(task.X_RW @ task.X_WC_initial), q_desired)
        # The camera pose comes out in the scene frame straight from the station; its SceneGraph only when
        # something renders (each system in the diagram costs time at every 1 ms plant step).
        station = add_iiwa_station(builder, config.plant_time_step, control_period=period,
                                   X_WR=RigidTransform(inverse(task.X_RW)),
                                   scene_graph=config.vision == "rendered")
        X_WC_port = station.X_WC
        twist = builder.AddNamedSystem("twist_to_joints", TwistToJoints(
            station.plant, station.camera_frame, period, command_gain=station.command_gain))
        builder.Connect(station.joint_state, twist.GetInputPort("joint_state"))
        builder.Connect(station.q_desired_free, twist.GetInputPort("q_desired"))
        builder.Connect(twist.GetOutputPort("joint_velocity_command"), station.joint_velocity_command)
        twist_input = twist.GetInputPort("V_C")
        joint_limits = (Q_LOWER, Q_UPPER)

    # The camera model stays in every mode: the log's true pixels and the true depths come from it.
    camera = builder.AddNamedSystem("camera_model", CameraModel(task.points_W, task.intrinsics))
    extractor, estimator = _add_vision(builder, task, config, camera, X_WC_port, station)
    weights = builder.AddNamedSystem("weight_computer", WeightComputer(
        method, n, intrinsics_estimate, config.weights, task.X_CdesC_initial[:3, 3], path_scale=task.scale,
        reference_point=config.reference_point, joint_limits=joint_limits))
    xy_des, Z_des = desired_features(task, config)
    controller = builder.AddNamedSystem("hybrid_controller", HybridController(
        method, xy_des, Z_des, config.gain, period, config.interaction, length_scale=task.scale,
        reference_point=config.reference_point))

    builder.Connect(X_WC_port, camera.GetInputPort("X_WC"))
    builder.Connect(extractor.GetOutputPort("pixels"), weights.GetInputPort("pixels"))
    builder.Connect(extractor.GetOutputPort("visible"), weights.GetInputPort("visible"))
    builder.Connect(estimator.GetOutputPort("X_CdesC"), weights.GetInputPort("X_CdesC"))
    builder.Connect(extractor.GetOutputPort("features"), controller.GetInputPort("features"))
    builder.Connect(extractor.GetOutputPort("depth_estimates"), controller.GetInputPort("depth_estimates"))
    builder.Connect(estimator.GetOutputPort("X_CdesC"), controller.GetInputPort("X_CdesC"))
    builder.Connect(weights.GetOutputPort("row_weights"), controller.GetInputPort("row_weights"))
    V_applied = _add_twist_faults(builder, controller.GetOutputPort("V_C"), config)
    builder.Connect(V_applied, twist_input)
    if station is not None:
        builder.Connect(station.joint_positions, weights.GetInputPort("joint_positions"))

    signals = {
        "pose": station.X_WC_vector if station is not None else _as_vector(builder, "camera_pose_vector", X_WC_port),
        "pixels": camera.GetOutputPort("pixels"),
        "V_C": controller.GetOutputPort("V_C"),
        "lambdas": weights.GetOutputPort("lambdas"),
        "error_norm": controller.GetOutputPort("error_norm"),
        # What the controller used, for the stability module (SPEC §6).
        "features": extractor.GetOutputPort("features"),
        "depth_estimates": extractor.GetOutputPort("depth_estimates"),
        "visible": extractor.GetOutputPort("visible"),
        "row_weights": weights.GetOutputPort("row_weights"),
        "X_CdesC_estimate": _as_vector(builder, "X_CdesC_vector", estimator.GetOutputPort("X_CdesC")),
    }
    if V_applied is not controller.GetOutputPort("V_C"):  # latency or hand-eye error: log what the robot got
        signals["V_applied"] = V_applied
    if config.pose == "pnp":
        signals["pose_fallbacks"] = estimator.GetOutputPort("pose_fallbacks")
    if station is not None:
        signals["joint_positions"] = station.joint_positions
        signals["twist_scale"] = twist.GetOutputPort("twist_scale")
    loggers = _add_loggers(builder, signals, period)
    tracking_log = None
    if station is not None and tracking_log_period == "plant_step":
        tracking_log_period = station.plant.time_step() or None
    if station is not None and tracking_log_period is not None:
        tracking_log = builder.AddNamedSystem("log_tracking_error", VectorLogSink(7, float(tracking_log_period)))
        builder.Connect(station.tracking_error, tracking_log.get_input_port())
    return ClosedLoop(builder.Build(), task, config, loggers, monitored={
        "V_C": controller.GetOutputPort("V_C"), "visible": extractor.GetOutputPort("visible")},
        station=station, q_initial=q_initial,
        held_signals=RENDERED_HELD_SIGNALS if config.vision == "rendered" else (), tracking_log=tracking_log)


RENDERED_HELD_SIGNALS = ("features", "depth_estimates", "visible", "row_weights", "lambdas", "X_CdesC_estimate")


def _add_vision(builder, task: Task, config: RunConfig, camera, X_WC_port, station):
    """Issue 5: feature extractor (ideal: camera model → fault injector; rendered: RgbdSensor image) and pose
    estimator (ground truth, or PnP on the measured pixels), wired to each other; returns both.

    Depths: the true ones (camera model) with the ground-truth pose, those of the model points under the PnP
    estimate with pnp, so an estimated pose means nothing the controller reads comes from the truth.
    """
    n = task.n_points
    if config.vision == "rendered":
        from drakevs.systems.rendered_vision import add_rendered_vision
        extractor = add_rendered_vision(builder, task, config, X_WC_port, station)  # faults applied inside
    else:
        extractor = builder.AddNamedSystem("feature_extractor", FeatureExtractor(
            n, task.intrinsics.with_errors(config.estimation.focal_scale, config.estimation.principal_offset_px),
            config.estimation.depth_scale))
        measured = _add_faults(builder, camera.GetOutputPort("pixels"), camera.GetOutputPort("visible"), task,
                               config)
        builder.Connect(measured[0], extractor.GetInputPort("pixels"))
        builder.Connect(measured[1], extractor.GetInputPort("visible"))
    if config.pose == "pnp":
        from drakevs.systems.rendered_vision import add_pnp_estimator
        estimator = add_pnp_estimator(builder, task, config)
        builder.Connect(extractor.GetOutputPort("pixels"), estimator.GetInputPort("pixels"))
        depths = estimator.GetOutputPort("depths")
    else:
        estimator = builder.AddNamedSystem("pose_estimator",
                                           GroundTruthPoseEstimator(n, task.X_WO, task.X_WC_desired))
        builder.Connect(extractor.GetOutputPort("features"), estimator.GetInputPort("features"))
        builder.Connect(X_WC_port, estimator.GetInputPort("X_WC"))
        depths = camera.GetOutputPort("depths")
    builder.Connect(extractor.GetOutputPort("visible"), estimator.GetInputPort("visible"))
    builder.Connect(depths, extractor.GetInputPort("depths"))
    return extractor, estimator


def _add_faults(builder, pixels_port, visible_port, task: Task, config: RunConfig):
    """Issue 8: the fault injector between the vision source and the extractor; the ports to read instead."""
    from drakevs.systems.fault_injector import add_faults
    return add_faults(builder, pixels_port, visible_port, task.n_points, task.intrinsics, config.faults,
                      config.period)


def _add_twist_faults(builder, twist_port, config: RunConfig):
    """Issue 8: latency and hand-eye error on the command path; the port the robot should read."""
    from drakevs.systems.fault_injector import add_twist_faults
    return add_twist_faults(builder, twist_port, config.faults, config.period)


def _as_vector(builder, name, pose_port):
    converter = builder.AddNamedSystem(name, PoseVector())
    builder.Connect(pose_port, converter.GetInputPort("X"))
    return converter.GetOutputPort("pose_vector")


def _add_loggers(builder, signals: dict, period: float) -> dict:
    """One sink for every logged signal, through a Multiplexer: a sink's publish event costs far more than
    copying a few numbers, so ten sinks made logging a third of a run. Returns {name: (sink, slice)}."""
    names = list(signals)
    sizes = [signals[k].size() for k in names]
    mux = builder.AddNamedSystem("log_signals", Multiplexer(sizes))
    for k, name in enumerate(names):
        builder.Connect(signals[name], mux.get_input_port(k))
    sink = builder.AddNamedSystem("log_run", VectorLogSink(sum(sizes), period))
    builder.Connect(mux.get_output_port(0), sink.get_input_port())
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    return {name: (sink, slice(int(offsets[k]), int(offsets[k + 1]))) for k, name in enumerate(names)}