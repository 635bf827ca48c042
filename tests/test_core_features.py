"""Interaction matrices against finite differences of their features under X_WC · exp(hV) (SPEC §2)."""
import numpy as np
import pytest

from drakevs.core.camera import Intrinsics, normalize, points_in_camera, project
from drakevs.core.features import RowLayout, theta_u_interaction
from drakevs.core.step import stack as feature_stack
from drakevs.core.se3 import exp_twist, inverse, rotation_from_theta_u, theta_u
from drakevs.scenarios import seed_task

INTR = Intrinsics()


def true_stack(task, X_WC, interaction="current"):
    pixels, Z = project(points_in_camera(X_WC, task.points_W), INTR)
    pix_d, Z_d = project(points_in_camera(task.X_WC_desired, task.points_W), INTR)
    return feature_stack(normalize(pixels, INTR), Z, normalize(pix_d, INTR), Z_d,
                         inverse(task.X_WC_desired) @ X_WC, interaction)


@pytest.mark.parametrize("task_name", ["seed1", "seed2"])
@pytest.mark.parametrize("axis", range(6))
def test_every_interaction_row_matches_finite_differences(task_name, axis):
    task = seed_task(task_name)
    X = task.X_WC_initial
    V = np.zeros(6)
    V[axis] = 1.0
    h = 1e-6
    e_plus, _ = true_stack(task, X @ exp_twist(V, h))
    e_minus, _ = true_stack(task, X @ exp_twist(V, -h))
    _, J = true_stack(task, X)
    numeric = (e_plus - e_minus) / (2 * h)
    np.testing.assert_allclose(J @ V, numeric, atol=1e-7, rtol=1e-6)


def test_interaction_rows_match_finite_differences_for_a_generic_twist_and_large_rotation():
    task = seed_task("seed2")
    rng = np.random.default_rng(0)
    X = task.X_WC_initial @ exp_twist(np.array([0.1, -0.05, 0.2, 0.4, -0.9, 1.2]))  # θ of R_C*C well above 1 rad
    for _ in range(5):
        V = rng.normal(size=6)
        h = 1e-6
        numeric = (true_stack(task, X @ exp_twist(V, h))[0] - true_stack(task, X @ exp_twist(V, -h))[0]) / (2 * h)
        np.testing.assert_allclose(true_stack(task, X)[1] @ V, numeric, atol=1e-7, rtol=1e-6)


@pytest.mark.parametrize("theta", [1e-9, 1e-5, 0.3, 2.0, 3.1])
def test_theta_u_interaction_maps_theta_u_to_itself_and_matches_finite_differences(theta):
    u = np.array([0.3, -0.5, 0.81])
    u /= np.linalg.norm(u)
    tu = theta * u
    L = theta_u_interaction(tu)
    np.testing.assert_allclose(L @ tu, tu, atol=1e-15)
    R = rotation_from_theta_u(tu)
    h = 1e-7
    for axis in range(3):
        w = np.zeros(3)
        w[axis] = 1.0
        numeric = (theta_u(R @ rotation_from_theta_u(h * w)) - theta_u(R @ rotation_from_theta_u(-h * w))) / (2 * h)
        np.testing.assert_allclose(L @ w, numeric, atol=2e-7)


def test_interaction_choices_desired_and_mean():
    task = seed_task("seed2")
    _, J_cur = true_stack(task, task.X_WC_initial, "current")
    _, J_des_at_goal = true_stack(task, task.X_WC_desired, "current")
    _, J_des = true_stack(task, task.X_WC_initial, "desired")
    _, J_mean = true_stack(task, task.X_WC_initial, "mean")
    np.testing.assert_allclose(J_des, J_des_at_goal, atol=1e-12)  # constant: the current matrix at the goal
    np.testing.assert_allclose(J_mean, 0.5 * (J_cur + J_des), atol=1e-12)
    with pytest.raises(ValueError, match="interaction"):
        true_stack(task, task.X_WC_initial, "median")


def test_row_layout_covers_every_row_once():
    layout = RowLayout(6)
    rows = np.zeros(layout.size, int)
    for s in (layout.points, layout.log_depth, layout.translation, layout.rotation):
        rows[s] += 1
    assert layout.size == 24 and np.all(rows == 1)
