"""The control law alone in a loop of your own (README, "The law alone"): drakevs.VisualServo moves an ideal
camera from seed task 2's start to its goal; prints the final pixel error and the last step's λ1, λ2."""
import numpy as np

from drakevs import VisualServo
from drakevs.core.camera import view
from drakevs.core.se3 import exp_twist, inverse
from drakevs.scenarios import get_task


def main(argv=None):
    task = get_task("seed2")                                    # object points, intrinsics, start and goal poses
    goal_pixels, goal_depths = task.view(task.X_WC_desired)     # what the camera sees at the goal
    servo = VisualServo("hybrid", goal_pixels, goal_depths, gain=0.5)
    X_WC, X_CdesW = task.X_WC_initial, inverse(task.X_WC_desired)
    for k in range(1000):                                       # 20 s at 50 Hz
        pixels, depths = view(X_WC, task.points_W, task.intrinsics)   # your camera and tracker here
        V_C = servo.compute(pixels, depths, X_CdesW @ X_WC)     # [v; ω] in the camera frame
        X_WC = X_WC @ exp_twist(V_C, 0.02)                      # your robot here
    error = np.abs(pixels - goal_pixels).mean()
    print(f"mean pixel error {error:.3f} px; λ1 = {servo.lambda1:.3f}, λ2 = {servo.lambda2:.3f}; "
          f"‖e‖ = {servo.error_norm:.2e}; e, J, row weights: servo.e, servo.J, servo.row_weights")
    return error


if __name__ == "__main__":
    main()
