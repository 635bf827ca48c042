"""One control step for one camera, as the diagram runs it: the maths of `weights`, `features` and `law`
specialised per method, with the rows a method cannot use left out and scalar maths for the 3-vectors.

The batched functions (`row_weights`, `feature_stack`, `weighted_law`) are the reference: tests check that these
give the same numbers to rounding. The specialisation exists because numpy's per-call overhead (~1 µs) dominates
a 24x6 problem: the batched path makes ~100 calls, this one ~30.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from drakevs.core.camera import Intrinsics
from drakevs.core.features import INTERACTION_CHOICES, RowLayout, log_depth_rows, point_rows, theta_u_interaction
from drakevs.core.law import Method, method_rows
from drakevs.core.se3 import theta_u
from drakevs.core.weights import WeightParams, _distance_to_segment_single, kc2011_weights

_EXP_CLIP = 700.0

_RANK_TOL = 1e-12


class StepWeights:
    """`row_weights` of one method for one camera: (w (3N+6,), λ1, λ2) from pixels, visibility and position."""

    def __init__(self, method: Method, n_points: int, intrinsics: Intrinsics, params: WeightParams,
                 segment_start: np.ndarray, reference_point: int = 0, path_scale: float = 1.0,
                 joint_limits: tuple | None = None):
        self.method, self.n = method, n_points
        self.intrinsics, self.params = intrinsics, params
        self.layout = layout = RowLayout(n_points)
        self.a = np.asarray(segment_start, dtype=float)
        self._origin = np.zeros(3)
        self.reference_point = reference_point
        self.sigma_r = params.sigma_r * path_scale
        self.limits = joint_limits
        self._margin = np.array([params.margin_u, params.margin_v])
        self._upper = intrinsics.size - self._margin
        self._template = np.zeros(layout.size)
        pose_one = method.pose_weight == "one"
        if method.translation and pose_one:
            self._template[layout.translation] = 1.0
        if method.rotation and pose_one:
            self._template[layout.rotation] = 1.0
        self._needs_lambdas = method.point_weight in ("lambda1", "visibility") or method.pose_weight == "lambda2"
        # Scalars for the per-step maths, precomputed once.
        self._bounds = (params.margin_u, params.margin_v, *self._upper.tolist())
        self._inv_2sd2 = 1.0 / (2.0 * params.sigma_d ** 2)
        self._inv_2sr2 = 1.0 / (2.0 * self.sigma_r ** 2)
        self._pose_rows = slice(layout.translation.start if method.translation else layout.rotation.start,
                                layout.rotation.stop if method.rotation else layout.translation.stop)

    def __call__(self, pixels: np.ndarray, visibility: np.ndarray, camera_position, joint_positions=None):
        m, layout = self.method, self.layout
        w = self._template.copy()
        lam1 = lam2 = None
        if self._needs_lambdas:
            # SPEC §4's d_i in scalar maths (N is small): clamped at 0, a lost or NaN point counts as on the border.
            m0, n0, u1, v1 = self._bounds
            d_min = math.inf
            for (u, v), seen in zip(pixels.tolist(), visibility.tolist()):
                d = min(u - m0, v - n0, u1 - u, v1 - v) if seen > 0 and u == u and v == v else 0.0  # u == u: not NaN
                d_min = min(d_min, d if d > 0 else 0.0)
            log_w2d = -d_min * d_min * self._inv_2sd2
            if m.point_weight == "visibility":
                lam1 = math.exp(log_w2d)
            else:
                r = _distance_to_segment_single(camera_position, self.a, self._origin)
                log_w3d = -r * r * self._inv_2sr2
                lam1 = 1.0 / (1.0 + math.exp(min(_EXP_CLIP, max(-_EXP_CLIP, log_w3d - log_w2d))))
                lam2 = 1.0 - lam1
        if m.pose_weight == "joint_margin":
            if joint_positions is None:
                lam2 = 0.0
            else:
                lo, hi = self.limits
                margin = max(float(np.minimum(joint_positions - lo, hi - joint_positions).min()), 0.0)
                lam2 = math.exp(-margin * margin / (2.0 * self.params.sigma_q ** 2))

        fade = np.fmax(visibility, 0.0)
        if m.points == "all":
            if m.point_weight == "kc2011":
                w[layout.points] = kc2011_weights(pixels, self.intrinsics, self.params).ravel() * np.repeat(fade, 2)
            else:
                g = 1.0 if m.point_weight == "one" else lam1
                w[0:2 * self.n:2] = w[1:2 * self.n:2] = fade * g
        elif m.points == "reference":
            k = self.reference_point
            w[2 * k:2 * k + 2] = fade[k]
            if m.log_depth:
                w[layout.log_depth.start + k] = fade[k]
        if m.pose_weight != "one" and (m.translation or m.rotation):
            w[self._pose_rows] = lam2  # translation and θu rows are contiguous
        if lam1 is None:
            lam1 = _mean_nonzero(w[layout.points]) if m.points != "none" else 0.0
        if lam2 is None:
            lam2 = _mean_nonzero(w[layout.pose]) if (m.translation or m.rotation) else 0.0
        return w, lam1, lam2


class StepLaw:
    """e, J of the rows a method can use and V = −μ (ΛJ)⁺ Λe, for one camera (`feature_stack` + `weighted_law`)."""

    def __init__(self, method: Method, features_desired: np.ndarray, depths_desired: np.ndarray, gain: float,
                 interaction: str = "current", length_scale: float = 1.0, reference_point: int = 0):
        if interaction not in INTERACTION_CHOICES:
            raise ValueError(f"unknown interaction matrix choice {interaction!r}; "
                             f"expected one of {INTERACTION_CHOICES}")
        self.xy_des = np.asarray(features_desired, dtype=float).reshape(-1, 2)
        self.Z_des = np.asarray(depths_desired, dtype=float)
        self.gain, self.interaction, self.s = float(gain), interaction, float(length_scale)
        n = self.xy_des.shape[0]
        rows = method_rows(method, n, reference_point)
        self.rows = np.array(rows)
        self.points = method.points
        self.log_depth, self.translation, self.rotation = method.log_depth, method.translation, method.rotation
        self.k = reference_point
        self._sel = slice(None) if method.points == "all" else slice(reference_point, reference_point + 1)
        self._J = np.zeros((len(rows), 6))  # structural zeros are never written
        self._e = np.zeros(len(rows))
        m = 0 if method.points == "none" else 2 * (n if method.points == "all" else 1)
        self._m = m
        self._Jx, self._Jy = self._J[0:m:2], self._J[1:m:2]  # views: the x rows and the y rows of the points
        self._iz = np.empty(m // 2)
        self._J_des_points = point_rows(self.xy_des[self._sel], self.Z_des[self._sel])
        self._J_des_depth = log_depth_rows(self.xy_des, self.Z_des)
        self._xy_des_flat = self.xy_des[self._sel].ravel()
        self._eye = np.eye(3)

    def __call__(self, xy: np.ndarray, Z: np.ndarray, X_CdesC: np.ndarray, w: np.ndarray):
        """(V_C (6,), ‖e‖ over the rows in use) for features xy (N, 2), depths Z (N,), weights w (3N+6,)."""
        J, e, m = self._J, self._e, self._m
        current = self.interaction == "current"
        if m:
            pts, Zs = xy[self._sel], Z[self._sel]
            e[:m] = pts.ravel() - self._xy_des_flat
            if current:  # the rows of SPEC §2, written in place into the x rows and the y rows of J
                x, y = pts[:, 0], pts[:, 1]
                Jx, Jy = self._Jx, self._Jy
                iz = np.divide(1.0, Zs, out=self._iz)
                np.negative(iz, out=Jx[:, 0])
                Jy[:, 1] = Jx[:, 0]
                np.multiply(x, iz, out=Jx[:, 2])
                np.multiply(y, iz, out=Jy[:, 2])
                np.multiply(x, y, out=Jx[:, 3])
                np.negative(Jx[:, 3], out=Jy[:, 4])
                np.multiply(x, x, out=Jx[:, 4])
                Jx[:, 4] += 1.0
                np.negative(Jx[:, 4], out=Jx[:, 4])
                Jx[:, 5] = y
                np.multiply(y, y, out=Jy[:, 3])
                Jy[:, 3] += 1.0
                np.negative(x, out=Jy[:, 5])
            else:
                J[:m] = self._mix(point_rows(pts, Zs), self._J_des_points)
        i = m
        if self.log_depth:
            k = self.k
            ratio = Z[k] / self.Z_des[k]
            e[i] = math.log(ratio) if ratio > 0 else math.nan
            J[i] = self._mix(log_depth_rows(xy[k:k + 1], Z[k:k + 1])[0], self._J_des_depth[k])
            i += 1
        R = X_CdesC[:3, :3]
        if self.translation:
            e[i:i + 3] = X_CdesC[:3, 3] / self.s
            J[i:i + 3, 0:3] = (R if current else 0.5 * (R + self._eye) if self.interaction == "mean"
                               else self._eye) / self.s
            i += 3
        if self.rotation:
            tu = theta_u(R)
            e[i:i + 3] = tu
            if current:
                J[i:i + 3, 3:6] = theta_u_interaction(tu)
            else:
                J[i:i + 3, 3:6] = 0.5 * (theta_u_interaction(tu) + self._eye) if self.interaction == "mean" \
                    else self._eye
        wr = w[self.rows]
        if np.count_nonzero(wr) == wr.shape[0]:
            error_norm = math.sqrt(float(e @ e))
            JtW2 = J.T * (wr * wr)
            A = JtW2 @ J
            b = JtW2 @ e
        else:  # unused rows may hold NaN (a lost point): they drop out
            used = wr != 0
            error_norm = math.sqrt(float(np.dot(e[used], e[used])))
            J, e, wr = J[used], e[used], wr[used]
            JtW2 = J.T * (wr * wr)
            A = JtW2 @ J
            b = JtW2 @ e
        # Cholesky solve of the normal equations (LAPACK dposv: a fraction of numpy.linalg.solve's overhead); a
        # failed or near-zero pivot means ΛJ has rank < 6: the pseudo-inverse then, as the law's definition says.
        chol, V, info = _dposv(A, b)
        pivots = chol.ravel()[::7].tolist()
        if info != 0 or min(pivots) ** 2 <= _RANK_TOL * max(pivots) ** 2:
            if not math.isfinite(float(A.sum() + b.sum())):
                return np.full(6, np.nan), error_norm
            V = np.linalg.pinv(J * wr[:, None]) @ (e * wr)
        V = -self.gain * V
        if not all(map(math.isfinite, V.tolist())):  # a non-finite row in use: the run stops as diverged
            return np.full(6, np.nan), error_norm
        return V, error_norm

    def _mix(self, current, desired):
        if self.interaction == "current":
            return current
        if self.interaction == "desired":
            return desired
        return 0.5 * (current + desired)


def _mean_nonzero(block: np.ndarray) -> float:
    nz = block[block != 0]
    return float(nz.mean()) if nz.size else 0.0
