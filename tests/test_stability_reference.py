"""The compiled stability step (drakevs.core.stability) against the textbook: plain numpy, a pseudo-inverse and
eigenvalue routines, at random states, rank-deficient stacks included. Shares no formula with drakevs."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drakevs.core.stability import StabilityAccumulator, step_quantities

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


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), T=st.integers(1, 40), noise=st.floats(0.0, 2.0))
def test_the_running_statistics_skip_no_step_that_changes_them(seed, T, noise):
    """An accumulator that keeps no series skips the eigenvalues of a step inside the running extremes
    (quantities_one's `_inside`): its minimum and maximum eigenvalue, their times, the failing steps and the first
    failure equal those of one that decomposes every step, on runs whose stacks wander in and out of the condition
    (Ĵ = J + noise of a varying level; some steps rank-deficient, some with a NaN row)."""
    rng = np.random.default_rng(seed)
    R = 18
    kept, running = (StabilityAccumulator(1, 0.5, 0.02, keep_series=k, full=False) for k in (True, False))
    J_base = rng.standard_normal((R, 6))
    for k in range(T):
        e, J_hat, J, w, M, V = random_state(rng, R, rng.choice(["full-rank", "few-rows", "dependent-columns"]))
        J = J_base + 0.1 * J
        J_hat = J + noise * rng.uniform(0, 1) * (J_hat - J) / 0.3
        if rng.random() < 0.05:
            J_hat[int(rng.integers(R))] = np.nan
        for acc in (kept, running):
            acc.add([0], [0.02 * k], e[None], J_hat[None], J[None], w[None], V[None], M[None])
    a, b = kept.summary(0), running.summary(0)
    scale = max(1.0, abs(a["max_stability_eig"] or 0.0), abs(a["min_stability_eig"] or 0.0))
    for key in ("min_stability_eig", "max_stability_eig"):
        assert b[key] == pytest.approx(a[key], abs=1e-12 * scale, nan_ok=True), key
    for key in ("failing_steps", "first_failure_time_s", "min_stability_eig_time_s", "n_steps",
                "lyapunov_decrease_fraction"):
        assert b[key] == a[key], key
    assert running.metrics(0) == pytest.approx(kept.metrics(0), abs=1e-12 * scale)


def test_the_running_statistics_do_skip_steps_inside_the_extremes():
    """The skip of the test above happens: on a run whose stacks vary a little about one state, most steps after
    the first few lie inside the running extremes (their eigenvalues are left [inf, NaN, .., −inf])."""
    rng = np.random.default_rng(3)
    e, J_hat, J, w, M, V = random_state(rng, 18, "full-rank")
    running = StabilityAccumulator(1, 0.5, 0.02, keep_series=False, full=False)
    skipped = 0
    for k in range(200):
        step = J_hat + 0.01 * rng.standard_normal(J_hat.shape)
        running.add([0], [0.02 * k], e[None], step[None], J[None], w[None], V[None], M[None])
        skipped += running._q[0, 0] == np.inf  # the step's quantities (the accumulator's scratch)
    assert skipped > 150
