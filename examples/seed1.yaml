# Seed task 1 of Abdul Hafez (Tables 1 and 2; SPEC.md §1): the camera-retreat task.
# Pose rows are (Tx, Ty, Tz, R, P, Y): position in metres, R = Rz(R)·Ry(P)·Rx(Y) in radians.
name: seed1
description: "camera retreat: pure rotation of 0.78 rad about the optical axis"
initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]
desired_camera: [0.0, -1.7, 0.0, 0.0, 0.78, -1.57]
object_pose: [0.0, 0.0, 0.0, 0.0, 0.0, -1.57]
object_points:   # in the object frame, metres
  - [0.0, 0.0, 0.0]
  - [0.25, 0.25, 0.0]
  - [-0.25, 0.25, 0.0]
  - [-0.25, -0.25, 0.0]
  - [-0.25, 0.25, -0.2]
  - [-0.2, -0.2, 0.1]
intrinsics: {fx: 1000.0, fy: 1000.0, cx: 320.0, cy: 240.0, width: 640, height: 480}
scale: 1.0
placement: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
# Run parameters (RunConfig, field for field; command-line options override them). These are the defaults.
run:
  method: hybrid
  gain: 0.5
  period: 0.02
  duration: 20.0
  interaction: current
  weights: {sigma_d: 30.0, sigma_r: 0.05, margin_u: 40.0, margin_v: 40.0}
