"""Arms to servo with: the bundled ones by name, and yours from a robot description (docs in README, "Your arm").

A robot description (a YAML file, or the `robot:` section of a task file) names a model and where the camera sits:

    model: my_arm.urdf            # URDF, SDFormat (.sdf) or a Drake model directive (.dmd.yaml); relative paths
                                  # are from the description's file
    camera_parent: tool0          # the frame of the model the camera is fixed to
    camera_offset: [0, 0, 0.05, 0, 0, 0]  # pose row of the camera frame C in that frame (m, rad; C: z optical axis,
                                  # x right, y down)
    base_frame: base_link         # welded at the world origin (omit for a model directive, which welds itself)
    home: [0, -1.57, 1.57, -1.57, -1.57, 0]   # the first IK seed (default: the middle of the joint ranges)
    desired_camera: [0.45, 0.1, 0.3, -1.57, 0, -1.57]  # pose row, in the robot's world, where a task's goal
                                  # camera is placed (tasks that give no placement of their own)
    scale: 0.2                    # the seed scene scaled by this for this arm's workspace

The joint limits (position, velocity, effort) are read from the model: a joint without position limits, or with a
zero range, is refused. `get_arm(name)`: "iiwa", "ur5e", a robot description file, or a model file (camera on the
last body of the chain, no offset).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drakevs.errors import BadInput, check_real, shown, shown_path
from drakevs.robots.iiwa.model import IIWA14, MODELS_DIR, ArmModel

MODEL_SUFFIXES = (".urdf", ".sdf", ".dmd.yaml")
DESCRIPTION_SUFFIXES = (".yaml", ".yml")
UR5E_DESCRIPTION = MODELS_DIR / "ur5e.yaml"


@dataclass(frozen=True)
class RobotDescription:
    """A robot description, field for field (see the module docstring)."""

    model: str
    camera_parent: str = ""
    camera_offset: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    base_frame: str = ""
    home: tuple | None = None
    desired_camera: tuple | None = None
    scale: float = 0.2
    name: str = ""
    source: str = field(default="", compare=False)  # the file it came from (for messages, relative paths)


@dataclass(frozen=True, eq=False)
class Arm:
    """An ArmModel (what the station and IK take) with where tasks go in its workspace."""

    model: ArmModel
    scale: float
    X_RCdes: np.ndarray  # desired camera pose in the robot world for tasks placed by drakevs (4x4)


def is_robot_file(name: str) -> bool:
    return str(name).endswith(MODEL_SUFFIXES + DESCRIPTION_SUFFIXES)


def get_arm(name: str) -> Arm:
    """The arm a RunConfig.robot names (ValueError in one line if it cannot be loaded)."""
    if name == "iiwa":
        from drakevs.scenarios.placement import IIWA_SCALE, iiwa_desired_camera_pose
        return Arm(IIWA14, IIWA_SCALE, iiwa_desired_camera_pose())
    if name == "ur5e":
        return _arm_of(str(UR5E_DESCRIPTION))
    if name.endswith("#robot") and name not in _REGISTERED:  # a task file's robot section, read in another process
        from drakevs.scenarios.files import load_run_file
        load_run_file(name[:-len("#robot")])  # registers it
    if name in _REGISTERED:
        return _arm_from_description(_REGISTERED[name])
    if is_robot_file(name):
        return _arm_of(str(name))
    raise BadInput(f"unknown robot {name!r}; expected free, iiwa, ur5e, a robot description (.yaml) or a model "
                     "file (.urdf, .sdf, .dmd.yaml)")


_REGISTERED: dict = {}


def register_description(key: str, description: RobotDescription) -> str:
    """Make a robot description (a task file's `robot:` section) available as RunConfig.robot = key; checks it."""
    _REGISTERED[key] = description
    _arm_from_description(description)
    return key


def description_from_dict(data: dict, source: str = "") -> RobotDescription:
    """The RobotDescription of a description's plain data (a YAML file's, or a task file's `robot:` section), every
    field checked before any model is loaded: BadInput "robot description SOURCE: FIELD ..." for an unknown or
    missing field, a value of the wrong type (a string for a number, a nested list, null), a pose row that is not
    6 numbers within the task files' ranges (lengths ±1e6 m, angles ±1e4 rad), a scale outside
    drakevs.scenarios.tasks.SCALE_RANGE, a home that is not finite numbers, or an empty model path."""
    from drakevs.scenarios.files import RobotFile, check_schema
    from drakevs.scenarios.tasks import MAX_ANGLE_RAD, check_name, check_pose_row, check_scale
    known = RobotDescription.__dataclass_fields__
    where = f"robot description {shown_path(source)}" if source else "robot"
    if not isinstance(data, dict):
        raise BadInput(f"{where}: the top level must be a mapping of fields, got {shown(data)}")
    extra = [k for k in data if k not in known or k == "source"]
    if extra:
        raise BadInput(f"{where}: unknown field {shown(extra[0])} (expected one of: "
                       f"{', '.join(k for k in known if k != 'source')})")
    if "model" not in data:
        raise BadInput(f"{where}: missing field 'model' (a URDF, SDFormat or .dmd.yaml file)")
    plain = {k: [list(x) if isinstance(x, tuple) else x for x in v] if isinstance(v, (tuple, list)) else v
             for k, v in data.items()}
    try:
        check_schema(plain, RobotFile)
        if not plain["model"].strip():
            raise BadInput("model is empty; give a .urdf, .sdf or .dmd.yaml file")
        values = dict(plain)
        values["camera_offset"] = check_pose_row("camera_offset", plain.get("camera_offset", (0.0,) * 6))
        if plain.get("desired_camera") is not None:
            values["desired_camera"] = check_pose_row("desired_camera", plain["desired_camera"])
        if plain.get("home") is not None:
            values["home"] = tuple(check_real(f"home[{k}]", q, -MAX_ANGLE_RAD, MAX_ANGLE_RAD)
                                   for k, q in enumerate(plain["home"]))
        if "scale" in plain:
            values["scale"] = check_scale("scale", plain["scale"])
        if plain.get("name"):
            check_name("name", plain["name"])
    except BadInput as err:
        raise BadInput(f"{where}: {err}") from None
    return RobotDescription(**values, source=source)


@functools.lru_cache(maxsize=32)
def _arm_of(path: str) -> Arm:
    p = Path(path)
    if not p.is_file():
        raise BadInput(f"robot {path}: no such file")
    if str(p).endswith(DESCRIPTION_SUFFIXES) and not str(p).endswith(".dmd.yaml"):
        from drakevs.scenarios.files import read_yaml  # the task files' reader: duplicate keys refused, merges kept
        data = read_yaml(p, "robot description")
        if isinstance(data, dict):  # as Drake's loader: top-level keys starting with '_' are private (templates)
            data = {k: v for k, v in data.items() if not (isinstance(k, str) and k.startswith("_"))}
        return _arm_from_description(description_from_dict(data, source=str(p)))
    return _arm_from_description(RobotDescription(model=str(p), source=""))


def _arm_from_description(d: RobotDescription) -> Arm:
    """The arm of a description, its model path resolved first: descriptions compare equal without their source
    file, so two files of the same fields naming a relative model in different folders are two arms."""
    model_path = Path(d.model)
    if not model_path.is_absolute() and d.source:
        model_path = Path(d.source).parent / model_path
    return _arm_of_model(d, str(model_path.resolve()))


@functools.lru_cache(maxsize=32)
def _arm_of_model(d: RobotDescription, model_file: str) -> Arm:
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from drakevs.core.se3 import pose_from_row
    where = f"robot description {shown_path(d.source)}" if d.source else f"robot {shown_path(d.model)}"
    model_path = Path(model_file)
    if not model_path.is_file():
        raise BadInput(f"{where}: model {d.model!r}: no such file")
    if not str(model_path).endswith(MODEL_SUFFIXES):
        raise BadInput(f"{where}: model {d.model!r} must be a .urdf, .sdf or .dmd.yaml file")
    plant = MultibodyPlant(0.0)
    try:
        models = Parser(plant).AddModels(str(model_path))
    except Exception as err:
        raise BadInput(f"{where}: model {d.model!r} could not be parsed ({str(err).splitlines()[0]})") from None
    model = models[-1] if models else None
    if d.base_frame:
        if not plant.HasFrameNamed(d.base_frame):
            raise BadInput(f"{where}: base_frame {d.base_frame!r} is not a frame of the model")
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(d.base_frame), RigidTransform())
    camera_parent = d.camera_parent
    if not camera_parent:  # the tip: the last body of the chain
        camera_parent = plant.get_body(plant.GetBodyIndices(model)[-1]).body_frame().name()
    elif not plant.HasFrameNamed(camera_parent):
        raise BadInput(f"{where}: camera_parent {camera_parent!r} is not a frame of the model")
    try:
        plant.Finalize()
    except Exception as err:
        raise BadInput(f"{where}: {str(err).splitlines()[0]}") from None
    n = plant.num_positions()
    if n == 0 or plant.num_velocities() != n:
        raise BadInput(f"{where}: the model must be a fixed-base arm of revolute/prismatic joints "
                         f"(it has {n} positions and {plant.num_velocities()} velocities; weld its base with "
                         "base_frame)")
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    v_limit = plant.GetVelocityUpperLimits()
    names = [plant.get_joint(j).name() for j in plant.GetJointIndices() if plant.get_joint(j).num_positions()]
    for k in range(n):
        if not (np.isfinite(lower[k]) and np.isfinite(upper[k]) and upper[k] > lower[k]):
            raise BadInput(f"{where}: joint {names[k]!r} has position limits [{lower[k]}, {upper[k]}]; every joint "
                             "needs a finite, non-zero range")
        if not (np.isfinite(v_limit[k]) and v_limit[k] > 0):
            raise BadInput(f"{where}: joint {names[k]!r} has velocity limit {v_limit[k]}; every joint needs a "
                             "positive finite one")
    if plant.num_actuators() != n:
        raise BadInput(f"{where}: the model has {plant.num_actuators()} actuators for {n} joints (URDF: a "
                         "<transmission> per joint)")
    effort = plant.GetEffortUpperLimits()
    home = np.asarray(d.home, dtype=float) if d.home is not None else 0.5 * (lower + upper)
    if home.shape != (n,):
        raise BadInput(f"{where}: home must have {n} joint positions (rad or m), one per joint, got {len(home)}")
    outside = [k for k in range(n) if not lower[k] <= home[k] <= upper[k]]
    if outside:
        k = outside[0]
        raise BadInput(f"{where}: home[{k}] = {home[k]:g} is outside joint {names[k]!r}'s limits "
                       f"[{lower[k]:g}, {upper[k]:g}]")
    name = d.name or model_path.name.split(".")[0]
    arm = ArmModel(name=name, model_file=model_path.resolve(), base_frame=d.base_frame, camera_frame="camera",
                   q_lower=lower, q_upper=upper, v_limit=v_limit, effort_limit=effort, q_home=home,
                   camera_parent=camera_parent, X_parent_camera=RigidTransform(pose_from_row(d.camera_offset)))
    X_RCdes = pose_from_row(d.desired_camera) if d.desired_camera is not None else _default_goal(arm)
    return Arm(arm, float(d.scale), X_RCdes)


def _default_goal(arm: ArmModel) -> np.ndarray:
    """Where the goal camera goes when the description does not say: where the camera is at home."""
    from drakevs.robots.iiwa.ik import camera_pose
    return camera_pose(arm.q_home, arm=arm).GetAsMatrix4()


def place_for_arm(task, robot: str):
    """The task as it runs on `robot` (a RunConfig.robot other than "free"): scaled and placed in its workspace,
    unless the task carries a placement of its own (drakevs.scenarios.placement.place_for_robot)."""
    from drakevs.scenarios.placement import place_for_robot
    arm = get_arm(robot)
    return place_for_robot(task, arm.scale, arm.X_RCdes)
