"""How a run ends: the statuses and the stop rule, once, for the diagram's runner and the batch engine.

At every control instant t_k, before the twist of t_k is computed, `stop_reason` looks at the loop's state:

    TWIST_NOT_FINITE  the twist computed at t_(k-1) is not finite            -> diverged
    STATE_NOT_FINITE  the camera pose, a depth, or the pixel of a point in front of the camera is not finite
                      (NaN state is never `timeout` or `converged`)        -> diverged
    FEATURES_LOST     fewer points seen (visibility > 0) than the method needs (`required_points`), or 2.5D's
                      reference point not seen                              -> features_lost

A run stopped at t_k keeps its log up to step k − 1 (the steps whose twist was computed); its clock reads t_k.
A run that is not stopped ends `converged` or, if not, `joint_limit` (a joint within JOINT_LIMIT_MARGIN_RAD of
a limit) or `timeout` (`final_status`). `error` is an exception in the simulator.
"""
from __future__ import annotations

from drakevs.core.jit import njit
from drakevs.core.law import Points, PointWeight, get_method

STATUSES = ("converged", "timeout", "features_lost", "joint_limit", "diverged", "error")
MIN_IMAGE_POINTS = 4
JOINT_LIMIT_MARGIN_RAD = 1e-2

# stop_reason's answers.
RUNNING, TWIST_NOT_FINITE, STATE_NOT_FINITE, FEATURES_LOST = 0, 1, 2, 3
REASON_STATUS = {TWIST_NOT_FINITE: "diverged", STATE_NOT_FINITE: "diverged", FEATURES_LOST: "features_lost"}


def required_points(method_name: str, robot: str, pose: str) -> tuple[int, bool]:
    """(points that must stay seen, whether the reference point must): 4 for the pure image-point laws (their
    ΛJ has rank < 6 below four points) and for PnP; 2.5D needs its reference point."""
    method = get_method(method_name)
    needed = 0
    if method.points == Points.ALL and method.point_weight == PointWeight.ONE and not (
            method.translation and robot != "free"):  # hybrid-ibvs: pose rows on a robot
        needed = MIN_IMAGE_POINTS
    if pose == "pnp":
        needed = MIN_IMAGE_POINTS
    return needed, method.points == Points.REFERENCE


@njit(inline=True)
def stop_reason(V_previous, X_WC, pixels, depths, visibility, needed, needs_reference, reference_point):
    """The stop rule at one control instant (see the module docstring); returns (reason, points seen).
    A sum of x − x is 0 exactly when every x is finite (NaN otherwise): one test instead of one per number."""
    finite = 0.0
    for c in range(6):
        finite += V_previous[c] - V_previous[c]
    if finite != 0.0:
        return TWIST_NOT_FINITE, 0
    for i in range(3):
        for j in range(4):
            finite += X_WC[i, j] - X_WC[i, j]
    seen = 0
    for i in range(depths.shape[0]):
        z = depths[i]
        finite += z - z
        if z > 0:  # a point behind the camera has no pixel (NaN)
            finite += (pixels[i, 0] - pixels[i, 0]) + (pixels[i, 1] - pixels[i, 1])
        seen += 1 if visibility[i] > 0.0 else 0  # a fading point is still seen
    if finite != 0.0:
        return STATE_NOT_FINITE, 0
    if seen < needed or (needs_reference and not visibility[reference_point] > 0.0):
        return FEATURES_LOST, seen
    return RUNNING, seen


def stop_message(reason: int, seen: int, t: float) -> str:
    if reason == TWIST_NOT_FINITE:
        return f"non-finite twist at t = {t:.2f} s"
    if reason == STATE_NOT_FINITE:
        return f"non-finite camera state (pose, depth or pixel) at t = {t:.2f} s"
    return f"{seen} points visible at t = {t:.2f} s"


def final_status(metrics: dict) -> str:
    """The status of a run that was not stopped: converged, joint_limit or timeout."""
    if metrics["converged"]:
        return "converged"
    margin = metrics.get("min_joint_margin_rad")
    return "joint_limit" if margin is not None and margin < JOINT_LIMIT_MARGIN_RAD else "timeout"


def run_notes(method_name: str, robot: str) -> list:
    """What a reader of a run's result should know about the configuration itself."""
    if method_name == "hybrid-ibvs" and robot == "free":
        return ["hybrid-ibvs on the free camera: no joint limits, so lambda2 = 0 (pure IBVS)"]
    return []

