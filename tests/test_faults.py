"""Faults during a run (issue 8): occlusion, noise, latency, hand-eye error, NaN, lost features, border fade."""
from dataclasses import fields

import numpy as np
import pytest

from drakevs.config import Faults, RunConfig
from drakevs.core.camera import Intrinsics
from drakevs.core.faults import FADE_BAND_PX, border_fade, measured_view, pixel_noise, twist_adjoint
from drakevs.core.features import RowLayout
from drakevs.core.step import ControlStep
from drakevs.core.se3 import exp_twist, pose_from_row
from drakevs.core.weights import WeightParams
from drakevs.runner import run
from drakevs.scenarios.files import FaultsFile
from drakevs.scenarios.tasks import seed_task

OCCLUDED = 1  # P2, hidden over the middle of seed task 2
WINDOW = (4.0, 6.0)


def _poses(log):
    X = np.zeros((log.n_steps, 4, 4))
    X[:, :3, :3], X[:, :3, 3], X[:, 3, 3] = log.R_WC, log.p_WC, 1.0
    return X


def _applied(log):
    return np.column_stack([log.extra[f"{c}_applied"] for c in ("vx", "vy", "vz", "wx", "wy", "wz")])


def _pixel_error(task, log):
    return np.mean(np.linalg.norm(log.pixels - task.view(task.X_WC_desired)[0], axis=-1), axis=1)


@pytest.fixture(scope="module")
def occlusion_runs():
    task = seed_task("seed2")
    faults = Faults(occlusions=((OCCLUDED, *WINDOW),))
    return task, {m: (run(task, RunConfig(method=m)), run(task, RunConfig(method=m, faults=faults)))
                  for m in ("hybrid", "pbvs")}


@pytest.mark.parametrize("method", ["hybrid", "pbvs"])
def test_two_second_occlusion_mid_task_completes(occlusion_runs, method):
    task, runs = occlusion_runs
    nominal, occluded = runs[method]
    assert occluded.status == "converged", occluded.message
    log = occluded.log
    during = (log.t >= WINDOW[0]) & (log.t < WINDOW[1])
    assert not log.visible[during, OCCLUDED].any() and log.visible[~during, OCCLUDED].all()
    # The hidden point's rows are out of the law while it is hidden.
    assert np.all(log.row_weights[during][:, 2 * OCCLUDED:2 * OCCLUDED + 2] == 0)
    # Same run up to the occlusion; afterwards it still settles within a few seconds of the nominal run.
    before = log.t < WINDOW[0]
    assert np.array_equal(log.V_C[before], nominal.log.V_C[before])
    assert occluded.metrics["convergence_time_s"] < nominal.metrics["convergence_time_s"] + 5.0
    if method == "pbvs":  # PBVS (ground-truth pose) never reads the image: the occlusion changes nothing
        assert np.array_equal(log.V_C, nominal.log.V_C)
    else:  # the hybrid reweights (a lost point counts as at the border: ω2D = 1, so λ1 >= 1/2)
        assert not np.array_equal(log.V_C[during], nominal.log.V_C[during])
        assert np.all(log.lambdas[during, 0] >= 0.5 - 1e-12)
        assert np.all(nominal.log.lambdas[during, 0] < 0.5)


def test_pixel_noise_is_reproducible_with_its_seed_and_differs_with_another():
    task = seed_task("seed2")

    def noisy(seed):
        return run(task, RunConfig(method="ibvs", duration=1.0,
                                   faults=Faults(pixel_noise_px=1.0, seed=seed))).log

    a, b, c = noisy(7), noisy(7), noisy(8)
    assert np.array_equal(a.V_C, b.V_C) and np.array_equal(a.features, b.features)
    assert not np.allclose(a.V_C, c.V_C)
    nominal = run(task, RunConfig(method="ibvs", duration=1.0)).log
    # Noise of σ = 1 px on the measurement, the truth (log pixels) untouched at step 0.
    assert np.array_equal(a.pixels[0], nominal.pixels[0])
    measured = a.features[0] * 1000.0 + np.array([320.0, 240.0])
    residual = measured - a.pixels[0]
    assert 0.3 < np.std(residual) < 3.0
    assert np.allclose(residual, pixel_noise(7, 0, (6, 2), 1.0))


def test_noise_is_a_function_of_seed_and_step_only():
    assert np.array_equal(pixel_noise(3, 10, (6, 2), 0.5), pixel_noise(3, 10, (6, 2), 0.5))
    assert not np.array_equal(pixel_noise(3, 10, (6, 2), 0.5), pixel_noise(3, 11, (6, 2), 0.5))
    assert np.array_equal(pixel_noise(3, 10, (6, 2), 0.0), np.zeros((6, 2)))


@pytest.mark.parametrize("k", [1, 3])
def test_latency_delays_the_twist_by_exactly_k_periods(k):
    task = seed_task("seed2")
    log = run(task, RunConfig(method="hybrid", duration=1.0, faults=Faults(latency_steps=k))).log
    applied = _applied(log)
    assert np.array_equal(applied[:k], np.zeros((k, 6)))
    assert np.array_equal(applied[k:], log.V_C[:-k])
    assert not np.array_equal(applied[k + 1:], log.V_C[:-k - 1])  # not k - 1 or k + 1 periods
    # And the camera moved with what was applied, zero-order hold over each period.
    X = _poses(log)
    moved = X[:-1] @ exp_twist(applied[:-1], 0.02)
    assert np.allclose(moved, X[1:], atol=1e-12)


def test_hand_eye_error_executes_the_twist_in_the_offset_frame():
    row = (0.02, -0.01, 0.01, 0.03, -0.02, 0.01)
    task = seed_task("seed2")
    result = run(task, RunConfig(method="hybrid", faults=Faults(hand_eye=row)))
    log = result.log
    applied = _applied(log)
    assert np.allclose(applied, log.V_C @ twist_adjoint(pose_from_row(row)).T, atol=1e-15)
    X = _poses(log)
    assert np.allclose(X[:-1] @ exp_twist(applied[:-1], 0.02), X[1:], atol=1e-12)
    assert result.status == "converged"  # a small mount error: the image loop still closes


def test_twist_adjoint_moves_the_offset_frame_with_the_commanded_twist():
    X_CM = pose_from_row((0.1, -0.2, 0.3, 0.4, -0.5, 0.6))
    V, h = np.array([0.1, -0.3, 0.2, 0.5, 0.1, -0.4]), 0.3
    # The modelled frame M moves with exp(hV): X_WM' = X_WM exp(hV), C rigidly attached.
    lhs = X_CM @ exp_twist(V, h) @ np.linalg.inv(X_CM)
    assert np.allclose(lhs, exp_twist(twist_adjoint(X_CM) @ V, h), atol=1e-12)


def test_nan_measurement_stops_the_run_as_diverged_and_keeps_the_log(tmp_path):
    task = seed_task("seed2")
    result = run(task, RunConfig(method="hybrid", faults=Faults(nan_from_s=3.0)))
    assert result.status == "diverged" and "non-finite" in result.message
    log = result.log
    k = int(round(3.0 / 0.02))
    assert log.n_steps == k + 1 and np.isclose(log.t[-1], 3.0)
    assert np.all(np.isfinite(log.V_C[:k])) and not np.all(np.isfinite(log.V_C[k]))
    assert np.all(np.isfinite(log.pixels))  # the truth is still logged
    result.write(tmp_path)
    lines = (tmp_path / "log.csv").read_text().splitlines()
    assert len(lines) == k + 2  # header and every step up to the failure
    assert np.isfinite(result.metrics["final_pixel_error_px"])


def test_too_many_occluded_points_end_ibvs_as_features_lost():
    task = seed_task("seed2")
    faults = Faults(occlusions=((0, 2.0, 4.0), (1, 2.0, 4.0), (2, 3.0, 4.0)))
    result = run(task, RunConfig(method="ibvs", faults=faults))
    assert result.status == "features_lost"
    # Stopped at t = 3 s, where the third point went; the log keeps every complete step before it.
    assert "3 points visible at t = 3.00 s" in result.message
    assert np.isclose(result.log.t[-1], 2.98) and result.log.visible[-1].sum() == 4
    # Two hidden points leave four: IBVS goes on.
    two = run(task, RunConfig(method="ibvs", duration=5.0, faults=Faults(occlusions=((0, 2.0, 4.0), (1, 2.0, 4.0)))))
    assert two.status != "features_lost" and two.log.n_steps == 251


def test_border_fade_is_continuous_and_one_inside_the_band():
    intr = Intrinsics()
    u = np.linspace(-1.0, 4.0, 501)
    pixels = np.stack([u, np.full_like(u, 240.0)], axis=-1)[:, None, :]
    f = border_fade(pixels, intr)[:, 0]
    assert np.all(f[u >= FADE_BAND_PX] == 1.0) and np.all(f[u <= 0.0] == 0.0)
    assert np.max(np.abs(np.diff(f))) < 0.02  # no step
    assert np.all(np.diff(f) >= 0)
    assert border_fade(np.array([[np.nan, np.nan]]), intr)[0] == 0.0


def test_ibvs_weight_of_a_leaving_point_falls_continuously():
    intr, params = Intrinsics(), WeightParams()
    n = 4
    base = np.array([[320.0, 240.0], [100.0, 100.0], [500.0, 300.0], [200.0, 400.0]])
    weights = []
    for u in np.linspace(3.0, -1.0, 81):
        pixels = base.copy()
        pixels[0, 0] = u
        visible = np.ones(n)
        _, vis = measured_view(pixels, visible, intr, 0.0, 0, 0, 0.0)
        step = ControlStep("ibvs", np.zeros((1, n, 2)), np.ones((1, n)), intrinsics=intr, params=params)
        w, _ = step.weights(pixels[None], vis[None], np.zeros((1, 3)))
        weights.append(w[0, 0])
    weights = np.array(weights)
    assert weights[0] == 1.0 and weights[-1] == 0.0
    assert np.max(np.abs(np.diff(weights))) < 0.05


def test_fault_free_seed_runs_never_reach_the_fade_band():
    # Nominal results stay as they were: the closest point (seed1) ends 3.4 px from the border.
    result = run(seed_task("seed1"), RunConfig(method="ibvs"))
    layout = RowLayout(6)
    assert np.all(result.log.row_weights[:, layout.points] == 1.0)
    assert 3.0 < result.metrics["min_border_distance_px"] < 4.0 and result.status == "converged"


@pytest.mark.parametrize("bad", [
    dict(pixel_noise_px=-1.0), dict(pixel_noise_px=float("nan")), dict(latency_steps=-1), dict(latency_steps=1.5),
    dict(occlusions=((0, 3.0, 2.0),)), dict(occlusions=((-1, 0.0, 1.0),)), dict(occlusions=((0, 1.0),)),
    dict(hand_eye=(0.0,) * 5), dict(hand_eye=(float("inf"),) + (0.0,) * 5), dict(seed=1.5),
])
def test_bad_fault_parameters_are_rejected(bad):
    with pytest.raises(ValueError, match="faults"):
        Faults(**bad)


def test_occluding_a_point_the_task_lacks_is_rejected():
    with pytest.raises(ValueError, match=r"point 6 \(0-based\) does not exist"):
        run(seed_task("seed1"), RunConfig(faults=Faults(occlusions=((6, 0.0, 1.0),))))


def test_task_file_faults_section_maps_onto_faults_one_to_one():
    assert {f.name for f in fields(FaultsFile)} == {f.name for f in fields(Faults)}
