"""The one weighted law and its reductions (paper Eqs. 33–34, Malis 1999), and the weights of SPEC §4, through
the compiled step (core.step)."""
import numpy as np
import pytest

from drakevs.core.camera import normalize
from drakevs.core.features import RowLayout
from drakevs.core.law import METHODS, get_method, method_rows
from drakevs.core.se3 import inverse
from drakevs.core.step import ControlStep, stack
from drakevs.core.weights import WeightParams, kc2011_h, lambda1_softmax
from drakevs.scenarios import seed_task

GAIN = 0.5


def setup(task, X_WC, method="hybrid"):
    """The step of `method` for `task`, its inputs at X_WC, and the full stack there."""
    intr = task.intrinsics
    pixels, Z = task.view(X_WC)
    pix_d, Z_d = task.view(task.X_WC_desired)
    X_CdesC = inverse(task.X_WC_desired) @ X_WC
    xy, xy_d = normalize(pixels, intr), normalize(pix_d, intr)
    step = ControlStep(method, xy_d[None], Z_d[None], intrinsics=intr, gain=GAIN,
                       segment_start=task.X_CdesC_initial[None, :3, 3], length_scale=task.scale)
    e, J = stack(xy, Z, xy_d, Z_d, X_CdesC, length_scale=task.scale)
    law = lambda w: step.law(xy[None], Z[None], X_CdesC[None], np.asarray(w, dtype=float)[None])[0][0]
    return step, law, e, J, pixels, X_CdesC


def weights_with(n, lam_points, lam_pose):
    layout = RowLayout(n)
    w = np.zeros(layout.size)
    w[layout.points] = lam_points
    w[layout.pose] = lam_pose
    return w


@pytest.mark.parametrize("task_name", ["seed1", "seed2"])
def test_hybrid_with_lambda2_zero_is_ibvs_and_with_lambda1_zero_is_pbvs(task_name):
    task = seed_task(task_name)
    _, law, e, J, _, _ = setup(task, task.X_WC_initial)
    layout = RowLayout(task.n_points)
    V_ibvs = -GAIN * np.linalg.pinv(J[layout.points]) @ e[layout.points]
    V_pbvs = -GAIN * np.linalg.pinv(J[layout.pose]) @ e[layout.pose]
    np.testing.assert_allclose(law(weights_with(task.n_points, 1.0, 0.0)), V_ibvs, atol=1e-12)
    np.testing.assert_allclose(law(weights_with(task.n_points, 0.0, 1.0)), V_pbvs, atol=1e-12)
    # And the general case is the weighted least-squares solution (the pseudo-inverse of ΛJ).
    w = weights_with(task.n_points, 0.3, 0.7)
    np.testing.assert_allclose(law(w), -GAIN * np.linalg.pinv(w[:, None] * J) @ (w * e), atol=1e-12)


@pytest.mark.parametrize("task_name", ["seed1", "seed2"])
def test_25d_through_the_stack_is_malis_block_triangular_law(task_name):
    task = seed_task(task_name)
    step, law, e, J, pixels, X_CdesC = setup(task, task.X_WC_initial, "2.5d")
    layout = RowLayout(task.n_points)
    w, _ = step.weights(pixels[None], np.ones((1, task.n_points)), X_CdesC[None, :3, 3])
    V = law(w[0])
    rows = [0, 1, layout.log_depth.start]
    e_v, L_v, L_vw = e[rows], J[rows, :3], J[rows, 3:]
    omega = -GAIN * e[layout.rotation]
    v = -np.linalg.solve(L_v, GAIN * e_v + L_vw @ omega)
    np.testing.assert_allclose(V, np.concatenate([v, omega]), atol=1e-12)


def test_zero_weight_rows_drop_out_even_when_nan():
    task = seed_task("seed2")
    intr = task.intrinsics
    step, law, _, _, pixels, X_CdesC = setup(task, task.X_WC_initial, "ibvs")
    w = weights_with(task.n_points, 1.0, 0.0)
    w[0:2] = 0.0  # point 1 lost
    xy = normalize(pixels, intr)
    xy[0] = np.nan
    Z = task.view(task.X_WC_initial)[1]
    Z_nan = Z.copy()
    Z_nan[0] = np.nan
    V_nan = step.law(xy[None], Z_nan[None], X_CdesC[None], w[None])[0][0]
    np.testing.assert_array_equal(V_nan, law(w))


def test_method_rows_are_the_rows_with_weight():
    task = seed_task("seed2")
    pixels, _ = task.view(task.X_WC_initial)
    layout = RowLayout(task.n_points)
    for name, method in METHODS.items():
        step, _, _, _, _, X_CdesC = setup(task, task.X_WC_initial, name)
        w, lambdas = step.weights(pixels[None], np.ones((1, task.n_points)), X_CdesC[None, :3, 3])
        assert w.shape == (1, layout.size) and np.all(np.isfinite(w)) and np.all(w >= 0), name
        outside = np.ones(layout.size, bool)
        outside[method_rows(method, task.n_points)] = False
        assert np.all(w[0, outside] == 0), name
    with pytest.raises(ValueError, match="unknown method 'foo'"):
        get_method("foo")


@pytest.mark.parametrize("log_w2d, log_w3d", [(0.0, 0.0), (-1e6, 0.0), (0.0, -1e6), (-1e300, -1e300),
                                              (-1e-300, -1e300)])
def test_hybrid_weights_sum_to_one_without_nan_at_extreme_distances(log_w2d, log_w3d):
    lam1 = lambda1_softmax(log_w2d, log_w3d)
    assert np.isfinite(lam1) and 0.0 <= lam1 <= 1.0


def test_hybrid_weights_follow_visibility_and_path():
    params = WeightParams()
    task = seed_task("seed2")
    pixels, _ = task.view(task.X_WC_initial)
    pix_d, Z_d = task.view(task.X_WC_desired)
    step = ControlStep("hybrid", normalize(pix_d, task.intrinsics)[None], Z_d[None], intrinsics=task.intrinsics,
                       segment_start=np.array([[0.0, 0.0, 1.0]]))
    on_line = np.array([[0.0, 0.0, 0.5]])
    _, lambdas = step.weights(pixels[None], np.ones((1, 6)), on_line)
    assert lambdas[0, 1] > 0.98  # on the straight path, every point ≥ 90 px inside the safe area: mostly PBVS
    near_border = pixels.copy()
    near_border[0] = [task.intrinsics.width - params.margin_u, 240.0]
    _, lambdas = step.weights(near_border[None], np.ones((1, 6)), on_line)
    assert lambdas[0, 0] == pytest.approx(0.5)  # ω2D = ω3D = 1


def test_kc2011_weight_is_zero_inside_and_finite_past_the_border():
    params = WeightParams()
    h = lambda s: kc2011_h(s, 0.0, 640.0, params.rho, params.kc_h_max)
    assert h(320.0) == 0 and h(600.0) == pytest.approx((600 - 576) / (640 - 600))
    assert h(640.0) == params.kc_h_max and h(700.0) == params.kc_h_max and h(-10.0) == params.kc_h_max
    assert h(float("nan")) == 0


@pytest.mark.parametrize("method", list(METHODS))
def test_every_law_is_scale_invariant_when_translation_rows_are_in_task_units(method):
    """A scene scaled by s gives V = [s·v; ω] (SPEC §1), so image trajectories do not depend on s."""
    s = 0.2
    twists = []
    for task in (seed_task("seed2"), seed_task("seed2").scaled(s)):
        step, law, _, _, pixels, X_CdesC = setup(task, task.X_WC_initial, method)
        w, _ = step.weights(pixels[None], np.ones((1, task.n_points)), X_CdesC[None, :3, 3])
        twists.append(law(w[0]))
    np.testing.assert_allclose(twists[1][:3], s * twists[0][:3], atol=1e-12)
    np.testing.assert_allclose(twists[1][3:], twists[0][3:], atol=1e-12)
