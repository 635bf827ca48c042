"""Stability of the weighted law along a trajectory (SPEC §6, paper §3.2), from arrays, batched over steps.

With V = −μ Ĵ_h⁺ Λê and Ĵ_h = ΛĴ, the weighted error obeys d(Λe)/dt = −μ J_h Ĵ_h⁺ (Λe) + Λ̇e, J_h = ΛJ built
from the truth. With more than six rows J_h Ĵ_h⁺ has rank ≤ 6 and cannot be positive definite (the paper's
Eq. 35 cannot hold literally), so the checkable local condition is that the 6x6 Ĵ_h⁺ J_h is positive definite
(Chaumette & Hutchinson 2006). Everything here is numpy; the first axis of every per-step array is the step.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drakevs.core.camera import Intrinsics, points_in_camera
from drakevs.core.features import RowLayout
from drakevs.core.se3 import inverse, make_pose
from drakevs.core.step import stack as feature_stack

RANK_RCOND = 1e-10  # singular values below this fraction of the largest count as zero


@dataclass
class StabilityAnalysis:
    """Per-step arrays (first axis: the T control steps) and a JSON-ready summary.

    eig_6x6 (T, 6): ascending eigenvalues of sym(Ĵ_h⁺ J_h); min_eig (T,) their minimum; holds (T,) min_eig > 0.
    eig_rows (T, M): ascending eigenvalues of sym(J_h Ĵ_h⁺) over the active rows, NaN-padded to M = 3N+6.
    n_active (T,): rows with non-zero weight; rank (T,), condition (T,): of Ĵ_h.
    L (T,): ½‖Λê‖² of the controller's error; L_true (T,): with the true error; L_decreased (T-1,): L_{k+1} < L_k.
    weight_rate_term (T,): êᵀΛ̇Λê; main_term (T,): êᵀΛ²JV; weight_rate_ratio (T,): |first| / |second|
    (NaN at the last step, where Λ̇ has no forward difference, and where the main term vanishes).
    """

    t: np.ndarray
    eig_6x6: np.ndarray
    min_eig: np.ndarray
    holds: np.ndarray
    eig_rows: np.ndarray
    n_active: np.ndarray
    rank: np.ndarray
    condition: np.ndarray
    L: np.ndarray
    L_true: np.ndarray
    L_decreased: np.ndarray
    weight_rate_term: np.ndarray
    main_term: np.ndarray
    weight_rate_ratio: np.ndarray
    summary: dict = field(default_factory=dict)

    def per_step(self) -> dict:
        """The per-step arrays by name (for JSON or CSV)."""
        return {k: getattr(self, k) for k in ("t", "min_eig", "holds", "n_active", "rank", "condition", "L",
                                              "L_true", "weight_rate_term", "main_term", "weight_rate_ratio")}


# ---------------------------------------------------------------- stacks from the truth and from the estimates

def true_stack(X_WC: np.ndarray, points_W: np.ndarray, X_WC_desired: np.ndarray, intrinsics: Intrinsics,
               length_scale: float = 1.0):
    """True error e (T, 3N+6) and interaction matrix J (T, 3N+6, 6) at camera poses X_WC (T, 4, 4).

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


# ---------------------------------------------------------------- the analysis proper

def analyse_stacks(t: np.ndarray, e_hat: np.ndarray, J_hat: np.ndarray, J_true: np.ndarray, weights: np.ndarray,
                   V: np.ndarray, e_true: np.ndarray | None = None) -> StabilityAnalysis:
    """The SPEC §6 quantities from the stacks of every step.

    t (T,); e_hat (T, M) the controller's error; J_hat (T, M, 6) its interaction matrix; J_true (T, M, 6) the
    true rate of e_hat (ê̇ = J_true V); weights (T, M) the row weights Λ; V (T, 6) the commanded twists, held over
    [t_k, t_{k+1}); e_true (T, M) the true error, for L_true (defaults to e_hat).
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(weights, dtype=float)
    T, M = w.shape
    active = (w != 0) & np.isfinite(w)
    w = np.where(active, w, 0.0)
    e_hat = np.where(active, e_hat, 0.0)
    e_true = e_hat if e_true is None else np.where(active, e_true, 0.0)
    Jh_hat = _weighted(J_hat, w, active)
    P6, P_rows = closed_loop_matrices(Jh_hat, _weighted(J_true, w, active))
    eig6 = np.linalg.eigvalsh(_sym(P6)) if T else np.zeros((0, 6))
    min_eig = eig6[:, 0] if T else np.zeros(0)

    s = np.linalg.svd(Jh_hat, compute_uv=False) if T else np.zeros((0, 6))
    s_max = s[:, :1] if T else np.zeros((0, 1))
    rank = np.count_nonzero(s > RANK_RCOND * s_max, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        condition = np.where(s[:, -1] > 0, s[:, 0] / s[:, -1], np.inf) if T else np.zeros(0)

    eig_rows = _active_row_eigs(P_rows, active)

    we = w * e_hat
    L = 0.5 * np.sum(we * we, axis=-1)
    wet = w * e_true
    L_true = 0.5 * np.sum(wet * wet, axis=-1)
    L_decreased = L[1:] < L[:-1]

    # dL/dt = êᵀΛΛ̇ê + êᵀΛ²ê̇; the paper keeps only the second. Λ̇ by forward difference: the twist of step k is
    # held until k+1, so [t_k, t_{k+1}) is the interval both terms describe.
    w_rate = np.full_like(w, np.nan)
    if T > 1:
        w_rate[:-1] = np.diff(w, axis=0) / np.diff(t)[:, None]
    weight_term = np.sum(e_hat * w_rate * w * e_hat, axis=-1)
    main_term = np.einsum("ti,ti,ti->t", w * w, e_hat, np.einsum("tij,tj->ti", _zero_inactive(J_true, active), V))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.abs(main_term) > 0, np.abs(weight_term) / np.abs(main_term), np.nan)

    a = StabilityAnalysis(t=t, eig_6x6=eig6, min_eig=min_eig, holds=min_eig > 0, eig_rows=eig_rows,
                          n_active=np.count_nonzero(active, axis=-1), rank=rank, condition=condition, L=L,
                          L_true=L_true, L_decreased=L_decreased, weight_rate_term=weight_term, main_term=main_term,
                          weight_rate_ratio=ratio)
    a.summary = summarise(a)
    return a


def closed_loop_matrices(Jh_hat: np.ndarray, Jh_true: np.ndarray):
    """(Ĵ_h⁺ J_h (..., 6, 6), J_h Ĵ_h⁺ (..., M, M)) from the weighted stacks (..., M, 6); zero rows drop out."""
    pinv = np.linalg.pinv(Jh_hat, rcond=RANK_RCOND)
    return pinv @ Jh_true, Jh_true @ pinv


def _zero_inactive(J, active):
    return np.where(active[..., None], J, 0.0)


def _weighted(J, w, active):
    return _zero_inactive(J, active) * w[..., None]


def _sym(A):
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def _active_row_eigs(A: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Ascending eigenvalues of sym(A) restricted to the active rows and columns, NaN-padded: one batched call
    per distinct active set (a run has few)."""
    T, M = active.shape
    out = np.full((T, M), np.nan)
    if T == 0:
        return out
    patterns, index = np.unique(active, axis=0, return_inverse=True)
    index = np.asarray(index).reshape(-1)
    for k, mask in enumerate(patterns):
        steps = np.flatnonzero(index == k)
        rows = np.flatnonzero(mask)
        if rows.size:
            sub = A[steps][:, rows][:, :, rows]
            out[steps, :rows.size] = np.linalg.eigvalsh(_sym(sub))
    return out


# ---------------------------------------------------------------- summary

def _intervals(t: np.ndarray, mask: np.ndarray) -> list:
    """[t_start, t_end] of each run of consecutive True steps."""
    if mask.size == 0:
        return []
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [[float(t[a]), float(t[b])] for a, b in zip(starts, ends)]


def _time_of(t, values, fn):
    if values.size == 0 or not np.any(np.isfinite(values)):
        return None, None
    k = int(fn(np.where(np.isfinite(values), values, np.inf if fn is np.argmin else -np.inf)))
    return float(values[k]), float(t[k])


def summarise(a: StabilityAnalysis) -> dict:
    """Where the 6x6 condition holds and fails (and by how much), L's decrease, rank/conditioning of Ĵ_h, and the
    neglected weight-rate term. Plain Python types, None where undefined."""
    T = a.t.shape[0]
    s: dict = {"n_steps": int(T)}
    if T == 0:
        return s | {"condition_holds_fraction": None, "min_stability_eig": None, "lyapunov_decrease_fraction": None,
                    "verdict": "no control step was logged"}
    fails = ~a.holds
    s["condition_holds_fraction"] = float(np.mean(a.holds))
    s["condition_holds_everywhere"] = bool(not np.any(fails))
    s["failing_steps"] = int(np.count_nonzero(fails))
    s["first_failure_time_s"] = float(a.t[np.argmax(fails)]) if np.any(fails) else None
    s["failure_intervals_s"] = _intervals(a.t, fails)
    s["min_stability_eig"], s["min_stability_eig_time_s"] = _time_of(a.t, a.min_eig, np.argmin)
    s["max_stability_eig"], _ = _time_of(a.t, a.eig_6x6[:, -1], np.argmax)
    s["worst_violation"] = float(max(0.0, -np.min(a.min_eig)))  # how far below zero the worst eigenvalue went

    s["min_rank"] = int(np.min(a.rank))
    s["rank_deficient_steps"] = int(np.count_nonzero(a.rank < 6))
    s["max_condition_number"], s["max_condition_number_time_s"] = _time_of(a.t, a.condition, np.argmax)
    s["max_active_rows"] = int(np.max(a.n_active))
    s["min_active_rows"] = int(np.min(a.n_active))
    er = a.eig_rows
    s["min_rows_eig"] = float(np.nanmin(er)) if np.any(np.isfinite(er)) else None
    s["max_rows_eig"] = float(np.nanmax(er)) if np.any(np.isfinite(er)) else None
    # Eq. 35 literally: J_h Ĵ_h⁺ > 0 needs every eigenvalue of its symmetric part positive.
    s["rows_positive_definite_fraction"] = float(np.mean(np.nanmin(np.where(np.isfinite(er), er, np.inf), -1) > 0))

    s["L_initial"] = float(a.L[0])
    s["L_final"] = float(a.L[-1])
    s["L_true_initial"], s["L_true_final"] = float(a.L_true[0]), float(a.L_true[-1])
    if T > 1:
        s["lyapunov_decrease_fraction"] = float(np.mean(a.L_decreased))
        up = ~a.L_decreased
        s["lyapunov_increase_steps"] = int(np.count_nonzero(up))
        s["first_lyapunov_increase_time_s"] = float(a.t[np.argmax(up)]) if np.any(up) else None
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(a.L[:-1] > 0, (a.L[1:] - a.L[:-1]) / a.L[:-1], 0.0)
        s["max_relative_lyapunov_increase"] = float(max(0.0, np.max(rel)))
    else:
        s["lyapunov_decrease_fraction"] = None

    r = a.weight_rate_ratio
    finite = np.isfinite(r)
    s["weights_time_varying"] = bool(np.any(np.abs(a.weight_rate_term[np.isfinite(a.weight_rate_term)]) > 0))
    if np.any(finite):
        s["weight_rate_ratio_median"] = float(np.median(r[finite]))
        s["weight_rate_ratio_p95"] = float(np.percentile(r[finite], 95))
        s["weight_rate_ratio_max"], s["weight_rate_ratio_max_time_s"] = _time_of(a.t, np.where(finite, r, np.nan),
                                                                                np.argmax)
        wt, mt = np.abs(a.weight_rate_term[finite]), np.abs(a.main_term[finite])
        s["weight_rate_integral_ratio"] = float(wt.sum() / mt.sum()) if mt.sum() > 0 else None
        # Steps where the neglected term outweighs the main one and pushes L up.
        s["weight_rate_dominant_fraction"] = float(np.mean((r[finite] > 1) & (a.weight_rate_term[finite] > 0)))
    s["verdict"] = verdict(s)
    return s


def verdict(s: dict) -> str:
    T = s["n_steps"]
    dec = s.get("lyapunov_decrease_fraction")
    dec_txt = "" if dec is None else f"; L decreased at {100 * dec:.1f} % of steps"
    if s["condition_holds_everywhere"]:
        return (f"The sufficient condition sym(Ĵ_h⁺J_h) > 0 holds at all {T} control steps (smallest eigenvalue "
                f"{s['min_stability_eig']:.3g} at t = {s['min_stability_eig_time_s']:.2f} s){dec_txt}.")
    return (f"The sufficient condition sym(Ĵ_h⁺J_h) > 0 fails at {s['failing_steps']} of {T} steps "
            f"({100 * (1 - s['condition_holds_fraction']):.1f} %), first at t = {s['first_failure_time_s']:.2f} s, "
            f"reaching {s['min_stability_eig']:.3g} at t = {s['min_stability_eig_time_s']:.2f} s{dec_txt}.")


# ---------------------------------------------------------------- from a run's arrays

def analyse_trajectory(t, p_WC, R_WC, points_W, X_WC_desired, intrinsics: Intrinsics, features, depth_estimates,
                       X_CdesC_estimate, row_weights, V_C, features_desired, depths_desired,
                       interaction: str = "current", intrinsics_estimate: Intrinsics | None = None,
                       length_scale: float = 1.0) -> StabilityAnalysis:
    """The analysis of a logged run: the truth from the true poses, the estimates from what the controller used.

    p_WC (T, 3), R_WC (T, 3, 3) true camera poses; points_W (N, 3); features (T, N, 2) the controller's normalised
    points, depth_estimates (T, N), X_CdesC_estimate (T, 4, 4), row_weights (T, 3N+6), V_C (T, 6);
    features_desired (N, 2) / depths_desired (N,) the controller's goal; intrinsics_estimate the controller's
    intrinsics (None: the true ones).
    """
    X_WC = make_pose(np.asarray(R_WC, dtype=float), np.asarray(p_WC, dtype=float))
    e_true, J_true = true_stack(X_WC, np.asarray(points_W, dtype=float), np.asarray(X_WC_desired, dtype=float),
                                intrinsics, length_scale)
    features = np.asarray(features, dtype=float)
    depth_estimates = np.asarray(depth_estimates, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        e_hat, J_hat = feature_stack(features, depth_estimates,
                                     np.broadcast_to(features_desired, features.shape),
                                     np.broadcast_to(depths_desired, depth_estimates.shape),
                                     np.asarray(X_CdesC_estimate, dtype=float), interaction, length_scale)
    gains = measurement_gains(features.shape[-2], intrinsics, intrinsics_estimate)
    return analyse_stacks(t, e_hat, J_hat, J_true * gains[:, None], row_weights, V_C, e_true)


def metrics_from(analysis: StabilityAnalysis) -> dict:
    """The two SPEC §5 stability metrics."""
    return {"lyapunov_decrease_fraction": analysis.summary.get("lyapunov_decrease_fraction"),
            "min_stability_eig": analysis.summary.get("min_stability_eig")}
