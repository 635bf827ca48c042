"""Stability of the loop that ran (docs/stability.md, paper §3.2), streamed one control step at a time.

At control step k the controller holds its error ê, its interaction matrix Ĵ and the row weights Λ, and commands
V_cmd = −μ Ĵ_h⁺ Λê with Ĵ_h = ΛĴ. The camera does not necessarily execute V_cmd: it executes V_exec = M V_cmd,
with M the hand-eye adjoint Ad(X_CM) under a mount error, the realised camera twist of a robot (DiffIK scaling,
joint tracking; see `robot_map`), and, under latency, the command of d periods ago. What the controller measures
changes at ê̇ = J V_exec, J its true interaction (built from the true pose and depths, times the measurement
gains of wrong intrinsics), so d(Λê)/dt = −μ J_h M Ĵ_h⁺ (Λê) + Λ̇ê with J_h = ΛJ. With more than six rows
J_h M Ĵ_h⁺ has rank ≤ 6 and cannot be positive definite (the paper's Eq. 35 cannot hold literally); the local
sufficient condition checked is that the 6x6 sym(Ĵ_h⁺ J_h M) is positive definite (Chaumette & Hutchinson 2006).

Under latency the static condition is only a heuristic: the twist applied now was computed from an older error.
The delay-aware check is the frozen-time discrete loop: for every eigenvalue λ of Ĵ_h⁺ J_h M the mode obeys
x_k+1 = x_k − μ h λ x_k−d, stable iff every root of z^(d+1) − z^d + μhλ = 0 lies inside the unit circle;
`loop_spectral_radius` is the largest root modulus (< 1: the frozen loop decays; d = 0 includes the sampling).

One compiled step per task (`stability_step_one`: the controller's and the true stack written by the control
step's own writers, core.step; then `quantities_one` and `fold_one`) serves the runner (a log's steps, in order)
and the batch engine (B tasks a step): each quantity has one definition. Memory: `StabilityAccumulator` keeps
one state row per run (running statistics, O(rows)) and, optionally, QUANTITIES floats per step; the m x m matrix
J_h M Ĵ_h⁺ is never formed: its symmetric part is evaluated on the span of 12 columns (`_rows_range_and_radius`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drakevs.core.camera import Intrinsics, view_into
from drakevs.core.features import RowLayout, interaction_code
from drakevs.core.jit import compiled_array, njit
from drakevs.core.law import FULL_STACK
from drakevs.core.linalg import apply_pseudo_inverse, cholesky_factor, cholesky_solve, orthogonal_columns, spd_rank_ok
from drakevs.core.se3 import compose_into, inverse, log_twist, make_pose
from drakevs.core.step import _desired_stack_into, _mix_into, _stack_into

STABILITY_METRIC_NAMES = ("lyapunov_decrease_fraction", "min_stability_eig", "stability_applicable")
RANK_RCOND = 1e-10  # singular values below this fraction of the largest count as zero
NORMAL_TOLERANCE = 1e-6  # Ĵ_h⁺ by the normal equations when min D_j > this · max D_j (A = L D Lᵀ), else by the SVD
_STILL_DISPLACEMENT = 1e-9  # robot_map: a commanded displacement below this (× scale) per period is no motion
_FULL_RECORD = FULL_STACK.record  # every row of RowLayout (the compiled code reads it as a constant)


@dataclass
class StabilityAnalysis:
    """Per-step series of one run (first axis: the T control steps) and a JSON-ready summary.

    eig_6x6 (T, 6): ascending eigenvalues of sym(Ĵ_h⁺ J_h M); min_eig (T,) their minimum; holds (T,) min_eig > 0.
    rows_eig_min / rows_eig_max (T,): extreme eigenvalues of sym(J_h M Ĵ_h⁺) over the active rows (Eq. 35).
    n_active (T,): rows with non-zero weight; rank (T,), condition (T,): of Ĵ_h.
    L (T,): ½‖Λê‖² of the controller's error; L_true (T,): with the true error; L_decreased (T-1,): L_k+1 < L_k.
    weight_rate_term (T,): êᵀΛ̇Λê; main_term (T,): êᵀΛ²J V_exec (the kept term, along the executed twist);
    weight_rate_ratio (T,): |first| / |second| (NaN at the last step, where Λ̇ has no forward difference).
    loop_spectral_radius (T,): of the frozen discrete loop with the run's delay (module docstring).
    unsettled (T,): the step is before the run settles (what the Lyapunov decrease is counted over).
    """

    t: np.ndarray
    eig_6x6: np.ndarray
    min_eig: np.ndarray
    holds: np.ndarray
    rows_eig_min: np.ndarray
    rows_eig_max: np.ndarray
    n_active: np.ndarray
    rank: np.ndarray
    condition: np.ndarray
    L: np.ndarray
    L_true: np.ndarray
    L_decreased: np.ndarray
    weight_rate_term: np.ndarray
    main_term: np.ndarray
    weight_rate_ratio: np.ndarray
    loop_spectral_radius: np.ndarray
    unsettled: np.ndarray
    summary: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)

    def per_step(self) -> dict:
        """The per-step arrays by name (for JSON or CSV)."""
        return {k: getattr(self, k) for k in ("t", "min_eig", "holds", "rows_eig_min", "rows_eig_max", "n_active",
                                              "rank", "condition", "L", "L_true", "weight_rate_term", "main_term",
                                              "weight_rate_ratio", "loop_spectral_radius", "unsettled")}


# ---------------------------------------------------------------- the truth, gains, executed maps

def stability_goal(xy_des, Z_des, points_W, X_WC_desired):
    """The per-task arrays stability_step_one reads, leading axis B: the controller's goal [x*0, y*0, x*1, ...,
    Z*0, ...] (B, 3N) from xy_des (B, N, 2), Z_des (B, N); the true points_W (B, N, 3), X_CdesW = X_WC*⁻¹ (B, 4, 4)
    and the true goal (B, 3N), the normalised view from X_WC_desired (B, 4, 4)."""
    points_W = compiled_array(points_W)
    B, n = points_W.shape[:2]
    goal_true = np.empty((B, 3 * n))
    _true_goals(compiled_array(X_WC_desired), points_W, goal_true)
    goal = np.concatenate([np.reshape(xy_des, (B, 2 * n)), np.reshape(Z_des, (B, n))], axis=1)
    return goal, points_W, compiled_array(inverse(X_WC_desired)), goal_true


@njit
def _true_goals(X_WC, points_W, goal):
    n = points_W.shape[1]
    xy = np.empty((n, 2))
    for b in range(X_WC.shape[0]):
        _true_view_into(X_WC[b], points_W[b], xy, goal[b, 2 * n:])
        for i in range(n):
            goal[b, 2 * i], goal[b, 2 * i + 1] = xy[i, 0], xy[i, 1]


def measurement_gains(n_points: int, intrinsics: Intrinsics, intrinsics_estimate: Intrinsics | None):
    """∂ê/∂e per row (3N+6,): the controller's point error is (f/f̂)·(true error) under wrong intrinsics.

    x̂ = (u − ĉx)/f̂x = (fx/f̂x)·x + const, so x̂ − x̂* = (fx/f̂x)(x − x*): the true Jacobian of what the controller
    measures is this gain times the true interaction row. Depth and pose rows come from the true depths/pose.
    """
    g = np.ones(RowLayout(n_points).size)
    if intrinsics_estimate is not None:
        g[RowLayout(n_points).points] = np.tile([intrinsics.fx / intrinsics_estimate.fx,
                                                 intrinsics.fy / intrinsics_estimate.fy], n_points)
    return g


def executed_twists(X_WC: np.ndarray, period: float) -> np.ndarray:
    """The twist each step actually executed (T-1, 6), in the camera frame: log(X_k⁻¹ X_k+1) / h.

    What moved the features between two control instants, whatever moved the camera (a robot's DiffIK and
    joint loop, a mount error, a delay); on the free camera it equals the applied twist to rounding.
    """
    X = np.asarray(X_WC, dtype=float)
    return log_twist(inverse(X[:-1]) @ X[1:]) / period


def robot_map(V_asked: np.ndarray, V_real: np.ndarray, length_scale: float = 1.0, period: float = 1.0):
    """The 6x6 map M (..., 6, 6) a robot applied, from the twist it was asked for and the one it realised.

    M = s·I + r·aᵀ/‖a‖² with a = V_asked, s = aᵀb/‖a‖², r = b − s·a (b = V_real): M a = b exactly. It is s·I when
    the robot only scaled the twist (DiffIK keeps the direction when a velocity limit binds), I when it tracked
    it, and the smallest rank-one correction of s·I otherwise. Steps asked to move less than 1 nm·scale are I.
    """
    a = np.asarray(V_asked, dtype=float)
    b = np.asarray(V_real, dtype=float)
    aa = np.einsum("...i,...i->...", a, a)
    moving = np.sqrt(aa) * period > _STILL_DISPLACEMENT * length_scale
    safe = np.where(moving, aa, 1.0)
    s = np.where(moving, np.einsum("...i,...i->...", a, b) / safe, 1.0)
    r = np.where(moving[..., None], b - s[..., None] * a, 0.0)
    return s[..., None, None] * np.eye(6) + r[..., :, None] * a[..., None, :] / safe[..., None, None]


# ---------------------------------------------------------------- the step's eigenvalues (compiled)

@njit(inline=True)
def _symmetric_eigenvalues(S, n, d, e):
    """Ascending eigenvalues d[:n] of the symmetric S[:n, :n] (destroyed; e (n,) scratch): Householder
    tridiagonalisation, then the implicit QL iteration with Wilkinson shifts (the textbook's tred2 and tqli)."""
    for k in range(n - 2):  # reflect S[k+1:, k] onto its first entry, in place: v = S[k+1:, k]
        norm2 = 0.0
        for i in range(k + 1, n):
            norm2 += S[i, k] * S[i, k]
        norm, x0 = math.sqrt(norm2), S[k + 1, k]
        if norm == 0.0:
            e[k] = 0.0
            continue
        e[k] = -norm if x0 >= 0 else norm
        S[k + 1, k] = x0 - e[k]
        scale = 1.0 / (norm * (norm + abs(x0)))  # 2 / vᵀv
        vp = 0.0  # p = scale · A v, then q = p − (scale/2 · vᵀp) v, A −= v qᵀ + q vᵀ (A = S[k+1:, k+1:])
        for i in range(k + 1, n):
            acc = 0.0
            for j in range(k + 1, n):
                acc += S[i, j] * S[j, k]
            d[i] = scale * acc
            vp += S[i, k] * d[i]
        for i in range(k + 1, n):
            d[i] -= 0.5 * scale * vp * S[i, k]
        for i in range(k + 1, n):
            for j in range(k + 1, n):
                S[i, j] -= S[i, k] * d[j] + d[i] * S[j, k]
    for i in range(n):
        d[i] = S[i, i]
    if n >= 2:
        e[n - 2] = S[n - 1, n - 2]
    e[n - 1] = 0.0
    for l in range(n):  # e[i] couples d[i] and d[i + 1]
        for _ in range(40):
            m = l
            while m < n - 1 and abs(e[m]) > 1e-16 * (abs(d[m]) + abs(d[m + 1])):
                m += 1
            if m == l:
                break
            g = (d[l + 1] - d[l]) / (2.0 * e[l])
            r = math.sqrt(g * g + 1.0)
            g = d[m] - d[l] + e[l] / (g + (r if g >= 0 else -r))
            s = c = 1.0
            p = 0.0
            i = m - 1
            while i >= l:
                f, b = s * e[i], c * e[i]
                r = math.sqrt(f * f + g * g)
                e[i + 1] = r
                if r == 0.0:  # underflow: deflate and start again
                    d[i + 1] -= p
                    e[m] = 0.0
                    break
                s, c = f / r, g / r
                g = d[i + 1] - p
                r = (d[i] - g) * s + 2.0 * c * b
                p = s * r
                d[i + 1] = g + p
                g = c * r - b
                i -= 1
            if i < l:
                d[l] -= p
                e[l] = g
                e[m] = 0.0
    for i in range(1, n):  # insertion sort
        x, j = d[i], i - 1
        while j >= 0 and d[j] > x:
            d[j + 1] = d[j]
            j -= 1
        d[j + 1] = x


# ---------------------------------------------------------------- one step of one task (compiled)

# A step's quantities, one float row (also the per-step series): the 6 ascending eigenvalues of sym(Ĵ_h⁺J_hM), the
# extreme eigenvalues of sym(J_hMĴ_h⁺) over the active rows, the active rows, rank and condition number of Ĵ_h
# (inf when rank < 6), L, L_true, the kept term êᵀΛ²J V_exec, the frozen loop's spectral radius, unsettled, t, and
# the previous step's neglected term êᵀΛ̇Λê and its ratio to the kept one (known once this step arrives).
(_EIG, _ROWS_MIN, _ROWS_MAX, _N_ACTIVE, _RANK, _CONDITION, _L, _L_TRUE, _MAIN, _RADIUS, _UNSETTLED_FLAG, _T,
 _NEGLECTED, _RATIO) = (0, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18)
QUANTITIES = 19
# A run's running statistics, one float row, followed by the previous step's masked error and weights (2R).
(_STEPS, _MIN_EIG, _MIN_EIG_T, _MAX_EIG, _FAILS, _FIRST_FAIL_T, _MIN_RANK, _MAX_RADIUS, _RADIUS_FAILS, _PREV_L,
 _PREV_T, _PREV_MAIN, _DEC, _PAIRS, _DESCENT, _MOVING, _DEC_COUNTED, _PAIRS_COUNTED, _DESCENT_COUNTED,
 _MOVING_COUNTED, _UNSETTLED_STEPS, _PREV_UNSETTLED, _NEGLECTED_SUM, _KEPT_SUM, _MAX_RATIO, _MAX_RATIO_T,
 _WEIGHTS_VARY, _DOMINANT, _RATIO_STEPS) = range(29)
_STATE = 29
# params: [μh, the delay d (periods), full (1: also the rows range and the loop radius, LAPACK; 0: the metrics' and
# the cheap summary quantities only), running only (1: no per-step series is kept, so a step whose eigenvalues
# cannot change the running statistics is not decomposed: `_inside`)].
_GAIN_PERIOD, _DELAY, _FULL, _RUNNING_ONLY = 0, 1, 2, 3


def new_state(n_runs: int, n_rows: int) -> np.ndarray:
    """The state rows (n_runs, 29 + 2 n_rows) of runs that have seen no step."""
    state = np.zeros((n_runs, _STATE + 2 * n_rows))
    state[:, [_MIN_EIG, _MIN_EIG_T, _MAX_EIG, _FIRST_FAIL_T, _PREV_L, _PREV_T, _PREV_MAIN, _MAX_RATIO,
              _MAX_RATIO_T]] = [np.inf, np.nan, -np.inf, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan]
    state[:, _MIN_RANK] = 6
    return state


def scratch(n_rows: int):
    """The scratch (work, rows) of `stability_step_one` for stacks of n_rows rows (one pair per thread)."""
    return np.zeros(4 * n_rows + 6), np.zeros((6 * n_rows + 24, 6))


@njit
def quantities_one(e_hat, J_hat, J_true, w, M, e_true, V, params, state, q, work, rows):
    """The step's quantities q (QUANTITIES,) of one task (module docstring) from its stacks: e_hat, e_true (R,),
    J_hat, J_true (R, 6) (J_true the true rate of e_hat), w (R,) the weights, M (6, 6), V (6,) the executed twist
    (NaN: the kept term is NaN); state: the run's state row (read only); work (6,) and rows (2R + 24, 6) scratch.
    Rows with weight 0 or NaN drop out (they may hold NaN).

    With params running-only, where every eigenvalue lies strictly between max(0, the running minimum) and the
    running maximum (`_inside`), the step changes none of the running statistics that depend on them (minimum,
    maximum, failures): q's eigenvalues are then [inf, NaN, NaN, NaN, NaN, −inf], which `fold_one` folds as such.

    P = Ĵ_h⁺ J_h M from the normal equations by the law's Cholesky (core.linalg) unless they are ill-conditioned
    (NORMAL_TOLERANCE), else by core.linalg's one-sided Jacobi SVD with the singular values at most
    RANK_RCOND · σ_max dropped. The rank, condition number, rows range and loop radius are left NaN
    (`full_quantities_one` adds them). Allocates nothing (the batch engine's loop runs it without numba's
    reference counting).
    """
    R = w.shape[0]
    A, B = rows[:R], rows[R:2 * R]  # Ĵ_h and J_h M over the active rows
    P, S = rows[2 * R:2 * R + 6], rows[2 * R + 6:2 * R + 12]
    m, finite = _active_rows(J_hat, J_true, w, M, A, B)
    L = L_true = main = 0.0
    for i in range(R):
        wi = w[i]
        if wi != 0 and math.isfinite(wi):
            we, wet = wi * e_hat[i], wi * e_true[i]
            L += we * we
            L_true += wet * wet
            for c in range(6):
                main += wi * we * J_true[i, c] * V[c]
    q[_N_ACTIVE], q[_L], q[_L_TRUE], q[_MAIN] = m, 0.5 * L, 0.5 * L_true, main
    q[_ROWS_MIN] = q[_ROWS_MAX] = q[_RADIUS] = q[_RANK] = q[_CONDITION] = math.nan
    if not finite:  # an active row is not finite
        q[_EIG:_EIG + 6] = math.nan
        return
    G, F = rows[2 * R + 12:2 * R + 18], rows[2 * R + 18:2 * R + 24]  # scratch
    if not _normal_solve(A, B, m, P, G, F):
        _pseudo_inverse_product(A, B, m, P, G, work[:6])
    for r in range(6):
        for c in range(6):
            S[r, c] = 0.5 * (P[r, c] + P[c, r])
    if params[_RUNNING_ONLY] > 0 and _inside(S, max(0.0, state[_MIN_EIG]), state[_MAX_EIG], G, F):
        q[_EIG:_EIG + 6] = math.nan
        q[_EIG], q[_EIG + 5] = math.inf, -math.inf
        return
    _symmetric_eigenvalues(S, 6, q[_EIG:_EIG + 6], work[:6])


@njit(inline=True)
def _pseudo_inverse_product(A, B, m, P, V, x):
    """P = A⁺B over the first m rows of A and B (A overwritten), the singular values at most RANK_RCOND · σ_max
    dropped (core.linalg); V (6, 6) and x (6,) scratch."""
    orthogonal_columns(A, m, V)
    for c in range(6):
        apply_pseudo_inverse(A, m, V, RANK_RCOND, B[:m, c], x)
        for r in range(6):
            P[r, c] = x[r]


@njit
def full_quantities_one(J_hat, J_true, w, M, params, q, rows):
    """q's rank and condition number of Ĵ_h, the extreme eigenvalues of sym(J_hMĴ_h⁺) over the active rows and
    the frozen loop's spectral radius (~100 µs in all), after `quantities_one` on the same arguments (its P is
    read from `rows`) and before `fold_one`: the runner's full analysis. Ĵ_h's singular values σ_j and Ĵ_h⁺ come
    from core.linalg's SVD (Ĵ_h V = U Σ: Ĵ_h⁺ = Σ_j V_j (U Σ)_jᵀ / σ_j² over σ_j > RANK_RCOND · σ_max). Allocates."""
    R = w.shape[0]
    A, B, P, V = rows[:R], rows[R:2 * R], rows[2 * R:2 * R + 6], rows[2 * R + 6:2 * R + 12]
    m, finite = _active_rows(J_hat, J_true, w, M, A, B)
    if not finite:
        return
    _orthogonal_columns_call(A, m, V)
    norm2 = np.zeros(6)  # σ_j²
    largest, smallest = 0.0, math.inf
    for j in range(6):
        for i in range(m):
            norm2[j] += A[i, j] * A[i, j]
        largest, smallest = max(largest, norm2[j]), min(smallest, norm2[j])
    pinv, rank = np.zeros((6, m)), 0
    for j in range(6):
        if norm2[j] > RANK_RCOND * RANK_RCOND * largest:
            rank += 1
            for r in range(6):
                for i in range(m):
                    pinv[r, i] += V[r, j] * A[i, j] / norm2[j]
    q[_RANK] = rank
    if m:
        q[_CONDITION] = math.sqrt(largest / smallest) if rank == 6 else math.inf
    _rows_range_and_radius(np.ascontiguousarray(B[:m]), pinv, P, params, q)


@njit
def _orthogonal_columns_call(A, m, V):
    """core.linalg.orthogonal_columns as a call: not compiled into full_quantities_one once more."""
    orthogonal_columns(A, m, V)


@njit(inline=True)
def _inside(S, lo, hi, A, F):
    """Whether every eigenvalue of the symmetric S (6, 6) lies in (lo, hi): S − lo·I and hi·I − S both have an
    L D Lᵀ factorization with positive pivots (core.linalg). False where a bound is not finite or S holds a NaN.
    In floating point this proves the eigenvalues above lo − ε and below hi + ε, ε ~ 1e-15 ‖S‖: a running minimum
    may be missed by that much. A, F (6, 6) scratch."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return False
    for r in range(6):
        for c in range(6):
            A[r, c] = S[r, c] - (lo if r == c else 0.0)
    if not cholesky_factor(A, F):
        return False
    for r in range(6):
        for c in range(6):
            A[r, c] = (hi if r == c else 0.0) - S[r, c]
    return cholesky_factor(A, F)


@njit(inline=True)
def _active_rows(J_hat, J_true, w, M, A, B):
    """A = Ĵ_h = ΛĴ and B = J_h M = ΛJM over the active rows (weight non-zero and finite), in order; returns
    (their number m, whether they are finite)."""
    identity = True
    for k in range(6):
        for c in range(6):
            identity &= M[k, c] == (1.0 if k == c else 0.0)
    m = 0
    total = 0.0
    for i in range(w.shape[0]):
        wi = w[i]
        if wi == 0 or not math.isfinite(wi):
            continue
        for c in range(6):
            acc = J_true[i, c]
            if not identity:
                acc = 0.0
                for k in range(6):
                    acc += J_true[i, k] * M[k, c]
            A[m, c], B[m, c] = wi * J_hat[i, c], wi * acc
            total += A[m, c] + B[m, c]
        m += 1
    return m, math.isfinite(total)


@njit(inline=True)
def _normal_solve(A, B, m, P, G, L):
    """P = A⁺B = (AᵀA)⁻¹AᵀB for A[:m] (m, 6) by the law's Cholesky (core.linalg; G, L (6, 6) scratch, P receives
    Pᵀ first); False, P not written, when its smallest pivot D_j is at most NORMAL_TOLERANCE of the largest."""
    for r in range(6):
        for c in range(6):
            g = h = 0.0
            for i in range(m):
                h += B[i, r] * A[i, c]
                if c <= r:
                    g += A[i, r] * A[i, c]
            G[r, c], P[r, c] = g, h  # G's lower triangle; P = (AᵀB)ᵀ: row r is the right-hand side of column r
    if not (cholesky_factor(G, L) and spd_rank_ok(L, NORMAL_TOLERANCE)):
        return False
    for r in range(6):
        cholesky_solve(L, P[r], P[r])
    for r in range(6):
        for c in range(r):
            P[r, c], P[c, r] = P[c, r], P[r, c]
    return True


@njit
def _rows_range_and_radius(JhM, pinv, P, params, q):
    """q's extreme eigenvalues of sym(J_h M Ĵ_h⁺) over the m active rows and the frozen loop's spectral radius.

    sym(J_hMĴ_h⁺) lies in the span of the 12 columns C = [J_hM, Ĵ_h⁺ᵀ]: with C = QR (Q orthonormal, m x min(m, 12))
    its eigenvalues are those of the small QᵀSQ, and 0 too when m > 12 (the m x m matrix is never formed).
    """
    m = JhM.shape[0]
    if m:
        pinvT = np.ascontiguousarray(pinv.T)
        Q, _ = np.linalg.qr(np.hstack((JhM, pinvT)))
        Qt = np.ascontiguousarray(Q.T)
        small = (Qt @ JhM) @ np.ascontiguousarray((Qt @ pinvT).T)  # QᵀJ_hM Ĵ_h⁺Q
        k = small.shape[0]
        eig = np.empty(k)
        _symmetric_eigenvalues(0.5 * (small + small.T), k, eig, np.empty(k))
        q[_ROWS_MIN], q[_ROWS_MAX] = (min(eig[0], 0.0), max(eig[-1], 0.0)) if m > k else (eig[0], eig[-1])
    q[_RADIUS] = loop_radius_one(np.linalg.eigvals(P.astype(np.complex128)), params[_GAIN_PERIOD],
                                 int(params[_DELAY]))


@njit
def loop_radius_one(lam, gain_period, delay):
    """Largest |z| over the roots of z^(d+1) − z^d + μhλ = 0 for every λ in lam (complex): the frozen discrete loop
    with a d-step delay (module docstring). < 1: that loop decays."""
    radius = 0.0
    n = delay + 1
    C = np.zeros((n, n), dtype=np.complex128)  # companion matrix: first row [1, 0, ..., 0, −c], ones below
    for lam_i in lam:
        c = gain_period * lam_i
        if delay == 0:
            radius = max(radius, abs(1.0 - c))
            continue
        C[:] = 0.0
        C[0, 0] = 1.0
        C[0, n - 1] = -c
        for i in range(1, n):
            C[i, i - 1] = 1.0
        for z in np.linalg.eigvals(C):
            radius = max(radius, abs(z))
    return radius


@njit
def fold_one(state, q, e_hat, w, t, unsettled):
    """Step q of one run at time t (s) into its state row (running statistics, then the previous step's masked
    error and weights); e_hat and w as given to quantities_one; unsettled: the run has not settled yet."""
    R = w.shape[0]
    prev_e, prev_w = state[_STATE:_STATE + R], state[_STATE + R:_STATE + 2 * R]
    min_eig = q[_EIG]
    # The condition and the frozen delayed loop.
    fails = not min_eig > 0
    if min_eig < state[_MIN_EIG]:
        state[_MIN_EIG], state[_MIN_EIG_T] = min_eig, t
    if q[_EIG + 5] > state[_MAX_EIG]:
        state[_MAX_EIG] = q[_EIG + 5]
    if fails and state[_FIRST_FAIL_T] != state[_FIRST_FAIL_T]:
        state[_FIRST_FAIL_T] = t
    state[_FAILS] += fails
    if q[_RADIUS] == q[_RADIUS]:  # evaluated (params full)
        state[_MIN_RANK] = min(state[_MIN_RANK], q[_RANK])
        state[_MAX_RADIUS] = max(state[_MAX_RADIUS], q[_RADIUS])
        state[_RADIUS_FAILS] += not q[_RADIUS] < 1.0
    # L's decrease over consecutive steps, counted up to the last unsettled step (the pair that starts there); the
    # executed descent êᵀΛ²J V_exec < 0 counted over the unsettled steps.
    L, main = q[_L], q[_MAIN]
    if math.isfinite(state[_PREV_L]):
        state[_DEC] += L < state[_PREV_L]
        state[_PAIRS] += 1
        if state[_PREV_UNSETTLED] > 0:
            state[_DEC_COUNTED], state[_PAIRS_COUNTED] = state[_DEC], state[_PAIRS]
    if math.isfinite(main) and main != 0:
        state[_DESCENT] += main < 0
        state[_MOVING] += 1
    if unsettled:
        state[_DESCENT_COUNTED], state[_MOVING_COUNTED] = state[_DESCENT], state[_MOVING]
        state[_UNSETTLED_STEPS] += 1
    # The previous step's neglected term êᵀΛ̇Λê, Λ̇ by forward difference, against its kept term.
    dt = t - state[_PREV_T]
    neglected = 0.0
    for i in range(R):
        wi = w[i] if (w[i] != 0 and math.isfinite(w[i])) else 0.0
        neglected += prev_e[i] * (wi - prev_w[i]) / dt * prev_w[i] * prev_e[i]
        prev_e[i], prev_w[i] = (e_hat[i] if wi != 0 else 0.0), wi
    kept = state[_PREV_MAIN]
    ratio = abs(neglected) / abs(kept) if abs(kept) > 0 else math.nan
    q[_NEGLECTED], q[_RATIO], q[_UNSETTLED_FLAG], q[_T] = neglected, ratio, unsettled, t
    if math.isfinite(neglected) and neglected != 0:
        state[_WEIGHTS_VARY] = 1.0
    if math.isfinite(ratio):
        state[_NEGLECTED_SUM] += abs(neglected)
        state[_KEPT_SUM] += abs(kept)
        state[_DOMINANT] += ratio > 1 and neglected > 0
        state[_RATIO_STEPS] += 1
        if not ratio <= state[_MAX_RATIO]:  # NaN: none yet
            state[_MAX_RATIO], state[_MAX_RATIO_T] = ratio, state[_PREV_T]
    state[_PREV_L], state[_PREV_T], state[_PREV_MAIN] = L, t, main
    state[_PREV_UNSETTLED] = unsettled
    state[_STEPS] += 1


@njit(inline=True)
def stacks_one(interaction, xy, Z, X_CdesC, goal, X_WC, points_W, X_CdesW, goal_true, s, gains, work, rows):
    """The controller's stack (e_hat, J_hat) and the truth's (e_true, J_true · gains), every row of RowLayout,
    written by the control step's writers (core.step) into work (3R + 2N) and rows (3R + 2N + 4, 6); returns the
    four views. The controller's: its interaction code, points xy (N, 2), depths Z (N,), pose X_CdesC and goal
    [x*0, y*0, x*1, ..., Z*0, ...] (3N,). The truth's: the camera pose X_WC and the task's points_W (N, 3),
    X_CdesW and goal_true (stability_goal). s: the task's length scale; gains (R,) of wrong intrinsics
    (measurement_gains)."""
    n = xy.shape[0]
    R = 3 * n + 6
    e_hat, e_true, e_des = work[:R], work[R:2 * R], work[2 * R:3 * R]
    J_hat, J_true, J_des = rows[:R], rows[R:2 * R], rows[2 * R:3 * R]
    xy_t, Z_t, X_t = rows[3 * R:3 * R + n, :2], work[3 * R:3 * R + n], rows[3 * R + n:3 * R + n + 4, :4]
    xy_d, Z_d = rows[3 * R + n + 4:3 * R + 2 * n + 4, :2], work[3 * R + n:3 * R + 2 * n]
    _stack(interaction, xy, Z, X_CdesC, goal, s, e_hat, J_hat, e_des, J_des, xy_d, Z_d)
    _true_view_into(X_WC, points_W, xy_t, Z_t)
    compose_into(X_CdesW, X_WC, X_t)
    _stack(0, xy_t, Z_t, X_t, goal_true, s, e_true, J_true, e_des, J_des, xy_d, Z_d)
    for i in range(R):
        for c in range(6):
            J_true[i, c] *= gains[i]
    return e_hat, J_hat, e_true, J_true


@njit
def _stack(interaction, xy, Z, X, goal, s, e, J, e_des, J_des, xy_des, Z_des):
    """Every row of RowLayout at the state (xy, Z, X = X_C*C) against the flat goal, with the interaction choice
    (core.step's writers; e_des .. Z_des scratch)."""
    r = _stack_into(_FULL_RECORD, 0, xy, Z, X, goal, s, e, J)
    if interaction != 0:
        _desired_stack_into(_FULL_RECORD, 0, goal, s, xy_des, Z_des, e_des, J_des)
        _mix_into(interaction, r, J, J_des.reshape(J_des.size))


@njit(inline=True)
def _true_view_into(X_WC, points_W, xy, Z):
    """Normalised coordinates and depths of the true points (the unit pinhole); NaN behind the camera."""
    view_into(X_WC, points_W, 1.0, 1.0, 0.0, 0.0, xy, Z)
    for i in range(Z.shape[0]):
        if not Z[i] > 0:
            Z[i] = math.nan


@njit
def stability_step_one(t, unsettled, interaction, xy, Z, X_CdesC, w, V, X_WC, M, goal, points_W, X_CdesW,
                       goal_true, s, gains, params, state, q, work, rows, report=None):
    """One control step of one task into its state row: stacks_one, quantities_one, fold_one (the arguments are
    theirs; q (QUANTITIES,) receives the step's quantities; work, rows = scratch(R), one pair per thread).
    report: None (numba then compiles it without the rest, allocation-free: the batch engine), or anything to add
    `full_quantities_one` where params say full (the runner's report)."""
    R = w.shape[0]
    e_hat, J_hat, e_true, J_true = stacks_one(interaction, xy, Z, X_CdesC, goal, X_WC, points_W, X_CdesW, goal_true,
                                              s, gains, work, rows)
    quantities_one(e_hat, J_hat, J_true, w, M, e_true, V, params, state, q, work[4 * R:], rows[4 * R:])
    if report is not None:
        if params[_FULL] > 0:
            full_quantities_one(J_hat, J_true, w, M, params, q, rows[4 * R:])
    fold_one(state, q, e_hat, w, t, unsettled)


@njit
def _add_views(ids, steps, t, unsettled, interaction, xy, Z, X_CdesC, w, V, X_WC, M, goal, points_W, X_CdesW,
               goal_true, s, gains, params, state, q, work, rows):
    """stability_step_one for j in order: t, unsettled, X_WC, M indexed by j, the controller's arrays (xy .. V) by
    steps[j], the task's (goal .. s) and its state row by b = ids[j]."""
    R = gains.shape[0]
    for j in range(ids.shape[0]):
        b, k = ids[j], steps[j]
        stability_step_one(t[j], unsettled[j], interaction, xy[k], Z[k], X_CdesC[k], w[k, :R], V[k], X_WC[j], M[j],
                           goal[b], points_W[b], X_CdesW[b], goal_true[b], s[b], gains, params, state[b], q[j], work,
                           rows, True)


@njit
def _add_stacks(ids, t, unsettled, e_hat, J_hat, J_true, w, V, M, e_true, params, state, q, work, rows):
    """quantities_one and fold_one for run ids[j] at its steps k (arrays (B', K, ...))."""
    for j in range(ids.shape[0]):
        for k in range(t.shape[1]):
            quantities_one(e_hat[j, k], J_hat[j, k], J_true[j, k], w[j, k], M[j, k], e_true[j, k], V[j, k], params,
                           state[ids[j]], q[j, k], work, rows)
            if params[_FULL] > 0:
                full_quantities_one(J_hat[j, k], J_true[j, k], w[j, k], M[j, k], params, q[j, k], rows)
            fold_one(state[ids[j]], q[j, k], e_hat[j, k], w[j, k], t[j, k], unsettled[j, k])


def step_quantities(e_hat, J_hat, J_true, weights, M=None, e_true=None, V_exec=None, gain_period=0.01,
                    delay_steps=0, full=True) -> dict:
    """The per-step quantities (quantities_one, every one) of stacks with any leading axes (...): e_hat (..., R),
    J_hat, J_true (..., R, 6), weights (..., R), M (..., 6, 6) or None (I), e_true (..., R) (default e_hat),
    V_exec (..., 6) or None. Returns eig6 (..., 6), rows_min, rows_max, n_active, rank, condition, L, L_true,
    main, radius (...)."""
    w = np.asarray(weights, dtype=float)
    lead, R = w.shape[:-1], w.shape[-1]
    flat = lambda a, tail: compiled_array(np.broadcast_to(a, lead + tail)).reshape((1, -1) + tail)
    T = int(np.prod(lead))
    q = np.zeros((1, T, QUANTITIES))
    _add_stacks(np.zeros(1, dtype=np.int64), np.zeros((1, T)), np.ones((1, T), dtype=np.bool_), flat(e_hat, (R,)),
                flat(J_hat, (R, 6)), flat(J_true, (R, 6)), flat(w, (R,)),
                flat(np.nan if V_exec is None else V_exec, (6,)), flat(np.eye(6) if M is None else M, (6, 6)),
                flat(e_hat if e_true is None else e_true, (R,)), np.array([gain_period, delay_steps, float(full), 0.0]),
                new_state(1, R), q, *scratch(R))
    q = q[0].reshape(lead + (QUANTITIES,))
    names = {"rows_min": _ROWS_MIN, "rows_max": _ROWS_MAX, "n_active": _N_ACTIVE, "rank": _RANK,
             "condition": _CONDITION, "L": _L, "L_true": _L_TRUE, "main": _MAIN, "radius": _RADIUS}
    return {"eig6": q[..., :6]} | {k: q[..., i] for k, i in names.items()}


def loop_spectral_radius(lam, gain_period: float, delay_steps: int = 0) -> np.ndarray:
    """loop_radius_one of each row of eigenvalues lam (..., 6)."""
    lam = np.asarray(lam, dtype=complex)
    flat = lam.reshape(-1, lam.shape[-1])
    return np.array([loop_radius_one(row, float(gain_period), int(delay_steps)) for row in flat]).reshape(
        lam.shape[:-1])


# ---------------------------------------------------------------- the streamed accumulator

_SERIES_COLUMNS = {"rows_min": _ROWS_MIN, "rows_max": _ROWS_MAX, "n_active": _N_ACTIVE, "rank": _RANK,
                   "condition": _CONDITION, "L": _L, "L_true": _L_TRUE, "main": _MAIN, "radius": _RADIUS}


class StabilityAccumulator:
    """The stability analysis of B runs, fed step by step (runner: B = 1; batch engine: B = its batch).

    gain μ and period h define the frozen discrete loop, latency_steps its delay d. keep_series keeps the step's
    quantities (QUANTITIES floats a step) for `analysis()` (the report's figures and summary); without it only the
    state rows behind `metrics()` and `summary()` are kept: O(B·rows) memory whatever the duration. full=False
    skips the two LAPACK quantities, the summary's rows range (Eq. 35 literally) and the frozen loop's radius
    (None in the summary): the batch engine, which returns the metrics only.

    Two ways in, the same compiled step: `add(ids, t, e_hat, J_hat, J_true, ...)` takes given stacks (one step of
    the runs `ids`, or K consecutive steps each); `add_views(...)` takes what the controller saw and the true pose
    and builds both stacks with the control step's writers (stability_step_one).
    """

    def __init__(self, n_runs: int = 1, gain: float = 0.5, period: float = 0.02, latency_steps: int = 0,
                 keep_series: bool = True, applicable: bool = True, reason: str | None = None, full: bool = True):
        self.B, self.delay, self.full = int(n_runs), int(latency_steps), bool(full)
        self.applicable, self.reason = bool(applicable), reason
        self.params = np.array([float(gain) * float(period), self.delay, float(self.full), float(not keep_series)])
        self.keep_series = keep_series
        self.state = self._scratch = self._q = None  # sized at the first step (the stack's rows)
        self._series = [[] for _ in range(self.B)] if keep_series else None

    def _ready(self, R: int, rows: int):
        if self.state is None:
            self.state, self._scratch = new_state(self.B, R), scratch(R)
        if self._q is None or self._q.shape[0] < rows:
            self._q = np.zeros((rows, QUANTITIES))
        return self._q[:rows]  # the steps' quantities (copied where kept)

    def add(self, ids, t, e_hat, J_hat, J_true, weights, V_exec=None, M=None, e_true=None, unsettled=None):
        """Fold control steps into the runs `ids` (B',) — one step each (arrays (B', ...)) or K consecutive steps
        each (arrays (B', K, ...)).

        t: times (B',) / (B', K); e_hat (…, R) the controller's error, J_hat (…, R, 6) its interaction matrix,
        J_true (…, R, 6) the true rate of e_hat (ê̇ = J_true V_exec), weights (…, R); V_exec (…, 6) the twist
        executed over [t_k, t_k+1) (None: the neglected-term ratio is not computed); M (…, 6, 6) the executed
        map (None: I); e_true (…, R) the true error (for L_true); unsettled (…,) bool, True while the run has
        not settled (None: every step counts).
        """
        ids = np.atleast_1d(np.asarray(ids, dtype=np.int64))
        one = np.ndim(t) == 1  # one step each: a time axis of length 1
        t = np.asarray(t, dtype=float)[:, None] if one else np.asarray(t, dtype=float)
        R = np.shape(weights)[-1]

        def arr(a, tail):
            a = np.asarray(a, dtype=float)
            return compiled_array(np.broadcast_to(a[:, None] if one and a.ndim == len(tail) + 1 else a, t.shape + tail))
        q = self._ready(R, t.size).reshape(t.shape + (QUANTITIES,))
        _add_stacks(ids, t, arr(True if unsettled is None else unsettled, ()) > 0, arr(e_hat, (R,)),
                    arr(J_hat, (R, 6)), arr(J_true, (R, 6)), arr(weights, (R,)),
                    arr(np.nan if V_exec is None else V_exec, (6,)), arr(np.eye(6) if M is None else M, (6, 6)),
                    arr(e_hat if e_true is None else e_true, (R,)), self.params, self.state, q, *self._scratch)
        if self.keep_series:
            for j, i in enumerate(ids):
                self._series[i].append(q[j].copy())

    def add_views(self, ids, t, unsettled, interaction: str, xy, Z, X_CdesC, weights, V_exec, X_WC, M, goal,
                  scale, gains, steps=None):
        """Fold one control step of each j into run ids[j] (or, with every ids[j] the same run, its consecutive
        steps): t (J,), unsettled (J,), the true camera poses X_WC (J, 4, 4), the executed map M (J, 6, 6); what
        the controller used, row k = steps[j] (default j) of xy (K, N, 2) normalised points, Z (K, N) depths,
        X_CdesC (K, 4, 4), weights (K, ≥ R) (the first R columns), the executed twist V_exec (K, 6). goal: the
        runs' `stability_goal(...)` (leading axis B); scale (B,) their length scales; gains (R,) the measurement
        gains."""
        ids = compiled_array(ids, dtype=np.int64)
        steps = np.arange(ids.size) if steps is None else compiled_array(steps, dtype=np.int64)
        q = self._ready(len(gains), ids.size)
        c = compiled_array
        _add_views(ids, steps, c(t), compiled_array(unsettled, dtype=np.bool_), interaction_code(interaction),
                   c(xy), c(Z), c(X_CdesC), c(weights), c(V_exec), c(X_WC), c(M), *goal, c(scale), c(gains),
                   self.params, self.state, q, *self._scratch)
        if self.keep_series and ids.size:
            if np.all(ids == ids[0]):  # one run's consecutive steps
                self._series[ids[0]].append(q.copy())
            else:
                for j, i in enumerate(ids):
                    self._series[i].append(q[j:j + 1].copy())

    # ------------------------------------------------------------ results

    def metrics(self, i: int = 0) -> dict:
        """The stability metrics of run i (docs/metrics.md), numbers or None.

        lyapunov_decrease_fraction: L_k+1 < L_k over the steps before the run settles; min_stability_eig: None
        when the condition is not applicable (stability_applicable False: nothing estimated, Ĵ = J by
        construction). (The frozen delayed loop's spectral radius is in the summary only: the eigenvalues of a
        non-symmetric, nearly defective Ĵ_h⁺J_hM are sensitive at the 1e-8 level, too loose for a metric.)
        """
        s = self._row(i)
        pairs = s[_PAIRS_COUNTED]
        return {
            "lyapunov_decrease_fraction": float(s[_DEC_COUNTED] / pairs) if pairs > 0 else None,
            "min_stability_eig": (float(s[_MIN_EIG]) if self.applicable and s[_STEPS] and np.isfinite(s[_MIN_EIG])
                                  else None),
            "stability_applicable": self.applicable,
        }

    def _row(self, i):
        return new_state(1, 0)[0] if self.state is None else self.state[i]

    def summary(self, i: int = 0) -> dict:
        """Running statistics of run i as plain Python types (None where undefined)."""
        a = self._row(i)
        n = int(a[_STEPS])
        s: dict = {"n_steps": n, "applicable": self.applicable,
                   "not_applicable_reason": None if self.applicable else self.reason, "delay_steps": self.delay}
        if n == 0:
            return s | {"condition_holds_fraction": None, "min_stability_eig": None,
                        "lyapunov_decrease_fraction": None, "verdict": "no control step was logged"}
        fails = int(a[_FAILS])
        s["condition_holds_fraction"] = float(1 - fails / n)
        s["condition_holds_everywhere"] = fails == 0
        s["condition"] = _condition_word(self.applicable, self.reason, n, fails)
        s["failing_steps"] = fails
        s["first_failure_time_s"] = _num(a[_FIRST_FAIL_T])
        s["min_stability_eig"] = _num(a[_MIN_EIG])
        s["min_stability_eig_time_s"] = _num(a[_MIN_EIG_T])
        s["max_stability_eig"] = _num(a[_MAX_EIG])
        s["worst_violation"] = float(max(0.0, -a[_MIN_EIG])) if np.isfinite(a[_MIN_EIG]) else None
        for key, col in (("min_rank", _MIN_RANK), ("max_loop_spectral_radius", _MAX_RADIUS),
                         ("loop_unstable_steps", _RADIUS_FAILS)):  # evaluated with full only
            s[key] = (float(a[col]) if col == _MAX_RADIUS else int(a[col])) if self.full else None
        s["unsettled_steps"] = int(a[_UNSETTLED_STEPS])
        ratio = lambda num, den: float(a[num] / a[den]) if a[den] else None
        s["lyapunov_decrease_fraction"] = ratio(_DEC_COUNTED, _PAIRS_COUNTED)
        s["lyapunov_pairs_counted"] = int(a[_PAIRS_COUNTED])
        s["lyapunov_decrease_fraction_all_steps"] = ratio(_DEC, _PAIRS)
        s["executed_descent_fraction"] = ratio(_DESCENT_COUNTED, _MOVING_COUNTED)
        s["weights_time_varying"] = bool(a[_WEIGHTS_VARY])
        if a[_RATIO_STEPS]:
            s["weight_rate_ratio_max"] = _num(a[_MAX_RATIO])
            s["weight_rate_ratio_max_time_s"] = _num(a[_MAX_RATIO_T])
            s["weight_rate_integral_ratio"] = ratio(_NEGLECTED_SUM, _KEPT_SUM) if a[_KEPT_SUM] > 0 else None
            s["weight_rate_dominant_fraction"] = ratio(_DOMINANT, _RATIO_STEPS)
        return s

    def analysis(self, i: int = 0) -> StabilityAnalysis:
        """The per-step series and the full summary of run i (needs keep_series)."""
        if not self.keep_series:
            raise ValueError("StabilityAccumulator(keep_series=False) keeps no per-step series")
        q = np.concatenate([p.reshape(-1, QUANTITIES) for p in self._series[i]]) if self._series[i] else \
            np.zeros((0, QUANTITIES))
        col = {k: q[:, c] for k, c in _SERIES_COLUMNS.items()}
        # The neglected term of step k arrives with step k + 1; none for the last step.
        later = lambda c: np.append(q[1:, c], np.nan) if q.shape[0] else np.zeros(0)
        L = col["L"]
        a = StabilityAnalysis(
            t=q[:, _T], eig_6x6=q[:, :6], min_eig=q[:, _EIG], holds=q[:, _EIG] > 0, rows_eig_min=col["rows_min"],
            rows_eig_max=col["rows_max"], n_active=col["n_active"].astype(int), rank=col["rank"].astype(int),
            condition=col["condition"], L=L, L_true=col["L_true"], L_decreased=L[1:] < L[:-1],
            weight_rate_term=later(_NEGLECTED), main_term=col["main"], weight_rate_ratio=later(_RATIO),
            loop_spectral_radius=col["radius"], unsettled=q[:, _UNSETTLED_FLAG] > 0)
        a.summary = summarise(a, self.summary(i))
        a.metrics = self.metrics(i)
        return a


def _num(x):
    return float(x) if np.isfinite(x) else None


def _condition_word(applicable: bool, reason, n: int, fails: int) -> str:
    if not applicable:
        return f"not applicable ({reason})" if reason else "not applicable"
    if n == 0:
        return "no step"
    return "holds at every step" if fails == 0 else f"fails at {fails} of {n} steps"


# ---------------------------------------------------------------- summary from the series

def _intervals(t: np.ndarray, mask: np.ndarray) -> list:
    """[t_start, t_end] of each run of consecutive True steps."""
    if mask.size == 0:
        return []
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [[float(t[a]), float(t[b])] for a, b in zip(starts, ends)]


def constraint_instants(t: np.ndarray, active_rows: np.ndarray, relaxed: np.ndarray) -> dict:
    """The control instants where a constrained law (qp, hybrid-qp; docs/qp.md) had a constraint active: there the
    twist is the QP's and not −μ (ΛJ)⁺ Λe, so the weighted law's stability condition does not describe it.
    Counts and [t_start, t_end] intervals (s) of active and of relaxed instants."""
    t = np.asarray(t, dtype=float)
    relaxed = np.asarray(relaxed) > 0
    active = (np.asarray(active_rows) > 0) | relaxed
    return {"constraint_active_steps": int(np.count_nonzero(active)),
            "constraint_relaxed_steps": int(np.count_nonzero(relaxed)),
            "constraint_active_intervals_s": _intervals(t, active),
            "constraint_relaxed_intervals_s": _intervals(t, relaxed)}


def summarise(a: StabilityAnalysis, running: dict) -> dict:
    """The running statistics completed by what needs the series: failure intervals, Eq. 35 literally, L's
    extremes, percentiles of the neglected-term ratio, the verdict."""
    s = dict(running)
    T = a.t.shape[0]
    if T == 0:
        return s
    s["failure_intervals_s"] = _intervals(a.t, ~a.holds)
    s["rank_deficient_steps"] = int(np.count_nonzero(a.rank < 6))
    c = np.where(np.isfinite(a.condition), a.condition, np.nan)
    s["max_condition_number"] = float(np.nanmax(c)) if np.any(np.isfinite(c)) else None
    s["max_condition_number_time_s"] = float(a.t[np.nanargmax(c)]) if np.any(np.isfinite(c)) else None
    s["max_active_rows"], s["min_active_rows"] = int(np.max(a.n_active)), int(np.min(a.n_active))
    s["min_rows_eig"] = float(np.nanmin(a.rows_eig_min)) if np.any(np.isfinite(a.rows_eig_min)) else None
    s["max_rows_eig"] = float(np.nanmax(a.rows_eig_max)) if np.any(np.isfinite(a.rows_eig_max)) else None
    # Eq. 35 literally: J_h Ĵ_h⁺ > 0 needs every eigenvalue of its symmetric part positive.
    s["rows_positive_definite_fraction"] = float(np.mean(a.rows_eig_min > 0))
    s["L_initial"], s["L_final"] = float(a.L[0]), float(a.L[-1])
    s["L_true_initial"], s["L_true_final"] = float(a.L_true[0]), float(a.L_true[-1])
    if T > 1:
        up = ~a.L_decreased
        counted = a.unsettled[:-1]
        s["lyapunov_increase_steps"] = int(np.count_nonzero(up & counted))
        s["first_lyapunov_increase_time_s"] = (float(a.t[np.argmax(up & counted)]) if np.any(up & counted)
                                               else None)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(a.L[:-1] > 0, (a.L[1:] - a.L[:-1]) / a.L[:-1], 0.0)
        s["max_relative_lyapunov_increase"] = float(max(0.0, np.max(np.where(counted, rel, 0.0))))
    r = a.weight_rate_ratio
    finite = np.isfinite(r)
    if np.any(finite):
        s["weight_rate_ratio_median"] = float(np.median(r[finite]))
        s["weight_rate_ratio_p95"] = float(np.percentile(r[finite], 95))
    s["verdict"] = verdict(s)
    return s


def verdict(s: dict) -> str:
    T = s["n_steps"]
    dec = s.get("lyapunov_decrease_fraction")
    dec_txt = "" if dec is None else (f"; before the run settles L decreased at {100 * dec:.1f} % of "
                                      f"{s['lyapunov_pairs_counted']} steps")
    delay = s.get("delay_steps", 0)
    loop_txt = ""
    if delay:
        rad = s.get("max_loop_spectral_radius")
        loop_txt = (f" Under a {delay}-step latency this static condition is only a heuristic; the frozen delayed "
                    f"loop's spectral radius reaches {rad:.4g} ({'< 1: it decays' if rad < 1 else '≥ 1 at '}"
                    f"{'' if rad < 1 else str(s['loop_unstable_steps']) + ' steps'}).")
    if not s.get("applicable", True):
        return (f"The sufficient condition is not applicable: {s['not_applicable_reason']}, so "
                f"sym(Ĵ_h⁺J_h) = I at every one of the {T} steps{dec_txt}.{loop_txt}")
    if s["condition_holds_everywhere"]:
        return (f"The sufficient condition sym(Ĵ_h⁺J_h M) > 0 holds at all {T} control steps (smallest eigenvalue "
                f"{s['min_stability_eig']:.3g} at t = {s['min_stability_eig_time_s']:.2f} s){dec_txt}.{loop_txt}")
    return (f"The sufficient condition sym(Ĵ_h⁺J_h M) > 0 fails at {s['failing_steps']} of {T} steps "
            f"({100 * (1 - s['condition_holds_fraction']):.1f} %), first at t = {s['first_failure_time_s']:.2f} s, "
            f"reaching {s['min_stability_eig']:.3g} at t = {s['min_stability_eig_time_s']:.2f} s{dec_txt}."
            f"{loop_txt}")


# ---------------------------------------------------------------- from stacks and from a run's arrays

def analyse_stacks(t, e_hat, J_hat, J_true, weights, V, e_true=None, M=None, gain: float = 0.5,
                   latency_steps: int = 0, unsettled=None) -> StabilityAnalysis:
    """The analysis of given stacks of one run (first axis: the T steps), through the accumulator.

    t (T,); e_hat (T, R); J_hat, J_true (T, R, 6); weights (T, R); V (T, 6) the executed twists; M (T, 6, 6) or
    None; unsettled (T,) or None.
    """
    t = np.asarray(t, dtype=float)
    acc = StabilityAccumulator(1, gain, float(t[1] - t[0]) if t.size > 1 else 1.0, latency_steps)
    if t.size:
        acc.add([0], t[None], np.asarray(e_hat)[None], np.asarray(J_hat)[None], np.asarray(J_true)[None],
                np.asarray(weights)[None], None if V is None else np.asarray(V)[None],
                None if M is None else np.asarray(M)[None], None if e_true is None else np.asarray(e_true)[None],
                None if unsettled is None else np.asarray(unsettled)[None])
    return acc.analysis(0)


def analyse_trajectory(t, p_WC, R_WC, points_W, X_WC_desired, intrinsics: Intrinsics, features, depth_estimates,
                       X_CdesC_estimate, row_weights, V_exec, features_desired, depths_desired,
                       interaction: str = "current", intrinsics_estimate: Intrinsics | None = None,
                       length_scale: float = 1.0, M=None, gain: float = 0.5, period: float | None = None,
                       latency_steps: int = 0, unsettled=None, applicable: bool = True,
                       reason: str | None = None, keep_series: bool = True, full: bool = True):
    """The analysis of a logged run, one compiled pass over its steps (StabilityAccumulator.add_views): the truth
    from the true poses, the estimates from what the controller used. Returns the StabilityAccumulator
    (analysis() / metrics()).

    p_WC (T, 3), R_WC (T, 3, 3) true camera poses; points_W (N, 3); features (T, N, 2) the controller's normalised
    points, depth_estimates (T, N), X_CdesC_estimate (T, 4, 4), row_weights (T, 3N+6), V_exec (T, 6) the executed
    twists; M: None (I), one (6, 6) map for every step, or (T, 6, 6); features_desired (N, 2) / depths_desired (N,)
    the controller's goal; intrinsics_estimate the controller's intrinsics (None: the true ones); keep_series and
    full as in StabilityAccumulator.
    """
    t = np.asarray(t, dtype=float)
    T = t.size
    h = period if period is not None else (float(t[1] - t[0]) if T > 1 else 1.0)
    acc = StabilityAccumulator(1, gain, h, latency_steps, keep_series=keep_series, applicable=applicable,
                               reason=reason, full=full)
    if T == 0:
        return acc
    features = np.asarray(features, dtype=float)
    n = features.shape[-2]
    goal = stability_goal(np.asarray(features_desired)[None], np.asarray(depths_desired)[None],
                          np.asarray(points_W)[None], np.asarray(X_WC_desired)[None])
    acc.add_views(np.zeros(T, dtype=np.int64), t, np.ones(T, dtype=bool) if unsettled is None else unsettled,
                  interaction, features, depth_estimates, X_CdesC_estimate, row_weights, V_exec,
                  make_pose(np.asarray(R_WC, dtype=float), np.asarray(p_WC, dtype=float)),
                  np.broadcast_to(np.eye(6) if M is None else M, (T, 6, 6)), goal, [length_scale],
                  measurement_gains(n, intrinsics, intrinsics_estimate))
    return acc
