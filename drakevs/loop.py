"""One function wires the closed loop for a task and a run configuration (drakevs.runner.run simulates it)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer, VectorLogSink

from drakevs.builders import VISION_CHAIN, add_visual_servo, desired_features  # noqa: F401 (re-exported)
from drakevs.config import ROBOTS, RunConfig
from drakevs.core.se3 import inverse
from drakevs.errors import BadInput, shown_path
from drakevs.robots.free_camera import FreeFlyingCamera
from drakevs.scenarios.tasks import Task
from drakevs.systems.pose_vector import PoseVector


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
    # derive from the image, which is searched in an update at t_k, after the sinks' t_k publish; the free
    # camera: "pose", its state X_WC(t_k); ideal vision: "X_CdesC_estimate", the controller's record).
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


def build_closed_loop(task: Task, config: RunConfig, *, tracking_log_period: float | str | None = "plant_step"
                      ) -> ClosedLoop:
    """robot → add_visual_servo (camera_model → ... → hybrid_controller) → robot, with the run's log sinks.

    On an arm, `task` must already be placed (drakevs.robots.arms.place_for_arm): its X_RW puts the
    scene in the robot's world, and the initial joint configuration is the IK of the initial camera pose.
    `tracking_log_period` (iiwa only): also log the joint loop's q - q_d that often (s), for
    ClosedLoop.max_tracking_error. The default, "plant_step", logs at every step of a discrete plant (free:
    RTF 21.7 against 21.6 without, seed2 pbvs) and not on the continuous plant, where a 1 ms log would stop
    the error-controlled integrator every 1 ms (RTF 34 -> 10); None: no log.

    A task with a target_motion gets an `object_motion` block driving the object pose. The built diagram exports
    the servo's ports: inputs `X_WO` (the object pose, unless target_motion drives it; unconnected, the task's) and
    outputs `X_WC` (the camera pose, RigidTransform), `V_C` (6, the commanded twist), `pixels` (2N),
    `lambdas` (2) and `error_norm` (1).
    """
    period = config.period
    builder = DiagramBuilder()
    station = q_initial = None
    joint_limits = None
    held_signals = RENDERED_HELD_SIGNALS if config.vision == "rendered" else ()
    if config.robot == "free":
        plant = builder.AddNamedSystem("free_camera", FreeFlyingCamera(task.X_WC_initial, period))
        X_WC_port = plant.GetOutputPort("X_WC")
        twist_input = plant.GetInputPort("V_C")
        # The pose logged from the camera's state (no converter): X_WC(t_k), recorded at t_k+1, so held.
        pose_log = plant.GetOutputPort("X_WC_held")
        held_signals += ("pose",)
    else:
        from drakevs.robots.arms import get_arm
        from drakevs.robots.iiwa import add_arm_station, solve_camera_ik
        from drakevs.robots.twist_to_joints import TwistToJoints
        from pydrake.math import RigidTransform
        # Seed the start's IK from the goal's so both sit on the same branch of the arm's redundancy.
        arm = get_arm(config.robot).model
        try:
            which = "desired"
            q_desired = solve_camera_ik(RigidTransform(task.X_RW @ task.X_WC_desired), arm.q_home, arm=arm)
            which = "initial"
            q_initial = solve_camera_ik(RigidTransform(task.X_RW @ task.X_WC_initial), q_desired, arm=arm)
        except BadInput as err:  # name the robot and the pose: the file's camera_offset, scale or desired_camera
            reason = str(err).split(": ", 1)[-1]
            hint = "" if config.robot in ROBOTS else "the robot file's camera_offset, desired_camera and scale, or "
            raise BadInput(f"robot {shown_path(config.robot)}: the task's {which} camera pose is out of reach "
                           f"({reason}); check {hint}the task's placement") from None
        # The camera pose comes out in the scene frame straight from the station; its SceneGraph only when
        # something renders (each system in the diagram costs time at every 1 ms plant step).
        station = add_arm_station(builder, config.plant_time_step, arm=arm, control_period=period,
                                   X_WR=RigidTransform(inverse(task.X_RW)),
                                   scene_graph=config.vision == "rendered")
        X_WC_port = station.X_WC
        twist = builder.AddNamedSystem("twist_to_joints", TwistToJoints(
            station.plant, station.camera_frame, period, command_gain=station.command_gain))
        builder.Connect(station.joint_state, twist.GetInputPort("joint_state"))
        builder.Connect(station.q_desired_free, twist.GetInputPort("q_desired"))
        builder.Connect(twist.GetOutputPort("joint_velocity_command"), station.joint_velocity_command)
        twist_input = twist.GetInputPort("V_C")
        joint_limits = (arm.q_lower, arm.q_upper)

    servo = add_visual_servo(builder, task, config, joint_limits=joint_limits, station=station,
                             joint_velocity_limits=None if station is None else station.arm.v_limit)
    builder.Connect(X_WC_port, servo.X_WC)
    builder.Connect(servo.V_C, twist_input)
    if servo.joint_positions is not None:
        builder.Connect(station.joint_positions, servo.joint_positions)
    if servo.joint_velocity_map is not None:  # the constrained laws' joint rows: q̇ = P(q) V_C
        from drakevs.systems.joint_velocity_map import JointVelocityMap
        velocity_map = builder.AddNamedSystem("joint_velocity_map", JointVelocityMap(station.plant,
                                                                                     station.camera_frame))
        builder.Connect(station.joint_positions, velocity_map.get_input_port())
        builder.Connect(velocity_map.get_output_port(), servo.joint_velocity_map)

    signals = {
        "pose": station.X_WC_vector if station is not None else pose_log,
        "pixels": servo.pixels,
        "V_C": servo.V_C_commanded,
        "lambdas": servo.lambdas,
        "error_norm": servo.error_norm,
        # What the controller used, for the stability module (docs: stability).
        "features": servo.features,
        "depth_estimates": servo.depth_estimates,
        "visible": servo.visible,
        "row_weights": servo.row_weights,
        "X_CdesC_estimate": servo.X_CdesC_held,
    }
    if config.vision == "rendered":  # the estimate is a held state already: logged as the estimator outputs it
        signals["X_CdesC_estimate"] = _as_vector(builder, "X_CdesC_vector", servo.X_CdesC)
    else:  # the controller's record of what it read at t_k, sampled at t_k+1
        held_signals += ("X_CdesC_estimate",)
    if servo.V_C is not servo.V_C_commanded:  # latency or hand-eye error: log what the robot got
        signals["V_applied"] = servo.V_C
    if servo.pose_fallbacks is not None:
        signals["pose_fallbacks"] = servo.pose_fallbacks
    if servo.constraint_report is not None:
        signals["constraint_report"] = servo.constraint_report
    if station is not None:
        signals["joint_positions"] = station.joint_positions
        signals["twist_scale"] = twist.GetOutputPort("twist_scale")
    loggers = _add_loggers(builder, signals, period)
    tracking_log = None
    if station is not None and tracking_log_period == "plant_step":
        tracking_log_period = station.plant.time_step() or None
    if station is not None and tracking_log_period is not None:
        tracking_log = builder.AddNamedSystem("log_tracking_error", VectorLogSink(station.arm.num_joints,
                                                                              float(tracking_log_period)))
        builder.Connect(station.tracking_error, tracking_log.get_input_port())
    if task.target_motion is not None:  # a moving target: its pose as a function of time
        from drakevs.systems.object_motion import ObjectMotion
        target = builder.AddNamedSystem("object_motion", ObjectMotion(task.X_WO, task.target_motion))
        builder.Connect(target.get_output_port(), servo.X_WO)
    else:
        builder.ExportInput(servo.X_WO, "X_WO")
    builder.ExportOutput(X_WC_port, "X_WC")
    for name in ("V_C", "pixels", "lambdas", "error_norm"):
        builder.ExportOutput(servo.V_C_commanded if name == "V_C" else getattr(servo, name), name)
    # What the stop rule reads at each control instant (drakevs.core.status).
    monitored = {"V_C": servo.V_C_commanded, "visible": servo.visible, "X_WC": X_WC_port, "pixels": servo.pixels,
                 "depths": servo.systems["camera_model"].GetOutputPort("depths")}
    return ClosedLoop(builder.Build(), task, config, loggers, monitored=monitored,
        station=station, q_initial=q_initial,
        held_signals=held_signals, tracking_log=tracking_log)


RENDERED_HELD_SIGNALS = ("features", "depth_estimates", "visible", "row_weights", "lambdas", "X_CdesC_estimate")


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