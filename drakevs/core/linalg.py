"""The small dense solvers of the project, compiled by numba: the square-root-free Cholesky factorisation
A = L D Lᵀ and solve of a symmetric positive definite 6 x 6 matrix (the law's normal equations (ΛJ)ᵀΛJ and
TwistToJoints' J Jᵀ), and the least-squares solution x = M⁺ y of an m x 6 matrix when those equations are
singular. The size is a constant so that the compiler unrolls the loops. None of them allocates: the batch
engine's loop, which calls them, is compiled without numba's reference counting (core.jit.njit_uncounted).

    ok = cholesky_factor(A, F)      # A = L D Lᵀ into F (6 x 6); False if a pivot D_j is not positive (A not SPD)
    cholesky_solve(F, b, x)         # x = A⁻¹ b from that F (b and x may be the same array)
    spd_rank_ok(F, tolerance)       # smallest pivot > tolerance · largest pivot (a scale-free rank test)
    pseudo_inverse_solve(M, m, y, x, V)   # x = M⁺ y over M's first m rows (M is overwritten; V (6, 6) scratch)
    orthogonal_columns(M, m, V); apply_pseudo_inverse(M, m, V, rcond, y, x)   # the same in two steps, any rcond

F holds the unit lower factor L below its diagonal, 1/D_j on it and L D above it (F[k, j] = L[j, k]·D_k, k < j).
Only the lower triangle of A is read. Without square roots and with the pivots inverted once, the factor and the
solve divide six times in all, which keeps a control step's chain of dependent operations short.
"""
from __future__ import annotations

import math

from drakevs.core.jit import njit

SIZE = 6


@njit(inline=True)
def cholesky_factor(A, F):
    """A = L D Lᵀ for symmetric A (6, 6) (lower triangle read) into F (module docstring); returns False at a
    non-positive pivot (NaN too)."""
    for i in range(SIZE):
        for j in range(i + 1):
            acc = A[i, j]
            for k in range(j):
                acc -= F[i, k] * F[k, j]  # L[i, k] · (L[j, k] D_k)
            if i == j:
                if not acc > 0.0:
                    return False
                F[i, i] = 1.0 / acc
            else:
                F[j, i] = acc  # L[i, j] D_j
                F[i, j] = acc * F[j, j]
    return True


@njit(inline=True)
def cholesky_solve(F, b, x):
    """x = (L D Lᵀ)⁻¹ b: L y = b, then Lᵀ x = D⁻¹ y (x may be b)."""
    for i in range(SIZE):
        acc = b[i]
        for k in range(i):
            acc -= F[i, k] * x[k]
        x[i] = acc
    for i in range(SIZE - 1, -1, -1):
        acc = x[i] * F[i, i]
        for k in range(i + 1, SIZE):
            acc -= F[k, i] * x[k]
        x[i] = acc


@njit(inline=True)
def spd_rank_ok(F, tolerance):
    """Whether the factored matrix is far from singular: min D_j > tolerance · max D_j (the ratio bounds that of
    A's extreme eigenvalues, independent of A's scale); F's diagonal holds 1/D_j."""
    lo = hi = F[0, 0]
    for i in range(1, SIZE):
        lo = min(lo, F[i, i])
        hi = max(hi, F[i, i])
    return lo > tolerance * hi


PINV_RCOND = 1e-15  # singular values at or below PINV_RCOND · σ_max count as zero (numpy.linalg.pinv's default)


@njit(inline=True)
def pseudo_inverse_solve(M, m, y, x, V):
    """x (6,) = M⁺ y, the minimum-norm least-squares solution over the first m rows of M (≥ m, 6) and y (m,), with
    the singular values at or below PINV_RCOND · σ_max dropped (`orthogonal_columns`, `apply_pseudo_inverse`). M is
    overwritten (its columns end as U Σ); V (6, 6) scratch."""
    orthogonal_columns(M, m, V)
    apply_pseudo_inverse(M, m, V, PINV_RCOND, y, x)


@njit(inline=True)
def orthogonal_columns(M, m, V):
    """M V = U Σ over the first m rows of M (≥ m, 6), in place, V (6, 6) orthogonal: one-sided Jacobi (Hestenes),
    plane rotations of M's column pairs, accumulated in V, until the columns are orthogonal. Then M's column j has
    the norm σ_j, the j-th singular value, and M⁺ = Σ_j V_j (M_j)ᵀ / σ_j²."""
    for i in range(SIZE):
        for j in range(SIZE):
            V[i, j] = 1.0 if i == j else 0.0
    for _ in range(64):  # sweeps; each converges quadratically once the columns are nearly orthogonal
        rotated = False
        for p in range(SIZE - 1):
            for q in range(p + 1, SIZE):
                alpha = beta = gamma = 0.0
                for k in range(m):
                    alpha += M[k, p] * M[k, p]
                    beta += M[k, q] * M[k, q]
                    gamma += M[k, p] * M[k, q]
                if not abs(gamma) > 1e-15 * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for k in range(m):
                    a, b = M[k, p], M[k, q]
                    M[k, p], M[k, q] = c * a - s * b, s * a + c * b
                for k in range(SIZE):
                    a, b = V[k, p], V[k, q]
                    V[k, p], V[k, q] = c * a - s * b, s * a + c * b
        if not rotated:
            break


@njit(inline=True)
def apply_pseudo_inverse(M, m, V, rcond, y, x):
    """x (6,) = M⁺ y from `orthogonal_columns`' M (its first m rows) and V, over the singular values σ_j above
    rcond · σ_max; y (m,) (any strides)."""
    sigma_max = 0.0
    for j in range(SIZE):
        norm2 = 0.0
        for k in range(m):
            norm2 += M[k, j] * M[k, j]
        sigma_max = max(sigma_max, math.sqrt(norm2))
    for i in range(SIZE):
        x[i] = 0.0
    for j in range(SIZE):
        norm2 = dot = 0.0
        for k in range(m):
            norm2 += M[k, j] * M[k, j]
            dot += M[k, j] * y[k]
        if math.sqrt(norm2) > rcond * sigma_max:
            for i in range(SIZE):
                x[i] += dot / norm2 * V[i, j]
