"""The KUKA LBR iiwa 14 as data: its bundled model file, frames, limits and home configuration.

The model is the bundled ``drakevs/robots/models/iiwa14.urdf`` (Drake's own iiwa lives in the remote
``drake_models`` package, which needs the internet). The robot base ``iiwa_link_0`` is welded at
the plant's world origin, so "robot world" R and the plant world are the same frame.

Camera frame C (the ``camera`` body): 0.05 m along the flange z axis, axes parallel to the flange
frame: z = optical axis = flange z, x = flange x, y = flange y. At q = 0 the camera sits 1.356 m
above the base and looks straight up, with C's x, y parallel to the world's.

``ArmModel`` describes any fixed-base arm carrying a camera frame the same way, so the station
(``drakevs.robots.iiwa.station``) and the camera IK (``drakevs.robots.iiwa.ik``) take one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, ModelInstanceIndex

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
IIWA_URDF = MODELS_DIR / "iiwa14.urdf"

NUM_JOINTS = 7
JOINT_NAMES = tuple(f"iiwa_joint_{i}" for i in range(1, NUM_JOINTS + 1))
BASE_FRAME_NAME = "iiwa_link_0"
FLANGE_FRAME_NAME = "iiwa_flange"
CAMERA_FRAME_NAME = "camera"
# Pose of the camera frame in the flange frame (must match the URDF's camera_joint).
CAMERA_OFFSET_M = 0.05
X_FLANGE_CAMERA = RigidTransform([0.0, 0.0, CAMERA_OFFSET_M])
FLANGE_HEIGHT_AT_ZERO_M = 1.306

# Datasheet limits of the LBR iiwa 14 R820 (the URDF holds the same numbers).
Q_UPPER = np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0])
Q_LOWER = -Q_UPPER
V_LIMIT = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])
EFFORT_LIMIT = np.array([320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0])

# Elbow and wrist bent, camera 0.70 m in front of the base at 0.43 m height looking along
# world +x: the station's default state (at rest, q_d = q) and the first IK seed.
Q_HOME = np.array([0.0, 0.6, 0.0, -1.75, 0.0, -0.8, 0.0])


@dataclass(frozen=True, eq=False)
class ArmModel:
    """A fixed-base arm with a camera frame, as data.

    model_file: URDF/SDFormat file of the arm alone (its joints are the plant's only degrees of
    freedom); base_frame: welded at the plant's world origin; camera_frame: the camera frame C
    (z optical axis, x right, y down). Limits (rad, rad/s, N·m) and q_home (the station's default
    state and the first IK seed) have one entry per joint, in the model's joint order.
    """

    name: str
    model_file: Path
    base_frame: str
    camera_frame: str
    q_lower: np.ndarray
    q_upper: np.ndarray
    v_limit: np.ndarray
    effort_limit: np.ndarray
    q_home: np.ndarray
    # A camera frame the model file does not hold: added at load as `camera_frame`, at X_parent_camera from the
    # frame `camera_parent` (drakevs.robots.arms builds such arms from a robot description).
    camera_parent: str | None = None
    X_parent_camera: RigidTransform | None = None

    @property
    def num_joints(self) -> int:
        return len(self.q_home)

    def load(self, plant: MultibodyPlant, model_name: str | None = None) -> ModelInstanceIndex:
        """Adds the arm to an unfinalized ``plant``, base welded at the world origin."""
        model_name = self.name if model_name is None else model_name
        parser = Parser(plant)
        parser.SetAutoRenaming(True)
        (model,) = parser.AddModels(str(self.model_file))
        if model_name and plant.GetModelInstanceName(model) != model_name:
            plant.RenameModelInstance(model, model_name)
        if self.base_frame:  # a model directive welds its own base
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(self.base_frame, model), RigidTransform())
        if self.camera_parent is not None:
            plant.AddFrame(FixedOffsetFrame(self.camera_frame, plant.GetFrameByName(self.camera_parent, model),
                                            self.X_parent_camera or RigidTransform()))
        return model

    def make_plant(self, time_step: float = 0.0) -> MultibodyPlant:
        """A finalized plant holding only this arm (no SceneGraph): for control and kinematics."""
        plant = MultibodyPlant(time_step)
        self.load(plant)
        plant.Finalize()
        return plant

    def chain(self):
        """The camera's kinematic chain as data (drakevs.core.kinematics.SerialChain), read off the shared plant:
        each revolute joint's axis and the fixed transforms between the joints, the base and the camera frame
        (welded links folded in). Cached per arm."""
        key = (self.name, str(self.model_file))
        chain = _CHAINS.get(key)
        if chain is None:
            chain = _CHAINS[key] = _serial_chain(self.shared_plant(), self.camera_frame)
        return chain

    def shared_plant(self) -> MultibodyPlant:
        """One robot-only continuous plant per arm and process, for kinematics, IK and inverse dynamics.

        It outlives every system that points at it (InverseDynamics does not own its plant).
        """
        X = self.X_parent_camera
        key = (self.name, str(self.model_file), self.camera_parent,
               None if X is None else tuple(X.GetAsMatrix34().ravel()))
        plant = _SHARED_PLANTS.get(key)
        if plant is None:
            plant = _SHARED_PLANTS[key] = self.make_plant()
        return plant


_SHARED_PLANTS: dict = {}
_CHAINS: dict = {}


def _serial_chain(plant: MultibodyPlant, camera_frame_name: str):
    """Walk from the camera frame's body to the world: revolute joints (in q order) and the transforms between."""
    from drakevs.core.kinematics import SerialChain

    frame = plant.GetFrameByName(camera_frame_name)
    body = frame.body()
    tail = frame.GetFixedPoseInBodyFrame().GetAsMatrix4()  # from the current body to the camera frame
    joints, links = [], []
    world = plant.world_body().index()
    while body.index() != world:
        joint = next(plant.get_joint(j) for j in plant.GetJointIndices() if plant.get_joint(j).child_body().index()
                     == body.index())
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame().GetAsMatrix4()
        X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame().GetAsMatrix4()
        to_child = np.linalg.inv(X_CM) @ tail  # from the joint's moving frame M to the chain's end
        if joint.num_positions() == 0:  # welded: fold it in
            tail = X_PF @ to_child
        elif joint.type_name() == "revolute":
            joints.append(joint)
            links.append(to_child)
            tail = X_PF
        else:
            raise ValueError(f"joint {joint.name()}: only revolute and welded joints form a serial chain")
        body = joint.parent_body()
    links.append(tail)
    joints.reverse()
    links.reverse()
    order = [joint.position_start() for joint in joints]
    if order != list(range(plant.num_positions())):
        raise ValueError("the chain's joints must be the plant's positions, in order")
    axes = np.array([joint.revolute_axis() for joint in joints], dtype=float)
    return SerialChain(np.ascontiguousarray(np.array(links, dtype=float)), np.ascontiguousarray(axes))

IIWA14 = ArmModel(
    name="iiwa",
    model_file=IIWA_URDF,
    base_frame=BASE_FRAME_NAME,
    camera_frame=CAMERA_FRAME_NAME,
    q_lower=Q_LOWER,
    q_upper=Q_UPPER,
    v_limit=V_LIMIT,
    effort_limit=EFFORT_LIMIT,
    q_home=Q_HOME,
)


def load_iiwa(plant: MultibodyPlant, model_name: str = "iiwa") -> ModelInstanceIndex:
    """Adds the iiwa14 to an unfinalized ``plant``, base welded at the world origin."""
    return IIWA14.load(plant, model_name)


def make_iiwa_plant(time_step: float = 0.0) -> MultibodyPlant:
    """A finalized plant holding only the iiwa (no SceneGraph): for control and kinematics."""
    return IIWA14.make_plant(time_step)
