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

Memory: `StabilityAccumulator` folds each step into running statistics and, optionally, a few scalars per step
(the 6 eigenvalues, L, ...): O(rows) work memory per step, never the (T, rows, rows) matrices. The 3N+6 x 3N+6
matrix J_h M Ĵ_h⁺ is never formed for large stacks either: the non-zero eigenvalues of its symmetric part are
those of a 12x12 matrix (`_rows_eig_range`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drakevs.core.camera import Intrinsics, points_in_camera
from drakevs.core.features import RowLayout
from drakevs.core.se3 import inverse, log_twist, make_pose
from drakevs.core.step import stack as feature_stack

STABILITY_METRIC_NAMES = ("lyapunov_decrease_fraction", "min_stability_eig", "stability_applicable")
RANK_RCOND = 1e-10  # singular values below this fraction of the largest count as zero
_DIRECT_ROWS_MAX = 64  # stacks up to this many rows: sym(J_h M Ĵ_h⁺) by a direct eigendecomposition
_STILL_DISPLACEMENT = 1e-9  # robot_map: a commanded displacement below this (× scale) per period is no motion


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


# ---------------------------------------------------------------- stacks from the truth, gains, executed maps

def true_stack(X_WC: np.ndarray, points_W: np.ndarray, X_WC_desired: np.ndarray, intrinsics: Intrinsics,
               length_scale: float = 1.0):
    """True error e (..., 3N+6) and interaction matrix J (..., 3N+6, 6) at camera poses X_WC (..., 4, 4).

    The truth is always the `current` matrix: it is the actual rate of the features, whatever matrix the
    controller chose. Points behind the camera give NaN rows (they are dropped by their zero weight).
    """
    del intrinsics  # normalised coordinates of the truth do not depend on the intrinsics
    xy, Z = _normalised(points_in_camera(X_WC, points_W))
    xy_des, Z_des = _normalised(points_in_camera(X_WC_desired, points_W))
    with np.errstate(divide="ignore", invalid="ignore"):
        return feature_stack(xy, Z, np.broadcast_to(xy_des, xy.shape), np.broadcast_to(Z_des, Z.shape),
                             inverse(X_WC_desired) @ X_WC, "current", length_scale)


def _normalised(p_C: np.ndarray):
    Z = p_C[..., 2]
    Z_front = np.where(Z > 0, Z, np.nan)
    return p_C[..., :2] / Z_front[..., None], Z_front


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


# ---------------------------------------------------------------- one step (any leading axes)

def step_quantities(e_hat, J_hat, J_true, weights, M=None, e_true=None, V_exec=None) -> dict:
    """The per-step quantities of stacks with any leading axes (...): e_hat (..., R), J_hat and J_true (..., R, 6),
    weights (..., R), M (..., 6, 6) or None (identity), e_true (..., R) (default e_hat), V_exec (..., 6) or None.

    Returns eig6 (..., 6) of sym(Ĵ_h⁺J_hM), lam (..., 6) the (complex) eigenvalues of Ĵ_h⁺J_hM, rows_min,
    rows_max, n_active, rank, condition, L, L_true, main (êᵀΛ²J V_exec, NaN without V_exec), and the masked
    e (..., R) and w (..., R) the weight-rate term needs.
    """
    w = np.asarray(weights, dtype=float)
    active = (w != 0) & np.isfinite(w)
    w = np.where(active, w, 0.0)
    e = np.where(active, e_hat, 0.0)
    et = e if e_true is None else np.where(active, e_true, 0.0)
    Jh_hat = np.where(active[..., None], J_hat, 0.0) * w[..., None]
    Jh = np.where(active[..., None], J_true, 0.0) * w[..., None]
    U, s, Vt = np.linalg.svd(Jh_hat, full_matrices=False)
    keep = s > RANK_RCOND * s[..., :1]
    inv_s = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    pinv = np.swapaxes(Vt, -1, -2) @ (inv_s[..., :, None] * np.swapaxes(U, -1, -2))  # (..., 6, R)
    JhM = Jh if M is None else Jh @ M
    P = pinv @ JhM
    eig6 = np.linalg.eigvalsh(_sym(P))
    lam = np.linalg.eigvals(P)
    with np.errstate(divide="ignore", invalid="ignore"):
        condition = np.where(s[..., -1] > 0, s[..., 0] / s[..., -1], np.inf)
    n_active = np.count_nonzero(active, axis=-1)
    rows_min, rows_max = _rows_eig_range(JhM, pinv, active, n_active)
    we, wet = w * e, w * et
    if V_exec is None:
        main = np.full(w.shape[:-1], np.nan)
    else:
        rate = np.einsum("...ij,...j->...i", np.where(active[..., None], J_true, 0.0), V_exec)
        main = np.sum(w * we * rate, axis=-1)
    return {"eig6": eig6, "lam": lam, "rows_min": rows_min, "rows_max": rows_max, "n_active": n_active,
            "rank": np.count_nonzero(keep, axis=-1), "condition": condition, "L": 0.5 * np.sum(we * we, axis=-1),
            "L_true": 0.5 * np.sum(wet * wet, axis=-1), "main": main, "e": e, "w": w}


def _rows_eig_range(JhM, pinv, active, n_active):
    """Smallest and largest eigenvalue of sym(J_h M Ĵ_h⁺) restricted to the active rows, per step.

    Small stacks: directly, the inactive rows given a sentinel diagonal above every eigenvalue. Large stacks: with
    A = J_h M Ĵ_h⁺ = U₁W₁ᵀ... its symmetric part is ½[J_hM, Ĵ_h⁺ᵀ][Ĵ_h⁺; (J_hM)ᵀ], whose non-zero eigenvalues are
    those of the 12x12 ½[Ĵ_h⁺; (J_hM)ᵀ][J_hM, Ĵ_h⁺ᵀ]; with more than 12 active rows 0 is in the spectrum too.
    """
    R = active.shape[-1]
    A = JhM @ pinv if R <= _DIRECT_ROWS_MAX else None
    if A is not None:
        S = _sym(A)
        big = np.sqrt(np.sum(S * S, axis=(-1, -2))) + 1.0
        S = np.where(active[..., :, None] & active[..., None, :], S, 0.0)
        S = S + np.where(active, 0.0, big[..., None])[..., None] * np.eye(R)
        eig = np.linalg.eigvalsh(S)
        m = np.maximum(n_active, 1)
        rows_max = np.take_along_axis(eig, (m - 1)[..., None], axis=-1)[..., 0]
        return np.where(n_active > 0, eig[..., 0], np.nan), np.where(n_active > 0, rows_max, np.nan)
    pT = np.swapaxes(pinv, -1, -2)
    left = np.concatenate([pinv, np.swapaxes(JhM, -1, -2)], axis=-2)  # (..., 12, R)
    right = np.concatenate([JhM, pT], axis=-1)  # (..., R, 12)
    small = np.linalg.eigvals(0.5 * (left @ right)).real
    rows_min = np.minimum(small.min(axis=-1), 0.0)
    rows_max = np.maximum(small.max(axis=-1), 0.0)
    few = (n_active <= 12) & (n_active > 0)
    if np.any(few):  # rare with a large stack: most points lost; the active rows alone, one step at a time
        for idx in zip(*np.nonzero(few)):
            rows = np.flatnonzero(active[idx])
            sub = _sym(JhM[idx][rows] @ pinv[idx][:, rows])
            ev = np.linalg.eigvalsh(sub)
            rows_min[idx], rows_max[idx] = ev[0], ev[-1]
    return np.where(n_active > 0, rows_min, np.nan), np.where(n_active > 0, rows_max, np.nan)


def loop_spectral_radius(lam: np.ndarray, gain_period: float, delay_steps: int = 0) -> np.ndarray:
    """Largest |z| over the roots of z^(d+1) − z^d + μhλ = 0 for every eigenvalue λ in lam (..., 6): the frozen-time
    discrete loop with a d-step delay (module docstring). < 1: that loop decays."""
    c = gain_period * np.asarray(lam)
    d = int(delay_steps)
    if d == 0:
        return np.max(np.abs(1.0 - c), axis=-1)
    n = d + 1  # companion matrix of z^n − z^(n−1) + c: first row [1, 0, ..., 0, −c], ones below the diagonal
    C = np.zeros(c.shape + (n, n), dtype=complex)
    C[..., 0, 0] = 1.0
    C[..., 0, -1] = -c
    C[..., np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.max(np.abs(np.linalg.eigvals(C)), axis=(-1, -2))


def closed_loop_matrices(Jh_hat: np.ndarray, Jh_true: np.ndarray):
    """(Ĵ_h⁺ J_h (..., 6, 6), J_h Ĵ_h⁺ (..., R, R)) from the weighted stacks (..., R, 6); zero rows drop out.
    (For checks on small stacks: the analysis itself never forms the R x R matrix.)"""
    pinv = np.linalg.pinv(Jh_hat, rcond=RANK_RCOND)
    return pinv @ Jh_true, Jh_true @ pinv


def _sym(A):
    return 0.5 * (A + np.swapaxes(A, -1, -2))


# ---------------------------------------------------------------- the streamed accumulator

_SERIES = ("t", "eig6", "rows_min", "rows_max", "n_active", "rank", "condition", "L", "L_true", "main",
           "radius", "unsettled")


class StabilityAccumulator:
    """The stability analysis of B runs, fed step by step (runner: B = 1; batch engine: B = its batch).

    gain μ and period h define the frozen discrete loop, latency_steps its delay d. keep_series keeps a few
    scalars per step per run for `analysis()` (the report's figures and summary); without it only the running
    statistics behind `metrics()` are kept: O(B·rows) memory whatever the duration.

    `add(ids, t, ...)` takes one step of the runs `ids` (arrays with a leading axis of len(ids)), or, with a second
    axis K, K consecutive steps of each (the runner feeds a log in chunks). See `add` for the arrays.
    """

    def __init__(self, n_runs: int = 1, gain: float = 0.5, period: float = 0.02, latency_steps: int = 0,
                 keep_series: bool = True, applicable: bool = True, reason: str | None = None):
        B = int(n_runs)
        self.applicable, self.reason = bool(applicable), reason
        self.B, self.gain_period, self.delay = B, float(gain) * float(period), int(latency_steps)
        self.keep_series = keep_series
        self.steps = np.zeros(B, dtype=int)
        self.min_eig = np.full(B, np.inf)
        self.min_eig_t = np.full(B, np.nan)
        self.max_eig = np.full(B, -np.inf)
        self.fail_steps = np.zeros(B, dtype=int)
        self.first_fail_t = np.full(B, np.nan)
        self.min_rank = np.full(B, 6)
        self.max_radius = np.zeros(B)
        self.radius_fail_steps = np.zeros(B, dtype=int)
        self.prev_L = np.full(B, np.nan)
        self.prev_t = np.full(B, np.nan)
        self.prev_main = np.full(B, np.nan)
        self.prev_e = self.prev_w = None
        # Lyapunov decrease and executed descent: running totals, and their values at the last unsettled step.
        self.dec = np.zeros(B, dtype=int)
        self.pairs = np.zeros(B, dtype=int)
        self.descent = np.zeros(B, dtype=int)
        self.moving = np.zeros(B, dtype=int)
        self.dec_counted = np.zeros(B, dtype=int)
        self.pairs_counted = np.zeros(B, dtype=int)
        self.descent_counted = np.zeros(B, dtype=int)
        self.moving_counted = np.zeros(B, dtype=int)
        self.unsettled_steps = np.zeros(B, dtype=int)
        self.prev_unsettled = np.zeros(B, dtype=bool)
        self.neglected_sum = np.zeros(B)
        self.kept_sum = np.zeros(B)
        self.max_ratio = np.full(B, np.nan)
        self.max_ratio_t = np.full(B, np.nan)
        self.weights_vary = np.zeros(B, dtype=bool)
        self.dominant = np.zeros(B, dtype=int)
        self.ratio_steps = np.zeros(B, dtype=int)
        self._series = [[] for _ in range(B)] if keep_series else None
        self._rates = [[] for _ in range(B)] if keep_series else None

    def add(self, ids, t, e_hat, J_hat, J_true, weights, V_exec=None, M=None, e_true=None, unsettled=None):
        """Fold control steps into the runs `ids` (B',) — one step each (arrays (B', ...)) or K consecutive steps
        each (arrays (B', K, ...)).

        t: times (B',) / (B', K); e_hat (…, R) the controller's error, J_hat (…, R, 6) its interaction matrix,
        J_true (…, R, 6) the true rate of e_hat (ê̇ = J_true V_exec), weights (…, R); V_exec (…, 6) the twist
        executed over [t_k, t_k+1) (None: the neglected-term ratio is not computed); M (…, 6, 6) the executed
        map (None: I); e_true (…, R) the true error (for L_true); unsettled (…,) bool, True while the run has
        not settled (None: every step counts).
        """
        ids = np.atleast_1d(np.asarray(ids, dtype=int))
        t = np.asarray(t, dtype=float)
        chunk = t.ndim == 2
        if not chunk:  # one step each: a time axis of length 1
            t = t[:, None]
            e_hat, J_hat, J_true, weights = (np.asarray(a)[:, None] for a in (e_hat, J_hat, J_true, weights))
            V_exec, M, e_true, unsettled = (None if a is None else np.asarray(a)[:, None]
                                            for a in (V_exec, M, e_true, unsettled))
        q = step_quantities(e_hat, J_hat, J_true, weights, M, e_true, V_exec)
        radius = loop_spectral_radius(q["lam"], self.gain_period, self.delay)
        uns = np.ones(t.shape, dtype=bool) if unsettled is None else np.asarray(unsettled, dtype=bool)
        self._fold(ids, t, q, radius, uns)
        if self.keep_series:
            for j, i in enumerate(ids):
                self._series[i].append({"t": t[j], "eig6": q["eig6"][j], "rows_min": q["rows_min"][j],
                                        "rows_max": q["rows_max"][j], "n_active": q["n_active"][j],
                                        "rank": q["rank"][j], "condition": q["condition"][j], "L": q["L"][j],
                                        "L_true": q["L_true"][j], "main": q["main"][j], "radius": radius[j],
                                        "unsettled": uns[j]})

    def _fold(self, ids, t, q, radius, uns):
        B_, K = t.shape
        if self.prev_e is None:
            R = q["e"].shape[-1]
            self.prev_e, self.prev_w = np.zeros((self.B, R)), np.zeros((self.B, R))
        min_eig = q["eig6"][..., 0]
        # The condition and the frozen delayed loop.
        fails = ~(min_eig > 0)
        k_min = np.argmin(np.where(np.isfinite(min_eig), min_eig, np.inf), axis=1)
        chunk_min = np.take_along_axis(min_eig, k_min[:, None], axis=1)[:, 0]
        better = chunk_min < self.min_eig[ids]
        self.min_eig_t[ids] = np.where(better, t[np.arange(B_), k_min], self.min_eig_t[ids])
        self.min_eig[ids] = np.where(better, chunk_min, self.min_eig[ids])
        self.max_eig[ids] = np.fmax(self.max_eig[ids], np.nanmax(q["eig6"][..., -1], axis=1))
        first = np.where(np.any(fails, axis=1), t[np.arange(B_), np.argmax(fails, axis=1)], np.nan)
        self.first_fail_t[ids] = np.where(np.isnan(self.first_fail_t[ids]), first, self.first_fail_t[ids])
        self.fail_steps[ids] += np.count_nonzero(fails, axis=1)
        self.min_rank[ids] = np.minimum(self.min_rank[ids], q["rank"].min(axis=1))
        self.max_radius[ids] = np.fmax(self.max_radius[ids], np.nanmax(radius, axis=1))
        self.radius_fail_steps[ids] += np.count_nonzero(~(radius < 1.0), axis=1)

        # L's decrease over consecutive steps, counted up to the last unsettled step (the pair that starts there).
        L = q["L"]
        L_prev = np.concatenate([self.prev_L[ids][:, None], L[:, :-1]], axis=1)
        has_prev = np.isfinite(L_prev)
        start_unsettled = np.concatenate([self.prev_unsettled[ids][:, None], uns[:, :-1]], axis=1) & has_prev
        dec_cum = self.dec[ids][:, None] + np.cumsum(has_prev & (L < L_prev), axis=1)
        pairs_cum = self.pairs[ids][:, None] + np.cumsum(has_prev, axis=1)
        main = q["main"]
        moving = np.isfinite(main) & (main != 0)
        descent_cum = self.descent[ids][:, None] + np.cumsum(moving & (main < 0), axis=1)
        moving_cum = self.moving[ids][:, None] + np.cumsum(moving, axis=1)
        self._snapshot(ids, start_unsettled, (dec_cum, self.dec_counted), (pairs_cum, self.pairs_counted))
        self._snapshot(ids, uns, (descent_cum, self.descent_counted), (moving_cum, self.moving_counted))
        self.unsettled_steps[ids] += np.count_nonzero(uns, axis=1)
        self.dec[ids], self.pairs[ids] = dec_cum[:, -1], pairs_cum[:, -1]
        self.descent[ids], self.moving[ids] = descent_cum[:, -1], moving_cum[:, -1]

        # The neglected term êᵀΛ̇Λê of each step, by forward difference: known once the next step arrives.
        e_seq = np.concatenate([self.prev_e[ids][:, None], q["e"]], axis=1)
        w_seq = np.concatenate([self.prev_w[ids][:, None], q["w"]], axis=1)
        t_seq = np.concatenate([self.prev_t[ids][:, None], t], axis=1)
        main_seq = np.concatenate([self.prev_main[ids][:, None], main], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            w_rate = (w_seq[:, 1:] - w_seq[:, :-1]) / (t_seq[:, 1:] - t_seq[:, :-1])[..., None]
            neglected = np.sum(e_seq[:, :-1] * w_rate * w_seq[:, :-1] * e_seq[:, :-1], axis=-1)  # (B', K)
            kept = main_seq[:, :-1]
            ratio = np.where(np.abs(kept) > 0, np.abs(neglected) / np.abs(kept), np.nan)
        ok = np.isfinite(ratio)
        self.weights_vary[ids] |= np.any(np.isfinite(neglected) & (neglected != 0), axis=1)
        self.neglected_sum[ids] += np.sum(np.where(ok, np.abs(neglected), 0.0), axis=1)
        self.kept_sum[ids] += np.sum(np.where(ok, np.abs(kept), 0.0), axis=1)
        self.dominant[ids] += np.count_nonzero(ok & (ratio > 1) & (neglected > 0), axis=1)
        self.ratio_steps[ids] += np.count_nonzero(ok, axis=1)
        k_r = np.argmax(np.where(ok, ratio, -np.inf), axis=1)
        r_best = np.where(np.any(ok, axis=1), ratio[np.arange(B_), k_r], np.nan)
        up = np.isnan(self.max_ratio[ids]) | (r_best > self.max_ratio[ids])
        up &= np.isfinite(r_best)
        self.max_ratio_t[ids] = np.where(up, t_seq[np.arange(B_), k_r], self.max_ratio_t[ids])
        self.max_ratio[ids] = np.where(up, r_best, self.max_ratio[ids])
        if self.keep_series:
            for j, i in enumerate(ids):
                self._rates[i].append((neglected[j], ratio[j]))

        self.prev_L[ids], self.prev_t[ids], self.prev_main[ids] = L[:, -1], t[:, -1], main[:, -1]
        self.prev_e[ids], self.prev_w[ids] = q["e"][:, -1], q["w"][:, -1]
        self.prev_unsettled[ids] = uns[:, -1]
        self.steps[ids] += K

    @staticmethod
    def _snapshot(ids, flags, *pairs):
        """For each run, the cumulative values at the last flagged position of the chunk (if any)."""
        any_ = np.any(flags, axis=1)
        last = flags.shape[1] - 1 - np.argmax(flags[:, ::-1], axis=1)
        for cum, counted in pairs:
            counted[ids] = np.where(any_, cum[np.arange(len(ids)), last], counted[ids])

    # ------------------------------------------------------------ results

    def metrics(self, i: int = 0) -> dict:
        """The stability metrics of run i (docs/metrics.md), numbers or None.

        lyapunov_decrease_fraction: L_k+1 < L_k over the steps before the run settles; min_stability_eig: None
        when the condition is not applicable (stability_applicable False: nothing estimated, Ĵ = J by
        construction). (The frozen delayed loop's spectral radius is in the summary only: the eigenvalues of a
        non-symmetric, nearly defective Ĵ_h⁺J_hM are sensitive at the 1e-8 level, too loose for a metric.)
        """
        n = int(self.steps[i])
        dec = (self.dec_counted[i] / self.pairs_counted[i]) if self.pairs_counted[i] > 0 else None
        return {
            "lyapunov_decrease_fraction": None if dec is None else float(dec),
            "min_stability_eig": (float(self.min_eig[i]) if self.applicable and n and np.isfinite(self.min_eig[i])
                                  else None),
            "stability_applicable": self.applicable,
        }

    def summary(self, i: int = 0) -> dict:
        """Running statistics of run i as plain Python types (None where undefined)."""
        n = int(self.steps[i])
        s: dict = {"n_steps": n, "applicable": self.applicable,
                   "not_applicable_reason": None if self.applicable else self.reason, "delay_steps": self.delay}
        if n == 0:
            return s | {"condition_holds_fraction": None, "min_stability_eig": None,
                        "lyapunov_decrease_fraction": None, "verdict": "no control step was logged"}
        s["condition_holds_fraction"] = float(1 - self.fail_steps[i] / n)
        s["condition_holds_everywhere"] = bool(self.fail_steps[i] == 0)
        s["condition"] = _condition_word(self.applicable, self.reason, n, int(self.fail_steps[i]))
        s["failing_steps"] = int(self.fail_steps[i])
        s["first_failure_time_s"] = _num(self.first_fail_t[i])
        s["min_stability_eig"] = _num(self.min_eig[i])
        s["min_stability_eig_time_s"] = _num(self.min_eig_t[i])
        s["max_stability_eig"] = _num(self.max_eig[i])
        s["worst_violation"] = float(max(0.0, -self.min_eig[i])) if np.isfinite(self.min_eig[i]) else None
        s["min_rank"] = int(self.min_rank[i])
        s["max_loop_spectral_radius"] = float(self.max_radius[i])
        s["loop_unstable_steps"] = int(self.radius_fail_steps[i])
        s["unsettled_steps"] = int(self.unsettled_steps[i])
        s["lyapunov_decrease_fraction"] = (float(self.dec_counted[i] / self.pairs_counted[i])
                                           if self.pairs_counted[i] else None)
        s["lyapunov_pairs_counted"] = int(self.pairs_counted[i])
        s["lyapunov_decrease_fraction_all_steps"] = float(self.dec[i] / self.pairs[i]) if self.pairs[i] else None
        s["executed_descent_fraction"] = (float(self.descent_counted[i] / self.moving_counted[i])
                                          if self.moving_counted[i] else None)
        s["weights_time_varying"] = bool(self.weights_vary[i])
        if self.ratio_steps[i]:
            s["weight_rate_ratio_max"] = _num(self.max_ratio[i])
            s["weight_rate_ratio_max_time_s"] = _num(self.max_ratio_t[i])
            s["weight_rate_integral_ratio"] = (float(self.neglected_sum[i] / self.kept_sum[i])
                                               if self.kept_sum[i] > 0 else None)
            s["weight_rate_dominant_fraction"] = float(self.dominant[i] / self.ratio_steps[i])
        return s

    def analysis(self, i: int = 0) -> StabilityAnalysis:
        """The per-step series and the full summary of run i (needs keep_series)."""
        if not self.keep_series:
            raise ValueError("StabilityAccumulator(keep_series=False) keeps no per-step series")
        parts = self._series[i]
        cat = {k: (np.concatenate([p[k] for p in parts]) if parts else np.zeros((0, 6) if k == "eig6" else 0))
               for k in _SERIES}
        T = cat["t"].size
        if parts:
            neglected = np.concatenate([r[0] for r in self._rates[i]])[1:]
            ratio = np.concatenate([r[1] for r in self._rates[i]])[1:]
            neglected, ratio = np.append(neglected, np.nan), np.append(ratio, np.nan)
        else:
            neglected = ratio = np.zeros(0)
        min_eig = cat["eig6"][:, 0] if T else np.zeros(0)
        a = StabilityAnalysis(
            t=cat["t"], eig_6x6=cat["eig6"], min_eig=min_eig, holds=min_eig > 0, rows_eig_min=cat["rows_min"],
            rows_eig_max=cat["rows_max"], n_active=cat["n_active"], rank=cat["rank"], condition=cat["condition"],
            L=cat["L"], L_true=cat["L_true"], L_decreased=cat["L"][1:] < cat["L"][:-1], weight_rate_term=neglected,
            main_term=cat["main"], weight_rate_ratio=ratio, loop_spectral_radius=cat["radius"],
            unsettled=cat["unsettled"].astype(bool))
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


CHUNK_STEPS = 64  # steps per vectorised chunk when a log is streamed (memory: CHUNK_STEPS · R · 6 floats)


def analyse_trajectory(t, p_WC, R_WC, points_W, X_WC_desired, intrinsics: Intrinsics, features, depth_estimates,
                       X_CdesC_estimate, row_weights, V_exec, features_desired, depths_desired,
                       interaction: str = "current", intrinsics_estimate: Intrinsics | None = None,
                       length_scale: float = 1.0, M=None, gain: float = 0.5, period: float | None = None,
                       latency_steps: int = 0, unsettled=None, applicable: bool = True,
                       reason: str | None = None, keep_series: bool = True):
    """The analysis of a logged run, streamed in chunks of CHUNK_STEPS steps: the truth from the true poses, the
    estimates from what the controller used. Returns the StabilityAccumulator (analysis() / metrics()).

    p_WC (T, 3), R_WC (T, 3, 3) true camera poses; points_W (N, 3); features (T, N, 2) the controller's normalised
    points, depth_estimates (T, N), X_CdesC_estimate (T, 4, 4), row_weights (T, 3N+6), V_exec (T, 6) the executed
    twists; M: None (I), one (6, 6) map for every step, or (T, 6, 6); features_desired (N, 2) / depths_desired (N,)
    the controller's goal; intrinsics_estimate the controller's intrinsics (None: the true ones).
    """
    t = np.asarray(t, dtype=float)
    T = t.size
    h = period if period is not None else (float(t[1] - t[0]) if T > 1 else 1.0)
    acc = StabilityAccumulator(1, gain, h, latency_steps, keep_series=keep_series, applicable=applicable,
                               reason=reason)
    points_W = np.asarray(points_W, dtype=float)
    X_WC_desired = np.asarray(X_WC_desired, dtype=float)
    n = np.asarray(features).shape[-2] if T else 0
    gains = measurement_gains(n, intrinsics, intrinsics_estimate)
    for a in range(0, T, CHUNK_STEPS):
        k = slice(a, min(a + CHUNK_STEPS, T))
        X_WC = make_pose(np.asarray(R_WC[k], dtype=float), np.asarray(p_WC[k], dtype=float))
        e_true, J_true = true_stack(X_WC, points_W, X_WC_desired, intrinsics, length_scale)
        feats = np.asarray(features[k], dtype=float)
        depths = np.asarray(depth_estimates[k], dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            e_hat, J_hat = feature_stack(feats, depths, np.broadcast_to(features_desired, feats.shape),
                                         np.broadcast_to(depths_desired, depths.shape),
                                         np.asarray(X_CdesC_estimate[k], dtype=float), interaction, length_scale)
        Mk = None if M is None else (np.broadcast_to(M, (k.stop - a, 6, 6)) if np.ndim(M) == 2 else M[k])
        acc.add([0], t[k][None], e_hat[None], J_hat[None], (J_true * gains[:, None])[None],
                np.asarray(row_weights[k])[None], np.asarray(V_exec[k])[None],
                None if Mk is None else np.asarray(Mk)[None], e_true[None],
                None if unsettled is None else np.asarray(unsettled[k])[None])
    return acc
