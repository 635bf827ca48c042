"""Feature rows of SPEC §2: each feature knows its error and its interaction matrix.

The full stack for N points has a fixed row layout (see :class:`RowLayout`); a method is a choice of row
weights over it (``drakevs.core.law``). Interaction matrices map the camera twist V_C = [v; w] (expressed in
the current camera frame C) to the rate of the feature.
"""
from __future__ import annotations

import math

import numpy as np

from drakevs.core.jit import njit
from drakevs.core.se3 import theta_u

INTERACTION_CHOICES = ("current", "desired", "mean")
_EYE3 = np.eye(3)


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


def point_rows(xy: np.ndarray, Z: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Interaction rows (..., 2N, 6) of normalised image points xy (..., N, 2) at depths Z (..., N)."""
    x, y = xy[..., 0], xy[..., 1]
    inv_z = 1.0 / Z
    xy_prod = x * y
    # The 12 columns of the x row and the y row, each one contiguous (12, ..., N), then one transposing copy
    # into (..., N, 2, 6) read as (..., 2N, 6): a column at a time into the strided output is 3x slower.
    T = np.empty((12,) + Z.shape)
    np.negative(inv_z, out=T[0])
    T[1] = 0.0
    np.multiply(x, inv_z, out=T[2])
    T[3] = xy_prod
    np.multiply(x, x, out=T[4])
    np.subtract(-1.0, T[4], out=T[4])
    T[5] = y
    T[6] = 0.0
    T[7] = T[0]
    np.multiply(y, inv_z, out=T[8])
    np.multiply(y, y, out=T[9])
    T[9] += 1.0
    np.negative(xy_prod, out=T[10])
    np.negative(x, out=T[11])
    L = np.moveaxis(T, 0, -1)
    shape = xy.shape[:-2] + (2 * xy.shape[-2], 6)
    if out is None:
        return L.reshape(shape)
    view = out.reshape(Z.shape + (12,))
    if np.may_share_memory(view, out):
        view[...] = L
    else:  # out's strides do not allow the (..., N, 12) view
        out[...] = L.reshape(shape)
    return out


def log_depth_rows(xy: np.ndarray, Z: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Interaction rows (..., N, 6) of log Z: [0, 0, -1/Z, -y, x, 0]."""
    L = np.zeros(xy.shape[:-1] + (6,)) if out is None else out
    L[..., 0:2] = 0.0
    L[..., 2] = -1.0 / Z
    L[..., 3] = -xy[..., 1]
    L[..., 4] = xy[..., 0]
    L[..., 5] = 0.0
    return L


def theta_u_interaction(tu: np.ndarray) -> np.ndarray:
    """L_θu (..., 3, 3) with d(θu)/dt = L_θu · w for θu of R_C*C and w in C (SPEC §2: the '+' sign).

    L = I + ½[θu]x + c(θ)[θu]x², c = (1 − sinc θ / sinc²(θ/2)) / θ² = (1 − x·cot x)/θ² with x = θ/2,
    by its series below 0.01 rad where the difference cancels.
    """
    if tu.ndim == 1:
        return _theta_u_interaction_single(tu)
    ux, uy, uz = tu[..., 0], tu[..., 1], tu[..., 2]
    t2 = ux * ux + uy * uy + uz * uz
    theta = np.sqrt(t2)
    small = theta < 1e-2
    x = np.where(small, 1.0, theta / 2.0)
    c = np.where(small, 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0, (1.0 - x / np.tan(x)) / (4.0 * x * x))
    # Entry by entry, [θu]x² = θu·θuᵀ − θ²·I (a stacked 3x3 matmul and its temporaries cost several times more).
    L = np.empty(tu.shape[:-1] + (3, 3))
    cx, cy = c * ux, c * uy
    cxy, cxz, cyz = cx * uy, cx * uz, cy * uz
    hx, hy, hz = 0.5 * ux, 0.5 * uy, 0.5 * uz
    L[..., 0, 0] = 1.0 - c * (uy * uy + uz * uz)
    L[..., 1, 1] = 1.0 - c * (ux * ux + uz * uz)
    L[..., 2, 2] = 1.0 - c * (ux * ux + uy * uy)
    L[..., 0, 1], L[..., 1, 0] = cxy - hz, cxy + hz
    L[..., 0, 2], L[..., 2, 0] = cxz + hy, cxz - hy
    L[..., 1, 2], L[..., 2, 1] = cyz - hx, cyz + hx
    return L


def _theta_u_interaction_single(tu: np.ndarray) -> np.ndarray:
    L = np.empty((3, 3))
    theta_u_interaction_into(tu, L)
    return L


@njit
def theta_u_interaction_into(tu, L):
    """L_θu of one θu into L (3, 3): theta_u_interaction's formula in scalar maths, compiled (once per control
    step in the diagram); [θu]x² = θu·θuᵀ − θ²·I."""
    ux, uy, uz = tu[0], tu[1], tu[2]
    t2 = ux * ux + uy * uy + uz * uz
    if t2 < 1e-4:
        c = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    else:
        x = math.sqrt(t2) / 2.0
        c = (1.0 - x / math.tan(x)) / (4.0 * x * x)
    d = 1.0 - c * t2
    cxy, cxz, cyz = c * ux * uy, c * ux * uz, c * uy * uz
    L[0, 0], L[0, 1], L[0, 2] = d + c * ux * ux, cxy - 0.5 * uz, cxz + 0.5 * uy
    L[1, 0], L[1, 1], L[1, 2] = cxy + 0.5 * uz, d + c * uy * uy, cyz - 0.5 * ux
    L[2, 0], L[2, 1], L[2, 2] = cxz - 0.5 * uy, cyz + 0.5 * ux, d + c * uz * uz


def pose_errors(X_CdesC: np.ndarray):
    """Translation error t = p_C*C and rotation error θu of R_C*C (desired values are zero)."""
    return X_CdesC[..., :3, 3], theta_u(X_CdesC[..., :3, :3])


def feature_stack(xy: np.ndarray, Z: np.ndarray, xy_des: np.ndarray, Z_des: np.ndarray, X_CdesC: np.ndarray,
                  interaction: str = "current", length_scale: float = 1.0):
    """Error e (..., 3N+6) and interaction matrix J (..., 3N+6, 6) of the full row stack.

    xy, Z: current normalised points and (estimated) depths; xy_des, Z_des: the desired ones; X_CdesC: the
    (estimated) pose of the current camera in the desired camera frame. `interaction` picks the depths and
    points the matrix is evaluated at (SPEC §2): `current`, `desired` (constant), or `mean` of the two matrices.
    Rows of points behind the camera (Z ≤ 0 or NaN) come out NaN; the law drops them with their zero weight.
    `length_scale` is the task's scale s: translation rows are t/s, so a scene scaled by s gives the same image
    trajectories when image rows and translation rows are mixed (SPEC §1; hybrid and kc2011 mix them).
    """
    if interaction not in INTERACTION_CHOICES:
        raise ValueError(f"unknown interaction matrix choice {interaction!r}; expected one of {INTERACTION_CHOICES}")
    n = xy.shape[-2]
    layout = RowLayout(n)
    batch = xy.shape[:-2]
    e = np.empty(batch + (layout.size,))
    J = np.zeros(batch + (layout.size, 6))

    e[..., layout.points] = (xy - xy_des).reshape(batch + (2 * n,))
    ratio = Z / Z_des
    e[..., layout.log_depth] = np.log(np.where(ratio > 0, ratio, np.nan))  # NaN, not a warning, behind the camera
    t, tu = pose_errors(X_CdesC)
    e[..., layout.translation] = t if length_scale == 1.0 else t / length_scale
    e[..., layout.rotation] = tu

    J_pose = J[..., layout.pose, :]
    if interaction == "current":
        point_rows(xy, Z, out=J[..., layout.points, :])
        log_depth_rows(xy, Z, out=J[..., layout.log_depth, :])
        J_pose[..., 0:3, 0:3] = X_CdesC[..., :3, :3]
        J_pose[..., 3:6, 3:6] = theta_u_interaction(tu)
    elif interaction == "desired":
        point_rows(xy_des, Z_des, out=J[..., layout.points, :])
        log_depth_rows(xy_des, Z_des, out=J[..., layout.log_depth, :])
        J_pose[..., 0:3, 0:3] = _EYE3
        J_pose[..., 3:6, 3:6] = _EYE3
    else:
        J[..., layout.points, :] = 0.5 * (point_rows(xy, Z) + point_rows(xy_des, Z_des))
        J[..., layout.log_depth, :] = 0.5 * (log_depth_rows(xy, Z) + log_depth_rows(xy_des, Z_des))
        J_pose[..., 0:3, 0:3] = 0.5 * (X_CdesC[..., :3, :3] + _EYE3)
        J_pose[..., 3:6, 3:6] = 0.5 * (theta_u_interaction(tu) + _EYE3)
    if length_scale != 1.0:
        J_pose[..., 0:3, 0:3] /= length_scale
    return e, J
