"""core.qp: the dense active-set QP solver of the constrained laws, against least squares, the KKT conditions and
Drake's OSQP and Clarabel through MathematicalProgram."""
import numpy as np
import pytest

from drakevs.core.qp import QP_FAILED, QP_RELAXED, QP_RIDGE, solve_qp


def _problem(rng, m=12, n=6, k=20, slack=0.5):
    """A random problem whose constraints hold at a random point V0 with slack: feasible by construction."""
    A = rng.normal(size=(m, n))
    b = rng.normal(size=m) * rng.uniform(0.1, 10.0)
    G = rng.normal(size=(k, n))
    V0 = rng.normal(size=n) * 0.3
    h = G @ V0 + rng.uniform(0.0, slack, size=k)
    return A, b, G, h


def _kkt_residuals(A, b, G, h, V, lam):
    """Stationarity, primal feasibility, dual feasibility, complementarity of min ½‖AV+b‖² s.t. GV ≤ h."""
    gradient = A.T @ (A @ V + b) + G.T @ lam
    slack = G @ V - h
    return (np.abs(gradient).max(), max(slack.max(), 0.0), max(-lam.min(), 0.0), np.abs(lam * slack).max())


def test_unconstrained_equals_least_squares():
    rng = np.random.default_rng(1)
    for _ in range(50):
        m = int(rng.integers(6, 30))
        A = rng.normal(size=(m, 6)) * rng.uniform(0.01, 100.0, size=6)  # badly scaled columns too
        b = rng.normal(size=m)
        result = solve_qp(A, b)
        V_ls = np.linalg.lstsq(A, -b, rcond=None)[0]
        assert result.status == 0
        assert np.abs(result.V - V_ls).max() <= 1e-12 * max(1.0, np.abs(V_ls).max())
        # Constraints that do not bind change nothing.
        G = rng.normal(size=(10, 6))
        loose = solve_qp(A, b, G, G @ V_ls + 1.0)
        assert not loose.active.any()
        assert np.abs(loose.V - V_ls).max() <= 1e-12 * max(1.0, np.abs(V_ls).max())


def test_kkt_conditions_at_random_problems():
    rng = np.random.default_rng(2)
    n_active = []
    for _ in range(300):
        A, b, G, h = _problem(rng, m=int(rng.integers(6, 25)), k=int(rng.integers(1, 40)))
        result = solve_qp(A, b, G, h)
        assert result.status == 0
        scale = 1.0 + np.abs(A.T @ b).max()
        stationarity, primal, dual, complementarity = _kkt_residuals(A, b, G, h, result.V, result.multipliers)
        assert stationarity <= 1e-10 * scale
        assert primal <= 1e-10 * (1.0 + np.abs(h).max())
        assert dual == 0.0  # multipliers are ≥ 0 by construction of the method
        assert complementarity <= 1e-10 * scale
        assert np.array_equal(result.active, result.multipliers > 0) or np.all(result.multipliers[~result.active] == 0)
        n_active.append(result.active.sum())
    assert max(n_active) >= 4  # the problems exercise several active constraints


def test_warm_start_gives_the_same_optimum_in_fewer_iterations():
    rng = np.random.default_rng(3)
    cold_iterations, warm_iterations = 0, 0
    for _ in range(100):
        A, b, G, h = _problem(rng)
        first = solve_qp(A, b, G, h)
        # The next control instant: the same problem slightly moved.
        A2 = A + 1e-3 * rng.normal(size=A.shape)
        b2 = b + 1e-3 * rng.normal(size=b.shape)
        cold = solve_qp(A2, b2, G, h)
        warm = solve_qp(A2, b2, G, h, warm=first.active)
        assert warm.status == cold.status == 0
        assert np.abs(warm.V - cold.V).max() <= 1e-10 * (1.0 + np.abs(cold.V).max())
        cold_iterations += cold.iterations
        warm_iterations += warm.iterations
    assert warm_iterations < 0.5 * cold_iterations
    # A stale warm start (every row flagged active) still gives the optimum.
    A, b, G, h = _problem(rng)
    assert np.allclose(solve_qp(A, b, G, h, warm=np.ones(len(h), dtype=bool)).V, solve_qp(A, b, G, h).V,
                       rtol=0, atol=1e-10)


def test_infeasible_constraints_are_relaxed_and_flagged():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(12, 6))
    b = rng.normal(size=12)
    # V0 ≤ −1 and V0 ≥ 1: infeasible by 2; soft rows relaxed by the smallest shared slack (1 each side).
    G = np.zeros((3, 6))
    G[0, 0], G[1, 0], G[2, 1] = 1.0, -1.0, 1.0
    h = np.array([-1.0, -1.0, 10.0])
    result = solve_qp(A, b, G, h)
    assert result.status & QP_RELAXED and not result.status & QP_FAILED
    assert result.relaxation == pytest.approx(1.0, abs=1e-12)  # the least slack that makes both hold
    assert np.all(G @ result.V <= h + result.relaxation + 1e-9)
    # A hard row (soft weight 0) is not relaxed: the soft one takes the whole slack.
    hard = solve_qp(A, b, G, h, soft=np.array([1.0, 0.0, 1.0]))
    assert hard.relaxed and G[1] @ hard.V <= h[1] + 1e-9
    assert hard.relaxation == pytest.approx(2.0, abs=1e-12)
    # Hard rows that contradict each other: failure, reported, NaN twist.
    failed = solve_qp(A, b, G, h, soft=np.zeros(3))
    assert failed.failed and np.all(np.isnan(failed.V))


def test_rank_deficient_objective_takes_the_ridge():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(3, 6))  # rank 3
    b = rng.normal(size=3)
    result = solve_qp(A, b)
    assert result.status & QP_RIDGE
    assert np.all(np.isfinite(result.V))
    # The ridge's solution tends to the minimum-norm least-squares solution.
    assert np.allclose(result.V, -np.linalg.pinv(A) @ b, atol=1e-6)


def test_non_finite_input_fails_loudly():
    A = np.eye(6)
    b = np.ones(6)
    b[2] = np.nan
    result = solve_qp(A, b)
    assert result.failed and np.all(np.isnan(result.V))


@pytest.mark.parametrize("solver_name", ["osqp", "clarabel"])
def test_agrees_with_drake_solvers(solver_name):
    from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions

    solver = OsqpSolver() if solver_name == "osqp" else ClarabelSolver()
    options = SolverOptions()
    tight = ({"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": 1, "max_iter": 100000} if solver_name == "osqp"
             else {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12})
    for key, value in tight.items():
        options.SetOption(solver.solver_id(), key, value)
    rng = np.random.default_rng(6)
    worst = 0.0
    for _ in range(30):
        A, b, G, h = _problem(rng)
        ours = solve_qp(A, b, G, h)
        prog = MathematicalProgram()
        V = prog.NewContinuousVariables(6, "V")
        prog.AddQuadraticCost(A.T @ A, A.T @ b, V, is_convex=True)
        prog.AddLinearConstraint(G, np.full(len(h), -np.inf), h, V)
        theirs = solver.Solve(prog, None, options)
        assert theirs.is_success()
        worst = max(worst, np.abs(theirs.GetSolution(V) - ours.V).max() / (1.0 + np.abs(ours.V).max()))
    assert worst <= (1e-12 if solver_name == "osqp" else 1e-9)  # measured: 1e-15, 2e-11


def test_the_qp_from_the_laws_factor_equals_the_qp_from_qr():
    """core.qp.solve_factored_qp (the constrained laws' path when ΛJ has full rank: R from the L D Lᵀ factor of
    the normal equations, y₀ = R V_u) against solve_least_squares_qp (R from the QR of A): the same active set,
    status and relaxation, the twist to 1e-9, on feasible problems and on infeasible ones (relaxed)."""
    from drakevs.core.linalg import cholesky_factor, cholesky_solve
    from drakevs.core.qp import qp_scratch_size, solve_factored_qp
    rng = np.random.default_rng(4)
    relaxed = active = 0
    for trial in range(300):
        A, b, G, h = _problem(rng, m=int(rng.integers(6, 25)), k=int(rng.integers(1, 40)))
        if trial % 4 == 3:  # some bounds moved past the others: infeasible, relaxed
            h = h - rng.uniform(0.0, 2.0, size=h.size) * (rng.uniform(size=h.size) < 0.3)
        soft = np.ones(h.size)
        reference = solve_qp(A, b, G, h, soft=soft)
        F, V = np.zeros((6, 6)), np.zeros(6)
        assert cholesky_factor(A.T @ A, F)
        cholesky_solve(F, -(A.T @ b), V)
        warm, lam = np.zeros(h.size, dtype=np.int64), np.zeros(h.size)
        status, relaxation, _ = solve_factored_qp(F, G, h, soft, 1e6, warm, V, lam,
                                                  np.empty(qp_scratch_size(0, 6, h.size)))
        assert status == reference.status
        assert np.array_equal(warm.astype(bool), reference.active)
        scale = max(1.0, np.abs(reference.V).max())
        assert np.abs(V - reference.V).max() <= 1e-9 * scale
        assert relaxation == pytest.approx(reference.relaxation, rel=1e-7, abs=1e-12)
        relaxed += bool(status & QP_RELAXED)
        active += bool(warm.any())
    assert relaxed >= 20 and active >= 100
