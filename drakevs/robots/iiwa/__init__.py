"""KUKA LBR iiwa 14 with an eye-in-hand camera: the model, the joint reference, the station, the camera IK.

- ``model``: the arm as data (``ArmModel``, ``IIWA14``), its model file, frames, limits and home pose;
- ``joint_reference``: the reference generator the joint loop tracks;
- ``station``: the plant and its joint loop in a caller's DiagramBuilder (``add_arm_station``, any ArmModel);
- ``ik``: the camera's forward and inverse kinematics.

Every public name of the four is importable from ``drakevs.robots.iiwa``.
"""

from drakevs.robots.iiwa.ik import camera_pose, solve_camera_ik
from drakevs.robots.iiwa.joint_reference import DEFAULT_RAMP_TIME, JointReference, joint_reference
from drakevs.robots.iiwa.model import (
    BASE_FRAME_NAME,
    CAMERA_FRAME_NAME,
    CAMERA_OFFSET_M,
    EFFORT_LIMIT,
    FLANGE_FRAME_NAME,
    FLANGE_HEIGHT_AT_ZERO_M,
    IIWA14,
    IIWA_URDF,
    JOINT_NAMES,
    NUM_JOINTS,
    Q_HOME,
    Q_LOWER,
    Q_UPPER,
    V_LIMIT,
    X_FLANGE_CAMERA,
    ArmModel,
    load_iiwa,
    make_iiwa_plant,
)
from drakevs.robots.iiwa.station import (
    DEFAULT_OMEGA,
    ArmStation,
    CameraPoseSelector,
    IiwaStation,
    add_arm_station,
    add_iiwa_station,
    configure_simulator,
    set_initial_state,
)

__all__ = [
    "ArmModel", "ArmStation", "BASE_FRAME_NAME", "CAMERA_FRAME_NAME", "CAMERA_OFFSET_M", "CameraPoseSelector",
    "DEFAULT_OMEGA", "DEFAULT_RAMP_TIME", "EFFORT_LIMIT", "FLANGE_FRAME_NAME", "FLANGE_HEIGHT_AT_ZERO_M", "IIWA14",
    "IIWA_URDF", "IiwaStation", "JOINT_NAMES", "JointReference", "NUM_JOINTS", "Q_HOME", "Q_LOWER", "Q_UPPER",
    "V_LIMIT", "X_FLANGE_CAMERA", "add_arm_station", "add_iiwa_station", "camera_pose", "configure_simulator",
    "joint_reference", "load_iiwa", "make_iiwa_plant", "set_initial_state", "solve_camera_ik",
]
