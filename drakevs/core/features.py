"""Feature rows of SPEC §2: each feature knows its error and its interaction matrix.

The full stack for N points has a fixed row layout (see :class:`RowLayout`); a method is a choice of row
weights over it (``drakevs.core.law``). Interaction matrices map the camera twist V_C = [v; w] (expressed in
the current camera frame C) to the rate of the feature.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drakevs.core.se3 import theta_u

INTERACTION_CHOICES = ("current", "desired", "mean")


@dataclass(frozen=True)
class RowLayout:
    """Row indices of the stacked feature vector for N points.

    points: 2N rows (x_i, y_i interleaved), log_depth: N rows, translation: 3 rows (t = p_C*C), rotation: 3 rows
    (θu of R_C*C).
    """

    n_points: int

    @property
    def points(self) -> slice:
        return slice(0, 2 * self.n_points)

    @property
    def log_depth(self) -> slice:
        return slice(2 * self.n_points, 3 * self.n_points)

    @property
    def translation(self) -> slice:
        return slice(3 * self.n_points, 3 * self.n_points + 3)

    @property
    def rotation(self) -> slice:
        return slice(3 * self.n_points + 3, 3 * self.n_points + 6)

    @property
    def pose(self) -> slice:
        return slice(3 * self.n_points, 3 * self.n_points + 6)

    @property
    def size(self) -> int:
        return 3 * self.n_points + 6


def point_rows(xy: np.ndarray, Z: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Interaction rows (..., 2N, 6) of normalised image points xy (..., N, 2) at depths Z (..., N)."""
    x, y = xy[..., 0], xy[..., 1]
    inv_z = 1.0 / Z
    L = np.zeros(xy.shape[:-2] + (2 * xy.shape[-2], 6)) if out is None else out
    Lx, Ly = L[..., 0::2, :], L[..., 1::2, :]
    xy_prod = x * y
    Lx[..., 0] = -inv_z
    Lx[..., 1] = 0.0
    Lx[..., 2] = x * inv_z
    Lx[..., 3] = xy_prod
    Lx[..., 4] = -(1.0 + x * x)
    Lx[..., 5] = y
    Ly[..., 0] = 0.0
    Ly[..., 1] = -inv_z
    Ly[..., 2] = y * inv_z
    Ly[..., 3] = 1.0 + y * y
    Ly[..., 4] = -xy_prod
    Ly[..., 5] = -x
    return L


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

    L = I + ½[θu]x + c(θ)[θu]x², c = (1 − sinc θ / sinc²(θ/2)) / θ², which tends to 1/12 at θ = 0.
    """
    theta = np.linalg.norm(tu, axis=-1)
    small = theta < 1e-4
    th = np.where(small, 1.0, theta)
    ratio = th * np.sin(th) / (2.0 * (1.0 - np.cos(th)))
    c = np.where(small, 1.0 / 12.0 + theta**2 / 720.0, (1.0 - ratio) / th**2)
    S = np.zeros(tu.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -tu[..., 2], tu[..., 1]
    S[..., 1, 0], S[..., 1, 2] = tu[..., 2], -tu[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -tu[..., 1], tu[..., 0]
    return np.eye(3) + 0.5 * S + c[..., None, None] * (S @ S)


def pose_errors(X_CdesC: np.ndarray):
    """Translation error t = p_C*C and rotation error θu of R_C*C (desired values are zero)."""
    return X_CdesC[..., :3, 3], theta_u(X_CdesC[..., :3, :3])


def feature_stack(xy: np.ndarray, Z: np.ndarray, xy_des: np.ndarray, Z_des: np.ndarray, X_CdesC: np.ndarray,
                  interaction: str = "current"):
    """Error e (..., 3N+6) and interaction matrix J (..., 3N+6, 6) of the full row stack.

    xy, Z: current normalised points and (estimated) depths; xy_des, Z_des: the desired ones; X_CdesC: the
    (estimated) pose of the current camera in the desired camera frame. `interaction` picks the depths and
    points the matrix is evaluated at (SPEC §2): `current`, `desired` (constant), or `mean` of the two matrices.
    """
    n = xy.shape[-2]
    layout = RowLayout(n)
    batch = xy.shape[:-2]
    e = np.empty(batch + (layout.size,))
    J = np.empty(batch + (layout.size, 6))

    e_pts = e[..., layout.points]
    e_pts[..., 0::2] = xy[..., 0] - xy_des[..., 0]
    e_pts[..., 1::2] = xy[..., 1] - xy_des[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        e[..., layout.log_depth] = np.log(Z / Z_des)
    t, tu = pose_errors(X_CdesC)
    e[..., layout.translation] = t
    e[..., layout.rotation] = tu

    if interaction not in INTERACTION_CHOICES:
        raise ValueError(f"unknown interaction matrix choice {interaction!r}; expected one of {INTERACTION_CHOICES}")
    J_pose = J[..., layout.pose, :]
    J_pose[...] = 0.0
    if interaction == "current":
        point_rows(xy, Z, out=J[..., layout.points, :])
        log_depth_rows(xy, Z, out=J[..., layout.log_depth, :])
        J_pose[..., 0:3, 0:3] = X_CdesC[..., :3, :3]
        J_pose[..., 3:6, 3:6] = theta_u_interaction(tu)
    elif interaction == "desired":
        point_rows(xy_des, Z_des, out=J[..., layout.points, :])
        log_depth_rows(xy_des, Z_des, out=J[..., layout.log_depth, :])
        J_pose[..., 0:3, 0:3] = np.eye(3)
        J_pose[..., 3:6, 3:6] = np.eye(3)
    else:
        J[..., layout.points, :] = 0.5 * (point_rows(xy, Z) + point_rows(xy_des, Z_des))
        J[..., layout.log_depth, :] = 0.5 * (log_depth_rows(xy, Z) + log_depth_rows(xy_des, Z_des))
        J_pose[..., 0:3, 0:3] = 0.5 * (X_CdesC[..., :3, :3] + np.eye(3))
        J_pose[..., 3:6, 3:6] = 0.5 * (theta_u_interaction(tu) + np.eye(3))
    return e, J
