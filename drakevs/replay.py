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
    radius = max(0.05 * float(np.ptp(task.points_O, axis=0).max()), 0.012 * diag)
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
    meshcat.SetProperty("/Axes", "visible", False)  # the world triad would sit on the object
    if not on_robot:
        meshcat.SetProperty("/Grid", "visible", False)  # the seed scene straddles z = 0: a grid would cut it
    _set_view(meshcat, task, everything, on_robot)


MESHCAT_FOV_DEG = 75.0  # the vertical field of view of Meshcat's default perspective camera
MIN_ASPECT = 1.0  # frame for 3D views at least square (beside the replay page's side bar, 1000x700 and up)


def _set_view(meshcat, task: Task, points_W: np.ndarray, on_robot: bool) -> None:
    """Look at the scene (and the robot standing at the world origin) from where it spreads widest, close
    enough that it fills the view of a window at least 4:3 (`view_pose`)."""
    R, p = task.X_RW[:3, :3], task.X_RW[:3, 3]
    pts = points_W @ R.T + p
    direction = None
    if on_robot:  # across the line from the robot base to the object, so the arm does not hide the scene
        pts = np.vstack([pts, [0.0, 0.0, 0.0], [0.0, 0.0, 1.3]])  # iiwa base and flange height
        reach = task.X_RW[:3, :3] @ task.X_WO[:3, 3] + p
        side = np.cross([0.0, 0.0, 1.0], reach)
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([0.0, -1.0, 0.0])
        direction = side + np.array([0.0, 0.0, 0.6])
    eye, target = view_pose(pts, direction)
    meshcat.SetCameraPose(eye, target)


def view_pose(points: np.ndarray, direction=None, fill: float = 0.9):
    """(eye, target) of a perspective camera (z up, Meshcat's field of view) that sees every point, their
    widest extent spanning `fill` of the view of a window at least 4:3. Without a `direction` (target to eye),
    the one of a grid of azimuths and elevations whose view the points fill most (largest projected box)."""
    pts = np.asarray(points, dtype=float)
    if direction is not None:
        return fit_view(pts, np.asarray(direction, dtype=float), fill)[:2]
    best = None
    for elevation in np.deg2rad((20.0, 35.0, 50.0)):
        for azimuth in np.deg2rad(np.arange(0.0, 360.0, 15.0)):
            d = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                          np.sin(elevation)])
            eye, target, area = fit_view(pts, d, fill)
            if best is None or area > best[2] * (1.0 + 1e-9):
                best = (eye, target, area)
    return best[0], best[1]


def fit_view(pts: np.ndarray, direction: np.ndarray, fill: float):
    """(eye, target, the fraction of the view the points' box fills from afar) for one view direction."""
    direction = direction / np.linalg.norm(direction)
    forward = -direction
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0.0, 0.0])
    up = np.cross(right, forward)
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    x, y = (pts - centre) @ right, (pts - centre) @ up
    centre = centre + right * 0.5 * (x.max() + x.min()) + up * 0.5 * (y.max() + y.min())  # centre the view
    x, y, z = (pts - centre) @ right, (pts - centre) @ up, (pts - centre) @ forward
    tan_v = np.tan(np.deg2rad(MESHCAT_FOV_DEG) / 2) * fill
    tan_h = tan_v * MIN_ASPECT
    distance = float(np.max(np.maximum(np.abs(y) / tan_v, np.abs(x) / tan_h) - z))
    distance = max(distance, 1e-3 + float(np.max(-z)))
    # How much of the view the points' box fills seen from afar (perspective aside, which would favour views
    # from right beside a near point).
    span_x, span_y = float(np.ptp(x)) / MIN_ASPECT, float(np.ptp(y))
    area = span_x * span_y / max(span_x, span_y, 1e-12) ** 2
    return centre - distance * forward, centre, area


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
    """A self-contained HTML page (opens from file://, no server) replaying the run, written to `path` (its
    directory created) through `<path>.partial`, renamed over it when whole.

    BadInput naming `path`, before any work, if `path` cannot be such a file: a directory, a name too long, an
    existing FIFO, device or other entry that is not a regular file (never renamed over)."""
    from pydrake.geometry import Meshcat

    from drakevs.outputs import check_output_file
    check_output_file(path, "path")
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
    html = add_overlay(html, task, result)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(html)
    tmp.replace(path)
    return path


def _css_color(color, alpha=1.0) -> str:
    from matplotlib.colors import to_rgb
    r, g, b = (int(round(255 * c)) for c in to_rgb(color))
    return f"rgba({r}, {g}, {b}, {alpha:g})"


def legend_entries(task: Task) -> list[tuple[str, str, str]]:
    """(kind, CSS colour, label) of what the replay draws: 'box' for solids, 'line' for lines."""
    from drakevs.plots import POINT_COLORS
    entries = [("box", _css_color("tab:blue"), "camera (with its view pyramid)"),
               ("line", _css_color("tab:blue"), "camera path"),
               ("box", _css_color("tab:green", 0.45), "desired camera"),
               ("line", _css_color("tab:green"), "straight segment to the goal")]
    entries += [("dot", _css_color(POINT_COLORS[i % len(POINT_COLORS)]), f"P{i + 1}") for i in range(task.n_points)]
    return entries


OVERLAY_ID = "drakevs-overlay"
SIDEBAR_PX = 280  # the legend and the controls, left of the 3D view


def add_overlay(html: str, task: Task, result) -> str:
    """The replay page with a legend, the run's title and a time display on top of the 3D view, and Meshcat's
    controls (play, pause, the time scrubber) open."""
    import html as html_lib

    from drakevs.compare import status_label
    esc = html_lib.escape
    duration = float(result.log.t[-1]) if result.log is not None and result.log.n_steps else 0.0
    m = result.metrics
    facts = []
    for key, text in (("max_path_deviation_m", "off the line {:.3f} m"), ("camera_retreat_m", "retreat {:.3f} m"),
                      ("min_border_distance_px", "min border {:.0f} px")):
        if m.get(key) is not None:
            facts.append(text.format(m[key]))
    swatches = []
    for kind, color, label in legend_entries(task):
        shape = {"box": "width:14px;height:10px;border-radius:2px",
                 "line": "width:18px;height:3px;margin:4px 0",
                 "dot": "width:10px;height:10px;border-radius:50%;margin:0 4px"}[kind]
        swatches.append(f'<div class="dvs-row"><span class="dvs-sw" style="{shape};background:{color}"></span>'
                        f"{esc(label)}</div>")
    points = "".join(s for s in swatches[4:])
    overlay = f"""
<style>
  #meshcat-pane {{ position: absolute; left: {SIDEBAR_PX}px; top: 0; width: calc(100vw - {SIDEBAR_PX}px) !important; }}
  #{OVERLAY_ID} {{ position: fixed; left: 0; top: 0; bottom: 0; width: {SIDEBAR_PX - 20}px; z-index: 10;
    overflow-y: auto; padding: 10px; font: 13px/1.35 system-ui, sans-serif; color: #222; background: #f7f7f7;
    border-right: 1px solid #ccc; }}
  #{OVERLAY_ID} .dvs-title {{ font-weight: 600; font-size: 14px; }}
  #{OVERLAY_ID} .dvs-time {{ font: 600 20px/1.3 ui-monospace, monospace; margin: 6px 0; }}
  #{OVERLAY_ID} .dvs-row {{ display: flex; align-items: center; gap: 6px; }}
  #{OVERLAY_ID} .dvs-points {{ display: flex; flex-wrap: wrap; gap: 2px 8px; margin: 2px 0 8px; }}
  #{OVERLAY_ID} .dvs-sw {{ display: inline-block; flex: none; }}
  #{OVERLAY_ID} .dvs-hint {{ color: #555; font-size: 11px; margin: 6px 0; }}
  #{OVERLAY_ID} .dg.main {{ position: static !important; margin: 0 !important; }}
</style>
<div id="{OVERLAY_ID}">
  <div class="dvs-title">{esc(result.task)} · {esc(result.method)} · {esc(result.robot)}</div>
  <div>{esc(status_label(result.status, m).replace("_", " "))}</div>
  <div>{esc(", ".join(facts))}</div>
  <div class="dvs-time" id="{OVERLAY_ID}-time">t = 0.00 s / {duration:.2f} s</div>
  {"".join(swatches[:4])}
  <div class="dvs-points">{points}</div>
  <div class="dvs-hint">Drag to orbit, scroll to zoom. Play, pause and the time scrubber: Animations below.</div>
  <div id="{OVERLAY_ID}-controls"></div>
</div>
<script>
(function () {{
  var label = document.getElementById("{OVERLAY_ID}-time");
  function tick() {{
    if (typeof viewer !== "undefined" && viewer.animator) {{
      var t = Math.min(viewer.animator.time || 0, {duration:.6f});
      label.textContent = "t = " + t.toFixed(2) + " s / {duration:.2f} s";
    }}
    requestAnimationFrame(tick);
  }}
  tick();
  if (typeof viewer !== "undefined" && viewer.gui) {{  // the controls open in the side bar, scene tree folded
    document.getElementById("{OVERLAY_ID}-controls").appendChild(viewer.gui.domElement);
    viewer.gui.width = {SIDEBAR_PX - 20};
    viewer.gui.open();
    if (viewer.gui.__folders && viewer.gui.__folders["Scene"]) {{ viewer.gui.__folders["Scene"].close(); }}
    window.addEventListener("load", function () {{ viewer.set_3d_pane_size(); }});
  }}
}})();
</script>
"""
    at = html.rfind("</body>")
    if at < 0:
        raise ValueError("Meshcat's page has no </body>: cannot add the legend")
    return html[:at] + overlay + html[at:]
