"""Wiring of the rendered vision chain and of the PnP pose estimate into a closed loop.

    rendered: marker object in SceneGraph → RgbdSensor on the camera frame → image_feature_extractor
    pnp:      measured pixels → pose_estimator (PnP, seeded with its last estimate) → X̂_CO, X̂_C*C, depths

The desired features and the desired object pose X̂_C*O come from the same front end at the desired pose (docs/conventions.md:
"what the camera sees, and estimates, at the desired pose"): the desired view is rendered and searched once at
build time in rendered mode, projected analytically in ideal mode.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drakevs.core.camera import Intrinsics
from drakevs.core.se3 import inverse
from drakevs.errors import BadInput
from drakevs.vision.markers import default_colors
from drakevs.systems.rendering import DEFAULT_MARKER_RADIUS
from drakevs.vision.tracking import depths_under, track_pose

# Desired views already rendered in this process: rendering needs a VTK pipeline (~1 s to build), and the runner
# asks for the desired features twice (controller, stability analysis).
_RENDERED_VIEWS: dict = {}


def marker_radius(task) -> float:
    """Marker spheres scale with the scene, so a scaled task (robot runs) shows the same image."""
    return DEFAULT_MARKER_RADIUS * task.scale


def intrinsics_tuple(intrinsics: Intrinsics) -> tuple:
    return (intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, intrinsics.width, intrinsics.height)


def render_view(task, X_WC: np.ndarray, renderer: str = "auto"):
    """(pixels (N, 2), found (N,)) detected in the rendered image of the task's object seen from X_WC (scene frame).

    A standalone diagram (SceneGraph, marker object, free camera) on the render engine `renderer` ('vtk', 'gl',
    'auto'); cached per engine, task geometry and pose.
    """
    from drakevs.systems.rendering import resolve_renderer
    renderer = resolve_renderer(renderer)
    key = (np.asarray(task.X_WO).tobytes(), np.asarray(task.points_O).tobytes(), np.asarray(X_WC).tobytes(),
           intrinsics_tuple(task.intrinsics), renderer)
    if key not in _RENDERED_VIEWS:
        from pydrake.geometry import SceneGraph
        from pydrake.math import RigidTransform
        from pydrake.systems.primitives import ConstantValueSource
        from pydrake.common.value import AbstractValue
        from pydrake.systems.framework import DiagramBuilder

        from drakevs.vision.markers import detect_markers
        from drakevs.systems.rendering import add_marker_object, add_rendered_camera

        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        add_marker_object(scene_graph, scene_graph.RegisterSource("marker_object"), task.X_WO, task.points_O,
                          radius=marker_radius(task), renderer=renderer)
        pose = builder.AddSystem(ConstantValueSource(AbstractValue.Make(RigidTransform(np.asarray(X_WC)))))
        color, sensor = add_rendered_camera(builder, scene_graph, intrinsics_tuple(task.intrinsics),
                                            pose.get_output_port(0), renderer=renderer)
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        image = color.Eval(sensor.GetMyContextFromRoot(context)).data
        _RENDERED_VIEWS[key] = detect_markers(image, default_colors(task.n_points))
    pixels, found = _RENDERED_VIEWS[key]
    return pixels.copy(), found.copy()


@dataclass(frozen=True)
class DesiredView:
    """The goal as the front end measures it: pixels (N, 2), depths (N,) and the object pose X̂_C*O."""

    pixels: np.ndarray
    depths: np.ndarray
    X_CdesO: np.ndarray


def desired_view(task, config) -> DesiredView:
    """The desired pixels (rendered + detected, or analytic) and depths/X_C*O (PnP, or the truth) for a run."""
    if config.vision == "rendered":
        pixels, found = render_view(task, task.X_WC_desired, config.renderer)
        if not np.all(found):
            missing = ", ".join(str(i) for i in np.flatnonzero(~found))  # 0-based, as in task files
            raise BadInput(f"rendered desired view of {task.name}: the marker(s) of point(s) {missing} (counted "
                           "from 0) not detected")
    else:
        pixels, _ = task.view(task.X_WC_desired)
    X_CdesO_true = inverse(task.X_WC_desired) @ task.X_WO
    if config.pose != "pnp":
        return DesiredView(pixels, depths_under(X_CdesO_true, task.points_O), X_CdesO_true)
    K = estimated_intrinsics(task, config).K
    X, ok = track_pose(pixels, np.ones(task.n_points), task.points_O, K, np.full((4, 4), np.nan))
    if not ok:
        raise BadInput(f"PnP failed on the desired view of {task.name}")
    return DesiredView(pixels, depths_under(X, task.points_O), X)


def estimated_intrinsics(task, config) -> Intrinsics:
    est = config.estimation
    return task.intrinsics.with_errors(est.focal_scale, est.principal_offset_px)


def add_rendered_vision(builder, task, config, X_WC_port=None, station=None):
    """Render the object and extract features from the image; returns the ImageFeatureExtractor.

    Free camera: X_WC_port (scene-frame camera pose) drives a SceneGraph camera frame. Robot: `station` (an
    IiwaStation, scene placed at task.X_RW) gets the object in its SceneGraph and the camera on its camera body.
    The extractor's `depths` input is left for the caller (true depths, or the PnP estimator's).
    """
    from drakevs.systems.image_feature_extractor import ImageFeatureExtractor
    from drakevs.systems.rendering import add_marker_object, add_plant_camera, add_rendered_camera

    intrinsics = intrinsics_tuple(task.intrinsics)
    if station is None:
        from pydrake.geometry import SceneGraph
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
        add_marker_object(scene_graph, scene_graph.RegisterSource("marker_object"), task.X_WO, task.points_O,
                          radius=marker_radius(task), renderer=config.renderer)
        color, _ = add_rendered_camera(builder, scene_graph, intrinsics, X_WC_port, renderer=config.renderer)
    else:
        scene_graph = station.scene_graph
        add_marker_object(scene_graph, scene_graph.RegisterSource("marker_object"), task.X_RW @ task.X_WO,
                          task.points_O, radius=marker_radius(task), renderer=config.renderer)
        frame = station.camera_frame
        color, _ = add_plant_camera(builder, scene_graph, station.plant, frame.body(),
                                    frame.GetFixedPoseInBodyFrame(), intrinsics, renderer=config.renderer)
    extractor = builder.AddNamedSystem("feature_extractor", ImageFeatureExtractor(
        task.n_points, default_colors(task.n_points), task.intrinsics, estimated_intrinsics(task, config),
        config.period, config.estimation.depth_scale, config.faults))
    builder.Connect(color, extractor.GetInputPort("color_image"))
    return extractor


def add_pnp_estimator(builder, task, config):
    """The PnP pose estimator (named pose_estimator, as the ground-truth one); inputs `pixels`, `visible`."""
    from drakevs.systems.pnp_pose_estimator import PnpPoseEstimator
    desired = desired_view(task, config)
    return builder.AddNamedSystem("pose_estimator", PnpPoseEstimator(
        task.n_points, task.points_O, estimated_intrinsics(task, config), desired.X_CdesO, config.period))
