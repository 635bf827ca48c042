# drakevs robot description of the bundled UR5e (ur5e.urdf: published DH parameters, primitive geometry).
name: ur5e
model: ur5e.urdf
base_frame: base_link
camera_parent: tool0
camera_offset: [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]   # 5 cm out of the flange, optical axis along tool0's z
home: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
# The goal camera 0.45 m in front of the base, 0.2 m to its right, 0.4 m up, looking along +x tilted 0.47 rad
# upwards: the wrist stays clear of its singularity (|sin q5| >= 0.69 at both seed tasks' start and goal) and
# no joint reaches its speed limit (looking level along +x, seed 2 starts at q5 = -3.10 rad, nearly singular).
desired_camera: [0.45, -0.2, 0.4, -1.5708, 0.0, -1.1]
scale: 0.2
