"""The one small dense solver of the project: Cholesky factor and solve of a symmetric positive definite n x n
matrix (n = 6 in practice: the law's normal equations (ΛJ)ᵀΛJ and TwistToJoints' J Jᵀ), compiled by numba.

    ok = cholesky_factor(A, L)      # L Lᵀ = A (L lower, n x n); False if a pivot is not positive (A not SPD)
    cholesky_solve(L, b, x)         # x = A⁻¹ b from that L (b and x may be the same array)
    spd_rank_ok(L, tolerance)       # smallest pivot² > tolerance · largest pivot² (a scale-free rank test)

Only the lower triangle of A is read; L's upper triangle is left as it was.
"""
from __future__ import annotations

import math

from drakevs.core.jit import njit


@njit(inline=True)
def cholesky_factor(A, L):
    """L Lᵀ = A for symmetric A (n, n) (lower triangle read); returns False at a non-positive pivot."""
    n = A.shape[0]
    for i in range(n):
        for j in range(i + 1):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if not acc > 0.0:  # NaN too
                    return False
                L[i, i] = math.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    return True


@njit(inline=True)
def cholesky_solve(L, b, x):
    """x = (L Lᵀ)⁻¹ b: forward then back substitution (x may be b)."""
    n = L.shape[0]
    for i in range(n):  # L y = b
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * x[k]
        x[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):  # Lᵀ x = y
        acc = x[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]


@njit(inline=True)
def spd_rank_ok(L, tolerance):
    """Whether the factored matrix is far from singular: min pivot² > tolerance · max pivot² (pivots = diag L,
    so the ratio is that of the extreme eigenvalue bounds of A, independent of A's scale)."""
    lo = hi = L[0, 0]
    for i in range(1, L.shape[0]):
        lo = min(lo, L[i, i])
        hi = max(hi, L[i, i])
    return lo * lo > tolerance * hi * hi
