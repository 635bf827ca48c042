# drakevs robot description of the bundled UR5e (ur5e.urdf: published DH parameters, primitive geometry).
name: ur5e
model: ur5e.urdf
base_frame: base_link
camera_parent: tool0
camera_offset: [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]   # 5 cm out of the flange, optical axis along tool0's z
home: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
desired_camera: [0.55, 0.0, 0.35, -1.5708, 0.0, -1.5708]   # in front of the base, looking along +x
scale: 0.2
