"""The metrics of docs/metrics.md from a run's trajectory."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drakevs.core.camera import Intrinsics, border_distance
from drakevs.core.se3 import rotation_distance
from drakevs.core.weights import distance_to_segment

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


@dataclass
class Trajectory:
    """What the metrics need, one entry per control step (the state before that step's twist is applied).

    p_WC (T, 3), R_WC (T, 3, 3) in the task's scene frame; pixels (T, N, 2) true projections (NaN behind the
    camera); twists (T, 6) the commanded V_C; joint_positions (T, 7) on a robot.
    """

    t: np.ndarray
    p_WC: np.ndarray
    R_WC: np.ndarray
    pixels: np.ndarray
    twists: np.ndarray
    joint_positions: np.ndarray | None = None


def pixel_errors(pixels: np.ndarray, pixels_desired: np.ndarray) -> np.ndarray:
    """Mean over points of the pixel distance to the desired pixel, per step (NaN if a point is behind)."""
    return np.mean(np.linalg.norm(pixels - pixels_desired, axis=-1), axis=-1)


def settle_time(t: np.ndarray, signal: np.ndarray, threshold: float):
    """First time after which `signal` stays below `threshold`, or None if it does not settle."""
    above = ~(signal < threshold)
    if above[-1]:
        return None
    idx = np.flatnonzero(above)
    return float(t[0] if idx.size == 0 else t[idx[-1] + 1])


def compute_metrics(traj: Trajectory, p_WCdes: np.ndarray, R_WCdes: np.ndarray, pixels_desired: np.ndarray,
                    intrinsics: Intrinsics, scale: float = 1.0, joint_lower=None, joint_upper=None) -> dict:
    """Every metric of docs/metrics.md except the two stability ones (filled by drakevs.core.stability)."""
    px_err = pixel_errors(traj.pixels, pixels_desired)
    pos_err = np.linalg.norm(traj.p_WC - p_WCdes, axis=-1)
    rot_err = rotation_distance(traj.R_WC, R_WCdes)
    p0 = traj.p_WC[0]
    z0 = traj.R_WC[0][:, 2]
    border = border_distance(traj.pixels, intrinsics)
    final_px = float(px_err[-1])
    m = {
        "converged": bool(pos_err[-1] < POSITION_TOL_M * scale and rot_err[-1] < ROTATION_TOL_RAD
                          and final_px < PIXEL_TOL_PX),
        "convergence_time_s": settle_time(traj.t, px_err, SETTLED_PIXEL_ERROR_PX),
        "final_position_error_m": float(pos_err[-1]),
        "final_rotation_error_rad": float(rot_err[-1]),
        "final_pixel_error_px": final_px,
        "path_length_m": float(np.sum(np.linalg.norm(np.diff(traj.p_WC, axis=0), axis=-1))),
        "straight_line_distance_m": float(np.linalg.norm(p_WCdes - p0)),
        "max_path_deviation_m": float(np.max(distance_to_segment(traj.p_WC, p0, p_WCdes))),
        "camera_retreat_m": float(np.max(np.maximum(0.0, -(traj.p_WC - p0) @ z0))),
        "max_abs_vz": float(np.max(np.abs(traj.twists[:, 2]))),
        "min_border_distance_px": float(np.min(border)),
        "features_left_image": bool(np.any(border < 0)),
        "min_joint_margin_rad": None,
        "max_tracking_error_rad": None,  # the robot's joint loop, max |q − q_d| (filled by the runner)
        "lyapunov_decrease_fraction": None,
        "min_stability_eig": None,
        # The constrained laws (qp, hybrid-qp): control steps with a constraint active, and with the constraints
        # relaxed (infeasible); None for the other methods (core.constraints.constraint_step_counts).
        "constraint_active_steps": None,
        "constraint_relaxed_steps": None,
    }
    if traj.joint_positions is not None and joint_lower is not None:
        q = traj.joint_positions
        m["min_joint_margin_rad"] = float(np.min(np.minimum(q - joint_lower, joint_upper - q)))
    return m
