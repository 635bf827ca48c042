"""The metrics of docs/metrics.md, once: an accumulator fed one control step at a time (the batch engine feeds it B
tasks per step; a logged run's trajectory is fed step by step by `compute_metrics`).

    acc = MetricsAccumulator(p_WCdes (B, 3), R_WCdes (B, 3, 3), pixels_desired (B, N, 2), intrinsics,
                             scale (B,), period, joint_limits=None)
    accumulate_one(acc.acc[b], k, X_WC, pixels, pixels_des, V, q, q_limits, W, H)  # compiled: step k of task b
    acc.update_trajectory(b, X_WC (T, 4, 4), pixels (T, N, 2), V (T, 6), q=None)   # a logged run, step by step
    acc.metrics(b) -> dict of METRIC_NAMES (the two stability metrics None: core.stability fills them)

A step holds the state before its twist is applied (the true pose and pixels, NaN pixels behind the camera) and
the commanded twist. A NaN along the run propagates into the max/sum metrics, as it would over the whole log.
"""
from __future__ import annotations

import math

import numpy as np

from drakevs.core.camera import Intrinsics, border_distance_one
from drakevs.core.jit import compiled_array, njit
from drakevs.core.se3 import rotation_distance
from drakevs.core.weights import segment_distance

METRIC_NAMES = (
    "converged", "convergence_time_s", "final_position_error_m", "final_rotation_error_rad",
    "final_pixel_error_px", "path_length_m", "straight_line_distance_m", "max_path_deviation_m",
    "camera_retreat_m", "max_abs_vz", "min_border_distance_px", "features_left_image", "min_joint_margin_rad",
    "max_tracking_error_rad", "lyapunov_decrease_fraction", "min_stability_eig",
    "constraint_active_steps", "constraint_relaxed_steps",
)

# The convergence thresholds of docs/metrics.md.
POSITION_TOL_M = 1e-3
ROTATION_TOL_RAD = 1e-3
PIXEL_TOL_PX = 0.5
SETTLED_PIXEL_ERROR_PX = 1.0

# The accumulator's columns (one row per task).
(_STEPS, _PATH, _DEVIATION, _RETREAT, _VZ, _BORDER, _UNSETTLED, _PX_ERROR, _MARGIN) = range(9)
_P0, _Z0, _P, _R, _P_DES = 9, 12, 15, 18, 27
_COLUMNS = 30


@njit(inline=True)
def _max(a, b):
    """max propagating NaN (np.max's rule)."""
    return math.nan if (a != a or b != b) else max(a, b)


@njit(inline=True)
def _min(a, b):
    return math.nan if (a != a or b != b) else min(a, b)


@njit(inline=True)
def pixel_error_one(pixels, pixels_des):
    """Mean over the points of the distance (px) to the desired pixel (NaN if a point is behind the camera)."""
    error = 0.0
    for i in range(pixels.shape[0]):
        du, dv = pixels[i, 0] - pixels_des[i, 0], pixels[i, 1] - pixels_des[i, 1]
        error += math.sqrt(du * du + dv * dv)
    return error / pixels.shape[0]


def pixel_errors(pixels: np.ndarray, pixels_desired: np.ndarray) -> np.ndarray:
    """pixel_error_one of each step: pixels (..., N, 2) against pixels_desired (N, 2) -> (...)."""
    pixels = np.asarray(pixels, dtype=float)
    flat = compiled_array(pixels.reshape((-1,) + pixels.shape[-2:]))
    out = np.empty(flat.shape[0])
    _pixel_errors(flat, compiled_array(pixels_desired), out)
    return out.reshape(pixels.shape[:-2])


@njit
def _pixel_errors(pixels, pixels_des, out):
    for k in range(pixels.shape[0]):
        out[k] = pixel_error_one(pixels[k], pixels_des)


@njit(inline=True)
def accumulate_one(acc, k, X, pixels, pixels_des, V, q, q_limits, width, height):
    """Step k of one task into its accumulator row acc (_COLUMNS,): X = X_WC (the top 3x4 is read)."""
    if acc[_STEPS] == 0:
        for i in range(3):
            acc[_P0 + i], acc[_Z0 + i] = X[i, 3], X[i, 2]
            acc[_P + i] = X[i, 3]
    path = 0.0
    for i in range(3):
        d = X[i, 3] - acc[_P + i]
        path += d * d
    acc[_PATH] += math.sqrt(path)
    retreat = 0.0
    for i in range(3):
        retreat -= (X[i, 3] - acc[_P0 + i]) * acc[_Z0 + i]
        acc[_P + i] = X[i, 3]
        for j in range(3):
            acc[_R + 3 * i + j] = X[i, j]
    acc[_RETREAT] = _max(acc[_RETREAT], _max(0.0, retreat))
    acc[_DEVIATION] = _max(acc[_DEVIATION], segment_distance(acc[_P:_P + 3], acc[_P0:_P0 + 3],
                                                             acc[_P_DES:_P_DES + 3]))
    acc[_VZ] = _max(acc[_VZ], abs(V[2]))
    for i in range(pixels.shape[0]):
        acc[_BORDER] = min(acc[_BORDER], border_distance_one(pixels[i, 0], pixels[i, 1], width, height, 0.0, 0.0))
    error = pixel_error_one(pixels, pixels_des)
    acc[_PX_ERROR] = error
    if not error < SETTLED_PIXEL_ERROR_PX:
        acc[_UNSETTLED] = k
    for j in range(q.shape[0]):
        acc[_MARGIN] = _min(acc[_MARGIN], min(q[j] - q_limits[0, j], q_limits[1, j] - q[j]))
    acc[_STEPS] += 1


@njit
def _accumulate_steps(acc, X, pixels, pixels_des, V, q, q_limits, width, height):
    for k in range(X.shape[0]):
        accumulate_one(acc, k, X[k], pixels[k], pixels_des, V[k], q[k], q_limits, width, height)


class MetricsAccumulator:
    """Running docs/metrics.md quantities of B tasks (see the module docstring)."""

    def __init__(self, p_WCdes, R_WCdes, pixels_desired, intrinsics: Intrinsics, scale, period: float,
                 joint_limits=None):
        self.p_des = np.asarray(p_WCdes, dtype=float)
        self.R_des = np.asarray(R_WCdes, dtype=float)
        self.pixels_des = compiled_array(pixels_desired)
        B = self.p_des.shape[0]
        self.scale = np.broadcast_to(np.asarray(scale, dtype=float), (B,))
        self.period = float(period)
        self.size = (float(intrinsics.width), float(intrinsics.height))
        self.q_limits = np.zeros((2, 0)) if joint_limits is None else np.asarray(joint_limits, dtype=float)
        self.acc = np.zeros((B, _COLUMNS))
        self.acc[:, _BORDER] = math.inf
        self.acc[:, _UNSETTLED] = -1.0
        self.acc[:, _MARGIN] = math.inf
        self.acc[:, _P_DES:_P_DES + 3] = self.p_des

    def update_trajectory(self, b: int, X_WC, pixels, V, q=None) -> None:
        """Every step of task b's trajectory, in order: X_WC (T, 4, 4), pixels (T, N, 2), V (T, 6), q (T, nq)."""
        T = X_WC.shape[0]
        _accumulate_steps(self.acc[b], compiled_array(X_WC), compiled_array(pixels),
                          self.pixels_des[b], compiled_array(V),
                          np.zeros((T, 0)) if q is None else compiled_array(q), self.q_limits,
                          *self.size)

    def metrics(self, b: int) -> dict:
        """The metrics of task b (docs/metrics.md)."""
        return self.metrics_of([b])[0]

    def metrics_of(self, tasks, extra: dict | None = None) -> list[dict]:
        """The metrics of each task of `tasks` (indices), computed together, each dict followed by the items of
        `extra` (the same for every task)."""
        tasks = np.asarray(tasks, dtype=np.int64)
        a = self.acc[tasks]
        p, R = a[:, _P:_P + 3], a[:, _R:_R + 9].reshape(-1, 3, 3)
        pos_err = np.linalg.norm(p - self.p_des[tasks], axis=-1)
        rot_err = rotation_distance(R, self.R_des[tasks]) if len(tasks) else np.zeros(0)
        converged = (pos_err < POSITION_TOL_M * self.scale[tasks]) & (rot_err < ROTATION_TOL_RAD) & (
            a[:, _PX_ERROR] < PIXEL_TOL_PX)
        steps, last_unsettled = a[:, _STEPS].astype(np.int64), a[:, _UNSETTLED].astype(np.int64)
        settled = last_unsettled != steps - 1
        convergence_time = np.where(settled, (last_unsettled + 1) * self.period, np.nan).tolist()
        margins = a[:, _MARGIN].tolist() if self.q_limits.shape[1] > 0 else [None] * len(tasks)
        nothing = [None] * len(tasks)
        # None: filled by others (the robot's joint loop: max |q − q_d|; core.stability; the constrained laws'
        # step counts, core.constraints.constraint_step_counts).
        columns = {
            "converged": converged.tolist(),
            "convergence_time_s": [None if t != t else t for t in convergence_time],
            "final_position_error_m": pos_err.tolist(),
            "final_rotation_error_rad": rot_err.tolist(),
            "final_pixel_error_px": a[:, _PX_ERROR].tolist(),
            "path_length_m": a[:, _PATH].tolist(),
            "straight_line_distance_m": np.linalg.norm(self.p_des[tasks] - a[:, _P0:_P0 + 3], axis=-1).tolist(),
            "max_path_deviation_m": a[:, _DEVIATION].tolist(),
            "camera_retreat_m": a[:, _RETREAT].tolist(),
            "max_abs_vz": a[:, _VZ].tolist(),
            "min_border_distance_px": a[:, _BORDER].tolist(),
            "features_left_image": (a[:, _BORDER] < 0).tolist(),
            "min_joint_margin_rad": margins,
            "max_tracking_error_rad": nothing,
            "lyapunov_decrease_fraction": nothing,
            "min_stability_eig": nothing,
            "constraint_active_steps": nothing,
            "constraint_relaxed_steps": nothing,
        }
        # Each dict a copy of one template (the columns that are the same for every task, and `extra`), updated
        # with the task's own values: a dict copy is cheaper than a dict built key by key.
        template = dict.fromkeys(columns) | dict(extra or {})
        names = list(template)
        varying = [name for name, value in columns.items() if value is not nothing]
        out = [template.copy() for _ in range(len(tasks))]
        for d, row in zip(out, zip(*(columns[name] for name in varying))):
            d.update(zip(varying, row))
        for j in np.flatnonzero(steps == 0).tolist():  # stopped before its first step: nothing to measure
            out[j] = {name: (False if name in ("converged", "features_left_image") else None) for name in names}
        return out


def compute_metrics(period, p_WC, R_WC, pixels, twists, p_WCdes, R_WCdes, pixels_desired, intrinsics: Intrinsics,
                    scale: float = 1.0, joint_positions=None, joint_limits=None) -> dict:
    """The metrics of one logged run: its steps (one per control period, s) fed to a MetricsAccumulator in order.
    p_WC (T, 3), R_WC (T, 3, 3), pixels (T, N, 2) true projections, twists (T, 6) commanded, joint_positions
    (T, nq) with joint_limits (lower, upper) on a robot."""
    T = len(p_WC)
    X = np.zeros((T, 4, 4))
    X[:, :3, :3], X[:, :3, 3], X[:, 3, 3] = R_WC, p_WC, 1.0
    acc = MetricsAccumulator(np.asarray(p_WCdes)[None], np.asarray(R_WCdes)[None], np.asarray(pixels_desired)[None],
                             intrinsics, scale, period, joint_limits if joint_positions is not None else None)
    acc.update_trajectory(0, X, pixels, twists, joint_positions)
    return acc.metrics(0)
