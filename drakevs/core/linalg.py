"""The one small dense solver of the project: Cholesky factor and solve of a symmetric positive definite 6 x 6
matrix (the law's normal equations (ΛJ)ᵀΛJ and TwistToJoints' J Jᵀ), compiled by numba. The size is a constant so
that the compiler unrolls the loops (~1.6x faster than the same loops over A.shape[0]).

    ok = cholesky_factor(A, L)      # L Lᵀ = A (L lower, 6 x 6); False if a pivot is not positive (A not SPD)
    cholesky_solve(L, b, x)         # x = A⁻¹ b from that L (b and x may be the same array)
    spd_rank_ok(L, tolerance)       # smallest pivot² > tolerance · largest pivot² (a scale-free rank test)

Only the lower triangle of A is read; L's upper triangle is left as it was.
"""
from __future__ import annotations

import math

from drakevs.core.jit import njit

SIZE = 6


@njit(inline=True)
def cholesky_factor(A, L):
    """L Lᵀ = A for symmetric A (6, 6) (lower triangle read); returns False at a non-positive pivot."""
    for i in range(SIZE):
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
    for i in range(SIZE):  # L y = b
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * x[k]
        x[i] = acc / L[i, i]
    for i in range(SIZE - 1, -1, -1):  # Lᵀ x = y
        acc = x[i]
        for k in range(i + 1, SIZE):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]


@njit(inline=True)
def spd_rank_ok(L, tolerance):
    """Whether the factored matrix is far from singular: min pivot² > tolerance · max pivot² (pivots = diag L,
    so the ratio is that of the extreme eigenvalue bounds of A, independent of A's scale)."""
    lo = hi = L[0, 0]
    for i in range(1, SIZE):
        lo = min(lo, L[i, i])
        hi = max(hi, L[i, i])
    return lo * lo > tolerance * hi * hi
