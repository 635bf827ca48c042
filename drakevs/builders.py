"""`add_visual_servo`: the vision chain of drakevs added to a caller's DiagramBuilder, wired, ports returned.

    X_WC ─► camera_model ─► (fault_injector) ─► feature_extractor ─► pose_estimator ─► weight_computer ─►
    X_WO ─┘                                                                            hybrid_controller ─► V_C

The caller brings the rest: a plant that moves the camera with the twist `V_C` and reports its pose `X_WC`, and
whatever loggers and visualisers it likes. `drakevs.loop.build_closed_loop` is one such caller.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort

from drakevs.config import RunConfig, check_run
from drakevs.core.camera import normalize
from drakevs.core.step import check_joint_limits, check_joint_velocity_limits
from drakevs.errors import BadInput
from drakevs.systems.camera_model import CameraModel
from drakevs.systems.feature_extractor import FeatureExtractor
from drakevs.systems.hybrid_controller import HybridController
from drakevs.systems.pose_estimator import GroundTruthPoseEstimator
from drakevs.systems.weight_computer import WeightComputer

# Names of the blocks as the diagram shows them.
VISION_CHAIN = ("camera_model", "feature_extractor", "pose_estimator", "weight_computer", "hybrid_controller")


@dataclass
class VisualServoPorts:
    """The ports of the vision chain that `add_visual_servo` added to a builder.

    Inputs (connect them):
      X_WC             AbstractValue[RigidTransform]: the true camera pose in the task's scene frame W (m).
      X_WO             AbstractValue[RigidTransform]: the object's pose in W (m). Optional: unconnected, the object
                       stands at the task's `X_WO`; connected, it may move (the goal moves with it).
      joint_positions  n_joints (rad): the arm's q, for the joint-limit weights (and the constrained laws' joint
                       rows); None unless `joint_limits` given.
      joint_velocity_map  6 n_joints: P row-major, q̇ = P V_C (systems.JointVelocityMap); the constrained laws
                       (`qp`, `hybrid-qp`) with `joint_limits` only, else None.
    Outputs:
      V_C              6: the twist to apply to the camera, [v; ω] in C (m/s, rad/s), held over each control
                       period; after the command faults (latency, hand-eye error) when a run configures them.
      V_C_commanded    6: the controller's twist before those faults (the same port when there are none).
      pixels           2N: true (u, v) of every object point (px).
      lambdas          2: [λ1, λ2], the method's 2D and 3D weights.
      error_norm       1: ‖e‖ of the stacked error over the rows in use.
      features, depth_estimates, visible, row_weights, X_CdesC: what the controller used (2N, N, N, 3N+6,
                       RigidTransform), for analyses.
      X_CdesC_held     12: the X_CdesC the controller's last update read, [p (m); R row-major] (a held state
                       like V_C: sampled at t_k+1 it is the value of t_k), for vector log sinks.
      pose_fallbacks   1 with the PnP estimator (steps that reused the previous estimate), else None.
      constraint_report  3 with the constrained laws (hybrid_controller's), else None.
    `systems` maps each block's name to the system added.
    """

    X_WC: InputPort
    X_WO: InputPort
    V_C: OutputPort
    V_C_commanded: OutputPort
    pixels: OutputPort
    lambdas: OutputPort
    error_norm: OutputPort
    features: OutputPort
    depth_estimates: OutputPort
    visible: OutputPort
    row_weights: OutputPort
    X_CdesC: OutputPort
    X_CdesC_held: OutputPort | None = None
    joint_positions: InputPort | None = None
    pose_fallbacks: OutputPort | None = None
    joint_velocity_map: InputPort | None = None
    constraint_report: OutputPort | None = None
    systems: dict = field(default_factory=dict)


def desired_features(task, config: RunConfig):
    """The controller's goal: the desired view through its own (estimated) camera model, as (xy (N, 2), Z (N,))."""
    if config.vision == "rendered" or config.pose == "pnp":
        from drakevs.systems.rendered_vision import desired_view
        view = desired_view(task, config)
        pixels, depths = view.pixels, view.depths
    else:
        pixels, depths = task.view(task.X_WC_desired)
    return controller_goal(pixels, depths, task.intrinsics, config)


def controller_goal(pixels, depths, intrinsics, config: RunConfig):
    """The goal (xy (..., N, 2), Z (..., N)) the controller stores, from the desired view, pixels (..., N, 2) and
    depths (..., N) of the camera `intrinsics`: normalised through its estimated model (config.estimation), its
    depths times depth_scale, or with the fixed depth model the fixed depth (at the goal too)."""
    est = config.estimation
    if config.depth_model == "fixed":
        depths = np.full(np.shape(depths), est.fixed_depth_m)
    return normalize(pixels, intrinsics.with_errors(est.focal_scale, est.principal_offset_px)), est.depth_scale * depths


def add_visual_servo(builder, task, config: RunConfig | None = None, *, joint_limits=None, station=None,
                     joint_velocity_limits=None, **run_parameters) -> VisualServoPorts:
    """Adds the five blocks of the vision chain to `builder`, wires them, and returns their ports.

    Args:
      builder: the caller's pydrake DiagramBuilder (not yet built).
      task: a drakevs Task, or a task name ("seed1", "seed2", "file.yaml"): object points and pose, camera
        intrinsics, the desired camera pose (it fixes the goal features and X_C*O) and the initial camera pose
        (it fixes the straight segment of the path weight).
      config: a drakevs.config.RunConfig (default: its defaults): method, gain, period, weights, interaction,
        estimation errors, faults, vision and pose modes.
      joint_limits: (lower, upper) joint limits (rad) of the arm carrying the camera, finite, each lower below its
        upper, one pair per joint (of the station's arm when a station is given): adds the weight computer's
        `joint_positions` input (the joint-limit weight of hybrid-ibvs).
      station: rendered vision on a robot only: the object holding the robot's `scene_graph`, `plant` and
        `camera_frame` (drakevs.robots.iiwa.IiwaStation), which renders the image.
      joint_velocity_limits: (rad/s) the arm's, positive and finite, one per joint, for the joint-velocity rows
        of the constrained laws; with joint_limits only.
      run_parameters: RunConfig fields that override `config`'s (method="pbvs", gain=0.8, ...).

    Every argument is checked before the builder is touched: BadInput (a ValueError) names the one at fault, and
    the builder is left as it was.

    Returns: VisualServoPorts. The block names are VISION_CHAIN (plus fault_injector, and the rendering blocks in
    rendered mode), so a builder holds one vision chain.
    """
    from drakevs.scenarios import get_task
    from drakevs.scenarios.tasks import Task
    # Every argument is checked before the builder is touched: a refused call adds nothing to it.
    if not isinstance(builder, DiagramBuilder):
        raise BadInput(f"builder must be a pydrake DiagramBuilder, got {type(builder).__name__}")
    if builder.already_built():
        raise BadInput("builder is already built (Build() was called): add the vision chain before building")
    taken = [name for name in VISION_CHAIN if builder.HasSubsystemNamed(name)]
    if taken:  # Build() would abort the process on the duplicate names
        raise BadInput(f"the builder already holds a vision chain (a system named {taken[0]!r}): one per builder")
    if not isinstance(task, Task):
        task = get_task(task)
    if config is not None and not isinstance(config, RunConfig):
        check_run(task, config)  # names the wrong type
    config = (config or RunConfig()).replace(**run_parameters) if run_parameters else (config or RunConfig())
    check_run(task, config)
    if config.vision == "rendered" and task.target_motion is not None:
        raise BadInput("target_motion: a moving target needs vision: ideal (the rendered marker object stands "
                         "still)")
    joint_limits, joint_velocity_limits = _check_joints(joint_limits, joint_velocity_limits, station, config)
    taken = [name for name in _names_added(config, station, joint_limits) if builder.HasSubsystemNamed(name)]
    if taken:
        raise BadInput(f"the builder already holds a system named {taken[0]!r}, a name the vision chain adds")
    n = task.n_points
    intrinsics_estimate = task.intrinsics.with_errors(config.estimation.focal_scale,
                                                      config.estimation.principal_offset_px)
    xy_des, Z_des = desired_features(task, config)  # rendered: a marker the desired view misses is BadInput
    systems = {}
    # The camera model stays in every mode: the log's true pixels and the true depths come from it.
    camera = systems["camera_model"] = builder.AddNamedSystem(
        "camera_model", CameraModel(task.points_O, task.intrinsics, task.X_WO))
    X_WC_input = camera.GetInputPort("X_WC")
    X_WC_source = None
    if config.vision == "rendered" and station is None:
        # The rendered camera follows the same pose as the camera model: one input, two readers.
        from pydrake.common.value import AbstractValue
        from pydrake.math import RigidTransform
        from pydrake.systems.primitives import PassThrough
        fan_out = builder.AddNamedSystem("camera_pose", PassThrough(AbstractValue.Make(RigidTransform())))
        builder.Connect(fan_out.get_output_port(), X_WC_input)
        X_WC_input, X_WC_source = fan_out.get_input_port(), fan_out.get_output_port()
    extractor, estimator, measured_pixels, measured_visible, depth_estimates = _add_vision(
        builder, task, config, camera, X_WC_source, station)
    systems["feature_extractor"], systems["pose_estimator"] = extractor, estimator
    weights = systems["weight_computer"] = builder.AddNamedSystem("weight_computer", WeightComputer(
        config.method, n, intrinsics_estimate, config.weights, task.X_CdesC_initial[:3, 3], path_scale=task.scale,
        reference_point=config.reference_point, joint_limits=joint_limits))
    controller = systems["hybrid_controller"] = builder.AddNamedSystem("hybrid_controller", HybridController(
        config.method, xy_des, Z_des, config.gain, config.period, config.interaction, length_scale=task.scale,
        reference_point=config.reference_point, intrinsics=intrinsics_estimate, constraints=config.constraints,
        joint_limits=joint_limits, joint_velocity_limits=joint_velocity_limits))
    constrained = controller.HasInputPort("visible")
    joint_positions = weights.GetInputPort("joint_positions") if joint_limits is not None else None
    if constrained:  # the constrained laws (docs/qp.md): seen points, and on a robot q and q̇ = P V
        builder.Connect(measured_visible, controller.GetInputPort("visible"))
        if joint_limits is not None:  # q for both the weights and the joint rows
            from pydrake.systems.primitives import PassThrough
            fan_out = builder.AddNamedSystem("joint_positions", PassThrough(joint_limits.shape[1]))
            builder.Connect(fan_out.get_output_port(), weights.GetInputPort("joint_positions"))
            builder.Connect(fan_out.get_output_port(), controller.GetInputPort("joint_positions"))
            joint_positions = fan_out.get_input_port()

    builder.Connect(measured_pixels, weights.GetInputPort("pixels"))
    builder.Connect(measured_visible, weights.GetInputPort("visible"))
    builder.Connect(estimator.GetOutputPort("X_CdesC"), weights.GetInputPort("X_CdesC"))
    builder.Connect(extractor.GetOutputPort("features"), controller.GetInputPort("features"))
    builder.Connect(depth_estimates, controller.GetInputPort("depth_estimates"))
    builder.Connect(estimator.GetOutputPort("X_CdesC"), controller.GetInputPort("X_CdesC"))
    builder.Connect(weights.GetOutputPort("row_weights"), controller.GetInputPort("row_weights"))
    V_commanded = controller.GetOutputPort("V_C")
    from drakevs.systems.fault_injector import add_twist_faults
    V_applied = add_twist_faults(builder, V_commanded, config.faults, config.period)
    return VisualServoPorts(
        X_WC=X_WC_input, X_WO=camera.GetInputPort("X_WO"), V_C=V_applied, V_C_commanded=V_commanded,
        pixels=camera.GetOutputPort("pixels"), lambdas=weights.GetOutputPort("lambdas"),
        error_norm=controller.GetOutputPort("error_norm"), features=extractor.GetOutputPort("features"),
        depth_estimates=depth_estimates, visible=measured_visible,
        row_weights=weights.GetOutputPort("row_weights"), X_CdesC=estimator.GetOutputPort("X_CdesC"),
        X_CdesC_held=controller.GetOutputPort("X_CdesC_held"),
        joint_positions=joint_positions,
        pose_fallbacks=estimator.GetOutputPort("pose_fallbacks") if config.pose == "pnp" else None,
        joint_velocity_map=(controller.GetInputPort("joint_velocity_map")
                            if constrained and joint_limits is not None else None),
        constraint_report=controller.GetOutputPort("constraint_report") if constrained else None,
        systems=systems)


def _check_joints(joint_limits, joint_velocity_limits, station, config: RunConfig) -> tuple:
    """add_visual_servo's joint_limits ((2, nq) array or None) and joint_velocity_limits ((nq,) or None), checked
    with the station when one is given; BadInput naming the argument otherwise: joint_limits finite, lower below
    upper, one pair per joint of the station's arm; joint_velocity_limits positive and finite, one per joint, and
    only with joint_limits (they bound the constrained laws' joint rows, which need the joints)."""
    n_station = None
    if station is not None:
        from pydrake.geometry import SceneGraph
        from pydrake.multibody.plant import MultibodyPlant
        from pydrake.multibody.tree import Frame
        plant, frame = getattr(station, "plant", None), getattr(station, "camera_frame", None)
        if not (isinstance(plant, MultibodyPlant) and isinstance(frame, Frame)):
            raise BadInput(f"station must hold the robot's plant (a MultibodyPlant) and camera_frame (a Frame), as "
                           f"drakevs.robots.iiwa.add_arm_station's does; got {type(station).__name__}")
        if config.vision == "rendered" and not isinstance(getattr(station, "scene_graph", None), SceneGraph):
            raise BadInput("station: rendered vision draws into the station's scene_graph, which it does not hold "
                           "(add_arm_station(scene_graph=True) gives one)")
        positions = getattr(station, "joint_positions", None)
        n_station = positions.size() if isinstance(positions, OutputPort) else None
    if joint_limits is not None:
        joint_limits = check_joint_limits("joint_limits", joint_limits)
        if n_station is not None and joint_limits.shape[1] != n_station:
            raise BadInput(f"joint_limits has {joint_limits.shape[1]} joints, but the station's arm has {n_station}")
    if joint_velocity_limits is not None:
        if joint_limits is None:
            raise BadInput("joint_velocity_limits is only used with joint_limits (the constrained laws' joint rows)")
        joint_velocity_limits = check_joint_velocity_limits("joint_velocity_limits", joint_velocity_limits,
                                                            joint_limits.shape[1])
    return joint_limits, joint_velocity_limits


def _names_added(config: RunConfig, station, joint_limits) -> list:
    """The names of the systems add_visual_servo adds under `config` besides VISION_CHAIN (the builder may hold
    none of them: Build() aborts the process on a duplicate name)."""
    from drakevs.core.law import get_method
    names = ["fault_injector"] if config.vision == "ideal" else []
    if config.vision == "rendered" and station is None:
        names += ["camera_pose", "scene_graph"]
    if joint_limits is not None and get_method(config.method).constrained:
        names.append("joint_positions")
    model = config.depth_model
    if model == "pnp" and config.pose != "pnp":
        names.append("depth_estimator")
    elif model in ("desired", "fixed"):
        names.append("depth_model")
    if config.faults.latency_steps > 0:
        names.append("latency")
    if any(config.faults.hand_eye):
        names.append("hand_eye_error")
    return names


def _depth_source(builder, task, config: RunConfig, measured_pixels, measured_visible, pose_depths):
    """The port the extractor reads its depths from, by config.depth_model (the extractor applies depth_scale):
    the pose source's (true or PnP), a constant (desired Z* or fixed), or a PnP estimate beside a true pose."""
    model = config.depth_model
    if model == "true" or (model == "pnp" and config.pose == "pnp"):
        return pose_depths
    if model == "pnp":
        from drakevs.systems.pnp_pose_estimator import PnpPoseEstimator
        from drakevs.systems.rendered_vision import desired_view, estimated_intrinsics
        pnp = builder.AddNamedSystem("depth_estimator", PnpPoseEstimator(
            task.n_points, task.points_O, estimated_intrinsics(task, config), desired_view(task, config).X_CdesO,
            config.period))
        builder.Connect(measured_pixels, pnp.GetInputPort("pixels"))
        builder.Connect(measured_visible, pnp.GetInputPort("visible"))
        return pnp.GetOutputPort("depths")
    from pydrake.systems.primitives import ConstantVectorSource
    _, Z_goal = desired_features(task, config.replace(estimation=dataclasses.replace(config.estimation,
                                                                                      depth_scale=1.0)))
    return builder.AddNamedSystem("depth_model", ConstantVectorSource(np.asarray(Z_goal, dtype=float))
                                  ).get_output_port()


def _add_vision(builder, task, config: RunConfig, camera, X_WC_source, station):
    """Feature extractor (ideal: camera model → fault injector; rendered: the RgbdSensor image) and pose estimator
    (ground truth: the camera model's true X_CO; or PnP on the measured pixels), wired to each other; returns
    (extractor, estimator, measured pixels port, measured visibility port, depth estimates port).

    The measured pixels and visibility are read from their source (ideal: add_faults' ports, not the extractor's
    copies of them; rendered: the image extractor's own outputs); so are the depth estimates when the ideal
    extractor leaves them unscaled (depth_scale 1: the depth source's port).
    Depths: the true ones (camera model) with the ground-truth pose, those of the model points under the PnP
    estimate with pnp, so an estimated pose means nothing the controller reads comes from the truth.
    """
    n = task.n_points
    if config.vision == "rendered":
        from drakevs.systems.rendered_vision import add_rendered_vision
        extractor = add_rendered_vision(builder, task, config, X_WC_source, station)  # faults applied inside
        measured = extractor.GetOutputPort("pixels"), extractor.GetOutputPort("visible")
    else:
        extractor = builder.AddNamedSystem("feature_extractor", FeatureExtractor(
            n, task.intrinsics.with_errors(config.estimation.focal_scale, config.estimation.principal_offset_px),
            config.estimation.depth_scale))
        from drakevs.systems.fault_injector import add_faults
        measured = add_faults(builder, camera.GetOutputPort("pixels"), camera.GetOutputPort("visible"), n,
                              task.intrinsics, config.faults, config.period)
        builder.Connect(measured[0], extractor.GetInputPort("pixels"))
        builder.Connect(measured[1], extractor.GetInputPort("visible"))
    if config.pose == "pnp":
        from drakevs.systems.rendered_vision import add_pnp_estimator
        estimator = add_pnp_estimator(builder, task, config)
        builder.Connect(measured[0], estimator.GetInputPort("pixels"))
        depths = estimator.GetOutputPort("depths")
    else:
        estimator = builder.AddNamedSystem("pose_estimator",
                                           GroundTruthPoseEstimator(n, task.X_WO, task.X_WC_desired))
        builder.Connect(extractor.GetOutputPort("features"), estimator.GetInputPort("features"))
        builder.Connect(camera.GetOutputPort("X_CO"), estimator.GetInputPort("X_CO_true"))
        depths = camera.GetOutputPort("depths")
    depths = _depth_source(builder, task, config, measured[0], measured[1], depths)
    builder.Connect(measured[1], estimator.GetInputPort("visible"))
    builder.Connect(depths, extractor.GetInputPort("depths"))
    scaled = config.vision == "rendered" or extractor.scales_depths
    depth_estimates = extractor.GetOutputPort("depth_estimates") if scaled else depths
    return extractor, estimator, measured[0], measured[1], depth_estimates
