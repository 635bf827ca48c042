"""The stop rule (core.status) and the metrics accumulator (core.metrics), each against its definition."""
import numpy as np
import pytest

from drakevs.core.camera import border_distance
from drakevs.core.metrics import compute_metrics
from drakevs.core.se3 import exp_twist, rotation_distance
from drakevs.core.status import (FEATURES_LOST, RUNNING, STATE_NOT_FINITE, TWIST_NOT_FINITE, required_points,
                                 stop_reason)
from drakevs.core.weights import distance_to_segment
from drakevs.scenarios import seed_task


def _state():
    task = seed_task("seed2")
    pixels, Z = task.view(task.X_WC_initial)
    return task.X_WC_initial.copy(), pixels, Z, np.ones(task.n_points)


def test_stop_rule_diverges_on_any_non_finite_state_and_counts_seen_points():
    X, pixels, Z, vis = _state()
    V = np.zeros(6)
    assert stop_reason(V, X, pixels, Z, vis, 4, False, 0) == (RUNNING, 6)
    for name, index in (("twist", (0,)), ("pose", (0, 3)), ("depth", (2,)), ("pixel", (1, 0))):
        args = [a.copy() for a in (V, X, pixels, Z)]
        target = {"twist": args[0], "pose": args[1], "depth": args[3], "pixel": args[2]}[name]
        target[index] = np.nan
        reason, _ = stop_reason(*args, vis, 4, False, 0)
        assert reason == (TWIST_NOT_FINITE if name == "twist" else STATE_NOT_FINITE), name
    behind = pixels.copy()
    behind[1] = np.nan  # a point behind the camera has NaN pixels: not a NaN state, just not seen
    Z_behind = Z.copy()
    Z_behind[1] = -1.0
    vis_lost = vis.copy()
    vis_lost[[1, 2, 3]] = 0.0
    assert stop_reason(V, X, behind, Z_behind, vis_lost, 4, False, 0) == (FEATURES_LOST, 3)
    assert stop_reason(V, X, behind, Z_behind, vis_lost, 0, False, 0) == (RUNNING, 3)
    assert stop_reason(V, X, pixels, Z, vis_lost, 0, True, 2) == (FEATURES_LOST, 3)  # 2.5D's reference point
    assert required_points("ibvs", "free", "ground-truth") == (4, False)
    assert required_points("hybrid-ibvs", "iiwa", "ground-truth") == (0, False)
    assert required_points("pbvs", "free", "pnp") == (4, False)
    assert required_points("2.5d", "free", "ground-truth") == (0, True)


@pytest.mark.parametrize("scale", [0.2, 1.0])
def test_metrics_accumulator_equals_the_definitions_on_a_trajectory(scale):
    task = seed_task("seed2").scaled(scale)
    rng = np.random.default_rng(0)
    X = [task.X_WC_initial]
    for _ in range(60):
        X.append(X[-1] @ exp_twist(rng.normal(scale=0.05, size=6) * np.r_[[scale] * 3, [1.0] * 3]))
    X = np.array(X + [task.X_WC_desired] * 10)  # ends settled at the goal: a convergence time
    p, R = X[:, :3, 3], X[:, :3, :3]
    pixels = task.view(X)[0]
    V = rng.normal(size=(len(X), 6))
    pixels_des = task.view(task.X_WC_desired)[0]
    p_des, R_des = task.X_WC_desired[:3, 3], task.X_WC_desired[:3, :3]
    m = compute_metrics(0.02, p, R, pixels, V, p_des, R_des, pixels_des, task.intrinsics, scale)
    px_err = np.linalg.norm(pixels - pixels_des, axis=-1).mean(-1)
    unsettled = np.flatnonzero(~(px_err < 1.0))
    assert m["path_length_m"] == pytest.approx(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=-1)), rel=1e-12)
    assert m["max_path_deviation_m"] == pytest.approx(np.max(distance_to_segment(p, p[0], p_des)), rel=1e-12)
    assert m["camera_retreat_m"] == pytest.approx(np.max(np.maximum(0, -(p - p[0]) @ R[0][:, 2])), rel=1e-12)
    assert m["max_abs_vz"] == np.max(np.abs(V[:, 2]))
    assert m["min_border_distance_px"] == np.min(border_distance(pixels, task.intrinsics))
    assert m["final_pixel_error_px"] == pytest.approx(px_err[-1], rel=1e-12)
    assert m["final_position_error_m"] == pytest.approx(np.linalg.norm(p[-1] - p_des), rel=1e-12)
    assert m["final_rotation_error_rad"] == pytest.approx(float(rotation_distance(R[-1], R_des)), rel=1e-12)
    assert m["convergence_time_s"] == pytest.approx(0.02 * (unsettled[-1] + 1)) and m["converged"]
    assert m["straight_line_distance_m"] == pytest.approx(np.linalg.norm(p_des - p[0]), rel=1e-12)
    V[5, 2] = np.nan  # a NaN twist in the log propagates, as a max over the log would
    assert np.isnan(compute_metrics(0.02, p, R, pixels, V, p_des, R_des, pixels_des, task.intrinsics)["max_abs_vz"])


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_stop_rule_diverges_on_a_non_finite_number_anywhere(value):
    """Every number the rule reads, one at a time: the twist, the 3x4 pose, a depth, the pixel of a point in front
    of the camera; a point behind the camera may have any pixel."""
    X, pixels, Z, vis = _state()
    V = np.zeros(6)
    n = len(Z)
    places = [("twist", (c,)) for c in range(6)] + [("pose", (i, j)) for i in range(3) for j in range(4)] + \
        [("depth", (i,)) for i in range(n)] + [("pixel", (i, c)) for i in range(n) for c in range(2)]
    for name, index in places:
        args = {"twist": V.copy(), "pose": X.copy(), "pixel": pixels.copy(), "depth": Z.copy()}
        args[name][index] = value
        reason, _ = stop_reason(args["twist"], args["pose"], args["pixel"], args["depth"], vis, 4, False, 0)
        assert reason == (TWIST_NOT_FINITE if name == "twist" else STATE_NOT_FINITE), (name, index)
    behind_Z, behind_pixels = Z.copy(), pixels.copy()
    behind_Z[0], behind_pixels[0] = -1.0, value
    assert stop_reason(V, X, behind_pixels, behind_Z, vis, 4, False, 0) == (RUNNING, n)
