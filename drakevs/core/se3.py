"""Rigid motions as 4x4 homogeneous numpy arrays (leading batch dimensions allowed).

Twists are ``[v; w]`` (linear first) expressed in the moving frame, as in SPEC §1.
"""
from __future__ import annotations

import numpy as np

_SMALL_ANGLE = 1e-6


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


def exp_twist(V: np.ndarray, h: float = 1.0) -> np.ndarray:
    """exp(h·V^) in SE(3) for twists V = [v; w] of shape (..., 6)."""
    V = np.asarray(V, dtype=float) * h
    v, w = V[..., :3], V[..., 3:]
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    W = skew(w)
    W2 = W @ W
    small = theta < _SMALL_ANGLE
    th = np.where(small, 1.0, theta)
    # Series near zero keeps the exact map smooth; Rodrigues elsewhere.
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(th)) / th**2)
    c = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (th - np.sin(th)) / th**3)
    eye = np.eye(3)
    R = eye + a * W + b * W2
    Vmat = eye + b * W + c * W2
    return make_pose(R, np.einsum("...ij,...j->...i", Vmat, v))


def theta_u(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector θu of rotation(s) R (..., 3, 3), θ in [0, π], robust near 0 and π."""
    R = np.asarray(R, dtype=float)
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cos_t = np.clip((tr - 1.0) / 2.0, -1.0, 1.0)
    vee = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    # atan2 keeps θ accurate near 0 and π, where arccos alone loses half the digits.
    theta = np.arctan2(np.linalg.norm(vee, axis=-1) / 2.0, cos_t)
    sin_t = np.sin(theta)
    near_pi = cos_t < -0.99
    scale = np.where(theta < _SMALL_ANGLE, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(sin_t == 0, 1.0, sin_t)))
    tu = vee * scale[..., None]
    if np.any(near_pi):
        tu = np.where(near_pi[..., None], _theta_u_near_pi(R, theta, vee), tu)
    return tu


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
