"""The live view: a run drawn in Meshcat while it simulates, tuned through the diagram's context."""
import numpy as np
import pytest

from drakevs.config import RunConfig
from drakevs.live import GAIN_SLIDER, IMAGE, SIGMA_D_SLIDER, STOP_BUTTON, LiveView, run_live
from drakevs.replay import CAMERA
from drakevs.runner import run
from drakevs.scenarios.tasks import seed_task
from headless_chromium import CHROMIUM, HeadlessChromium

SWITCH_T = 1.0  # s: the gain slider moves from 0.5 to 1.0 here


@pytest.fixture(scope="module")
def meshcat():
    from pydrake.geometry import StartMeshcat
    return StartMeshcat()


def _index(log, t):
    return int(np.argmin(np.abs(log.t - t)))


def _gain_jump(result):
    """|V| just after the switch over |V| just before, divided by the natural decay of the step before."""
    V = np.linalg.norm(result.log.V_C, axis=1)
    k = _index(result.log, SWITCH_T)
    return (V[k] / V[k - 1]) / (V[k - 1] / V[k - 2])


def test_a_slider_moved_through_meshcat_changes_the_gain_the_loop_uses(meshcat):
    task, config = seed_task("seed2"), RunConfig(duration=1.5)
    view = LiveView(meshcat, task, config, rate=None)
    step = view.step

    def step_and_move(context):
        if abs(context.get_time() - SWITCH_T) < 1e-6:
            meshcat.SetSliderValue(GAIN_SLIDER, 1.0)
        return step(context)

    view.step = step_and_move
    result = run(task, config, observer=view)
    times = np.array([a[0] for a in view.applied])
    gains = np.array([a[1] for a in view.applied])
    assert np.all(gains[times < SWITCH_T - 1e-9] == 0.5) and np.all(gains[times > SWITCH_T - 1e-9] == 1.0)
    # The law is linear in μ: doubling μ doubles the next twist, up to one step of the loop's own decay.
    assert _gain_jump(result) == pytest.approx(2.0, rel=1e-3)
    assert meshcat.HasPath(CAMERA) and meshcat.HasPath(f"{IMAGE}/point/P1") and meshcat.HasPath(f"{IMAGE}/goal/P1")


def test_bad_rate_is_refused(meshcat):
    with pytest.raises(ValueError, match="rate"):
        LiveView(meshcat, seed_task("seed2"), RunConfig(), rate=-1.0)


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium/Chrome on this machine to open the live view")
def test_live_view_in_headless_chromium(meshcat, tmp_path):
    """A paced run watched by a browser: the page gets the scene, a slider moved through Meshcat's API shows in
    the page and changes the gain the loop uses, a slider moved in the page changes σ_d in the loop, and the
    page's stop button ends the run."""
    task, config = seed_task("seed2"), RunConfig(duration=4.0)
    view = LiveView(meshcat, task, config, rate=1.0)
    seen = {}
    with HeadlessChromium(size=(1200, 700)) as browser:
        started, step = view.started, view.step

        def start_and_open(loop, context):
            started(loop, context)
            browser.open(meshcat.web_url())
            browser.wait_for(f"typeof viewer !== 'undefined' && '{SIGMA_D_SLIDER}' in viewer.gui_controllers")
            browser.evaluate("viewer.gui.open(); null")

        def step_and_drive(context):
            t = context.get_time()
            if abs(t - SWITCH_T) < 1e-6:
                meshcat.SetSliderValue(GAIN_SLIDER, 1.0)
                browser.evaluate(f"viewer.gui_controllers['{SIGMA_D_SLIDER}'].setValue(60); null")
            if abs(t - 1.5) < 1e-6:
                seen["gain_in_page"] = browser.evaluate(f"viewer.gui_controllers['{GAIN_SLIDER}'].getValue()")
                seen["shot"] = browser.screenshot(tmp_path / "live.png")
            if abs(t - 2.0) < 1e-6:
                browser.evaluate(f"var c = viewer.gui_controllers['{STOP_BUTTON}']; c.object[c.property](); null")
            return step(context)

        view.started, view.step = start_and_open, step_and_drive
        result = run(task, config, observer=view)
    assert view.max_connections >= 1, (result.message, view.stopped_at)
    assert seen.get("gain_in_page") == 1.0, (result.message, view.stopped_at, view.applied[-1], seen)
    assert _gain_jump(result) == pytest.approx(2.0, rel=1e-3)
    sigma_d = np.array([a[2] for a in view.applied])
    assert sigma_d[0] == config.weights.sigma_d and sigma_d[-1] == 60.0
    assert 2.0 <= view.stopped_at <= 2.3 and "stopped" in result.message  # the click reaches the loop
    from PIL import Image
    pixels = np.asarray(Image.open(seen["shot"]).convert("RGB"), dtype=float)
    saturation = pixels.max(axis=-1) - pixels.min(axis=-1)
    assert np.count_nonzero(saturation > 60) > 500  # the coloured scene, points and controls were drawn


def test_run_live_closes_when_the_run_ends(meshcat):
    lines = []
    result, view = run_live(seed_task("seed2"), RunConfig(duration=0.2), rate=None, meshcat=meshcat,
                            out=lines.append)
    assert result.sim_time_s == pytest.approx(0.2) and "meshcat: open" in lines[0] and len(lines) == 1
