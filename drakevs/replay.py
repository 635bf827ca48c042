"""3D replay of a run in Meshcat, from its Result alone (the diagram needs no Meshcat in it).

The scene (object points, camera path, straight segment, desired camera) is drawn in the task's scene frame W,
placed at X_RW in the robot's world; the camera, and the iiwa when the log has joint positions, are animated by
recording one Meshcat transform per control step.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from drakevs.scenarios.tasks import Task

SCENE = "/drakevs/scene"
CAMERA = f"{SCENE}/camera"
ROBOT_PREFIX = "/drakevs/robot"


def _rgba(color, alpha=1.0):
    from matplotlib.colors import to_rgba
    from pydrake.geometry import Rgba
    r, g, b, _ = to_rgba(color)
    return Rgba(r, g, b, alpha)


def _frustum_segments(task: Task, depth: float):
    """Start and end points (3, 8) of the camera's view pyramid, in C, cut at `depth`."""
    K = task.intrinsics
    corners = [(0, 0), (K.width, 0), (K.width, K.height), (0, K.height)]
    c = np.array([[(u - K.cx) / K.fx * depth, (v - K.cy) / K.fy * depth, depth] for u, v in corners]).T
    apex = np.zeros((3, 4))
    return np.hstack([apex, c]), np.hstack([c, np.roll(c, -1, axis=1)])


def _draw_camera(meshcat, path: str, task: Task, size: float, depth: float, color, alpha=1.0) -> None:
    from pydrake.geometry import Box, Cylinder
    from pydrake.math import RigidTransform
    meshcat.SetObject(f"{path}/body", Box(1.2 * size, size, 1.4 * size), _rgba(color, alpha))
    meshcat.SetTransform(f"{path}/body", RigidTransform([0, 0, -0.7 * size]))
    meshcat.SetObject(f"{path}/lens", Cylinder(0.35 * size, 0.4 * size), _rgba("black", alpha))
    meshcat.SetTransform(f"{path}/lens", RigidTransform([0, 0, 0.1 * size]))
    start, end = _frustum_segments(task, depth)
    meshcat.SetLineSegments(f"{path}/frustum", start, end, 2.0, _rgba(color, alpha))


def draw_scene(meshcat, task: Task, log=None) -> None:
    """The static part: object points, desired camera, straight segment and (given a log) the camera path."""
    from pydrake.geometry import Sphere
    from pydrake.math import RigidTransform

    from drakevs.plots import POINT_COLORS
    meshcat.SetTransform(SCENE, RigidTransform(task.X_RW))
    p0, p1 = task.X_WC_initial[:3, 3], task.X_WC_desired[:3, 3]
    everything = np.vstack([task.points_W, p0, p1] + ([log.p_WC] if log is not None else []))
    diag = float(np.linalg.norm(np.ptp(everything, axis=0)))
    reach = float(np.linalg.norm(p0 - task.X_WO[:3, 3]))
    size, depth = 0.04 * reach, 0.25 * reach
    radius = max(0.04 * float(np.ptp(task.points_O, axis=0).max()), 0.01 * diag)
    for i, p in enumerate(task.points_W):
        name = f"{SCENE}/object/P{i + 1}"
        meshcat.SetObject(name, Sphere(radius), _rgba(POINT_COLORS[i % len(POINT_COLORS)]))
        meshcat.SetTransform(name, RigidTransform(p))
    _draw_camera(meshcat, f"{SCENE}/desired_camera", task, size, depth, "tab:green", alpha=0.35)
    meshcat.SetTransform(f"{SCENE}/desired_camera", RigidTransform(task.X_WC_desired))
    _draw_camera(meshcat, CAMERA, task, size, depth, "tab:blue")
    meshcat.SetTransform(CAMERA, RigidTransform(task.X_WC_initial))
    meshcat.SetLine(f"{SCENE}/straight_segment", np.column_stack([p0, p1 + 1e-9]), 3.0, _rgba("tab:green"))
    if log is not None:
        meshcat.SetLine(f"{SCENE}/camera_path", np.ascontiguousarray(log.p_WC.T), 3.0, _rgba("tab:blue"))
    on_robot = not np.allclose(task.X_RW, np.eye(4))
    if not on_robot:
        meshcat.SetProperty("/Grid", "visible", False)  # the seed scene straddles z = 0: a grid would cut it
    _set_view(meshcat, task, everything, on_robot)


def _set_view(meshcat, task: Task, points_W: np.ndarray, on_robot: bool) -> None:
    """Look at the scene (and the robot standing at the world origin) from the side, far enough to see it all."""
    R, p = task.X_RW[:3, :3], task.X_RW[:3, 3]
    pts = points_W @ R.T + p
    if on_robot:
        pts = np.vstack([pts, [0.0, 0.0, 0.0], [0.0, 0.0, 1.3]])  # iiwa base and flange height
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, diag = 0.5 * (lo + hi), max(float(np.linalg.norm(hi - lo)), 1e-3)
    if on_robot:  # across the line from the robot base to the object, so the arm does not hide the scene
        reach = task.X_RW[:3, :3] @ task.X_WO[:3, 3] + p
        side = np.cross([0.0, 0.0, 1.0], reach)
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([0.0, -1.0, 0.0])
        direction = side + np.array([0.0, 0.0, 0.6])
    else:
        direction = np.array([0.55, -1.0, 0.75])
    eye = centre + (1.0 if on_robot else 0.8) * diag * direction / np.linalg.norm(direction)
    meshcat.SetCameraPose(eye, centre)


class _RobotGeometry:
    """The arm's geometry (default the iiwa's) drawn by a MeshcatVisualizer of its own small diagram (plant + scene
    graph only)."""

    def __init__(self, meshcat, robot: str = "iiwa"):
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        from drakevs.robots.arms import get_arm
        builder = DiagramBuilder()
        self.plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        get_arm(robot).model.load(self.plant)
        self.plant.Finalize()
        params = MeshcatVisualizerParams()
        params.prefix = ROBOT_PREFIX
        self.visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self.vis_context = self.visualizer.GetMyContextFromRoot(self.context)

    def show(self, t: float, q) -> None:
        self.context.SetTime(t)
        self.plant.SetPositions(self.plant_context, q)
        self.visualizer.ForcedPublish(self.vis_context)


def record_replay(meshcat, task: Task, result, max_fps: float = 50.0) -> None:
    """Draw the scene and record the run as a Meshcat animation (played in the browser, or saved by StaticHtml)."""
    from pydrake.math import RigidTransform
    log = result.log
    if log is None or log.n_steps == 0:
        raise ValueError("the result has no log to replay")
    if result.robot != "free":  # as runner.run did: the log is in the placed, scaled scene
        from drakevs.robots.arms import place_for_arm
        task = place_for_arm(task, result.robot)
    draw_scene(meshcat, task, log)
    robot = _RobotGeometry(meshcat, result.robot) if log.joint_positions is not None else None
    dt = float(log.t[1] - log.t[0]) if log.n_steps > 1 else 1.0
    stride = max(1, int(np.ceil(1.0 / (max_fps * dt))))  # long or fine runs: keep the page small
    fps = 1.0 / (stride * dt)
    meshcat.StartRecording(frames_per_second=fps, set_visualizations_while_recording=False)
    if robot is not None:
        robot.show(0.0, log.joint_positions[0])  # the visualizer's first publish sets the geometry up
    for k in range(0, log.n_steps, stride):
        t = float(log.t[k])
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = log.R_WC[k], log.p_WC[k]
        meshcat.SetTransform(CAMERA, RigidTransform(X), t)
        if robot is not None:
            robot.show(t, log.joint_positions[k])
    meshcat.StopRecording()
    meshcat.PublishRecording()


def write_replay_html(task: Task, result, path, meshcat=None) -> Path:
    """A self-contained HTML page (opens from file://, no server) replaying the run."""
    from pydrake.geometry import Meshcat
    own = meshcat is None
    if own:
        import logging
        drake_log = logging.getLogger("drake")
        level = drake_log.level
        drake_log.setLevel(logging.WARNING)  # no "Meshcat listening" line: this page needs no server
        try:
            meshcat = Meshcat()
        finally:
            drake_log.setLevel(level)
    try:
        record_replay(meshcat, task, result)
        html = meshcat.StaticHtml()
    finally:
        if own:
            del meshcat  # frees its port
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(html)
    tmp.replace(path)
    return path


def serve_live(task: Task, run_fn, wait: bool = True):
    """Start Meshcat on localhost, draw the scene, run, then play the run there; serve until Ctrl-C.

    run_fn() -> Result. Returns (result, meshcat).
    """
    import sys
    import time

    from pydrake.geometry import StartMeshcat
    meshcat = StartMeshcat()
    print(f"meshcat: open {meshcat.web_url()} to watch", file=sys.stderr)
    draw_scene(meshcat, task)
    result = run_fn()
    record_replay(meshcat, task, result)
    if wait:
        print("meshcat: replaying the run; press Ctrl-C to stop serving", file=sys.stderr)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    return result, meshcat
