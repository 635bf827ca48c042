"""The compiled control step (core.step) equals the textbook oracle (tests/reference.py) at random states: every
method and interaction, scales 0.2, 1 and 3, near θ = π, rank-deficient stacks, lost points; B > 1 equals B = 1."""
import numpy as np
import pytest

import reference
from drakevs.core.camera import normalize
from drakevs.core.features import INTERACTION_CHOICES
from drakevs.core.law import METHODS
from drakevs.core.se3 import exp_twist, inverse
from drakevs.core.step import CONSTRAINED, NOT_FINITE, PSEUDO_INVERSE, RELAXED, SOLVED, ControlStep, stack
from drakevs.core.weights import WeightParams
from drakevs.scenarios import seed_task

Q_LIMITS = (-np.ones(7) * 2.9, np.ones(7) * 2.9)
PARAMS = WeightParams()


def states(task, count=10, seed=0):
    """Camera poses around the task's start, some with points near or past the border, some with a point lost."""
    rng = np.random.default_rng(seed)
    for k in range(count):
        X = task.X_WC_initial @ exp_twist(rng.normal(scale=[0.3, 0.3, 0.2, 0.15, 0.15, 0.4])
                                          * np.r_[[task.scale] * 3, [1.0] * 3])
        pixels, Z = task.view(X)
        visibility = np.clip(rng.uniform(0.5, 3.0, task.n_points), 0.0, 1.0)
        if k % 4 == 3:
            visibility[k % task.n_points] = 0.0
            pixels[k % task.n_points] = np.nan  # lost: NaN like an undetected marker
        yield X, pixels, Z * rng.uniform(0.7, 1.4), visibility, rng.uniform(-2.5, 2.5, 7)


def make_step(task, method, interaction="current", robot=False):
    pix_d, Z_d = task.view(task.X_WC_desired)
    return ControlStep(method, normalize(pix_d, task.intrinsics)[None], Z_d[None], intrinsics=task.intrinsics,
                       params=PARAMS, gain=0.5, interaction=interaction,
                       segment_start=task.X_CdesC_initial[None, :3, 3], length_scale=task.scale,
                       joint_limits=Q_LIMITS if robot else None)


def oracle(task, method, interaction, X, pixels, Z, visibility, q=None):
    pix_d, Z_d = task.view(task.X_WC_desired)
    X_CdesC = inverse(task.X_WC_desired) @ X
    e, J = reference.stack(normalize(pixels, task.intrinsics), Z, normalize(pix_d, task.intrinsics), Z_d, X_CdesC,
                           task.scale, interaction)
    w = reference.weights(method, pixels, visibility, X_CdesC[:3, 3], task.X_CdesC_initial[:3, 3], task.scale,
                          PARAMS, task.intrinsics.width, task.intrinsics.height, q, Q_LIMITS if q is not None else None)
    return w, e, J, reference.law(e, J, w, 0.5)


def run_step(step, task, X, pixels, Z, visibility, q=None):
    X_CdesC = inverse(task.X_WC_desired) @ X
    w, lambdas = step.weights(pixels[None], visibility[None], X_CdesC[None, :3, 3], None if q is None else q[None])
    extra = {}
    if step.constrained:  # the constrained laws read the visibility and, on a robot, q and q̇ = P V
        extra["visibility"] = visibility[None]
        if q is not None:
            extra["joint_positions"] = q[None]
            extra["joint_velocity_map"] = np.random.default_rng(0).normal(size=(1, q.size, 6))
    V, error_norm, status = step.law(normalize(pixels, task.intrinsics)[None], Z[None], X_CdesC[None], w, **extra)
    return w[0], lambdas[0], V[0], error_norm[0], status[0]


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("interaction", INTERACTION_CHOICES)
@pytest.mark.parametrize("scale", [0.2, 1.0, 3.0])
def test_step_equals_the_textbook_oracle(method, interaction, scale):
    task = seed_task("seed2").scaled(scale)
    for robot in (False, True):
        step = make_step(task, method, interaction, robot)
        for X, pixels, Z, visibility, q in states(task, seed=int(10 * scale)):
            q = q if robot else None
            w_ref, e, _, V_ref = oracle(task, method, interaction, X, pixels, Z, visibility, q)
            w, lambdas, V, error_norm, status = run_step(step, task, X, pixels, Z, visibility, q)
            np.testing.assert_allclose(w, w_ref, rtol=1e-12, atol=1e-15)  # λ2 = 1 − λ1 near λ1 = 1
            if step.constrained and status in (CONSTRAINED, RELAXED):
                # A constraint binds: V is the QP's optimum (tests/test_qp.py, tests/test_constraints.py).
                assert np.all(np.isfinite(V))
                continue
            np.testing.assert_allclose(V, V_ref, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(V_ref).max()))
            assert status == SOLVED
            assert error_norm == pytest.approx(np.linalg.norm(e[w_ref != 0]), rel=1e-12)
            if method == "hybrid":  # λ1 = the point rows' weight over their visibility; λ1 + λ2 = 1
                i = int(np.argmax(visibility))
                assert lambdas[0] == pytest.approx(w_ref[2 * i] / visibility[i], rel=1e-12)
                assert lambdas.sum() == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("method", ["pbvs", "2.5d", "hybrid", "kc2011"])
@pytest.mark.parametrize("angle", [3.0, 3.13, np.pi - 1e-7, np.pi])
def test_step_equals_the_oracle_near_a_half_turn(method, angle):
    task = seed_task("seed2")
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    X_CdesC = exp_twist(np.concatenate([[0.05, -0.02, 0.1], angle * axis]))
    X = task.X_WC_desired @ X_CdesC
    pix_d, Z_d = task.view(task.X_WC_desired)
    # The law does not need the points to agree with the pose: points near the goal keep ΛJ well conditioned.
    pixels = pix_d + 10 * np.cos(np.arange(pix_d.size)).reshape(pix_d.shape)
    Z = Z_d * 1.1
    _, e, _, V_ref = oracle(task, method, "current", X, pixels, Z, np.ones(task.n_points))
    _, _, V, _, status = run_step(make_step(task, method), task, X, pixels, Z, np.ones(task.n_points))
    assert status == SOLVED
    np.testing.assert_allclose(V, V_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(e[-3:]), angle, rtol=1e-12)


@pytest.mark.parametrize("interaction", INTERACTION_CHOICES)
def test_step_takes_the_pseudo_inverse_when_the_stack_is_rank_deficient(interaction):
    """IBVS with two points seen (4 rows, rank 4 < 6): the normal equations are singular, V = −μ (ΛJ)⁺ Λe."""
    task = seed_task("seed1")
    X = task.X_WC_initial
    pixels, Z = task.view(X)
    visibility = np.array([1.0, 0.5, 0, 0, 0, 0])
    pixels[2:] = np.nan  # the unseen points may be NaN
    _, _, _, V_ref = oracle(task, "ibvs", interaction, X, pixels, Z, visibility)
    _, _, V, _, status = run_step(make_step(task, "ibvs", interaction), task, X, pixels, Z, visibility)
    assert status == PSEUDO_INVERSE
    np.testing.assert_allclose(V, V_ref, rtol=1e-10, atol=1e-12)


def test_step_gives_nan_when_a_row_in_use_is_not_finite():
    task = seed_task("seed2")
    X = task.X_WC_initial
    pixels, Z = task.view(X)
    Z[0] = np.nan  # a corrupted depth of a point in use
    w, _, V, _, status = run_step(make_step(task, "ibvs"), task, X, pixels, Z, np.ones(task.n_points))
    assert status == NOT_FINITE and np.all(np.isnan(V)) and w[0] == 1.0


@pytest.mark.parametrize("method", list(METHODS))
def test_a_batch_gives_each_task_what_it_gets_alone(method):
    """B tasks of other scales and goals at once: each row equals the task's B = 1 step, bit for bit."""
    tasks = [seed_task("seed2").scaled(s) for s in (0.2, 1.0, 3.0)] + [seed_task("seed1")]
    singles, inputs = [], []
    for i, task in enumerate(tasks):
        X, pixels, Z, visibility, _ = list(states(task, count=4, seed=i))[i]
        singles.append(run_step(make_step(task, method, "mean"), task, X, pixels, Z, visibility))
        X_CdesC = inverse(task.X_WC_desired) @ X
        inputs.append((pixels, visibility, X_CdesC, normalize(pixels, task.intrinsics), Z))
    goals = [t.view(t.X_WC_desired) for t in tasks]
    step = ControlStep(method, np.stack([normalize(p, t.intrinsics) for (p, _), t in zip(goals, tasks)]),
                       np.stack([Z for _, Z in goals]), intrinsics=tasks[0].intrinsics, params=PARAMS,
                       interaction="mean", segment_start=np.stack([t.X_CdesC_initial[:3, 3] for t in tasks]),
                       length_scale=np.array([t.scale for t in tasks]))
    pixels, visibility, X_CdesC, xy, Z = (np.stack(a) for a in zip(*inputs))
    w, lambdas = step.weights(pixels, visibility, np.ascontiguousarray(X_CdesC[:, :3, 3]))
    V, error_norm, status = step.law(xy, Z, X_CdesC, w)
    for b, single in enumerate(singles):
        for got, want in zip((w[b], lambdas[b], V[b], error_norm[b], status[b]), single):
            np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("interaction", INTERACTION_CHOICES)
def test_full_stack_equals_the_oracle(interaction):
    task = seed_task("seed2").scaled(0.2)
    pix_d, Z_d = task.view(task.X_WC_desired)
    for X, pixels, Z, _, _ in states(task, count=3):
        args = (normalize(pixels, task.intrinsics), Z, normalize(pix_d, task.intrinsics), Z_d)
        X_CdesC = inverse(task.X_WC_desired) @ X
        e, J = stack(*args, X_CdesC, interaction, task.scale)
        e_ref, J_ref = reference.stack(*args, X_CdesC, task.scale, interaction)
        np.testing.assert_allclose(e, e_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(J, J_ref, rtol=1e-12, atol=1e-12)
