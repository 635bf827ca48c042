"""Row weights of docs/law.md: the paper's visibility and path weights, joint-margin weights, and Kermorgant's h."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from drakevs.core.jit import compiled_array, njit
from drakevs.errors import check_real

# WeightParams ranges (low, high): low exclusive for the sigmas, high exclusive for rho. Outside them G(d; σ)
# under- or overflows. The sigmas' lower bounds keep core.step's 1/(2σ²) finite (σ_r times a task scale of at
# least 1e-6 included: 1/(2·(1e-12)²) = 5e23): a σ of 1e-300 would make σ² 0 and that division fail.
WEIGHT_RANGES = {"sigma_d": (1e-3, 1e6), "sigma_r": (1e-6, 1e6), "sigma_q": (1e-6, 1e3),
                 "margin_u": (0.0, 1e6), "margin_v": (0.0, 1e6), "rho": (0.0, 0.5), "kc_h_max": (1e-6, 1e9)}


@dataclass(frozen=True)
class WeightParams:
    """Weight parameters, with the reason for each default (each checked against WEIGHT_RANGES when built).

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
        """Each field a finite number in WEIGHT_RANGES (stored as a float), or BadInput naming weights.<field>."""
        for f in fields(self):
            low, high = WEIGHT_RANGES[f.name]
            value = check_real(f"weights.{f.name}", getattr(self, f.name), low, high,
                               low_open=f.name.startswith("sigma"), high_open=f.name == "rho")
            object.__setattr__(self, f.name, value)


# The compiled pieces of docs/law.md that core.step's weights are made of (scalars in, scalar out).

@njit(inline=True)
def segment_distance(p, a, b):
    """Distance of the point p (3,) to the segment [a, b]; a point segment when a == b."""
    return math.sqrt(segment_distance_squared(p, a, b))


@njit(inline=True)
def segment_distance_squared(p, a, b):
    """segment_distance squared (the path weight's exponent needs no square root)."""
    bx, by, bz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    denom = bx * bx + by * by + bz * bz
    s = 0.0
    if denom > 0:
        s = min(1.0, max(0.0, ((p[0] - a[0]) * bx + (p[1] - a[1]) * by + (p[2] - a[2]) * bz) / denom))
    dx, dy, dz = p[0] - a[0] - s * bx, p[1] - a[1] - s * by, p[2] - a[2] - s * bz
    return dx * dx + dy * dy + dz * dz


def distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """segment_distance of points p (..., 3) to the segments [a, b] (broadcast)."""
    p, a, b = (np.asarray(x, dtype=float) for x in (p, a, b))
    shape = np.broadcast_shapes(p.shape, a.shape, b.shape)
    flat = [compiled_array(np.broadcast_to(x, shape).reshape(-1, 3)) for x in (p, a, b)]
    d = np.empty(flat[0].shape[0])
    _segment_distances(*flat, d)
    return d.reshape(shape[:-1])


@njit
def _segment_distances(p, a, b, d):
    for i in range(p.shape[0]):
        d[i] = segment_distance(p[i], a[i], b[i])


@njit(inline=True)
def lambda1_softmax(log_w2d, log_w3d):
    """λ1 = ω2D/(ω2D + ω3D) as a two-way softmax of the log weights: never divides by zero (λ2 = 1 − λ1). NaN
    where a log weight is NaN (a NaN camera position: the weights, and so the law, are not finite)."""
    x = log_w3d - log_w2d
    if x != x:
        return math.nan
    return 1.0 / (1.0 + math.exp(min(_EXP_CLIP, max(-_EXP_CLIP, x))))


@njit(inline=True)
def kc2011_h(s, lower, upper, rho, h_max):
    """Kermorgant & Chaumette's h of one image coordinate s in [lower, upper] (activation bounds ρ inside),
    capped at h_max; NaN compares False: h = 0."""
    span = upper - lower
    act_lo, act_hi = lower + rho * span, upper - rho * span
    h = 0.0
    if s > act_hi:
        h = (s - act_hi) / (upper - s) if s < upper else math.inf
    elif s < act_lo:
        h = (act_lo - s) / (s - lower) if s > lower else math.inf
    return min(h, h_max)


_EXP_CLIP = 700.0
