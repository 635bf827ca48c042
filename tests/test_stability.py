"""Stability module (SPEC §6): hand-checkable cases, then the seed runs."""
import numpy as np
import pytest

from drakevs.core.camera import Intrinsics, points_in_camera
from drakevs.core.features import RowLayout, theta_u_interaction
from drakevs.core.step import stack as feature_stack
from drakevs.core.se3 import exp_twist, rot_z
from drakevs.core.stability import (analyse_stacks, analyse_trajectory, closed_loop_matrices, measurement_gains,
                                    true_stack)
from drakevs.scenarios import seed_task

TASK = seed_task("seed2")
N = TASK.n_points


def _poses(T=5, seed=0):
    """Camera poses between the initial and desired pose of seed2 (all points in front)."""
    rng = np.random.default_rng(seed)
    X = np.stack([TASK.X_WC_desired @ exp_twist(0.1 * rng.standard_normal(6)) for _ in range(T)])
    return X


def _estimates(X_WC, depth_scale=1.0):
    """What an ideal controller with depth estimates × depth_scale sees at poses X_WC."""
    p_C = points_in_camera(X_WC, TASK.points_W)
    xy, Z = p_C[..., :2] / p_C[..., 2:3], p_C[..., 2]
    p_des = points_in_camera(TASK.X_WC_desired, TASK.points_W)
    xy_des, Z_des = p_des[:, :2] / p_des[:, 2:3], p_des[:, 2]
    X_CdesC = np.linalg.inv(TASK.X_WC_desired) @ X_WC
    return xy, depth_scale * Z, X_CdesC, xy_des, depth_scale * Z_des


def _analyse(X_WC, weights, depth_scale=1.0, V=None):
    xy, Z, X_CdesC, xy_des, Z_des = _estimates(X_WC, depth_scale)
    T = X_WC.shape[0]
    V = np.zeros((T, 6)) if V is None else V
    return analyse_trajectory(np.arange(T) * 0.02, X_WC[:, :3, 3], X_WC[:, :3, :3], TASK.points_W,
                              TASK.X_WC_desired, TASK.intrinsics, xy, Z, X_CdesC, weights, V, xy_des, Z_des)


def _weights(T, points=True, pose=False, value=1.0):
    layout = RowLayout(N)
    w = np.zeros((T, layout.size))
    if points:
        w[:, layout.points] = value
    if pose:
        w[:, layout.pose] = 1.0
    return w


def test_exact_estimates_give_identity():
    X = _poses()
    for points, pose in ((True, False), (False, True), (True, True)):
        a = _analyse(X, _weights(len(X), points, pose))
        np.testing.assert_allclose(a.eig_6x6, 1.0, atol=1e-9)
        assert a.summary["condition_holds_everywhere"]
        assert np.all(a.rank == 6)


def test_rows_matrix_has_rank_at_most_six_and_is_not_positive_definite():
    X = _poses()
    layout = RowLayout(N)
    w = _weights(len(X), True, True)
    a = _analyse(X, w, depth_scale=0.7)
    xy, Z, X_CdesC, xy_des, Z_des = _estimates(X, 0.7)
    _, J_hat = feature_stack(xy, Z, xy_des, Z_des, X_CdesC)
    _, J = true_stack(X, TASK.points_W, TASK.X_WC_desired, TASK.intrinsics)
    active = w[0] != 0
    _, P_rows = closed_loop_matrices(J_hat[:, active] * w[:, active, None], J[:, active] * w[:, active, None])
    assert P_rows.shape[-1] == np.count_nonzero(active) > 6
    assert np.all(np.linalg.matrix_rank(P_rows) <= 6)
    # Eq. 35 cannot hold literally: its symmetric part has non-positive eigenvalues at every step.
    assert np.all(np.nanmin(a.eig_rows, axis=-1) <= 1e-9)
    assert a.summary["rows_positive_definite_fraction"] == 0.0
    assert a.n_active[0] == layout.size - N  # points and pose, no log-depth rows


def test_exactly_six_rows_with_exact_estimates_is_positive_definite():
    # Three points: J is square, J Ĵ⁺ = I (the paper's case where Eq. 32 holds).
    X = _poses(3)
    layout = RowLayout(N)
    w = np.zeros((3, layout.size))
    w[:, 0:6] = 1.0
    a = _analyse(X, w)
    np.testing.assert_allclose(a.eig_rows[:, :6], 1.0, atol=1e-8)
    assert np.all(np.isnan(a.eig_rows[:, 6:]))
    assert a.summary["rows_positive_definite_fraction"] == 1.0


@pytest.mark.parametrize("c", [0.4, 2.5])
def test_ibvs_depth_scale_by_hand(c):
    # All depths × c: every translation column of the point rows is 1/c times the true one, so J = Ĵ·D with
    # D = diag(c, c, c, 1, 1, 1), hence Ĵ⁺J = D: eigenvalues c (three times) and 1 (three times).
    X = _poses()
    a = _analyse(X, _weights(len(X)), depth_scale=c)
    np.testing.assert_allclose(a.eig_6x6, np.sort([c, c, c, 1, 1, 1])[None].repeat(len(X), 0), atol=1e-9)
    assert a.summary["min_stability_eig"] == pytest.approx(min(c, 1.0))


def test_pbvs_rotation_estimate_error_by_hand():
    # True camera at the desired pose (J = I on the pose rows); the estimate believes it is rotated by φ about z:
    # Ĵ = diag(Rz(φ), L_θu(φz)). Ĵ⁺J = Ĵ⁻¹; sym(Rz(−φ)) has eigenvalues cos φ, cos φ, 1; L_θu acts on the xy
    # plane as aI + b[z]x with a = sinc φ / sinc²(φ/2), b = φ/2, whose inverse has symmetric part a/(a² + b²).
    for phi in (0.5, 2.0, 2.8):
        J_hat = np.zeros((1, 6, 6))
        J_hat[0, :3, :3] = rot_z(phi)
        J_hat[0, 3:, 3:] = theta_u_interaction(np.array([0.0, 0.0, phi]))
        J = np.eye(6)[None]
        a_ = np.sinc(phi / np.pi) / np.sinc(phi / 2 / np.pi) ** 2
        b_ = phi / 2
        expected = np.sort([np.cos(phi), np.cos(phi), 1.0, a_ / (a_**2 + b_**2), a_ / (a_**2 + b_**2), 1.0])
        an = analyse_stacks(np.zeros(1), np.zeros((1, 6)), J_hat, J, np.ones((1, 6)), np.zeros((1, 6)))
        np.testing.assert_allclose(an.eig_6x6[0], expected, atol=1e-12)
        assert an.summary["condition_holds_everywhere"] == (np.cos(phi) > 0)


def test_failure_times_intervals_and_rank_deficiency():
    # 6 pose rows, J = I; the estimate flips the x column at steps 2-3 and drops a row at step 5.
    T = 7
    J = np.broadcast_to(np.eye(6), (T, 6, 6)).copy()
    J_hat = J.copy()
    J_hat[2:4, 0, 0] = -0.5
    w = np.ones((T, 6))
    w[5, 4] = 0.0
    a = analyse_stacks(np.arange(T) * 0.1, np.ones((T, 6)), J_hat, J, w, np.zeros((T, 6)))
    s = a.summary
    np.testing.assert_allclose(a.min_eig, [1, 1, -2, -2, 1, 0, 1], atol=1e-12)
    assert s["first_failure_time_s"] == pytest.approx(0.2)
    assert s["failure_intervals_s"] == [[pytest.approx(0.2), pytest.approx(0.3)], [pytest.approx(0.5)] * 2]
    assert s["worst_violation"] == pytest.approx(2.0)
    assert s["min_stability_eig_time_s"] == pytest.approx(0.2)
    assert s["min_rank"] == 5 and s["rank_deficient_steps"] == 1
    assert s["condition_holds_fraction"] == pytest.approx(4 / 7)


def test_lyapunov_and_weight_rate_term_by_hand():
    # One row, J = 1. L = ½(w e)²: 0.5, 0.125, 0.5 → one decrease in two steps. At step 0: Λ̇ = (1 − 1)/1 = 0; at
    # step 1: Λ̇ = 1, e = 0.5, Λ = 1 → êΛ̇Λê = 0.25; main term Λ²·e·J·V = 1·0.5·1·(−0.5) = −0.25 → ratio 1.
    t = np.array([0.0, 1.0, 2.0])
    e = np.array([[1.0], [0.5], [0.5]])
    w = np.array([[1.0], [1.0], [2.0]])
    V = np.zeros((3, 6))
    V[:, 0] = -0.5
    J = np.zeros((3, 1, 6))
    J[:, 0, 0] = 1.0
    a = analyse_stacks(t, e, J, J, w, V)
    np.testing.assert_allclose(a.L, [0.5, 0.125, 0.5])
    assert a.L_decreased.tolist() == [True, False]
    assert a.summary["lyapunov_decrease_fraction"] == 0.5
    np.testing.assert_allclose(a.weight_rate_term[:2], [0.0, 0.25])
    np.testing.assert_allclose(a.main_term, [-0.5, -0.25, -1.0])
    np.testing.assert_allclose(a.weight_rate_ratio[:2], [0.0, 1.0])
    assert np.isnan(a.weight_rate_ratio[2])  # no forward difference at the last step
    assert a.summary["weights_time_varying"]


def test_measurement_gains_follow_the_focal_error():
    est = Intrinsics().with_errors(focal_scale=1.25)
    g = measurement_gains(N, Intrinsics(), est)
    np.testing.assert_allclose(g[RowLayout(N).points], 0.8)
    np.testing.assert_allclose(g[RowLayout(N).log_depth.start:], 1.0)
    assert measurement_gains(N, Intrinsics(), None).tolist() == [1.0] * RowLayout(N).size


def test_empty_log():
    a = analyse_stacks(np.zeros(0), np.zeros((0, 6)), np.zeros((0, 6, 6)), np.zeros((0, 6, 6)), np.zeros((0, 6)),
                       np.zeros((0, 6)))
    assert a.summary["min_stability_eig"] is None


# ---------------------------------------------------------------- along closed-loop runs

def test_run_fills_stability_metrics_and_matches_hand_value():
    from drakevs.config import Estimation, RunConfig
    from drakevs.runner import run, stability_of
    config = RunConfig(method="ibvs", estimation=Estimation(depth_scale=2.0), duration=4.0)
    r = run(TASK, config)
    a = stability_of(TASK, config, r.log)
    np.testing.assert_allclose(a.min_eig, 1.0, atol=1e-9)  # min(c, 1) with c = 2 at every step
    np.testing.assert_allclose(a.eig_6x6[:, 3:], 2.0, atol=1e-9)
    assert r.metrics["min_stability_eig"] == pytest.approx(1.0)
    assert 0.0 <= r.metrics["lyapunov_decrease_fraction"] <= 1.0


def test_report_files(tmp_path):
    import json
    from drakevs.config import RunConfig
    from drakevs.report import make_report
    result, analysis = make_report(seed_task("seed1"), RunConfig(method="hybrid", duration=2.0), tmp_path)
    data = json.loads((tmp_path / "stability.json").read_text())
    assert data["summary"]["n_steps"] == analysis.t.size
    page = (tmp_path / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 4 and "Verdict" in page
    assert analysis.summary["verdict"] in (tmp_path / "report.md").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("task", ["seed1", "seed2"])
def test_seed_tasks_keep_the_condition(task):
    from drakevs.config import RunConfig
    from drakevs.core.law import METHODS
    from drakevs.runner import run
    for method in METHODS:
        r = run(seed_task(task), RunConfig(method=method))
        assert r.metrics["min_stability_eig"] > 0, (task, method)
        if method in ("ibvs", "pbvs", "2.5d"):
            assert r.metrics["lyapunov_decrease_fraction"] >= 0.99, (task, method)
