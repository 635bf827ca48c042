"""The live view: a run shown in Meshcat while it simulates, paced to real time, tuned from the browser.

    view = LiveView(meshcat, task, config, rate=1.0)
    result = run(task, config, observer=view)      # drakevs.runner.run calls view.started / view.step

What the page shows: the scene of the replay (object points, the desired camera, the straight segment), the
camera moving along its path, and the camera's image plane as a panel beside the scene: the image border, the
safe area (m0, n0), each point where the camera sees it now and its goal (a ring). The controls:

- sliders `gain μ (1/s)`, `sigma_d (px)` and `sigma_r (m)`, and one button per method (`method: hybrid`, ...):
  they set the numeric parameters of the controller and the weight computer in the running diagram's context
  (`HybridController.set_gain/set_method`, `WeightComputer.set_sigmas/set_method`), read at the next control
  instant;
- `stop`: ends the run at the next control instant (its status is then what the metrics say, with a message).

`step` paces the loop: after each control period it sleeps until wall time catches up with
simulated time / rate, so the page moves at `rate` times real time (slower if the machine cannot keep up).
"""
from __future__ import annotations

import collections
import time

import numpy as np

from drakevs.core.law import METHODS
from drakevs.replay import (CAMERA, SCENE, fit_view, _rgba, draw_scene, view_pose)

GAIN_SLIDER = "gain μ (1/s)"
SIGMA_D_SLIDER = "sigma_d (px)"
SIGMA_R_SLIDER = "sigma_r (m)"
STOP_BUTTON = "stop"
METHOD_BUTTON = "method: {}"
IMAGE = "/drakevs/image"  # the image-plane panel, in the world frame of the viewer
PATH_REFRESH_S = 0.2  # the camera path line is redrawn this often (simulated s)
MAX_LAG_S = 0.25  # behind the paced clock by more than this (s), the pacing restarts from now
RATE_WINDOW = 25  # control periods over which the page's real-time rate is measured


class LiveView:
    """Observer of one run (drakevs.runner.run(observer=...)) drawing it live in `meshcat`.

    rate: simulated seconds per wall second (1.0: real time; None: as fast as it goes).
    `applied`: per control instant, (t, gain, sigma_d, sigma_r, method) as read back from the diagram's context
    after the controls were applied, i.e. what the loop uses from that instant on.
    """

    def __init__(self, meshcat, task, config, rate: float | None = 1.0):
        if rate is not None and not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"the live view's rate must be a positive number, got {rate}")
        self.meshcat, self.task, self.config, self.rate = meshcat, task, config, rate
        self.applied: list[tuple] = []
        self.stopped_at: float | None = None
        self.max_connections = 0
        self._stop_clicks = 0
        self._method_clicks: dict[str, int] = {}
        self._path: list[np.ndarray] = []
        self._last_path_t = -np.inf
        self._recent = collections.deque(maxlen=RATE_WINDOW)

    # ---------------------------------------------------------------- runner hooks

    def started(self, loop, root_context) -> None:
        """Draw the scene and the image panel, add the controls (runner.run, before the first step)."""
        self.loop = loop
        diagram = loop.diagram
        self.controller = diagram.GetSubsystemByName("hybrid_controller")
        self.weights = diagram.GetSubsystemByName("weight_computer")
        self._X_WC = diagram.GetOutputPort("X_WC")
        self._pixels = diagram.GetOutputPort("pixels")
        task = loop.task  # as the loop runs it (placed on a robot)
        self.task = task
        mc = self.meshcat
        mc.Delete("/drakevs")
        mc.DeleteAddedControls()
        draw_scene(mc, task)
        self._draw_image_panel(task)
        params = self.config.weights
        mc.AddSlider(GAIN_SLIDER, 0.05, 3.0, 0.05, self.config.gain)
        mc.AddSlider(SIGMA_D_SLIDER, 1.0, 200.0, 1.0, params.sigma_d)
        mc.AddSlider(SIGMA_R_SLIDER, 0.005, 1.0, 0.005, params.sigma_r)
        for name in self.controller.method_names():
            mc.AddButton(METHOD_BUTTON.format(name))
            self._method_clicks[name] = 0
        mc.AddButton(STOP_BUTTON)
        self._wall0, self._sim0 = time.perf_counter(), root_context.get_time()
        self._show(root_context)
        self._apply_controls(root_context)

    def step(self, root_context) -> bool:
        """After each control period: draw, apply the controls, pace; True ends the run (the stop button)."""
        self._show(root_context)
        stop = self._apply_controls(root_context)
        self._pace(root_context.get_time())
        if stop:
            self.stopped_at = root_context.get_time()
        return stop

    # ---------------------------------------------------------------- controls

    def _apply_controls(self, root_context) -> bool:
        mc = self.meshcat
        self.max_connections = max(self.max_connections, mc.GetNumActiveConnections())
        controller_context = self.controller.GetMyMutableContextFromRoot(root_context)
        weights_context = self.weights.GetMyMutableContextFromRoot(root_context)
        for name in self._method_clicks:
            clicks = mc.GetButtonClicks(METHOD_BUTTON.format(name))
            if clicks != self._method_clicks[name]:
                self._method_clicks[name] = clicks
                self.controller.set_method(controller_context, name)
                self.weights.set_method(weights_context, name)
        self.controller.set_gain(controller_context, mc.GetSliderValue(GAIN_SLIDER))
        self.weights.set_sigmas(weights_context, mc.GetSliderValue(SIGMA_D_SLIDER),
                                mc.GetSliderValue(SIGMA_R_SLIDER))
        sigma_d, sigma_r = self.weights.sigmas(weights_context)
        self.applied.append((root_context.get_time(), self.controller.gain(controller_context), sigma_d, sigma_r,
                             self.controller.method_name(controller_context)))
        clicks = mc.GetButtonClicks(STOP_BUTTON)
        stop = clicks != self._stop_clicks
        self._stop_clicks = clicks
        return stop

    def _pace(self, sim_time: float) -> None:
        """Sleep until wall time matches sim time / rate; a loop that fell behind (a slow step, a page
        loading) goes on from where it is at the rate, rather than racing to catch up."""
        now = time.perf_counter()
        if self.rate is not None:
            ahead = (sim_time - self._sim0) / self.rate - (now - self._wall0)
            if ahead > 0:
                time.sleep(ahead)
                now += ahead
            elif ahead < -MAX_LAG_S:
                self._wall0 += -ahead
        self._recent.append((now, sim_time))
        (wall_a, sim_a), (wall_b, sim_b) = self._recent[0], self._recent[-1]
        if wall_b > wall_a:
            self.meshcat.SetRealtimeRate((sim_b - sim_a) / (wall_b - wall_a))

    # ---------------------------------------------------------------- drawing

    def _show(self, root_context) -> None:
        from pydrake.math import RigidTransform
        t = root_context.get_time()
        X_WC = self._X_WC.Eval(root_context)
        self.meshcat.SetTransform(CAMERA, X_WC)
        self.meshcat.SetSimulationTime(t)
        self._path.append(X_WC.translation().copy())
        if t - self._last_path_t >= PATH_REFRESH_S and len(self._path) > 1:
            self.meshcat.SetLine(f"{SCENE}/camera_path", np.ascontiguousarray(np.array(self._path).T), 3.0,
                                 _rgba("tab:blue"))
            self._last_path_t = t
        pixels = np.asarray(self._pixels.Eval(root_context)).reshape(-1, 2)
        for i, (u, v) in enumerate(pixels):
            name = f"{IMAGE}/point/P{i + 1}"
            if np.all(np.isfinite((u, v))):
                self.meshcat.SetProperty(name, "visible", True)
                self.meshcat.SetTransform(name, RigidTransform(self._panel_point(u, v, 0.002)))
            else:
                self.meshcat.SetProperty(name, "visible", False)

    def _panel_point(self, u: float, v: float, lift: float = 0.0) -> np.ndarray:
        """A pixel (u, v) as a point of the panel frame (x right, y up, z toward the viewer)."""
        K = self.task.intrinsics
        return np.array([(u - K.width / 2) * self._px, (K.height / 2 - v) * self._px, lift])

    def _draw_image_panel(self, task) -> None:
        """The image plane as a panel beside the scene, facing the view, and the view framing both."""
        from pydrake.geometry import Box, Cylinder, Sphere
        from pydrake.math import RigidTransform, RotationMatrix

        from drakevs.plots import POINT_COLORS
        mc = self.meshcat
        R, p = task.X_RW[:3, :3], task.X_RW[:3, 3]
        scene = np.vstack([task.points_W, task.X_WC_initial[:3, 3], task.X_WC_desired[:3, 3]]) @ R.T + p
        on_robot = not np.allclose(task.X_RW, np.eye(4))
        if on_robot:
            scene = np.vstack([scene, [0.0, 0.0, 0.0], [0.0, 0.0, 1.3]])
        eye, target = view_pose(scene)
        forward = (target - eye) / np.linalg.norm(target - eye)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        K = task.intrinsics
        extent = (scene - target) @ right
        height = 1.1 * float(np.ptp((scene - target) @ up) or np.ptp(extent))
        self._px = height / K.height  # metres per pixel on the panel
        width = K.width * self._px
        centre = target + right * (extent.max() + 0.15 * width + width / 2)
        X_panel = RigidTransform(RotationMatrix(np.column_stack([right, up, -forward])), centre)
        mc.SetTransform(IMAGE, X_panel)
        mc.SetObject(f"{IMAGE}/background", Box(width, height, 1e-3 * width), _rgba("0.22"))  # a dark screen
        mc.SetTransform(f"{IMAGE}/background", RigidTransform([0.0, 0.0, -1e-3 * width]))
        m0, n0 = self.config.weights.margin_u, self.config.weights.margin_v
        self._rectangle(f"{IMAGE}/border", 0, 0, K.width, K.height, "white", 3.0)
        self._rectangle(f"{IMAGE}/safe_area", m0, n0, K.width - m0, K.height - n0, "#f4a259", 2.0)
        desired, _ = task.view(task.X_WC_desired)
        r = 9.0 * self._px
        for i, (u, v) in enumerate(desired):
            color = POINT_COLORS[i % len(POINT_COLORS)]
            goal = f"{IMAGE}/goal/P{i + 1}"
            mc.SetObject(goal, Cylinder(1.8 * r, 1e-4 * width), _rgba(color, 0.7))
            mc.SetTransform(goal, RigidTransform(self._panel_point(u, v)))  # a disc facing the viewer
            mc.SetObject(f"{IMAGE}/point/P{i + 1}", Sphere(r), _rgba(color))
        corners = np.array([X_panel.multiply(self._panel_point(u, v)) for u, v in
                            ((0, 0), (K.width, 0), (0, K.height), (K.width, K.height))])
        direction = eye - target
        eye, target, _ = fit_view(np.vstack([scene, corners]), direction, 0.9)
        mc.SetCameraPose(eye, target)

    def _rectangle(self, path: str, u0, v0, u1, v1, color, width: float) -> None:
        c = np.array([self._panel_point(u, v, 0.001) for u, v in ((u0, v0), (u1, v0), (u1, v1), (u0, v1), (u0, v0))])
        self.meshcat.SetLine(path, np.ascontiguousarray(c.T), width, _rgba(color))


def method_buttons() -> list[str]:
    """The method buttons' labels, in METHODS order."""
    return [METHOD_BUTTON.format(name) for name in METHODS]


def run_live(task, config, *, rate: float | None = 1.0, keep_open: bool = False, meshcat=None, out=print):
    """`drakevs run --meshcat`: start Meshcat, run with the live view, then close (or serve until Ctrl-C or the
    stop button with keep_open). Returns (result, view)."""
    from pydrake.geometry import StartMeshcat

    from drakevs.runner import run
    meshcat = meshcat or StartMeshcat()
    pace = f"at {rate:g}x real time" if rate else "as fast as it goes"
    out(f"meshcat: open {meshcat.web_url()} to watch the run ({pace})")
    view = LiveView(meshcat, task, config, rate=rate)
    result = run(task, config, observer=view)
    if keep_open:
        out("meshcat: the run has ended; serving until Ctrl-C or the page's stop button")
        clicks = meshcat.GetButtonClicks(STOP_BUTTON)
        try:
            while meshcat.GetButtonClicks(STOP_BUTTON) == clicks:
                time.sleep(0.1)
        except KeyboardInterrupt:
            pass
    return result, view
