"""Rigid motions as 4x4 homogeneous numpy arrays (leading batch dimensions allowed).

Twists are ``[v; w]`` (linear first) expressed in the moving frame, as in SPEC §1.
"""
from __future__ import annotations

import math

import numpy as np

from drakevs.core.jit import njit

_SMALL_ANGLE = 1e-6
_SERIES_ANGLE = 1e-3


def skew(w: np.ndarray) -> np.ndarray:
    """[w]x for w of shape (..., 3)."""
    w = np.asarray(w, dtype=float)
    S = np.zeros(w.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -w[..., 2], w[..., 1]
    S[..., 1, 0], S[..., 1, 2] = w[..., 2], -w[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -w[..., 1], w[..., 0]
    return S


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def make_pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    X = np.zeros(R.shape[:-2] + (4, 4))
    X[..., :3, :3] = R
    X[..., :3, 3] = p
    X[..., 3, 3] = 1.0
    return X


def pose_from_row(row) -> np.ndarray:
    """SPEC §1 pose row (Tx, Ty, Tz, R, P, Y): p = (Tx, Ty, Tz), R = Rz(R)·Ry(P)·Rx(Y)."""
    row = np.asarray(row, dtype=float)
    if row.shape != (6,):
        raise ValueError(f"a pose row has 6 numbers (Tx, Ty, Tz, R, P, Y), got shape {row.shape}")
    if not np.all(np.isfinite(row)):
        raise ValueError(f"pose row {row.tolist()} has a non-finite value")
    return make_pose(rot_z(row[3]) @ rot_y(row[4]) @ rot_x(row[5]), row[:3])


def inverse(X: np.ndarray) -> np.ndarray:
    Rt = np.swapaxes(X[..., :3, :3], -1, -2)
    Y = np.zeros_like(X)
    Y[..., :3, :3] = Rt
    Y[..., :3, 3] = -(Rt @ X[..., :3, 3:4])[..., 0]
    Y[..., 3, 3] = 1.0
    return Y


def transform_points(X_AB: np.ndarray, p_B: np.ndarray) -> np.ndarray:
    """p_A = X_AB · p_B for points p_B of shape (..., N, 3)."""
    return p_B @ np.swapaxes(X_AB[..., :3, :3], -1, -2) + X_AB[..., None, :3, 3]


def transform_points_inverse(X_AB: np.ndarray, p_A: np.ndarray) -> np.ndarray:
    """p_B = X_AB⁻¹ · p_A for points p_A of shape (..., N, 3), without forming the inverse."""
    return (p_A - X_AB[..., None, :3, 3]) @ X_AB[..., :3, :3]


def _exp_coefficients(theta):
    """a = sin θ/θ, b = (1 − cos θ)/θ², c = (θ − sin θ)/θ³, by series below 1e-3 where the ratios cancel."""
    small = theta < _SERIES_ANGLE
    th = np.where(small, 1.0, theta)
    t2 = theta * theta
    a = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(th) / th)
    b = np.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, 2.0 * np.sin(th / 2.0) ** 2 / (th * th))
    c = np.where(small, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0, (th - np.sin(th)) / (th * th * th))
    return a, b, c


def exp_twist(V: np.ndarray, h: float = 1.0) -> np.ndarray:
    """exp(h·V^) in SE(3) for twists V = [v; w] of shape (..., 6)."""
    V = np.asarray(V, dtype=float) * h
    if V.ndim == 1:
        return _exp_twist_single(V)
    v, w = V[..., :3], V[..., 3:]
    a, b, c = _exp_coefficients(np.linalg.norm(w, axis=-1))
    W = skew(w)
    W2 = W @ W
    eye = np.eye(3)
    R = eye + a[..., None, None] * W + b[..., None, None] * W2
    Vmat = eye + b[..., None, None] * W + c[..., None, None] * W2
    return make_pose(R, (Vmat @ v[..., None])[..., 0])


def _exp_twist_single(V: np.ndarray) -> np.ndarray:
    X = np.empty((4, 4))
    exp_twist_into(V, X)
    return X


@njit
def exp_twist_into(V, X):
    """exp(V^) of one twist V = [v; w] into the 4x4 X: exp_twist's formulas in scalar maths, compiled (the free
    camera and TwistToJoints call it every control step)."""
    vx, vy, vz, wx, wy, wz = V[0], V[1], V[2], V[3], V[4], V[5]
    theta = math.sqrt(wx * wx + wy * wy + wz * wz)
    t2 = theta * theta
    if theta < _SERIES_ANGLE:
        a, b, c = 1.0 - t2 / 6.0 + t2 * t2 / 120.0, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, 1.0 / 6.0 - t2 / 120.0
    else:
        s = math.sin(theta)
        a, b, c = s / theta, 2.0 * math.sin(theta / 2.0) ** 2 / t2, (theta - s) / (t2 * theta)
    # W = [w]x, W2 = W·W = w·wᵀ − θ²·I; R = I + a·W + b·W2, p = v + (b·W + c·W2)·v
    W = ((0.0, -wz, wy), (wz, 0.0, -wx), (-wy, wx, 0.0))
    w = (wx, wy, wz)
    v = (vx, vy, vz)
    for i in range(3):
        p_i = v[i]
        for j in range(3):
            W2_ij = w[i] * w[j] - (t2 if i == j else 0.0)
            X[i, j] = (1.0 if i == j else 0.0) + a * W[i][j] + b * W2_ij
            p_i += (b * W[i][j] + c * W2_ij) * v[j]
        X[i, 3] = p_i
        X[3, i] = 0.0
    X[3, 3] = 1.0


def theta_u(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector θu of rotation(s) R (..., 3, 3), θ in [0, π], robust near 0 and π."""
    R = np.asarray(R, dtype=float)
    if R.ndim == 2:
        return _theta_u_single(R)
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cos_t = np.clip((tr - 1.0) / 2.0, -1.0, 1.0)
    vee = np.empty(R.shape[:-2] + (3,))
    vx = np.subtract(R[..., 2, 1], R[..., 1, 2], out=vee[..., 0])
    vy = np.subtract(R[..., 0, 2], R[..., 2, 0], out=vee[..., 1])
    vz = np.subtract(R[..., 1, 0], R[..., 0, 1], out=vee[..., 2])
    # atan2 keeps θ accurate near 0 and π, where arccos alone loses half the digits.
    theta = np.arctan2(np.sqrt(vx * vx + vy * vy + vz * vz) / 2.0, cos_t)
    sin_t = np.sin(theta)
    near_pi = cos_t < -0.99
    scale = np.where(theta < _SMALL_ANGLE, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(sin_t == 0, 1.0, sin_t)))
    tu = vee * scale[..., None]
    if np.any(near_pi):
        tu = np.where(near_pi[..., None], _theta_u_near_pi(R, theta, vee), tu)
    return tu


def _theta_u_single(R: np.ndarray) -> np.ndarray:
    tu = np.empty(3)
    theta_u_into(R, tu)
    return tu


@njit
def theta_u_into(R, tu):
    """θu of one rotation R (the top-left 3x3 of R: a 4x4 pose will do) into tu (3,): theta_u's formulas in
    scalar maths, compiled (once per control step in the diagram)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2],
                                                   R[2, 0], R[2, 1], R[2, 2])
    cos_t = min(1.0, max(-1.0, (r00 + r11 + r22 - 1.0) / 2.0))
    vx, vy, vz = r21 - r12, r02 - r20, r10 - r01
    theta = math.atan2(math.sqrt(vx * vx + vy * vy + vz * vz) / 2.0, cos_t)
    if cos_t < -0.99:  # as _theta_u_near_pi: the largest column of B = (sym(R) − cosθ·I) / (1 − cosθ) = uuᵀ
        c = math.cos(theta)
        col, best = 0, -math.inf
        for j in range(3):
            b_jj = (R[j, j] - c) / (1.0 - c)
            if b_jj > best:
                col, best = j, b_jj
        root = math.sqrt(max(best, 1e-300))
        u = np.empty(3)
        for i in range(3):
            u[i] = ((R[i, col] + R[col, i]) / 2.0 - (c if i == col else 0.0)) / (1.0 - c) / root
        sign = -1.0 if u[0] * vx + u[1] * vy + u[2] * vz < 0 else 1.0
        for i in range(3):
            tu[i] = u[i] * (sign * theta)
        return
    scale = 0.5 + theta * theta / 12.0 if theta < _SMALL_ANGLE else theta / (2.0 * math.sin(theta))
    tu[0], tu[1], tu[2] = vx * scale, vy * scale, vz * scale


def _theta_u_near_pi(R, theta, vee):
    # Near π the skew part vanishes: the axis comes from sym(R) = cosθ·I + (1 − cosθ)·uuᵀ (largest column),
    # its sign from the skew part.
    cos_t = np.cos(theta)[..., None, None]
    B = ((R + np.swapaxes(R, -1, -2)) / 2.0 - cos_t * np.eye(3)) / (1.0 - cos_t)
    diag = np.stack([B[..., 0, 0], B[..., 1, 1], B[..., 2, 2]], -1)
    k = np.argmax(diag, axis=-1)
    col = np.take_along_axis(B, k[..., None, None].repeat(3, -2), -1)[..., 0]
    u = col / np.sqrt(np.maximum(np.take_along_axis(diag, k[..., None], -1), 1e-300))
    sign = np.where(np.einsum("...i,...i->...", u, vee) < 0, -1.0, 1.0)
    return u * (sign * theta)[..., None]


def rotation_from_theta_u(tu: np.ndarray) -> np.ndarray:
    return exp_twist(np.concatenate([np.zeros_like(tu), tu], -1))[..., :3, :3]


def rotation_distance(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle of R_aᵀ R_b in radians."""
    return np.linalg.norm(theta_u(np.swapaxes(R_a, -1, -2) @ R_b), axis=-1)
