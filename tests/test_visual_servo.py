"""drakevs.VisualServo: the law alone, in a plain Python loop, reproduces the diagram's run step for step."""
import numpy as np
import pytest

import drakevs
from drakevs.config import RunConfig
from drakevs.core.camera import view
from drakevs.core.se3 import exp_twist, inverse
from drakevs.runner import run
from drakevs.scenarios import get_task


def servo_loop(task, servo, steps, period=0.02):
    """A user's loop: an ideal camera moved by the twist, the law computed from its view."""
    X_WC, X_CdesW = task.X_WC_initial.copy(), inverse(task.X_WC_desired)
    trajectory = []
    for _ in range(steps):
        pixels, depths = view(X_WC, task.points_W, task.intrinsics)
        trajectory.append(pixels)
        V_C = servo.compute(pixels, depths, X_CdesW @ X_WC)
        X_WC = X_WC @ exp_twist(V_C, period)
    return np.array(trajectory)


@pytest.mark.parametrize("method", ["hybrid", "kc2011", "pbvs", "2.5d"])
def test_a_plain_loop_around_visual_servo_reproduces_the_diagram_on_seed2(method):
    task = get_task("seed2")
    reference = run(task, RunConfig(method=method))
    xy_des_pixels, Z_des = task.view(task.X_WC_desired)
    servo = drakevs.VisualServo(method, xy_des_pixels, Z_des, gain=0.5)
    pixels = servo_loop(task, servo, reference.log.n_steps)
    np.testing.assert_allclose(pixels, reference.log.pixels, atol=1e-9, rtol=0.0)


def test_compute_exposes_the_error_jacobian_and_weights_of_the_call():
    task = get_task("seed2")
    servo = drakevs.VisualServo.for_task(task, method="hybrid")
    pixels, depths = task.view(task.X_WC_initial)
    V = servo.compute(pixels, depths, task.X_CdesC_initial)
    n = task.n_points
    assert servo.e.shape == (2 * n + 6,) and servo.J.shape == (2 * n + 6, 6)
    w = servo.row_weights[servo.rows]
    # The returned twist is the weighted least-squares solution of J V = −μ e with weights w.
    expected = -0.5 * np.linalg.lstsq(servo.J * w[:, None], servo.e * w, rcond=None)[0]
    np.testing.assert_allclose(V, expected, atol=1e-10)
    assert servo.lambda1 + servo.lambda2 == pytest.approx(1.0)
    # The error rows are x − x* of the points and then t, θu of X_C*C.
    xy = (pixels - task.intrinsics.center) / task.intrinsics.focal
    np.testing.assert_allclose(servo.e[:2 * n], (xy - servo.desired_features).ravel(), atol=1e-14)
    np.testing.assert_allclose(servo.e[2 * n:2 * n + 3], task.X_CdesC_initial[:3, 3], atol=1e-14)


def test_features_and_pixels_give_the_same_twist():
    task = get_task("seed1")
    pixels, depths = task.view(task.X_WC_initial)
    a = drakevs.VisualServo.for_task(task, method="kc2011").compute(pixels, depths, task.X_CdesC_initial)
    xy = (pixels - task.intrinsics.center) / task.intrinsics.focal
    b = drakevs.VisualServo.for_task(task, method="kc2011").compute(features=xy, depths=depths,
                                                                      X_CdesC=task.X_CdesC_initial)
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_bad_arguments_name_the_problem():
    with pytest.raises(ValueError, match="unknown method"):
        drakevs.VisualServo("ibvs2", np.zeros((4, 2)), np.ones(4))
    with pytest.raises(ValueError, match="desired depths"):
        drakevs.VisualServo("ibvs", np.zeros((4, 2)), np.ones(3))
