"""The 3D replay page: built from a Result alone, self-contained, and it draws something in a browser."""
import shutil
import subprocess

import numpy as np
import pytest

from drakevs.cli import main
from drakevs.config import RunConfig
from drakevs.replay import (CAMERA, MESHCAT_FOV_DEG, OVERLAY_ID, ROBOT_PREFIX, SCENE, SIDEBAR_PX, add_overlay,
                            record_replay, view_pose)
from drakevs.runner import run
from drakevs.scenarios.tasks import seed_task

CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)),
                None)


@pytest.fixture(scope="module")
def meshcat():
    from pydrake.geometry import Meshcat
    return Meshcat()


@pytest.fixture(scope="module")
def short_run():
    task = seed_task("seed2")
    return task, run(task, RunConfig(duration=2.0))


class TimedTransforms:
    """A Meshcat that also keeps the recorded (timed) transforms, which Meshcat's Python API cannot read back."""

    def __init__(self, meshcat):
        self._meshcat, self.timed = meshcat, []

    def __getattr__(self, name):
        return getattr(self._meshcat, name)

    def SetTransform(self, path, X, time_in_recording=None):
        if time_in_recording is None:
            return self._meshcat.SetTransform(path, X)
        self.timed.append((path, time_in_recording, X.GetAsMatrix4()))
        return self._meshcat.SetTransform(path, X, time_in_recording)


def test_replay_draws_the_scene_and_animates_the_camera_along_the_log(meshcat, short_run):
    task, result = short_run
    meshcat.Delete()
    spy = TimedTransforms(meshcat)
    record_replay(spy, task, result)
    for path in (f"{CAMERA}/frustum", f"{SCENE}/camera_path", f"{SCENE}/straight_segment",
                 f"{SCENE}/desired_camera/body", *(f"{SCENE}/object/P{i + 1}" for i in range(task.n_points))):
        assert meshcat.HasPath(path), path
    frames = [(t, X) for path, t, X in spy.timed if path == CAMERA]
    log = result.log
    assert [t for t, _ in frames] == list(log.t)  # 50 Hz log: one key frame per control step
    assert np.allclose(frames[-1][1][:3, 3], log.p_WC[-1]) and np.allclose(frames[-1][1][:3, :3], log.R_WC[-1])
    assert np.allclose(frames[0][1], task.X_WC_initial, atol=1e-9)


def test_replay_draws_the_iiwa_when_the_log_has_joint_positions(meshcat, short_run):
    from dataclasses import replace

    from drakevs.robots.iiwa import Q_HOME
    task, result = short_run
    n = result.log.n_steps
    q = Q_HOME + np.outer(np.linspace(0.0, 1.0, n), np.full(7, 0.1))
    robot_result = replace(result, robot="iiwa", log=replace(result.log, joint_positions=q))
    meshcat.Delete()
    record_replay(meshcat, task, robot_result)
    assert meshcat.HasPath(ROBOT_PREFIX)


def test_replay_without_a_log_fails_clearly(meshcat, short_run):
    from dataclasses import replace
    task, result = short_run
    with pytest.raises(ValueError, match="no log"):
        record_replay(meshcat, task, replace(result, log=None))


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium/Chrome on this machine to open the replay page")
def test_replay_page_draws_something_in_headless_chromium(tmp_path):
    from PIL import Image
    html = tmp_path / "replay.html"
    assert main(["run", "--task", "seed2", "--duration", "3", "--html", str(html)]) == 0
    text = html.read_text()
    assert "<html" in text.lower() and "http://localhost" not in text.split("<script")[0]
    shot = tmp_path / "shot.png"
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync", "--no-first-run",
                    f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}", "--window-size=800,600",
                    "--virtual-time-budget=10000", html.as_uri()], capture_output=True, timeout=120, check=True)
    assert f'id="{OVERLAY_ID}-time"' in text and "straight segment to the goal" in text
    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    sidebar = pixels[:, :SIDEBAR_PX - 5]
    assert np.count_nonzero(sidebar.max(axis=-1) - sidebar.min(axis=-1) > 60) > 50  # the legend's colours
    # Right of the side bar (legend, time, controls) WebGL must have drawn the scene.
    body = pixels[:, SIDEBAR_PX + 5:]
    assert body.std() > 5.0
    # Coloured (saturated) pixels: the blue camera and path, the points; a grey-only page has none.
    saturation = body.max(axis=-1) - body.min(axis=-1)
    assert np.count_nonzero(saturation > 60) > 200


@pytest.mark.parametrize("task_name", ["seed1", "seed2"])
def test_the_view_frames_the_scene(task_name):
    """Every scene point projects inside the view (a square view of Meshcat's field of view), and the widest
    extent fills most of it."""
    task = seed_task(task_name)
    pts = np.vstack([task.points_W, task.X_WC_initial[:3, 3], task.X_WC_desired[:3, 3]])
    eye, target = view_pose(pts)
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = pts - eye
    depth = d @ forward
    assert np.all(depth > 0)
    tan = np.tan(np.deg2rad(MESHCAT_FOV_DEG) / 2)
    u, v = (d @ right) / depth / tan, (d @ up) / depth / tan  # -1..1 across a square view
    extent = max(np.abs(u).max(), np.abs(v).max())
    assert 0.8 < extent <= 0.9 + 1e-9


def test_the_page_has_a_legend_a_time_display_and_open_controls(short_run):
    task, result = short_run
    page = add_overlay("<html><body><script>var viewer;</script></body></html>", task, result)
    assert page.index(OVERLAY_ID) < page.index("</body>")
    for text in ("camera path", "desired camera", "straight segment to the goal",
                 *(f"P{i + 1}" for i in range(task.n_points)), f"/ {result.log.t[-1]:.2f} s",
                 "viewer.gui.open()", "viewer.animator"):
        assert text in page, text
