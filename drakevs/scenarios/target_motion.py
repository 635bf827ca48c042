"""A moving target: the object's pose as a function of time, and what a run reports about following it.

The desired camera pose is fixed to the object (X_OC* constant), so when the object moves the goal moves with it;
the goal features (what the camera sees at the goal) do not change.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drakevs.core.metrics import pixel_errors
from drakevs.core.se3 import inverse, rotation_from_theta_u
from drakevs.errors import BadInput

# Bounds on each component of the velocities: the task's own bounds (scenarios.tasks.MAX_LENGTH_M = 1e6 m on a
# coordinate, MAX_ANGLE_RAD = 1e4 rad on an angle) covered in one second. 1e6 m/s is a three-hundredth of the
# speed of light, 1e4 rad/s some 1600 turns a second: beyond them a velocity is a typo, and its poses overflow.
MAX_LINEAR_SPEED_M_S = 1e6
MAX_ANGULAR_SPEED_RAD_S = 1e4


@dataclass(frozen=True)
class TargetMotion:
    """The object moves with a constant velocity in the scene frame W from t = 0 until `until_s`, then stops.

    linear_velocity: of the object's origin, in W (m/s), each component within ±MAX_LINEAR_SPEED_M_S.
    angular_velocity: in W, about the object's origin (rad/s), each within ±MAX_ANGULAR_SPEED_RAD_S. until_s: when
    the motion stops (s); None: it never does. BadInput naming target_motion.<field>[k] otherwise.
    """

    linear_velocity: tuple = (0.0, 0.0, 0.0)
    angular_velocity: tuple = (0.0, 0.0, 0.0)
    until_s: float | None = None

    def __post_init__(self):
        from drakevs.config import check_real
        for name, bound in (("linear_velocity", MAX_LINEAR_SPEED_M_S), ("angular_velocity", MAX_ANGULAR_SPEED_RAD_S)):
            given = tuple(getattr(self, name))
            if len(given) != 3:
                raise BadInput(f"target_motion.{name} must be 3 finite numbers, got {getattr(self, name)}")
            value = tuple(check_real(f"target_motion.{name}[{k}]", x, -bound, bound) for k, x in enumerate(given))
            object.__setattr__(self, name, value)
        if self.until_s is not None and not (np.isfinite(self.until_s) and self.until_s >= 0):
            raise BadInput(f"target_motion.until_s must be a non-negative finite time, got {self.until_s}")

    def object_pose(self, X_WO_initial: np.ndarray, t) -> np.ndarray:
        """X_WO at time t (a scalar, or an array of times: (T, 4, 4)): p(t) = p0 + v τ, R(t) = exp([ω] τ) R0,
        τ = min(t, until_s)."""
        tau = np.asarray(t, dtype=float)
        if self.until_s is not None:
            tau = np.minimum(tau, self.until_s)
        tau = np.maximum(tau, 0.0)
        X = np.broadcast_to(np.asarray(X_WO_initial, dtype=float), tau.shape + (4, 4)).copy()
        R = rotation_from_theta_u(tau[..., None] * np.asarray(self.angular_velocity))
        X[..., :3, :3] = R @ X[..., :3, :3]
        X[..., :3, 3] = X[..., :3, 3] + tau[..., None] * np.asarray(self.linear_velocity)
        return X

    def scaled(self, s: float) -> "TargetMotion":
        """The same motion in the scene scaled by s about the object (lengths, so velocities, times s)."""
        return TargetMotion(tuple(s * v for v in self.linear_velocity), self.angular_velocity, self.until_s)


def desired_camera_at(task, t) -> np.ndarray:
    """The goal camera pose X_WC*(t) of a task whose object moves (its X_WC_desired when it stands still)."""
    if getattr(task, "target_motion", None) is None:
        return np.broadcast_to(task.X_WC_desired, np.shape(t) + (4, 4)).copy()
    X_WO = task.target_motion.object_pose(task.X_WO, t)
    return X_WO @ (inverse(task.X_WO) @ task.X_WC_desired)


def tracking_metrics(task, t, p_WC, pixels) -> dict:
    """While the target moves (the second half of its motion, when a proportional law has settled on its lag):
    `tracking_error_px`, the largest mean pixel error, and `tracking_error_m`, the largest distance of the camera
    from the moving goal. None for a task whose target stands still."""
    motion = getattr(task, "target_motion", None)
    if motion is None:
        return {"tracking_error_px": None, "tracking_error_m": None}
    t = np.asarray(t)
    end = t[-1] if motion.until_s is None else min(motion.until_s, t[-1])
    window = (t >= 0.5 * end) & (t <= end)
    pixels_desired, _ = task.view(task.X_WC_desired)
    goal = desired_camera_at(task, t[window])
    return {"tracking_error_px": float(np.max(pixel_errors(pixels[window], pixels_desired))),
            "tracking_error_m": float(np.max(np.linalg.norm(p_WC[window] - goal[:, :3, 3], axis=-1)))}
