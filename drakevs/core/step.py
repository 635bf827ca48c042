"""One control step for one camera, as the diagram runs it: the maths of `weights`, `features` and `law` in two
compiled loops (numba, `core.jit`), one for the row weights and one for the feature rows and the law.

The batched numpy functions (`row_weights`, `feature_stack`, `weighted_law`) are the reference: tests check that
these kernels give the same numbers to rounding for every method and interaction. The kernels exist because
numpy's per-call overhead (~0.5 µs) dominates a 24x6 problem: the numpy version of one step made ~60 calls
(~35 µs), the kernels make two (~3 µs).
"""
from __future__ import annotations

import math

import numpy as np

from drakevs.core.camera import Intrinsics
from drakevs.core.features import (INTERACTION_CHOICES, RowLayout, log_depth_rows, point_rows,
                                   theta_u_interaction_into)
from drakevs.core.jit import njit
from drakevs.core.law import Method, method_rows
from drakevs.core.se3 import theta_u_into
from drakevs.core.weights import WeightParams, kc2011_weights, segment_distance


_EXP_CLIP = 700.0
_RANK_TOL = 1e-12

# Integer codes of the method table, for the kernels.
_POINTS = {"none": 0, "all": 1, "reference": 2}
_POINT_WEIGHT = {"one": 0, "lambda1": 1, "visibility": 2, "kc2011": 3}
_POSE_WEIGHT = {"one": 0, "lambda2": 1, "joint_margin": 2}
_INTERACTION = {name: i for i, name in enumerate(INTERACTION_CHOICES)}  # current 0, desired 1, mean 2
_OK, _RANK_DEFICIENT, _NOT_FINITE = 0, 1, 2


@njit
def _weights_kernel(pixels, visibility, h, p, a, origin, q, q_lower, q_upper, cfg, icfg, w):
    """Fills w (3N+6,) and returns (λ1, λ2): SPEC §4 for one camera (see StepWeights)."""
    points, point_weight, pose_weight, k, translation, rotation, has_q = (icfg[0], icfg[1], icfg[2], icfg[3],
                                                                          icfg[4], icfg[5], icfg[6])
    m0, n0, u1, v1, inv_2sd2, inv_2sr2, inv_2sq2 = cfg[0], cfg[1], cfg[2], cfg[3], cfg[4], cfg[5], cfg[6]
    n = visibility.shape[0]
    lam1 = lam2 = math.nan  # NaN: not set by the method, the mean of its row weights below
    if point_weight == 1 or point_weight == 2 or pose_weight == 1:
        # d_i clamped at 0; a lost or NaN point counts as on the border.
        d_min = math.inf
        for i in range(n):
            u, v = pixels[i, 0], pixels[i, 1]
            d = 0.0
            if visibility[i] > 0 and u == u and v == v:  # u == u: not NaN
                d = max(min(min(u - m0, v - n0), min(u1 - u, v1 - v)), 0.0)
            d_min = min(d_min, d)
        log_w2d = -d_min * d_min * inv_2sd2
        if point_weight == 2:
            lam1 = math.exp(log_w2d)
        else:  # the camera's distance to the straight segment [a, 0]
            r = segment_distance(p, a, origin)
            log_w3d = -r * r * inv_2sr2
            lam1 = 1.0 / (1.0 + math.exp(min(_EXP_CLIP, max(-_EXP_CLIP, log_w3d - log_w2d))))
            lam2 = 1.0 - lam1
    if pose_weight == 2:
        lam2 = 0.0  # no joints (free camera): SPEC §3
        if has_q:
            margin = math.inf
            for j in range(q.shape[0]):
                margin = min(margin, min(q[j] - q_lower[j], q_upper[j] - q[j]))
            margin = max(margin, 0.0)
            lam2 = math.exp(-margin * margin * inv_2sq2)

    w[:] = 0.0
    if points == 1:
        g = 1.0 if point_weight == 0 or point_weight == 3 else lam1
        for i in range(n):
            fade = max(visibility[i], 0.0) if visibility[i] == visibility[i] else 0.0  # np.fmax(v, 0)
            w[2 * i] = h[2 * i] * fade * g
            w[2 * i + 1] = h[2 * i + 1] * fade * g
    elif points == 2:
        fade = max(visibility[k], 0.0) if visibility[k] == visibility[k] else 0.0
        w[2 * k] = w[2 * k + 1] = fade
        if icfg[7]:  # log depth row
            w[2 * n + k] = fade
    g_pose = 1.0 if pose_weight == 0 else lam2
    if translation:
        w[3 * n] = w[3 * n + 1] = w[3 * n + 2] = g_pose
    if rotation:
        w[3 * n + 3] = w[3 * n + 4] = w[3 * n + 5] = g_pose
    if lam1 != lam1:
        lam1 = _mean_nonzero(w, 0, 2 * n) if points != 0 else 0.0
    if lam2 != lam2:
        lam2 = _mean_nonzero(w, 3 * n, 3 * n + 6) if (translation or rotation) else 0.0
    return lam1, lam2


@njit
def _mean_nonzero(w, start, stop):
    total, count = 0.0, 0
    for i in range(start, stop):
        if w[i] != 0:
            total += w[i]
            count += 1
    return total / count if count else 0.0


@njit
def _law_kernel(xy, Z, X, w, rows, xy_des, Z_des, J_des_points, J_des_depth, icfg, s, gain, e, J, V):
    """Fills e, J (the method's rows, current/desired/mean interaction) and V = −μ (ΛJ)⁺ Λe by the normal
    equations; returns (status, ‖e‖ over the rows with a non-zero weight). status 1: ΛJ has rank < 6 (the caller
    takes the pseudo-inverse of the e and J written here), 2: a row in use is not finite."""
    points, k, log_depth, translation, rotation, interaction = icfg[0], icfg[1], icfg[2], icfg[3], icfg[4], icfg[5]
    r = 0
    if points != 0:
        first, last = (0, xy.shape[0]) if points == 1 else (k, k + 1)
        for i in range(first, last):
            x, y = xy[i, 0], xy[i, 1]
            e[r], e[r + 1] = x - xy_des[i, 0], y - xy_des[i, 1]
            if interaction == 1:
                for c in range(6):
                    J[r, c], J[r + 1, c] = J_des_points[2 * i, c], J_des_points[2 * i + 1, c]
            else:  # SPEC §2: [−1/Z, 0, x/Z, xy, −(1+x²), y] and [0, −1/Z, y/Z, 1+y², −xy, −x]
                iz = 1.0 / Z[i]
                J[r, 0], J[r, 1], J[r, 2], J[r, 3], J[r, 4], J[r, 5] = -iz, 0.0, x * iz, x * y, -(1.0 + x * x), y
                J[r + 1, 0], J[r + 1, 1], J[r + 1, 2] = 0.0, -iz, y * iz
                J[r + 1, 3], J[r + 1, 4], J[r + 1, 5] = 1.0 + y * y, -(x * y), -x
                if interaction == 2:
                    for c in range(6):
                        J[r, c] = 0.5 * (J[r, c] + J_des_points[2 * i, c])
                        J[r + 1, c] = 0.5 * (J[r + 1, c] + J_des_points[2 * i + 1, c])
            r += 2
    if log_depth:  # log(Z/Z*) and its row [0, 0, −1/Z, −y, x, 0]
        ratio = Z[k] / Z_des[k]
        e[r] = math.log(ratio) if ratio > 0 else math.nan
        row = (0.0, 0.0, -1.0 / Z[k], -xy[k, 1], xy[k, 0], 0.0)
        for c in range(6):
            J[r, c] = row[c] if interaction == 0 else J_des_depth[k, c] if interaction == 1 \
                else 0.5 * (row[c] + J_des_depth[k, c])
        r += 1
    if translation:  # t/s, d(t/s)/dt = R v / s (current), I v / s (desired)
        for i in range(3):
            e[r + i] = X[i, 3] / s
            for c in range(6):
                J[r + i, c] = 0.0
            for c in range(3):
                R_ic = X[i, c]
                eye = 1.0 if i == c else 0.0
                J[r + i, c] = (R_ic if interaction == 0 else eye if interaction == 1 else 0.5 * (R_ic + eye)) / s
        r += 3
    if rotation:  # θu and L_θu (se3.theta_u, features.theta_u_interaction)
        tu = e[r:r + 3]
        theta_u_into(X, tu)
        L = J[r:r + 3, 3:6]
        theta_u_interaction_into(tu, L)
        for i in range(3):
            for c in range(3):
                J[r + i, c] = 0.0
                if interaction != 0:
                    eye = 1.0 if i == c else 0.0
                    L[i, c] = eye if interaction == 1 else 0.5 * (L[i, c] + eye)
        r += 3

    # Normal equations over the rows with a non-zero weight (the others may hold NaN: a lost point).
    A = np.zeros((6, 6))
    b = np.zeros(6)
    norm2 = 0.0
    for i in range(r):
        wi = w[rows[i]]
        if wi == 0:
            continue
        ei = e[i]
        norm2 += ei * ei
        w2 = wi * wi
        for c in range(6):
            jc = w2 * J[i, c]
            b[c] += jc * ei
            for c2 in range(c, 6):
                A[c, c2] += jc * J[i, c2]
    error_norm = math.sqrt(norm2)
    total = 0.0
    for c in range(6):
        total += b[c]
        for c2 in range(c, 6):
            total += A[c, c2]
    if not math.isfinite(total):
        return _NOT_FINITE, error_norm
    # Cholesky A = LLᵀ; a failed or near-zero pivot means ΛJ has rank < 6.
    for c in range(6):
        for c2 in range(c):
            A[c, c2] = 0.0
        for c2 in range(c):
            acc = A[c2, c]
            for m in range(c2):
                acc -= A[m, c2] * A[m, c]
            A[c2, c] = acc / A[c2, c2]
        diag = A[c, c]
        for m in range(c):
            diag -= A[m, c] * A[m, c]
        if not diag > 0:
            return _RANK_DEFICIENT, error_norm
        A[c, c] = math.sqrt(diag)
    lo, hi = A[0, 0], A[0, 0]
    for c in range(1, 6):
        lo, hi = min(lo, A[c, c]), max(hi, A[c, c])
    if lo * lo <= _RANK_TOL * hi * hi:
        return _RANK_DEFICIENT, error_norm
    for c in range(6):  # Uᵀ y = b (U = the upper triangle written above)
        acc = b[c]
        for m in range(c):
            acc -= A[m, c] * b[m]
        b[c] = acc / A[c, c]
    for c in range(5, -1, -1):  # U x = y
        acc = b[c]
        for m in range(c + 1, 6):
            acc -= A[c, m] * b[m]
        b[c] = acc / A[c, c]
    finite = True
    for c in range(6):
        V[c] = -gain * b[c]
        finite = finite and math.isfinite(V[c])
    return (_OK if finite else _NOT_FINITE), error_norm


class StepWeights:
    """`row_weights` of one method for one camera: (w (3N+6,), λ1, λ2) from pixels, visibility and position."""

    def __init__(self, method: Method, n_points: int, intrinsics: Intrinsics, params: WeightParams,
                 segment_start: np.ndarray, reference_point: int = 0, path_scale: float = 1.0,
                 joint_limits: tuple | None = None):
        self.method, self.n = method, n_points
        self.intrinsics, self.params = intrinsics, params
        self.layout = RowLayout(n_points)
        self.a = np.asarray(segment_start, dtype=float).copy()
        self._origin = np.zeros(3)
        self.sigma_r = params.sigma_r * path_scale
        self.limits = joint_limits
        upper = intrinsics.size - np.array([params.margin_u, params.margin_v])
        self._cfg = np.array([params.margin_u, params.margin_v, *upper.tolist(), 1.0 / (2.0 * params.sigma_d ** 2),
                              1.0 / (2.0 * self.sigma_r ** 2), 1.0 / (2.0 * params.sigma_q ** 2)])
        self._icfg = np.array([_POINTS[method.points], _POINT_WEIGHT[method.point_weight],
                               _POSE_WEIGHT[method.pose_weight], reference_point, method.translation,
                               method.rotation, 0, method.log_depth], dtype=np.int64)
        self._ones = np.ones(2 * n_points)
        self._no_q = np.zeros(0)
        if joint_limits is None:
            self._q_lower = self._q_upper = self._no_q
        else:
            self._q_lower, self._q_upper = (np.asarray(x, dtype=float).copy() for x in joint_limits)
        self._icfg_q = self._icfg.copy()
        self._icfg_q[6] = 1

    def __call__(self, pixels: np.ndarray, visibility: np.ndarray, camera_position, joint_positions=None):
        h = self._ones
        if self.method.point_weight == "kc2011":
            h = kc2011_weights(pixels, self.intrinsics, self.params).ravel()
        w = np.empty(self.layout.size)
        if joint_positions is None or self.limits is None:
            q, icfg = self._no_q, self._icfg
        else:
            q, icfg = joint_positions, self._icfg_q
        lam1, lam2 = _weights_kernel(pixels, visibility, h, camera_position, self.a, self._origin, q,
                                     self._q_lower, self._q_upper, self._cfg, icfg, w)
        return w, lam1, lam2


class StepLaw:
    """e, J of the rows a method can use and V = −μ (ΛJ)⁺ Λe, for one camera (`feature_stack` + `weighted_law`)."""

    def __init__(self, method: Method, features_desired: np.ndarray, depths_desired: np.ndarray, gain: float,
                 interaction: str = "current", length_scale: float = 1.0, reference_point: int = 0):
        if interaction not in INTERACTION_CHOICES:
            raise ValueError(f"unknown interaction matrix choice {interaction!r}; "
                             f"expected one of {INTERACTION_CHOICES}")
        self.xy_des = np.ascontiguousarray(features_desired, dtype=float).reshape(-1, 2)
        self.Z_des = np.ascontiguousarray(depths_desired, dtype=float)
        self.gain, self.interaction, self.s = float(gain), interaction, float(length_scale)
        n = self.xy_des.shape[0]
        rows = method_rows(method, n, reference_point)
        self.rows = np.array(rows, dtype=np.int64)
        self._icfg = np.array([_POINTS[method.points], reference_point, method.log_depth, method.translation,
                               method.rotation, _INTERACTION[interaction]], dtype=np.int64)
        self._J_des_points = point_rows(self.xy_des, self.Z_des)
        self._J_des_depth = log_depth_rows(self.xy_des, self.Z_des)
        self._e = np.empty(len(rows))
        self._J = np.empty((len(rows), 6))

    def __call__(self, xy: np.ndarray, Z: np.ndarray, X_CdesC: np.ndarray, w: np.ndarray):
        """(V_C (6,), ‖e‖ over the rows in use) for features xy (N, 2), depths Z (N,), weights w (3N+6,)."""
        V = np.empty(6)
        status, error_norm = _law_kernel(xy, Z, X_CdesC, w, self.rows, self.xy_des, self.Z_des,
                                         self._J_des_points, self._J_des_depth, self._icfg, self.s, self.gain,
                                         self._e, self._J, V)
        if status == _RANK_DEFICIENT:  # the pseudo-inverse, as the law's definition says
            wr = w[self.rows]
            used = wr != 0
            V = -self.gain * (np.linalg.pinv(self._J[used] * wr[used, None]) @ (self._e[used] * wr[used]))
            if not np.all(np.isfinite(V)):
                status = _NOT_FINITE
        if status == _NOT_FINITE:  # a non-finite row in use: the run stops as diverged
            return np.full(6, np.nan), error_norm
        return V, error_norm
