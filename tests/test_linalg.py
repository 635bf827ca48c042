"""core.linalg, the one 6x6 solver: against numpy on random SPD matrices of every conditioning, and its refusals."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drakevs.core.jit import njit
from drakevs.core.linalg import cholesky_factor, cholesky_solve, spd_rank_ok


@njit
def _solve(A, b):
    L, x = np.zeros((6, 6)), np.zeros(6)
    if not cholesky_factor(A, L):
        return False, False, L, x
    cholesky_solve(L, b, x)
    return True, spd_rank_ok(L, 1e-12), L, x


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), log_condition=st.floats(0.0, 10.0))
def test_solves_random_spd_systems_as_numpy_does(seed, log_condition):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    eig = np.logspace(0.0, -log_condition, 6) * 10.0 ** rng.uniform(-3, 3)
    A = (Q * eig) @ Q.T
    A = 0.5 * (A + A.T)
    b = rng.normal(size=6)
    ok, rank_ok, L, x = _solve(np.tril(A) + np.triu(np.full((6, 6), np.nan), 1), b)  # only the lower triangle read
    assert ok and rank_ok
    np.testing.assert_allclose(np.tril(L) @ np.tril(L).T, A, rtol=0, atol=1e-13 * eig.max())
    x_ref = np.linalg.solve(A, b)
    assert np.linalg.norm(x - x_ref) <= 1e-15 * 10.0 ** log_condition * 50 * np.linalg.norm(x_ref)


def test_refuses_indefinite_and_nan_and_flags_rank_deficiency():
    rng = np.random.default_rng(1)
    M = rng.normal(size=(6, 6))
    assert not _solve(-(M @ M.T) - np.eye(6), np.ones(6))[0]
    A = M @ M.T + np.eye(6)
    A[3, 2] = np.nan
    assert not _solve(A, np.ones(6))[0]
    J = rng.normal(size=(5, 6))  # rank 5: J^T J + a round-off floor
    ok, rank_ok, _, _ = _solve(J.T @ J + 1e-14 * np.eye(6), np.ones(6))
    assert ok and not rank_ok
