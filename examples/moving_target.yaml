# Seed task 1's scene with a moving target: the object slides 0.4 m sideways and 0.1 m up while turning
# 0.3 rad about the vertical, over 10 s, then stops; the goal (the desired camera pose relative to the object)
# moves with it. Pose rows are (Tx, Ty, Tz, R, P, Y): metres, R = Rz(R)·Ry(P)·Rx(Y) in radians.
name: moving_target
description: "the camera follows an object moving at constant velocity for 10 s, then settles on it"
initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]
desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]
object_pose: [0.0, 0.0, 0.0, 0.0, 0.0, -1.57]
target_motion:
  linear_velocity: [0.04, 0.0, 0.01]    # m/s, scene frame
  angular_velocity: [0.0, 0.0, 0.03]    # rad/s, scene frame, about the object's origin
  until_s: 10.0
run:
  method: hybrid
  duration: 25.0
