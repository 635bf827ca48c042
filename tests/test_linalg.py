"""core.linalg, the 6x6 solvers: against numpy on random SPD matrices of every conditioning, and its refusals; the
pseudo-inverse solve against numpy.linalg.pinv on random matrices of every rank and shape."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drakevs.core.jit import njit
from drakevs.core.linalg import cholesky_factor, cholesky_solve, pseudo_inverse_solve, spd_rank_ok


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
    unit_lower, pivots = np.tril(L, -1) + np.eye(6), 1.0 / np.diag(L)  # L's diagonal holds 1/D
    np.testing.assert_allclose((unit_lower * pivots) @ unit_lower.T, A, rtol=0, atol=1e-13 * eig.max())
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


@njit
def _pinv_solve(M, y):
    V, x = np.zeros((6, 6)), np.zeros(6)
    pseudo_inverse_solve(M, M.shape[0], y, x, V)
    return x


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rows=st.integers(1, 40), rank=st.integers(0, 6),
       log_scale=st.floats(-6.0, 6.0), log_condition=st.floats(0.0, 8.0))
def test_pseudo_inverse_solve_equals_numpy_pinv(seed, rows, rank, log_scale, log_condition):
    """x = M⁺ y for m x 6 matrices of any rank (exactly deficient ones included), scale and conditioning."""
    rng = np.random.default_rng(seed)
    U, _, Wt = np.linalg.svd(rng.normal(size=(rows, 6)), full_matrices=False)  # U (m, p), p = min(m, 6)
    k = min(rank, U.shape[1])
    sigma = np.zeros(U.shape[1])
    sigma[:k] = np.logspace(0.0, -log_condition, k) * 10.0 ** log_scale
    M = (U * sigma) @ Wt
    y = rng.normal(size=rows)
    x_ref = np.linalg.pinv(M) @ y
    x = _pinv_solve(M.copy(), y)
    scale = np.linalg.norm(y) / sigma[:k].min() if k else 1.0
    assert np.linalg.norm(x - x_ref) <= 1e-12 * 10.0 ** log_condition * max(scale, 1e-300) + 1e-300


def test_pseudo_inverse_solve_of_zero_rows_is_zero():
    assert np.all(_pinv_solve(np.zeros((3, 6)), np.ones(3)) == 0.0)
    assert np.all(_pinv_solve(np.zeros((0, 6)), np.zeros(0)) == 0.0)
