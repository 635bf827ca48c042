"""The per-step specialisation (core.step) gives the batched reference functions' numbers for every method."""
import numpy as np
import pytest

from drakevs.core.camera import normalize
from drakevs.core.features import INTERACTION_CHOICES, feature_stack
from drakevs.core.law import METHODS, WeightInputs, row_weights, weighted_law
from drakevs.core.se3 import exp_twist, inverse
from drakevs.core.step import StepLaw, StepWeights
from drakevs.core.weights import WeightParams
from drakevs.scenarios import seed_task

Q_LO, Q_HI = -np.ones(7) * 2.9, np.ones(7) * 2.9


def states(task, count=12, seed=0):
    """Camera poses around the task's start, some with points near or past the border, one with a point lost."""
    rng = np.random.default_rng(seed)
    for k in range(count):
        X = task.X_WC_initial @ exp_twist(rng.normal(scale=[0.3, 0.3, 0.2, 0.15, 0.15, 0.4]))
        pixels, Z = task.view(X)
        visibility = np.clip(rng.uniform(0.5, 3.0, task.n_points), 0.0, 1.0)
        if k % 4 == 3:
            visibility[k % task.n_points] = 0.0
            pixels[k % task.n_points] = np.nan  # lost: NaN like an undetected marker
        yield X, pixels, Z, visibility, rng.uniform(-2.5, 2.5, 7)


@pytest.mark.parametrize("method_name", list(METHODS))
@pytest.mark.parametrize("scale", [1.0, 0.2])
def test_step_weights_equal_row_weights(method_name, scale):
    task = seed_task("seed2").scaled(scale)
    method, params = METHODS[method_name], WeightParams()
    start = task.X_CdesC_initial[:3, 3]
    for robot in (False, True):
        step = StepWeights(method, task.n_points, task.intrinsics, params, start, path_scale=scale,
                           joint_limits=(Q_LO, Q_HI) if robot else None)
        for X, pixels, _, visibility, q in states(task):
            p = (inverse(task.X_WC_desired) @ X)[:3, 3]
            inputs = WeightInputs(pixels, visibility > 0, p, start, joint_positions=q if robot else None,
                                  joint_lower=Q_LO, joint_upper=Q_HI, visibility=visibility)
            w_ref, l1_ref, l2_ref = row_weights(method, inputs, task.intrinsics, params, path_scale=scale)
            w, l1, l2 = step(pixels, visibility, p, q if robot else None)
            np.testing.assert_allclose(w, w_ref, rtol=1e-13, atol=1e-300)
            assert l1 == pytest.approx(float(l1_ref), rel=1e-13, abs=1e-300)
            assert l2 == pytest.approx(float(l2_ref), rel=1e-13, abs=1e-300)


@pytest.mark.parametrize("method_name", list(METHODS))
@pytest.mark.parametrize("interaction", INTERACTION_CHOICES)
def test_step_law_equals_feature_stack_and_weighted_law(method_name, interaction):
    scale = 0.2 if method_name in ("hybrid", "kc2011") else 1.0
    task = seed_task("seed2").scaled(scale)
    method, params, intr = METHODS[method_name], WeightParams(), task.intrinsics
    pix_d, Z_d = task.view(task.X_WC_desired)
    xy_d = normalize(pix_d, intr)
    start = task.X_CdesC_initial[:3, 3]
    law = StepLaw(method, xy_d, Z_d, 0.5, interaction, length_scale=scale)
    weights = StepWeights(method, task.n_points, intr, params, start, path_scale=scale)
    for X, pixels, Z, visibility, _ in states(task, seed=1):
        X_CdesC = inverse(task.X_WC_desired) @ X
        xy = normalize(pixels, intr)
        w, _, _ = weights(pixels, visibility, X_CdesC[:3, 3])
        e, J = feature_stack(xy, Z, xy_d, Z_d, X_CdesC, interaction, length_scale=scale)
        V_ref = weighted_law(e, J, w, 0.5)
        V, error_norm = law(xy, Z, X_CdesC, w)
        np.testing.assert_allclose(V, V_ref, rtol=1e-10, atol=1e-12)
        used = w != 0
        assert error_norm == pytest.approx(float(np.linalg.norm(e[used])), rel=1e-12)


def test_step_law_gives_nan_when_a_used_row_is_not_finite():
    task = seed_task("seed2")
    pix_d, Z_d = task.view(task.X_WC_desired)
    law = StepLaw(METHODS["ibvs"], normalize(pix_d, task.intrinsics), Z_d, 0.5)
    pixels, Z = task.view(task.X_WC_initial)
    xy = normalize(pixels, task.intrinsics)
    xy[0, 0] = np.nan
    w = np.zeros(3 * task.n_points + 6)
    w[: 2 * task.n_points] = 1.0
    V, _ = law(xy, Z, inverse(task.X_WC_desired) @ task.X_WC_initial, w)
    assert np.all(np.isnan(V))


@pytest.mark.parametrize("method_name", ["pbvs", "2.5d", "hybrid"])
@pytest.mark.parametrize("angle", [3.0, 3.13, np.pi])
def test_step_law_near_a_half_turn(method_name, angle):
    """θu's branch near π (axis from the symmetric part of R) is the one se3.theta_u takes."""
    task = seed_task("seed2")
    method, intr = METHODS[method_name], task.intrinsics
    pix_d, Z_d = task.view(task.X_WC_desired)
    xy_d = normalize(pix_d, intr)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    X_CdesC = exp_twist(np.concatenate([[0.05, -0.02, 0.1], angle * axis]))
    # The law does not need the points to agree with the pose: features near the goal keep ΛJ well conditioned.
    xy, Z = xy_d + 0.01 * np.cos(np.arange(xy_d.size)).reshape(xy_d.shape), Z_d * 1.1
    w = np.ones(3 * task.n_points + 6)
    e, J = feature_stack(xy, Z, xy_d, Z_d, X_CdesC)
    used = np.zeros_like(w, dtype=bool)
    used[StepLaw(method, xy_d, Z_d, 0.5).rows] = True
    law = StepLaw(method, xy_d, Z_d, 0.5)
    V, error_norm = law(xy, Z, X_CdesC, np.where(used, w, 0.0))
    np.testing.assert_allclose(V, weighted_law(e, J, np.where(used, w, 0.0), 0.5), rtol=1e-10, atol=1e-12)
    assert error_norm == pytest.approx(float(np.linalg.norm(e[used])), rel=1e-12)


@pytest.mark.parametrize("interaction", INTERACTION_CHOICES)
def test_step_law_takes_the_pseudo_inverse_when_rank_is_short(interaction):
    """Two points seen (4 rows, rank 4 < 6): the normal equations are singular, the law is (ΛJ)⁺ Λe."""
    task = seed_task("seed1")
    method, intr = METHODS["ibvs"], task.intrinsics
    pix_d, Z_d = task.view(task.X_WC_desired)
    xy_d = normalize(pix_d, intr)
    pixels, Z = task.view(task.X_WC_initial)
    xy = normalize(pixels, intr)
    X_CdesC = inverse(task.X_WC_desired) @ task.X_WC_initial
    w = np.zeros(3 * task.n_points + 6)
    w[:4] = [1.0, 1.0, 0.5, 0.5]
    xy[3:] = np.nan  # the unseen points may be NaN
    e, J = feature_stack(xy, Z, xy_d, Z_d, X_CdesC, interaction)
    V, error_norm = StepLaw(method, xy_d, Z_d, 0.5, interaction)(xy, Z, X_CdesC, w)
    rows = w != 0
    V_ref = -0.5 * np.linalg.pinv(J[rows] * w[rows, None]) @ (e[rows] * w[rows])
    np.testing.assert_allclose(V, V_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(V, weighted_law(e, J, w, 0.5), rtol=1e-10, atol=1e-12)
    assert error_norm == pytest.approx(float(np.linalg.norm(e[rows])), rel=1e-12)


def test_kernels_give_the_same_numbers_as_plain_python(monkeypatch):
    """numba compiles the same source that runs without it (core.jit): both give the same numbers."""
    import drakevs.core.step as step
    task = seed_task("seed2").scaled(0.2)
    intr, params = task.intrinsics, WeightParams()
    pix_d, Z_d = task.view(task.X_WC_desired)
    xy_d = normalize(pix_d, intr)
    start = task.X_CdesC_initial[:3, 3]
    results = {}
    for compiled in (True, False):
        if not compiled:
            for name in ("_weights_kernel", "_law_kernel"):
                kernel = getattr(step, name)
                monkeypatch.setattr(step, name, getattr(kernel, "py_func", kernel))
        out = []
        for method_name in METHODS:
            method = METHODS[method_name]
            weights = step.StepWeights(method, task.n_points, intr, params, start, path_scale=0.2,
                                       joint_limits=(Q_LO, Q_HI))
            law = step.StepLaw(method, xy_d, Z_d, 0.5, "mean", length_scale=0.2)
            for X, pixels, Z, visibility, q in states(task, count=4, seed=2):
                X_CdesC = inverse(task.X_WC_desired) @ X
                w, lam1, lam2 = weights(pixels, visibility, X_CdesC[:3, 3], q)
                out.append((w, lam1, lam2, *law(normalize(pixels, intr), Z, X_CdesC, w)))
        results[compiled] = out
    for a, b in zip(results[True], results[False]):
        for x, y in zip(a, b):
            np.testing.assert_allclose(x, y, rtol=1e-14, atol=1e-300)
