"""Issue 5: the closed loop through rendered images (RgbdSensor → marker detection → PnP)."""
from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from drakevs.config import Faults, RunConfig
from drakevs.core.camera import points_in_camera, project
from drakevs.core.law import METHODS
from drakevs.loop import build_closed_loop
from drakevs.runner import collect_log, make_simulator, run
from drakevs.scenarios.placement import place_for_iiwa
from drakevs.scenarios.tasks import seed_task
from drakevs.systems.image_feature_extractor import ImageFeatureExtractor
from drakevs.vision.markers import default_colors

PERIOD = 1.0 / 30.0
RENDERED = RunConfig(method="ibvs", vision="rendered", pose="pnp", period=PERIOD)


def _rms(a, b):
    ok = np.all(np.isfinite(a) & np.isfinite(b), axis=-1)
    return float(np.sqrt(np.mean(np.sum((a[ok] - b[ok]) ** 2, axis=-1))))


def _initial_view(task, config):
    """(extracted pixels, analytic pixels, visible) at t = 0 through the built diagram."""
    loop = build_closed_loop(task, config)
    simulator = make_simulator(loop)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    sub = lambda name: loop.diagram.GetSubsystemByName(name)  # noqa: E731
    extractor, camera = sub("feature_extractor"), sub("camera_model")
    measured = extractor.GetOutputPort("pixels").Eval(extractor.GetMyContextFromRoot(context)).reshape(-1, 2)
    visible = extractor.GetOutputPort("visible").Eval(extractor.GetMyContextFromRoot(context))
    truth = camera.GetOutputPort("pixels").Eval(camera.GetMyContextFromRoot(context)).reshape(-1, 2)
    return measured, truth, visible


@pytest.mark.parametrize("name", ["seed1", "seed2"])
@pytest.mark.parametrize("which", ["initial", "desired"])
def test_extracted_pixels_match_projection_on_seed_views(name, which):
    task = seed_task(name)
    if which == "desired":
        task = replace(task, X_WC_initial=task.X_WC_desired)
    measured, truth, visible = _initial_view(task, RENDERED)
    assert np.all(visible > 0), visible
    assert _rms(measured, truth) < 0.3


def test_iiwa_camera_sees_what_the_model_projects():
    measured, truth, visible = _initial_view(place_for_iiwa(seed_task("seed2")), RENDERED.replace(robot="iiwa"))
    assert np.all(visible > 0), visible
    assert _rms(measured, truth) < 0.3


def test_blank_image_gives_no_stale_marker():
    n = 6
    task = seed_task("seed1")
    extractor = ImageFeatureExtractor(n, default_colors(n), task.intrinsics, task.intrinsics, PERIOD)
    context = extractor.CreateDefaultContext()
    extractor.GetInputPort("depths").FixValue(context, np.ones(n))
    extractor.GetInputPort("color_image").FixValue(context, ImageRgba8U(640, 480))
    simulator = Simulator(extractor, context)
    simulator.Initialize()
    # Pretend an earlier image had found every marker; the next periodic update on a blank image must erase them.
    context.get_mutable_discrete_state(0).set_value(np.full(2 * n, 100.0))
    context.get_mutable_discrete_state(1).set_value(np.ones(n))
    simulator.AdvanceTo(0.5 * PERIOD)
    assert np.all(np.isnan(extractor.GetOutputPort("pixels").Eval(context)))
    assert np.all(extractor.GetOutputPort("visible").Eval(context) == 0.0)


def test_rendered_pnp_ibvs_converges_on_seed2_free_camera():
    task = seed_task("seed2")
    # A higher gain than the default converges within 6 s of simulated time: 180 rendered frames.
    result = run(task, RENDERED.replace(gain=1.5, duration=6.0))
    assert result.status == "converged", (result.status, result.metrics["final_pixel_error_px"])
    log = result.log
    # Timing: the features the controller used at row k are the image of row k (no frame of delay).
    intr = task.intrinsics
    used_pixels = log.features * intr.focal + intr.center
    assert _rms(used_pixels[log.visible], log.pixels[log.visible]) < 0.3
    # Depths from the PnP pose, against the true depths of the logged poses.
    X_WC = np.zeros((log.n_steps, 4, 4))
    X_WC[:, :3, :3], X_WC[:, :3, 3], X_WC[:, 3, 3] = log.R_WC, log.p_WC, 1.0
    _, Z = project(points_in_camera(X_WC, task.points_W), intr)
    assert np.max(np.abs(log.depth_estimates / Z - 1.0)) < 0.01
    assert log.extra["pose_fallbacks"][-1] == 0


def test_hidden_markers_are_counted_as_pose_fallbacks():
    # Points 1-3 hidden over steps k = 3, 4, 5 (t in [0.09, 0.19)): 3 visible < 4, PnP cannot run.
    config = RENDERED.replace(duration=0.4, faults=Faults(occlusions=((0, 0.09, 0.19), (1, 0.09, 0.19),
                                                                       (2, 0.09, 0.19))))
    loop = build_closed_loop(seed_task("seed2"), config)
    simulator = Simulator(loop.diagram)  # no runner monitor: it would stop the run as features_lost
    simulator.Initialize()
    simulator.AdvanceTo(12 * PERIOD)
    log = collect_log(loop, simulator.get_context())
    fallbacks = log.extra["pose_fallbacks"]
    np.testing.assert_array_equal(fallbacks[:11], [0, 0, 0, 1, 2, 3, 3, 3, 3, 3, 3])
    # While hidden, the estimate is the last good one (held), and tracking resumes afterwards.
    # (row 2 is logged from a re-solve seeded with itself: equal to LM precision)
    np.testing.assert_allclose(log.X_CdesC_estimate[3], log.X_CdesC_estimate[2], atol=1e-6)
    np.testing.assert_array_equal(log.X_CdesC_estimate[5], log.X_CdesC_estimate[3])
    assert not np.array_equal(log.X_CdesC_estimate[6], log.X_CdesC_estimate[5])
    assert np.all(~log.visible[3:6, :3]) and np.all(log.visible[6])


def test_pixel_noise_and_calibration_error_reach_the_rendered_path():
    task = seed_task("seed2")
    clean, truth, _ = _initial_view(task, RENDERED)
    noisy, _, _ = _initial_view(task, RENDERED.replace(faults=Faults(pixel_noise_px=2.0, seed=3)))
    assert 1.0 < _rms(noisy, clean) < 6.0
    # Miscalibration: the controller's features use the wrong intrinsics, the measured pixels stay the same.
    loop = build_closed_loop(task, RENDERED.replace(estimation=RENDERED.estimation.__class__(focal_scale=1.2)))
    simulator = Simulator(loop.diagram)
    simulator.Initialize()
    extractor = loop.diagram.GetSubsystemByName("feature_extractor")
    ctx = extractor.GetMyContextFromRoot(simulator.get_context())
    pixels = extractor.GetOutputPort("pixels").Eval(ctx).reshape(-1, 2)
    features = extractor.GetOutputPort("features").Eval(ctx).reshape(-1, 2)
    np.testing.assert_allclose(features, (pixels - task.intrinsics.center) / (1.2 * task.intrinsics.focal))
    assert _rms(pixels, truth) < 0.3


@pytest.mark.slow
@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("name", ["seed1", "seed2"])
def test_every_method_converges_rendered_pnp_free_camera(method, name):
    result = run(seed_task(name), RENDERED.replace(method=method))
    assert result.status == "converged", (result.status, result.message, result.metrics["final_pixel_error_px"])


@pytest.mark.parametrize("points", [4, 6])
def test_markers_not_detected_in_the_desired_view_are_named_by_their_point_index_from_0(tmp_path, capsys, points):
    """A 32x24 image where no marker is found: the points are named 0 .. n-1, as point indices are in task files."""
    from drakevs.cli import EXIT_BAD_INPUT, main
    object_points = [[0.1 * k, 0.05 * (k % 2), 0.0] for k in range(points)]
    task = tmp_path / "small_img.yaml"
    task.write_text("initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\n"
                    "desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\n"
                    "intrinsics: {fx: 20.0, fy: 20.0, cx: 16.0, cy: 12.0, width: 32, height: 24}\n"
                    f"object_points: {object_points}\n"
                    "run: {weights: {margin_u: 2.0, margin_v: 2.0}}\n")
    assert main(["run", "--task", str(task), "--vision", "rendered", "--duration", "0.2"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"point(s) {', '.join(str(k) for k in range(points))} (counted from 0) not detected" in err, err
