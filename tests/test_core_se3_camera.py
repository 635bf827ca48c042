"""SE(3) helpers, projection and the seed scene of SPEC §1."""
import numpy as np
import pytest

from drakevs.core.camera import Intrinsics, border_distance, in_image, normalize, project
from drakevs.core.se3 import (exp_twist, inverse, pose_from_row, rot_x, rot_y, rot_z, rotation_from_theta_u,
                              theta_u, transform_points)
from drakevs.errors import BadInput
from drakevs.scenarios import seed_task


def test_pose_row_is_rz_ry_rx_about_world_axes():
    X = pose_from_row([1, 2, 3, 0.3, -0.2, 0.7])
    np.testing.assert_allclose(X[:3, :3], rot_z(0.3) @ rot_y(-0.2) @ rot_x(0.7))
    np.testing.assert_allclose(X[:3, 3], [1, 2, 3])


def test_seed_camera_looks_along_world_plus_y():
    task = seed_task("seed1")
    np.testing.assert_allclose(task.X_WC_initial[:3, 2], [0, 1, 0], atol=1e-3)


def test_seed_task1_desired_view_is_initial_rotated_by_078_about_image_centre():
    task = seed_task("seed1")
    intr = task.intrinsics
    x0 = normalize(task.view(task.X_WC_initial)[0], intr)
    x1 = normalize(task.view(task.X_WC_desired)[0], intr)
    # The relative motion is a rotation of 0.78 rad about the optical axis; the paper's 1.57 (not π/2) tilts
    # the axis by 8e-4 rad.
    X_rel = inverse(task.X_WC_initial) @ task.X_WC_desired
    np.testing.assert_allclose(X_rel[:3, 3], 0, atol=1e-12)
    tu = theta_u(X_rel[:3, :3])
    assert np.linalg.norm(tu) == pytest.approx(0.78, abs=1e-12)
    assert np.arccos(abs(tu[2]) / 0.78) < 1e-3
    # So the image turns rigidly by 0.78 rad about the principal point (to a fraction of a pixel).
    angle = -np.sign(tu[2]) * 0.78
    R2 = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    assert np.max(np.abs(x1 - x0 @ R2.T)) * intr.fx < 1.0


def test_seed_task2_starts_and_ends_with_every_point_in_the_image():
    task = seed_task("seed2")
    for X in (task.X_WC_initial, task.X_WC_desired):
        pixels, depths = task.view(X)
        assert in_image(pixels, depths, task.intrinsics).all()


@pytest.mark.parametrize("theta", [0.0, 1e-8, 0.5, 3.0, np.pi - 1e-7, np.pi])
def test_theta_u_round_trip_including_near_pi(theta):
    u = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    R = rotation_from_theta_u(theta * u)
    tu = theta_u(R)
    np.testing.assert_allclose(rotation_from_theta_u(tu), R, atol=1e-9)
    assert abs(np.linalg.norm(tu) - theta) < 1e-9


def test_exp_twist_composes_and_inverts():
    V = np.array([0.3, -0.1, 0.2, 0.5, 0.1, -0.4])
    X = exp_twist(V, 0.7) @ exp_twist(V, 0.3)
    np.testing.assert_allclose(X, exp_twist(V, 1.0), atol=1e-14)
    np.testing.assert_allclose(inverse(X) @ X, np.eye(4), atol=1e-14)
    # Batched and small-angle paths agree with the single one.
    batch = exp_twist(np.stack([V, V * 1e-9]), 1.0)
    np.testing.assert_allclose(batch[0], exp_twist(V), atol=1e-15)
    np.testing.assert_allclose(batch[1][:3, 3], V[:3] * 1e-9, atol=1e-20)


def test_projection_matches_pinhole_and_rejects_points_behind():
    intr = Intrinsics()
    uv, Z = project(np.array([[0.1, -0.2, 2.0], [0.0, 0.0, -1.0]]), intr)
    np.testing.assert_allclose(uv[0], [1000 * 0.05 + 320, 1000 * -0.1 + 240])
    assert np.isnan(uv[1]).all() and Z[1] == -1.0
    assert border_distance(uv, intr)[1] == -np.inf


def test_border_distance_is_signed():
    intr = Intrinsics()
    d = border_distance(np.array([[320.0, 240.0], [-5.0, 240.0], [630.0, 475.0]]), intr)
    np.testing.assert_allclose(d, [240.0, -5.0, 5.0])


def test_transform_points_batch():
    X = np.stack([pose_from_row([0, 0, 1, 0, 0, 0]), pose_from_row([1, 0, 0, np.pi / 2, 0, 0])])
    p = transform_points(X, np.array([[[1.0, 0, 0]], [[1.0, 0, 0]]]))
    np.testing.assert_allclose(p[:, 0], [[1, 0, 1], [1, 1, 0]], atol=1e-15)


def test_bad_intrinsics_are_rejected():
    with pytest.raises(BadInput, match="fx"):
        Intrinsics(fx=0)
    with pytest.raises(BadInput, match="cy"):
        Intrinsics(cy=float("nan"))


def _skew_twist(V):
    M = np.zeros((4, 4))
    w = V[3:]
    M[:3, :3] = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]]
    M[:3, 3] = V[:3]
    return M


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.05, 0.1 * (1 - 1e-12), 0.1, 0.1 * (1 + 1e-12), 0.3, 2.0, 3.1])
def test_exp_twist_equals_the_matrix_exponential_on_both_sides_of_its_series(angle):
    """exp_coefficients switches from its series to sines at θ = 0.1: both sides equal expm to rounding, and the
    two sides meet: no step at the switch beyond the sine form's own cancellation there ((θ − sin θ)/θ³ keeps
    about 13 digits at θ = 0.1)."""
    from scipy.linalg import expm
    rng = np.random.default_rng(7)
    for _ in range(20):
        V = rng.normal(size=6)
        V[3:] *= angle / np.linalg.norm(V[3:])
        np.testing.assert_allclose(exp_twist(V), expm(_skew_twist(V)), rtol=0, atol=2e-15)
    from drakevs.core.se3 import exp_coefficients
    below, above = exp_coefficients(0.01 * (1 - 1e-13)), exp_coefficients(0.01 * (1 + 1e-13))
    np.testing.assert_allclose(below, above, rtol=1e-13, atol=0)


def test_log_twist_inverts_exp_twist():
    from drakevs.core.se3 import log_twist
    rng = np.random.default_rng(8)
    V = rng.normal(size=(200, 6))
    V[:, 3:] *= (np.logspace(-8, np.log10(3.0), 200) / np.linalg.norm(V[:, 3:], axis=1))[:, None]  # θ below π
    np.testing.assert_allclose(log_twist(exp_twist(V)), V, rtol=0, atol=5e-14)


def test_compose_into_may_write_over_its_first_argument():
    from drakevs.core.se3 import compose_into
    rng = np.random.default_rng(9)
    A, B = exp_twist(rng.normal(size=6)), exp_twist(rng.normal(size=6))
    expected = A @ B
    compose_into(A, B, A)
    np.testing.assert_allclose(A, expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("theta", [1e-9, 1e-3, 0.01, 0.5, 1.5, 2.9, 3.0, np.pi - 1e-4, np.pi - 1e-8, np.pi])
def test_theta_u_returns_the_half_angle_cotangent_term(theta):
    """theta_u_into's (θ/2)·cot(θ/2), from the rotation's sine and cosine, equals the one of θ = |θu| (which
    L_θu needs), with θu of unit axis (|θu| = θ)."""
    from drakevs.core.se3 import theta_u_into
    rng = np.random.default_rng(10)
    for _ in range(20):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        R, tu = rotation_from_theta_u(theta * u), np.zeros(3)
        half_cot = theta_u_into(R, tu)
        angle = np.linalg.norm(tu)
        assert abs(angle - theta) < 1e-9
        x = angle / 2.0
        assert abs(half_cot - x / np.tan(x)) <= 1e-12 * max(1.0, abs(half_cot)), (theta, half_cot)
