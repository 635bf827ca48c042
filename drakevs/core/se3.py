"""Rigid motions as 4x4 homogeneous numpy arrays (leading batch dimensions allowed).

Twists are ``[v; w]`` (linear first) expressed in the moving frame, as in docs/conventions.md.
"""
from __future__ import annotations

import math

import numpy as np

from drakevs.core.jit import compiled_array, njit

_SMALL_ANGLE = 1e-6
_SERIES_ANGLE = 0.1  # exp_coefficients' series below it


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
    """docs/conventions.md pose row (Tx, Ty, Tz, R, P, Y): p = (Tx, Ty, Tz), R = Rz(R)·Ry(P)·Rx(Y)."""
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
    """exp(h·V^) in SE(3) for twists V = [v; w] of shape (..., 6) (exp_twist_into for each)."""
    V = np.asarray(V, dtype=float)
    flat = compiled_array(V.reshape(-1, 6))
    X = np.empty((flat.shape[0], 4, 4))
    _exp_twists(flat, float(h), X)
    return X.reshape(V.shape[:-1] + (4, 4))


@njit
def _exp_twists(V, h, X):
    for b in range(V.shape[0]):
        exp_twist_into(V[b], X[b], h)


@njit(inline=True)
def exp_coefficients(t2):
    """(a, b, c) = (sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³) of t2 = θ². Below θ = 0.1, where the ratios cancel,
    their Taylor series to the θ⁸ term: the first term left out is under 3e-18 of each, so they are exact to
    rounding, and the usual small rotation of a control period needs no sine."""
    if t2 < _SERIES_ANGLE * _SERIES_ANGLE:
        a = 1.0 + t2 * (-1.0 / 6.0 + t2 * (1.0 / 120.0 + t2 * (-1.0 / 5040.0 + t2 / 362880.0)))
        b = 0.5 + t2 * (-1.0 / 24.0 + t2 * (1.0 / 720.0 + t2 * (-1.0 / 40320.0 + t2 / 3628800.0)))
        c = 1.0 / 6.0 + t2 * (-1.0 / 120.0 + t2 * (1.0 / 5040.0 + t2 * (-1.0 / 362880.0 + t2 / 39916800.0)))
        return a, b, c
    theta = math.sqrt(t2)
    s = math.sin(theta)
    return s / theta, 2.0 * math.sin(theta / 2.0) ** 2 / t2, (theta - s) / (t2 * theta)


@njit
def _exp_coefficient_arrays(t2, b, c):
    for i in range(t2.shape[0]):
        _, b[i], c[i] = exp_coefficients(t2[i])


@njit(inline=True)
def exp_twist_into(V, X, h=1.0):
    """exp(h·V^) of one twist V = [v; w] into the 4x4 X (a 3x4 will do: the last row is then not written).

    R = I + a·W + b·W², p = (I + b·W + c·W²)·v with W = [w]x and (a, b, c) = exp_coefficients(θ²).
    """
    vx, vy, vz, wx, wy, wz = h * V[0], h * V[1], h * V[2], h * V[3], h * V[4], h * V[5]
    t2 = wx * wx + wy * wy + wz * wz
    a, b, c = exp_coefficients(t2)
    # W2 = W·W = w·wᵀ − θ²·I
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
    if X.shape[0] == 4:
        X[3, 0] = X[3, 1] = X[3, 2] = 0.0
        X[3, 3] = 1.0


@njit(inline=True)
def compose_into(A, B, out):
    """out = A·B for 4x4 poses (out may be A, not B: each row of A is read before that row of out is written)."""
    for i in range(3):
        a0, a1, a2, a3 = A[i, 0], A[i, 1], A[i, 2], A[i, 3]
        for j in range(4):
            acc = a0 * B[0, j] + a1 * B[1, j] + a2 * B[2, j]
            out[i, j] = acc + a3 if j == 3 else acc
    out[3, 0] = out[3, 1] = out[3, 2] = 0.0
    out[3, 3] = 1.0


def theta_u(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector θu of rotation(s) R (..., 3, 3) (or poses (..., 4, 4)), θ in [0, π] (theta_u_into)."""
    R = np.asarray(R, dtype=float)
    flat = compiled_array(R.reshape((-1,) + R.shape[-2:]))
    tu = np.empty((flat.shape[0], 3))
    _theta_us(flat, tu)
    return tu.reshape(R.shape[:-2] + (3,))


@njit
def _theta_us(R, tu):
    for b in range(R.shape[0]):
        theta_u_into(R[b], tu[b])


@njit(inline=True)
def theta_u_into(R, tu):
    """θu of one rotation R (the top-left 3x3 of R: a 4x4 pose will do) into tu (3,), robust near 0 and π;
    returns (θ/2)·cot(θ/2), which L_θu needs (core.features.rotation_rows_into), from the same sine and cosine.

    With s = |vee(R − Rᵀ)|/2 and c = (tr R − 1)/2 (sin θ and cos θ, up to a common factor ρ = hypot(s, c)),
    θ = atan2(s, c) keeps θ accurate near 0 and π, where arccos alone loses half the digits; u = vee/(2s), the
    unit axis (θ/(2s) by its series below θ = 1e-6); near π (c < −0.99) the skew part vanishes and the axis comes
    from sym(R) = cos θ·I + (1 − cos θ)·uuᵀ (its largest column), its sign from the skew part. cot(θ/2) = (ρ + c)/s
    for c ≥ 0 and s/(ρ − c) below, each free of cancellation on its side; 1 at θ = 0.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2],
                                                   R[2, 0], R[2, 1], R[2, 2])
    cos_t = (r00 + r11 + r22 - 1.0) / 2.0
    if cos_t > 1.0:  # clamped so, a NaN stays NaN (and θu with it)
        cos_t = 1.0
    elif cos_t < -1.0:
        cos_t = -1.0
    vx, vy, vz = r21 - r12, r02 - r20, r10 - r01
    sin_t = math.sqrt(vx * vx + vy * vy + vz * vz) / 2.0
    theta = math.atan2(sin_t, cos_t)
    rho = math.sqrt(sin_t * sin_t + cos_t * cos_t)
    half_cot = 1.0
    if sin_t > 0.0:
        half_cot = 0.5 * theta * ((rho + cos_t) / sin_t if cos_t >= 0.0 else sin_t / (rho - cos_t))
    if cos_t < -0.99:
        c = math.cos(theta)
        col, best = 0, -math.inf
        for j in range(3):
            b_jj = (R[j, j] - c) / (1.0 - c)
            if b_jj > best:
                col, best = j, b_jj
        root = math.sqrt(max(best, 1e-300))
        u0 = ((R[0, col] + R[col, 0]) / 2.0 - (c if col == 0 else 0.0)) / (1.0 - c) / root
        u1 = ((R[1, col] + R[col, 1]) / 2.0 - (c if col == 1 else 0.0)) / (1.0 - c) / root
        u2 = ((R[2, col] + R[col, 2]) / 2.0 - (c if col == 2 else 0.0)) / (1.0 - c) / root
        sign = (-1.0 if u0 * vx + u1 * vy + u2 * vz < 0 else 1.0) * theta / math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        tu[0], tu[1], tu[2] = u0 * sign, u1 * sign, u2 * sign
        return half_cot
    scale = 0.5 + theta * theta / 12.0 if theta < _SMALL_ANGLE else theta / (2.0 * sin_t)
    tu[0], tu[1], tu[2] = vx * scale, vy * scale, vz * scale
    return half_cot


def rotation_from_theta_u(tu: np.ndarray) -> np.ndarray:
    return exp_twist(np.concatenate([np.zeros_like(tu), tu], -1))[..., :3, :3]


def rotation_distance(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle of R_aᵀ R_b in radians."""
    return np.linalg.norm(theta_u(np.swapaxes(R_a, -1, -2) @ R_b), axis=-1)


def log_twist(X: np.ndarray) -> np.ndarray:
    """The twist V = [v; w] (..., 6) with exp(V^) = X for poses X (..., 4, 4): exp_twist's inverse.

    w = θu of R; v = A(w)⁻¹ p with A = I + b·[w]x + c·[w]x², b = (1 − cos θ)/θ², c = (θ − sin θ)/θ³ (exp_twist's
    translation map). The average twist of a
    body that moves from X_k to X_k+1 in time h is log_twist(X_k⁻¹ X_k+1) / h (exact when it was held constant).
    """
    X = np.asarray(X, dtype=float)
    w = theta_u(X[..., :3, :3])
    t2 = compiled_array(np.sum(w * w, axis=-1)).reshape(-1)
    b, c = np.empty_like(t2), np.empty_like(t2)
    _exp_coefficient_arrays(t2, b, c)
    b, c = b.reshape(w.shape[:-1]), c.reshape(w.shape[:-1])
    W = skew(w)
    A = np.eye(3) + b[..., None, None] * W + c[..., None, None] * (W @ W)
    v = np.linalg.solve(A, X[..., :3, 3][..., None])[..., 0]
    return np.concatenate([v, w], axis=-1)
