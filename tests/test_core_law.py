"""The weighted law and its reductions (paper Eqs. 33–34, Malis 1999), and the weights of SPEC §4."""
import numpy as np
import pytest

from drakevs.core.camera import normalize
from drakevs.core.features import RowLayout, feature_stack
from drakevs.core.law import METHODS, WeightInputs, get_method, row_weights, weighted_law
from drakevs.core.se3 import inverse
from drakevs.core.weights import WeightParams, hybrid_weights, kc2011_weights, log_gaussian
from drakevs.scenarios import seed_task

GAIN = 0.5


def stack(task, X_WC):
    intr = task.intrinsics
    pixels, Z = task.view(X_WC)
    pix_d, Z_d = task.view(task.X_WC_desired)
    e, J = feature_stack(normalize(pixels, intr), Z, normalize(pix_d, intr), Z_d, inverse(task.X_WC_desired) @ X_WC)
    return e, J, pixels


def weights_with(n, lam_points, lam_pose):
    layout = RowLayout(n)
    w = np.zeros(layout.size)
    w[layout.points] = lam_points
    w[layout.pose] = lam_pose
    return w


@pytest.mark.parametrize("task_name", ["seed1", "seed2"])
def test_hybrid_with_lambda2_zero_is_ibvs_and_with_lambda1_zero_is_pbvs(task_name):
    task = seed_task(task_name)
    e, J, _ = stack(task, task.X_WC_initial)
    layout = RowLayout(task.n_points)
    V_ibvs = -GAIN * np.linalg.pinv(J[layout.points]) @ e[layout.points]
    V_pbvs = -GAIN * np.linalg.pinv(J[layout.pose]) @ e[layout.pose]
    np.testing.assert_allclose(weighted_law(e, J, weights_with(task.n_points, 1.0, 0.0), GAIN), V_ibvs, atol=1e-12)
    np.testing.assert_allclose(weighted_law(e, J, weights_with(task.n_points, 0.0, 1.0), GAIN), V_pbvs, atol=1e-12)
    # And the general case is the weighted least-squares solution (the pseudo-inverse of ΛJ).
    w = weights_with(task.n_points, 0.3, 0.7)
    np.testing.assert_allclose(weighted_law(e, J, w, GAIN), -GAIN * np.linalg.pinv(w[:, None] * J) @ (w * e),
                               atol=1e-12)


@pytest.mark.parametrize("task_name", ["seed1", "seed2"])
def test_25d_through_the_stack_is_malis_block_triangular_law(task_name):
    task = seed_task(task_name)
    e, J, pixels = stack(task, task.X_WC_initial)
    layout = RowLayout(task.n_points)
    inputs = WeightInputs(pixels, np.ones(task.n_points, bool), np.zeros(3), np.zeros(3))
    w, _, _ = row_weights(get_method("2.5d"), inputs, task.intrinsics, WeightParams())
    V = weighted_law(e, J, w, GAIN)
    rows = [0, 1, layout.log_depth.start]
    e_v, L_v, L_vw = e[rows], J[rows, :3], J[rows, 3:]
    tu = e[layout.rotation]
    omega = -GAIN * tu
    v = -np.linalg.solve(L_v, GAIN * e_v + L_vw @ omega)
    np.testing.assert_allclose(V, np.concatenate([v, omega]), atol=1e-12)


def test_zero_weight_rows_drop_out_even_when_nan():
    task = seed_task("seed2")
    e, J, _ = stack(task, task.X_WC_initial)
    w = weights_with(task.n_points, 1.0, 0.0)
    w[0:2] = 0.0  # point 1 lost
    e2, J2 = e.copy(), J.copy()
    e2[0:2] = np.nan
    J2[0:2] = np.nan
    np.testing.assert_allclose(weighted_law(e2, J2, w, GAIN), weighted_law(e, J, w, GAIN), atol=1e-14)


def test_rank_deficient_stack_falls_back_to_pseudo_inverse():
    task = seed_task("seed2")
    e, J, _ = stack(task, task.X_WC_initial)
    w = np.zeros(RowLayout(task.n_points).size)
    w[0:4] = 1.0  # two points: rank 4
    np.testing.assert_allclose(weighted_law(e, J, w, GAIN), -GAIN * np.linalg.pinv(J[:4]) @ e[:4], atol=1e-12)


def test_batched_law_equals_single_evaluations():
    task = seed_task("seed2")
    es, Js = zip(*[stack(task, X)[:2] for X in (task.X_WC_initial, task.X_WC_desired @ np.diag([1, 1, 1, 1.0]))])
    w = weights_with(task.n_points, 0.4, 0.6)
    batch = weighted_law(np.stack(es), np.stack(Js), np.stack([w, w]), GAIN)
    for k in range(2):
        np.testing.assert_allclose(batch[k], weighted_law(es[k], Js[k], w, GAIN), atol=1e-15)


@pytest.mark.parametrize("d2, r2", [(0.0, 0.0), (1e6, 0.0), (0.0, 1e6), (1e300, 1e300), (1e-300, 1e300)])
def test_hybrid_weights_sum_to_one_without_nan_at_extreme_distances(d2, r2):
    lam1, lam2 = hybrid_weights(log_gaussian(np.sqrt(d2), 30.0), log_gaussian(np.sqrt(r2), 0.05))
    assert np.isfinite(lam1) and np.isfinite(lam2)
    assert lam1 + lam2 == pytest.approx(1.0, abs=1e-15)
    assert 0.0 <= lam1 <= 1.0


def test_hybrid_weights_follow_visibility_and_path():
    params = WeightParams()
    task = seed_task("seed2")
    pixels, _ = task.view(task.X_WC_initial)
    visible = np.ones(task.n_points, bool)
    on_line = WeightInputs(pixels, visible, np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, 1.0]))
    _, lam1, lam2 = row_weights(get_method("hybrid"), on_line, task.intrinsics, params)
    assert lam2 > 0.98  # on the straight path, every point ≥ 90 px inside the safe area: mostly PBVS
    near_border = pixels.copy()
    near_border[0] = [task.intrinsics.width - params.margin_u, 240.0]
    _, lam1, lam2 = row_weights(get_method("hybrid"), WeightInputs(near_border, visible, on_line.camera_position,
                                                                   on_line.segment_start), task.intrinsics, params)
    assert lam1 == pytest.approx(0.5)  # ω2D = ω3D = 1


def test_kc2011_weight_is_zero_inside_and_finite_past_the_border():
    params = WeightParams()
    intr = seed_task("seed1").intrinsics
    px = np.array([[320.0, 240.0], [600.0, 240.0], [640.0, 240.0], [700.0, -10.0], [np.nan, np.nan]])
    h = kc2011_weights(px, intr, params)
    assert np.all(h[0] == 0) and h[1, 0] == pytest.approx((600 - 576) / (640 - 600))
    assert np.all(np.isfinite(h)) and h[2, 0] == params.kc_h_max and np.all(h[3] == params.kc_h_max)
    assert np.all(h[4] == 0)


def test_every_method_is_a_row_weight_selection():
    task = seed_task("seed2")
    pixels, _ = task.view(task.X_WC_initial)
    inputs = WeightInputs(pixels, np.ones(task.n_points, bool), np.array([0.1, 0, 1]), np.array([0, 0, 1.0]))
    layout = RowLayout(task.n_points)
    for name, method in METHODS.items():
        w, lam1, lam2 = row_weights(method, inputs, task.intrinsics, WeightParams())
        assert w.shape == (layout.size,) and np.all(np.isfinite(w)) and np.all(w >= 0), name
    with pytest.raises(ValueError, match="unknown method 'foo'"):
        get_method("foo")


@pytest.mark.parametrize("method", list(METHODS))
def test_every_law_is_scale_invariant_when_translation_rows_are_in_task_units(method):
    """A scene scaled by s gives V = [s·v; ω] (SPEC §1), so image trajectories do not depend on s."""
    s = 0.2
    full, scaled = seed_task("seed2"), seed_task("seed2").scaled(s)
    twists = []
    for task in (full, scaled):
        intr = task.intrinsics
        X_WC = task.X_WC_initial
        pixels, Z = task.view(X_WC)
        pix_d, Z_d = task.view(task.X_WC_desired)
        X_CdesC = inverse(task.X_WC_desired) @ X_WC
        e, J = feature_stack(normalize(pixels, intr), Z, normalize(pix_d, intr), Z_d, X_CdesC,
                             length_scale=task.scale)
        inputs = WeightInputs(pixels, np.ones(task.n_points, bool), X_CdesC[:3, 3], task.X_CdesC_initial[:3, 3])
        w, _, _ = row_weights(get_method(method), inputs, intr, WeightParams(), path_scale=task.scale)
        twists.append(weighted_law(e, J, w, GAIN))
    np.testing.assert_allclose(twists[1][:3], s * twists[0][:3], atol=1e-12)
    np.testing.assert_allclose(twists[1][3:], twists[0][3:], atol=1e-12)
