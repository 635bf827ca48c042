"""The compiled stability step (drakevs.core.stability) against the textbook: plain numpy, a pseudo-inverse and
eigenvalue routines, at random states, rank-deficient stacks included. Shares no formula with drakevs."""
import numpy as np
import pytest

from drakevs.core.stability import step_quantities

GAIN_PERIOD = 0.5 * 0.02


def textbook(e, J_hat, J, w, M, V, delay=0):
    """SPEC §6 per step, as written: active rows (weight ≠ 0), Ĵ_h = ΛĴ, J_h = ΛJ, P = Ĵ_h⁺ J_h M."""
    a = w != 0
    Jh_hat, JhM = w[a, None] * J_hat[a], w[a, None] * J[a] @ M
    pinv = np.linalg.pinv(Jh_hat, rcond=1e-10)
    P = pinv @ JhM
    rows = JhM @ pinv  # the rows x rows matrix of Eq. 35
    s = np.linalg.svd(Jh_hat, compute_uv=False) if a.sum() else np.zeros(0)
    s = np.concatenate([s, np.zeros(6 - s.size)])
    rank = int(np.sum(s > 1e-10 * s[0]))
    radius = 0.0
    for lam in np.linalg.eigvals(P):  # roots of z^(d+1) - z^d + μhλ
        coefficients = np.zeros(delay + 2, dtype=complex)
        coefficients[0], coefficients[1], coefficients[-1] = 1.0, -1.0, GAIN_PERIOD * lam
        if delay == 0:
            coefficients = np.array([1.0, -1.0 + GAIN_PERIOD * lam])
        radius = max(radius, np.max(np.abs(np.roots(coefficients))))
    ev_rows = np.linalg.eigvalsh(0.5 * (rows + rows.T)) if a.sum() else np.array([np.nan])
    return {"eig6": np.linalg.eigvalsh(0.5 * (P + P.T)), "rows_min": ev_rows[0], "rows_max": ev_rows[-1],
            "n_active": a.sum(), "rank": rank, "condition": s[0] / s[5] if rank == 6 else np.inf,
            "L": 0.5 * np.sum((w * e) ** 2), "main": np.sum(w[a] ** 2 * e[a] * (J[a] @ V)), "radius": radius}


def random_state(rng, R, kind):
    J = rng.standard_normal((R, 6)) * np.array([1, 1, 1, 0.5, 0.5, 2.0])
    J_hat = J + 0.3 * rng.standard_normal((R, 6))
    w = np.abs(rng.standard_normal(R)) + 0.1
    w[rng.random(R) < 0.2] = 0.0
    if kind == "few-rows":  # fewer than six active rows: rank < 6 whatever the matrices
        w[rng.permutation(R)[:R - 4]] = 0.0
    elif kind == "dependent-columns":  # Ĵ's last column a combination of two others: rank 5
        J_hat[:, 5] = 0.7 * J_hat[:, 0] - 1.3 * J_hat[:, 3]
    elif kind == "lost-rows":  # every row but five pose rows off: rank 5, as a pose stack without one row
        w[:] = 0.0
        w[-6:-1] = 1.0
    M = np.eye(6) + 0.2 * rng.standard_normal((6, 6))
    return rng.standard_normal(R), J_hat, J, w, M, rng.standard_normal(6)


@pytest.mark.parametrize("kind, R", [("full-rank", 18), ("full-rank", 10), ("large", 70), ("few-rows", 18),
                                     ("dependent-columns", 18), ("lost-rows", 18)])
@pytest.mark.parametrize("delay", [0, 2])
def test_compiled_step_equals_the_textbook_at_random_states(kind, R, delay):
    rng = np.random.default_rng(R + 100 * delay + len(kind))
    for _ in range(20):
        e, J_hat, J, w, M, V = random_state(rng, R, kind)
        q = step_quantities(e, J_hat, J, w, M, V_exec=V, gain_period=GAIN_PERIOD, delay_steps=delay)
        ref = textbook(e, J_hat, J, w, M, V, delay)
        scale = max(1.0, np.max(np.abs(ref["eig6"])))
        np.testing.assert_allclose(q["eig6"], ref["eig6"], atol=1e-9 * scale, rtol=0)
        for key in ("rows_min", "rows_max"):
            assert q[key] == pytest.approx(ref[key], abs=1e-9 * scale, nan_ok=True), key
        assert q["n_active"] == ref["n_active"] and q["rank"] == ref["rank"]
        assert q["condition"] == pytest.approx(ref["condition"], rel=1e-8)
        assert q["L"] == pytest.approx(ref["L"], rel=1e-13) and q["main"] == pytest.approx(ref["main"], rel=1e-12)
        assert q["radius"] == pytest.approx(ref["radius"], rel=1e-7)
        if kind in ("few-rows", "dependent-columns", "lost-rows"):
            assert ref["rank"] < 6


def test_the_batch_engine_evaluation_gives_the_same_eigenvalues():
    # full=False (the batch engine: the metrics only) skips the rows range, rank and loop radius, and must give
    # the condition's eigenvalues bit for bit: the metric is the same number in both engines.
    rng = np.random.default_rng(7)
    for kind in ("full-rank", "few-rows", "dependent-columns"):
        e, J_hat, J, w, M, V = random_state(rng, 18, kind)
        full = step_quantities(e, J_hat, J, w, M, V_exec=V)
        metrics_only = step_quantities(e, J_hat, J, w, M, V_exec=V, full=False)
        np.testing.assert_array_equal(metrics_only["eig6"], full["eig6"])
        assert metrics_only["L"] == full["L"] and np.isnan(metrics_only["radius"])
