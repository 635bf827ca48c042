"""Stability module (docs/stability.md): hand-checkable cases, the streamed accumulator, then closed-loop runs with
numbers a wrong analysis would miss."""
import numpy as np
import pytest

import reference

from drakevs.core.camera import Intrinsics, points_in_camera
from drakevs.core.features import RowLayout, theta_u_interaction
from drakevs.core.se3 import exp_twist, rot_z
from drakevs.core.stability import (StabilityAccumulator, analyse_stacks, analyse_trajectory,
                                    loop_spectral_radius, measurement_gains, robot_map, step_quantities)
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
                              TASK.X_WC_desired, TASK.intrinsics, xy, Z, X_CdesC, weights, V, xy_des,
                              Z_des).analysis(0)


def _textbook_stacks(estimates):
    """J (T, 3N+6, 6) of tests/reference.py at each step of _estimates(...) (the truth with depth_scale 1)."""
    xy, Z, X_CdesC, xy_des, Z_des = estimates
    return np.stack([reference.stack(xy[k], Z[k], xy_des, Z_des, X_CdesC[k], 1.0)[1] for k in range(len(xy))])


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
    J_hat, J = _textbook_stacks(_estimates(X, 0.7)), _textbook_stacks(_estimates(X))
    active = w[0] != 0
    Jh_hat, Jh = J_hat[:, active] * w[:, active, None], J[:, active] * w[:, active, None]
    P_rows = Jh @ np.linalg.pinv(Jh_hat, rcond=1e-10)
    assert P_rows.shape[-1] == np.count_nonzero(active) > 6
    assert np.all(np.linalg.matrix_rank(P_rows) <= 6)
    # Eq. 35 cannot hold literally: its symmetric part has non-positive eigenvalues at every step; the streamed
    # extremes equal those of the full rows x rows matrix.
    S = 0.5 * (P_rows + np.swapaxes(P_rows, -1, -2))
    full = np.linalg.eigvalsh(S)
    np.testing.assert_allclose(a.rows_eig_min, full[:, 0], atol=1e-12)
    np.testing.assert_allclose(a.rows_eig_max, full[:, -1], atol=1e-12)
    assert np.all(a.rows_eig_min <= 1e-9)
    assert a.summary["rows_positive_definite_fraction"] == 0.0
    assert a.n_active[0] == layout.size - N  # points and pose, no log-depth rows


def test_exactly_six_rows_with_exact_estimates_is_positive_definite():
    # Three points: J is square, J Ĵ⁺ = I (the paper's case where Eq. 32 holds).
    X = _poses(3)
    layout = RowLayout(N)
    w = np.zeros((3, layout.size))
    w[:, 0:6] = 1.0
    a = _analyse(X, w)
    np.testing.assert_allclose(a.rows_eig_min, 1.0, atol=1e-8)
    np.testing.assert_allclose(a.rows_eig_max, 1.0, atol=1e-8)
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
    # Counted until the run settles: settled from step 1 on, only the pair (0, 1) counts, and it decreased.
    b = analyse_stacks(t, e, J, J, w, V, unsettled=np.array([True, False, False]))
    assert b.summary["lyapunov_decrease_fraction"] == 1.0 and b.summary["lyapunov_pairs_counted"] == 1
    assert b.summary["lyapunov_decrease_fraction_all_steps"] == 0.5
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
    assert r.metrics["min_stability_eig"] == pytest.approx(1.0, abs=1e-9)
    assert r.metrics["stability_applicable"] is True


def test_nothing_estimated_is_not_applicable():
    from drakevs.config import RunConfig
    from drakevs.runner import run, stability_of
    config = RunConfig(method="hybrid", duration=2.0)
    r = run(TASK, config)
    assert r.metrics["min_stability_eig"] is None and r.metrics["stability_applicable"] is False
    a = stability_of(TASK, config, r.log)
    assert a.summary["condition"] == "not applicable (Ĵ = J by construction)"
    assert "not applicable" in a.summary["verdict"]
    np.testing.assert_allclose(a.eig_6x6, 1.0, atol=1e-9)  # what "by construction" means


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
def test_seed_tasks_nominal_runs_are_not_applicable_and_decrease_L(task):
    from drakevs.config import RunConfig
    from drakevs.core.law import METHODS
    from drakevs.runner import run
    for method in METHODS:
        r = run(seed_task(task), RunConfig(method=method))
        assert r.metrics["stability_applicable"] is False and r.metrics["min_stability_eig"] is None, method
        if method in ("ibvs", "pbvs", "2.5d"):
            assert r.metrics["lyapunov_decrease_fraction"] == 1.0, (task, method)


def test_lyapunov_decrease_is_counted_until_the_run_settles():
    # hybrid on seed2 under 0.5 px noise: it settles (mean pixel error below 1 px for good) at 10.68 s, so exactly
    # 10.68 / 0.02 = 534 steps count; over every step the jitter of the converged tail drags the fraction down.
    from drakevs.config import Faults, RunConfig
    from drakevs.runner import run, stability_of
    config = RunConfig(method="hybrid", faults=Faults(pixel_noise_px=0.5, seed=3))
    r = run(TASK, config)
    a = stability_of(TASK, config, r.log)
    s = a.summary
    assert s["lyapunov_pairs_counted"] == round(r.metrics["convergence_time_s"] / config.period)
    assert r.metrics["lyapunov_decrease_fraction"] == s["lyapunov_decrease_fraction"] > 0.9
    assert s["lyapunov_decrease_fraction_all_steps"] < 0.8


def test_iiwa_reports_the_realised_twist_when_diffik_scales_it():
    # seed2 IBVS on the iiwa: the first commands exceed the joint speed limits, DiffIK scales them (twist_scale
    # 0.85 at t = 0) keeping their direction, so M = s·I and all six eigenvalues of sym(Ĵ_h⁺J_hM) equal s. At the
    # first step the joint reference also ramps up from rest, so the camera realises only ~0.70 of the command:
    # that, not 1, is the smallest eigenvalue the module reports.
    from drakevs.config import RunConfig
    from drakevs.runner import run, stability_of
    from drakevs.scenarios.placement import place_for_iiwa
    config = RunConfig(method="ibvs", robot="iiwa", duration=0.5)
    r = run(TASK, config)
    a = stability_of(place_for_iiwa(TASK), config, r.log)
    scale = r.log.extra["twist_scale"]
    assert scale[0] == pytest.approx(0.850, abs=1e-3)
    np.testing.assert_allclose(a.eig_6x6[4:-1], np.repeat(scale[4:-1, None], 6, 1), atol=1e-6)
    assert r.metrics["stability_applicable"] is True
    assert r.metrics["min_stability_eig"] == pytest.approx(0.698, abs=0.01) == a.min_eig[0]


# ---------------------------------------------------------------- the streamed accumulator

def _random_stacks(T, R, seed=0):
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((T, R, 6))
    J_hat = J + 0.3 * rng.standard_normal((T, R, 6))
    w = np.abs(rng.standard_normal((T, R))) + 0.1
    w[:, :3] *= (np.arange(T) % 5 != 0)[:, None]  # some rows switch off and on
    return rng.standard_normal((T, R)), J_hat, J, w, rng.standard_normal((T, 6)), rng.standard_normal((T, 6, 6))


def test_streaming_in_chunks_one_step_at_a_time_and_in_a_batch_agree():
    T, R = 23, 10
    e, J_hat, J, w, V, M = _random_stacks(T, R)
    t = np.arange(T) * 0.02
    uns = np.arange(T) < 15
    whole = analyse_stacks(t, e, J_hat, J, w, V, M=M, unsettled=uns)
    acc = StabilityAccumulator(2, 0.5, 0.02, latency_steps=2)
    e2, J_hat2, J2, w2, V2, M2 = _random_stacks(T, R, seed=1)
    for k in range(T):  # two runs interleaved, one step at a time, as the batch engine feeds them
        acc.add([0, 1], np.full(2, t[k]), np.stack([e[k], e2[k]]), np.stack([J_hat[k], J_hat2[k]]),
                np.stack([J[k], J2[k]]), np.stack([w[k], w2[k]]), np.stack([V[k], V2[k]]), np.stack([M[k], M2[k]]),
                None, np.array([uns[k], True]))
    one = acc.analysis(0)
    for key in ("min_eig", "rows_eig_min", "rows_eig_max", "L", "weight_rate_term", "main_term", "condition"):
        np.testing.assert_allclose(getattr(one, key), getattr(whole, key), rtol=1e-12, atol=1e-12, err_msg=key)
    for key in ("min_stability_eig", "lyapunov_decrease_fraction", "weight_rate_integral_ratio",
                "executed_descent_fraction", "failing_steps", "first_failure_time_s"):
        assert one.summary[key] == pytest.approx(whole.summary[key], rel=1e-12), key
    other = analyse_stacks(t, e2, J_hat2, J2, w2, V2, M=M2, latency_steps=2)
    assert acc.metrics(1) == pytest.approx(other.metrics)


def test_large_stack_rows_eigenvalues_without_the_rows_matrix():
    # 70 rows: past the direct route's limit (64), the 12x12 route, checked against the full rows x rows matrix.
    T, R = 3, 70
    e, J_hat, J, w, V, M = _random_stacks(T, R, seed=3)
    q = step_quantities(e, J_hat, J, w, M)
    active = w != 0
    for k in range(T):
        rows = np.flatnonzero(active[k])
        Jh_hat, Jh = J_hat[k][rows] * w[k][rows, None], J[k][rows] * w[k][rows, None]
        A = Jh @ M[k] @ np.linalg.pinv(Jh_hat)
        ev = np.linalg.eigvalsh(0.5 * (A + A.T))
        assert q["rows_min"][k] == pytest.approx(ev[0], abs=1e-9)
        assert q["rows_max"][k] == pytest.approx(ev[-1], abs=1e-9)
        P = np.linalg.pinv(Jh_hat) @ Jh @ M[k]
        np.testing.assert_allclose(q["eig6"][k], np.linalg.eigvalsh(0.5 * (P + P.T)), atol=1e-10)


def test_loop_spectral_radius_by_hand():
    # d = 0: z = 1 − μhλ. d = 1: z² − z + c = 0; for c > 1/4 complex roots with |z|² = c.
    lam = np.array([[1.0, 2.0, 0.5, 1.0, 1.0, 1.0]])
    assert loop_spectral_radius(lam, 0.01)[0] == pytest.approx(0.995)
    assert loop_spectral_radius(np.full((1, 6), 2.0), 0.3, 1)[0] == pytest.approx(np.sqrt(0.6))  # c = 0.6
    assert loop_spectral_radius(lam, 0.3, 1)[0] == pytest.approx((1 + np.sqrt(1 - 4 * 0.15)) / 2)  # λ = 0.5: real
    # A negative real part makes the undelayed loop grow: |1 − μhλ| > 1.
    assert loop_spectral_radius(np.array([[-0.13 + 0.99j] * 6]), 0.01)[0] > 1.0
    # Delay: z^(d+1) − z^d + c = 0 with real c > 0 is stable iff c < 2 sin(π / (2(2d + 1))): 0.445 for d = 3,
    # 0.241 for d = 6, so c = 0.3 is stable with a 3-step delay and unstable with 6.
    assert loop_spectral_radius(np.ones((1, 6)), 0.3, 3)[0] < 1.0
    assert loop_spectral_radius(np.ones((1, 6)), 0.3, 6)[0] > 1.0
    assert loop_spectral_radius(np.ones((1, 6)), 0.44, 3)[0] < 1.0 < loop_spectral_radius(np.ones((1, 6)), 0.45, 3)[0]


def test_robot_map_reproduces_the_realised_twist():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((5, 6)), rng.standard_normal((5, 6))
    M = robot_map(a, b)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", M, a), b, atol=1e-12)
    np.testing.assert_allclose(robot_map(a, 0.4 * a), 0.4 * np.eye(6)[None].repeat(5, 0), atol=1e-12)  # scaling
    np.testing.assert_allclose(robot_map(np.zeros((1, 6)), b[:1]), np.eye(6)[None])  # no motion asked: I


def test_pbvs_hand_eye_rotation_fails_the_condition_and_the_run():
    # PBVS with the true pose: Ĵ = J on the pose rows, so Ĵ⁺JM = M = Ad(X_CM); a mount rotation φ about z with no
    # offset gives Ad = diag(Rz(φ), Rz(φ)), sym eigenvalues cos φ (four times) and 1: cos 1.7 = −0.1288.
    from drakevs.config import Faults, RunConfig
    from drakevs.runner import run, stability_of
    config = RunConfig(method="pbvs", duration=5.0, faults=Faults(hand_eye=(0, 0, 0, 1.7, 0, 0)))
    r = run(TASK, config)
    assert r.metrics["min_stability_eig"] == pytest.approx(np.cos(1.7), abs=1e-9)
    a = stability_of(TASK, config, r.log)
    assert a.summary["failing_steps"] == a.summary["n_steps"]
    np.testing.assert_allclose(a.eig_6x6[:, :4], np.cos(1.7), atol=1e-9)
    assert a.summary["max_loop_spectral_radius"] > 1.0  # the discrete loop grows too
    assert r.status != "converged" and r.metrics["final_position_error_m"] > 1.0


@pytest.mark.parametrize("method, depth_scale, expected", [("hybrid", 0.3, 0.32690), ("kc2011", 3.0, 0.94615)])
def test_depth_errors_on_mixed_stacks_regression(method, depth_scale, expected):
    # Measured (examples/measurements/stability.md): the minimum over the run of sym(Ĵ_h⁺J_h); checked here against
    # an independent recomputation with numpy's pinv at the step of the minimum.
    from drakevs.config import Estimation, RunConfig
    from drakevs.loop import desired_features
    from drakevs.runner import run, stability_of
    config = RunConfig(method=method, estimation=Estimation(depth_scale=depth_scale))
    r = run(TASK, config)
    a = stability_of(TASK, config, r.log)
    assert r.metrics["min_stability_eig"] == pytest.approx(expected, abs=2e-5)
    k = int(np.argmin(a.min_eig))
    xy_des, Z_des = desired_features(TASK, config)
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = r.log.R_WC[k], r.log.p_WC[k]
    X_CdesC = np.linalg.inv(TASK.X_WC_desired) @ X
    _, J_hat = reference.stack(r.log.features[k], r.log.depth_estimates[k], xy_des, Z_des, X_CdesC, 1.0)
    J = _textbook_stacks(_estimates(X[None]))[0]
    w = r.log.row_weights[k]
    P = np.linalg.pinv(J_hat * w[:, None]) @ (J * w[:, None])
    assert np.linalg.eigvalsh(0.5 * (P + P.T))[0] == pytest.approx(expected, abs=2e-5)
