"""Row weights of SPEC §4: the paper's visibility and path weights, joint-margin weights, and Kermorgant's h."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from drakevs.core.camera import Intrinsics, border_distance
from drakevs.core.jit import njit


@dataclass(frozen=True)
class WeightParams:
    """Weight parameters, with the reason for each default.

    sigma_d: px. The visibility weight G(d; σ_d) must stay negligible while every point is well inside the safe
        area and take over within ~2σ_d of its border: 30 px gives 1e-6 at 160 px, 0.6 at 30 px, 1 at the border.
    sigma_r: m, in the full-size scene (multiplied by the task's scale s on a robot). The path weight G(r; σ_r)
        keeps PBVS in charge while the camera stays within a few centimetres of the straight segment: the seed
        segment of task 2 is 2.2 m long, and 0.05 m lets the hybrid bend the path by ~0.1 m to save visibility.
    sigma_q: rad. Joint-limit weight of `hybrid-ibvs`: the pose rows rise within ~0.3 rad of a limit (the margin
        the robot tasks keep is 0.2 rad, so the rows take over before it is spent).
    margin_u, margin_v: px (the paper's m0, n0). A 40 px band (6 % of the width, 8 % of the height) keeps a
        marker of the rendered pipeline whole while it is still inside the safe area.
    rho: Kermorgant & Chaumette's activation ratio (their paper's value): h is zero on the central 80 %.
    kc_h_max: cap on Kermorgant's unbounded h. 50 makes a point at the border outweigh the pose rows by 50:1
        (an effective hard constraint) while the command stays finite and the law well conditioned.
    """

    sigma_d: float = 30.0
    sigma_r: float = 0.05
    sigma_q: float = 0.15
    margin_u: float = 40.0
    margin_v: float = 40.0
    rho: float = 0.1
    kc_h_max: float = 50.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value):
                raise ValueError(f"weight parameter {f.name} is not finite ({value})")
            if f.name.startswith("sigma") or f.name == "kc_h_max":
                if value <= 0:
                    raise ValueError(f"weight parameter {f.name} must be positive, got {value}")
            elif value < 0:
                raise ValueError(f"weight parameter {f.name} must be non-negative, got {value}")
        if not self.rho < 0.5:
            raise ValueError(f"weight parameter rho must be below 0.5, got {self.rho}")


def log_gaussian(x, sigma):
    """log G(x; σ) with G(x; σ) = exp(−x²/2σ²), peaking at 1 (SPEC §4)."""
    x = np.asarray(x, dtype=float)
    return -(x * x) / (2.0 * sigma * sigma)


def safe_area_distance(pixels: np.ndarray, visible: np.ndarray, intrinsics: Intrinsics,
                       params: WeightParams) -> np.ndarray:
    """d_i of SPEC §4: distance (px) to the border of the safe area, clamped at 0; lost points count as 0."""
    d = border_distance(pixels, intrinsics, params.margin_u, params.margin_v)
    return np.where(visible & np.isfinite(d), np.maximum(d, 0.0), 0.0)


def distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p (..., 3) to the segment [a, b]; a point segment when a == b."""
    if np.ndim(p) == 1 and np.ndim(a) == 1 and np.ndim(b) == 1:
        return _distance_to_segment_single(p, a, b)
    p, a, b = np.asarray(p, dtype=float), np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ab = b - a
    pa = p - a
    # Column by column: einsum and norm over a length-3 axis are several times slower than elementwise maths.
    n = ab.shape[-1]
    denom = ab[..., 0] * ab[..., 0]
    dot = pa[..., 0] * ab[..., 0]
    for i in range(1, n):
        denom = denom + ab[..., i] * ab[..., i]
        dot = dot + pa[..., i] * ab[..., i]
    s = dot / np.where(denom > 0, denom, 1.0)
    s = np.clip(np.where(denom > 0, s, 0.0), 0.0, 1.0)
    r = pa - s[..., None] * ab
    d2 = r[..., 0] * r[..., 0]
    for i in range(1, n):
        d2 = d2 + r[..., i] * r[..., i]
    return np.sqrt(d2)


def _distance_to_segment_single(p, a, b) -> float:
    return segment_distance(np.asarray(p, dtype=float), np.asarray(a, dtype=float), np.asarray(b, dtype=float))


@njit
def segment_distance(p, a, b):
    """distance_to_segment for one point in scalar maths, compiled (once per control step in the diagram)."""
    bx, by, bz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    denom = bx * bx + by * by + bz * bz
    s = 0.0
    if denom > 0:
        s = min(1.0, max(0.0, ((p[0] - a[0]) * bx + (p[1] - a[1]) * by + (p[2] - a[2]) * bz) / denom))
    dx, dy, dz = p[0] - a[0] - s * bx, p[1] - a[1] - s * by, p[2] - a[2] - s * bz
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def log_visibility_weight(d: np.ndarray, params: WeightParams) -> np.ndarray:
    """log ω2D = max_i log G(d_i; σ_d) (paper Eqs. 38–39)."""
    if d.ndim < 2 or d.shape[-1] == 0:
        return log_gaussian(np.min(d, axis=-1), params.sigma_d)
    d_min = d[..., 0]  # elementwise over the points: a min-reduction over a short last axis is slow in numpy
    for i in range(1, d.shape[-1]):
        d_min = np.minimum(d_min, d[..., i])
    return log_gaussian(d_min, params.sigma_d)


def hybrid_weights(log_w2d: np.ndarray, log_w3d: np.ndarray):
    """λ1 = ω2D/(ω2D + ω3D), λ2 = 1 − λ1, as a two-way softmax: never divides by zero."""
    lam1 = 1.0 / (1.0 + np.exp(np.clip(log_w3d - log_w2d, -700.0, 700.0)))
    return lam1, 1.0 - lam1


def joint_margin_weight(q: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray, params: WeightParams):
    """λ2 of `hybrid-ibvs`: max_j G(margin_j; σ_q), margin_j the distance of joint j to its nearest limit."""
    margin = np.minimum(q - q_lower, q_upper - q)
    return np.exp(log_gaussian(np.maximum(np.min(margin, axis=-1), 0.0), params.sigma_q))


def kc2011_weights(pixels: np.ndarray, intrinsics: Intrinsics, params: WeightParams) -> np.ndarray:
    """Kermorgant & Chaumette's h per image coordinate (..., N, 2), capped at params.kc_h_max.

    Bounds [s⁻, s⁺] are the image rectangle [0, W] x [0, H]; activation bounds ρ inside them.
    """
    lo = np.zeros(2)
    hi = np.array([float(intrinsics.width), float(intrinsics.height)])
    span = hi - lo
    act_lo, act_hi = lo + params.rho * span, hi - params.rho * span
    s = np.asarray(pixels, dtype=float)
    if s.ndim <= 2:  # one camera: only the coordinates past an activation bound (usually none) are computed
        h = np.zeros(s.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            past = s > act_hi
            if np.any(past):
                sp, a, b = s[past], np.broadcast_to(act_hi, s.shape)[past], np.broadcast_to(hi, s.shape)[past]
                h[past] = np.where(sp < b, (sp - a) / (b - sp), np.inf)
            past = s < act_lo
            if np.any(past):
                sp, a, b = s[past], np.broadcast_to(act_lo, s.shape)[past], np.broadcast_to(lo, s.shape)[past]
                h[past] = np.where(sp > b, (a - sp) / (sp - b), np.inf)
        return np.minimum(h, params.kc_h_max)
    # A batch: elementwise, one coordinate at a time against scalar bounds (boolean-mask gathers, or broadcasting
    # over the length-2 axis, cost several times the arithmetic); NaN compares False: h = 0. The two activation
    # bands are disjoint (rho < 0.5).
    h = np.empty(s.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        for c in range(2):
            sc, l, u, al, au = s[..., c], float(lo[c]), float(hi[c]), float(act_lo[c]), float(act_hi[c])
            upper = np.where(sc < u, (sc - au) / (u - sc), np.inf)
            lower = np.where(sc > l, (al - sc) / (sc - l), np.inf)
            h[..., c] = np.where(sc > au, upper, np.where(sc < al, lower, 0.0))
    return np.minimum(h, params.kc_h_max)
