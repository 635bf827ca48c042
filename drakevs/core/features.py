"""Feature rows of docs/law.md: the interaction rows of each feature, one compiled writer per feature.

The full stack for N points has a fixed row layout (:class:`RowLayout`); a method is a choice of rows and row
weights over it (``drakevs.core.law``); ``drakevs.core.step`` writes a method's errors and rows with these
writers. Interaction matrices map the camera twist V_C = [v; w] (expressed in the current camera frame C) to
the rate of the feature.

    point_rows_into(x, y, Z, J, r)      rows r, r+1: [−1/Z, 0, x/Z, xy, −(1+x²), y], [0, −1/Z, y/Z, 1+y², −xy, −x]
    log_depth_row_into(x, y, Z, J, r)   row r of log Z: [0, 0, −1/Z, −y, x, 0]
    translation_rows_into(R, s, J, r)   rows r..r+2 of t/s, t = p_C*C: [R_C*C / s, 0]
    rotation_rows_into(tu, q, J, r)     rows r..r+2 of θu (of R_C*C): [0, L_θu], q = x·cot x (se3.theta_u_into)
    theta_u_interaction_into(tu, L)     L_θu (3x3)
"""
from __future__ import annotations

import math

import numpy as np

from drakevs.core.jit import compiled_array, njit

# The interaction matrix choice (docs/law.md), in the order the compiled step numbers them (0, 1, 2).
INTERACTION_CHOICES = ("current", "desired", "mean")


class RowLayout:
    """Row indices of the stacked feature vector for N points.

    points: 2N rows (x_i, y_i interleaved), log_depth: N rows, translation: 3 rows (t = p_C*C), rotation: 3 rows
    (θu of R_C*C). Instances are cached per N: the control loop asks for them at every step.
    """

    _cache: dict = {}

    def __new__(cls, n_points: int):
        layout = cls._cache.get(n_points)
        if layout is None:
            layout = super().__new__(cls)
            n = int(n_points)
            layout.n_points = n
            layout.points = slice(0, 2 * n)
            layout.log_depth = slice(2 * n, 3 * n)
            layout.translation = slice(3 * n, 3 * n + 3)
            layout.rotation = slice(3 * n + 3, 3 * n + 6)
            layout.pose = slice(3 * n, 3 * n + 6)
            layout.size = 3 * n + 6
            cls._cache[n_points] = layout
        return layout

    def __repr__(self) -> str:
        return f"RowLayout({self.n_points})"


def interaction_code(interaction: str) -> int:
    """The index of an interaction choice (current 0, desired 1, mean 2); ValueError naming it otherwise."""
    if interaction not in INTERACTION_CHOICES:
        raise ValueError(f"unknown interaction matrix choice {interaction!r}; expected one of {INTERACTION_CHOICES}")
    return INTERACTION_CHOICES.index(interaction)


@njit(inline=True)
def point_rows_into(x, y, Z, J, r):
    iz = 1.0 / Z
    J[r, 0], J[r, 1], J[r, 2], J[r, 3], J[r, 4], J[r, 5] = -iz, 0.0, x * iz, x * y, -(1.0 + x * x), y
    J[r + 1, 0], J[r + 1, 1], J[r + 1, 2] = 0.0, -iz, y * iz
    J[r + 1, 3], J[r + 1, 4], J[r + 1, 5] = 1.0 + y * y, -(x * y), -x


@njit(inline=True)
def log_depth_row_into(x, y, Z, J, r):
    J[r, 0], J[r, 1], J[r, 2], J[r, 3], J[r, 4], J[r, 5] = 0.0, 0.0, -1.0 / Z, -y, x, 0.0


@njit(inline=True)
def translation_rows_into(R, s, J, r):
    for i in range(3):
        for c in range(3):
            J[r + i, c] = R[i, c] / s
            J[r + i, 3 + c] = 0.0


@njit(inline=True)
def rotation_rows_into(tu, half_cot, J, r):
    for i in range(3):
        for c in range(3):
            J[r + i, c] = 0.0
    _theta_u_interaction(tu, half_cot, J[r:r + 3, 3:6])


@njit(inline=True)
def theta_u_interaction_into(tu, L):
    """L_θu (3, 3) with d(θu)/dt = L_θu · w for θu of R_C*C and w in C (docs/law.md: the '+' sign).

    L = I + ½[θu]x + c(θ)[θu]x², c = (1 − sinc θ / sinc²(θ/2)) / θ² = (1 − x·cot x)/θ² with x = θ/2, by its
    series below θ = 0.01 where the difference cancels; [θu]x² = θu·θuᵀ − θ²·I. (The step takes x·cot x from
    se3.theta_u_into, which has θ's sine and cosine.)
    """
    x = math.sqrt(tu[0] * tu[0] + tu[1] * tu[1] + tu[2] * tu[2]) / 2.0
    _theta_u_interaction(tu, x / math.tan(x) if x > 0.0 else 1.0, L)


@njit(inline=True)
def _theta_u_interaction(tu, half_cot, L):
    """theta_u_interaction_into with x·cot x = half_cot given."""
    ux, uy, uz = tu[0], tu[1], tu[2]
    t2 = ux * ux + uy * uy + uz * uz
    if t2 < 1e-4:
        c = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    else:
        c = (1.0 - half_cot) / t2
    d = 1.0 - c * t2
    cxy, cxz, cyz = c * ux * uy, c * ux * uz, c * uy * uz
    L[0, 0], L[0, 1], L[0, 2] = d + c * ux * ux, cxy - 0.5 * uz, cxz + 0.5 * uy
    L[1, 0], L[1, 1], L[1, 2] = cxy + 0.5 * uz, d + c * uy * uy, cyz - 0.5 * ux
    L[2, 0], L[2, 1], L[2, 2] = cxz - 0.5 * uy, cyz + 0.5 * ux, d + c * uz * uz


def theta_u_interaction(tu: np.ndarray) -> np.ndarray:
    """L_θu (..., 3, 3) of θu (..., 3) (theta_u_interaction_into for each)."""
    tu = np.asarray(tu, dtype=float)
    flat = compiled_array(tu.reshape(-1, 3))
    L = np.empty((flat.shape[0], 3, 3))
    _theta_u_interactions(flat, L)
    return L.reshape(tu.shape[:-1] + (3, 3))


@njit
def _theta_u_interactions(tu, L):
    for b in range(tu.shape[0]):
        theta_u_interaction_into(tu[b], L[b])
