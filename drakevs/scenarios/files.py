"""YAML task files: a task's scene and, optionally, its run parameters (docs/conventions.md).

A file is read once (`read_yaml`: UTF-8, safe YAML, duplicate keys rejected, syntax errors with line and column),
walked against the dataclasses below (the schema Drake's typed YAML loader reads, `yaml_load_typed`) and built
into them; every malformed file gets one drakevs.errors.BadInput line naming the field, and the values are
range-checked by the one validator of drakevs.config and drakevs.scenarios.tasks.check_task.
"""
# No `from __future__ import annotations`: the schema walk reads the field types as objects, not strings.

import math
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Optional

import yaml

from drakevs.config import Estimation, Faults, RunConfig
from drakevs.core.camera import Intrinsics
from drakevs.core.constraints import ConstraintParams
from drakevs.core.weights import WeightParams
from drakevs.errors import BadInput, shown, shown_path
from drakevs.scenarios.target_motion import TargetMotion
from drakevs.scenarios.tasks import (SEED_OBJECT_POINTS, SEED_OBJECT_POSE, Task, check_intrinsics, check_pose_row,
                                     check_scale, task_from_rows)

REQUIRED = "required"  # field metadata: the file must give it
LENGTH = "length"      # field metadata: exact length of a list (pose rows 6, points 3)
INF_IS_NONE = "inf_is_none"  # field metadata: a bound where .inf means no bound (the twist bounds)


def _row(length, default=MISSING, required=False):
    meta = {LENGTH: length, REQUIRED: required}
    if default is MISSING:
        return field(default_factory=list, metadata=meta)
    return field(default_factory=lambda: list(default), metadata=meta)


@dataclass
class IntrinsicsFile:
    fx: float = Intrinsics.fx
    fy: float = Intrinsics.fy
    cx: float = Intrinsics.cx
    cy: float = Intrinsics.cy
    width: int = Intrinsics.width
    height: int = Intrinsics.height


@dataclass
class WeightsFile:
    """drakevs.core.weights.WeightParams, field for field; an absent field keeps its default."""

    sigma_d: Optional[float] = None
    sigma_r: Optional[float] = None
    sigma_q: Optional[float] = None
    margin_u: Optional[float] = None
    margin_v: Optional[float] = None
    rho: Optional[float] = None
    kc_h_max: Optional[float] = None


@dataclass
class EstimationFile:
    """drakevs.config.Estimation, field for field."""

    depth_scale: Optional[float] = None
    focal_scale: Optional[float] = None
    principal_offset_px: Optional[list[float]] = field(default=None, metadata={LENGTH: 2})
    depth: Optional[str] = None
    fixed_depth_m: Optional[float] = None


@dataclass
class FaultsFile:
    """drakevs.config.Faults, field for field; occlusions as [point, t0, t1] lists, point 0-based."""

    pixel_noise_px: Optional[float] = None
    latency_steps: Optional[int] = None
    occlusions: Optional[list[list[float]]] = field(default=None, metadata={LENGTH: 3})
    hand_eye: Optional[list[float]] = field(default=None, metadata={LENGTH: 6})
    nan_from_s: Optional[float] = None
    seed: Optional[int] = None


@dataclass
class ConstraintsFile:
    """drakevs.core.constraints.ConstraintParams (the constrained laws qp, hybrid-qp), field for field; twist
    bounds (m/s, rad/s) are off unless given, and .inf is none too."""

    margin_px: Optional[float] = None
    visibility_rate: Optional[float] = None
    max_linear_speed: Optional[float] = field(default=None, metadata={INF_IS_NONE: True})
    max_angular_speed: Optional[float] = field(default=None, metadata={INF_IS_NONE: True})
    joint_margin_rad: Optional[float] = None
    joint_rate: Optional[float] = None
    slack_penalty: Optional[float] = None


@dataclass
class RunFile:
    """drakevs.config.RunConfig, field for field; the CLI's options override what the file gives."""

    method: Optional[str] = None
    robot: Optional[str] = None
    gain: Optional[float] = None
    period: Optional[float] = None
    duration: Optional[float] = None
    interaction: Optional[str] = None
    reference_point: Optional[int] = None
    vision: Optional[str] = None
    pose: Optional[str] = None
    plant_time_step: Optional[float] = None
    renderer: Optional[str] = None
    weights: Optional[WeightsFile] = None
    estimation: Optional[EstimationFile] = None
    faults: Optional[FaultsFile] = None
    max_control_steps: Optional[int] = None
    constraints: Optional[ConstraintsFile] = None


@dataclass
class TargetMotionFile:
    """drakevs.scenarios.target_motion.TargetMotion: the object moves at a constant velocity until until_s."""

    linear_velocity: list[float] = _row(3, (0.0, 0.0, 0.0))  # of the object origin, in the scene frame (m/s)
    angular_velocity: list[float] = _row(3, (0.0, 0.0, 0.0))  # in the scene frame, about the origin (rad/s)
    until_s: Optional[float] = None  # when it stops (s); absent: never


@dataclass
class RobotFile:
    """drakevs.robots.arms.RobotDescription: your arm (a model file) and where its camera sits."""

    model: str = field(default="", metadata={REQUIRED: True})  # .urdf, .sdf or .dmd.yaml, relative to the task file
    camera_parent: str = ""  # the model's frame the camera is fixed to (default: the chain's last body)
    camera_offset: list[float] = _row(6, (0.0,) * 6)  # pose row of the camera in camera_parent
    base_frame: str = ""  # welded at the world origin
    home: Optional[list[float]] = None  # the first IK seed (default: mid-range)
    desired_camera: Optional[list[float]] = field(default=None, metadata={LENGTH: 6})  # goal camera, robot world
    scale: float = 0.2  # the scene scaled by this when the task gives no placement
    name: str = ""


@dataclass
class TaskFile:
    """The top level of a task file. Pose rows (docs/conventions.md): (Tx, Ty, Tz, R, P, Y), metres and
    radians."""

    initial_camera: list[float] = _row(6, required=True)
    desired_camera: list[float] = _row(6, required=True)
    name: str = ""  # empty: the file name without its extension
    description: str = ""
    object_pose: list[float] = _row(6, SEED_OBJECT_POSE)
    object_points: list[list[float]] = field(default_factory=lambda: [list(p) for p in SEED_OBJECT_POINTS],
                                             metadata={LENGTH: 3})  # length of each point
    intrinsics: IntrinsicsFile = field(default_factory=IntrinsicsFile)
    scale: float = 1.0  # the scene scaled by this about the object origin (robot workspaces)
    placement: list[float] = _row(6, (0.0,) * 6)  # pose row of the scene frame W in the robot's world
    target_motion: Optional[TargetMotionFile] = None  # a moving object; absent: it stands at object_pose
    robot: Optional[RobotFile] = None  # your arm; the run goes on it (run.robot must then be absent)
    run: RunFile = field(default_factory=RunFile)


def load_task_file(path) -> Task:
    """The Task a YAML task file defines (its `run:` section is checked but not returned)."""
    return load_run_file(path)[0]


def load_run_file(path) -> tuple[Task, dict]:
    """(Task, run overrides): the overrides are keyword arguments of RunConfig.replace, already validated.

    The file is read and parsed once; any problem raises BadInput, one line naming the file and the field."""
    path = Path(path)
    return load_task_data(read_yaml(path, "task file"), path)


def load_task_data(raw, path) -> tuple[Task, dict]:
    """load_run_file of the plain data `read_yaml` gave for the file at `path` (named in messages)."""
    path = Path(path)
    prefix = f"task file {path}"
    if not isinstance(raw, dict):
        raise BadInput(f"{prefix}: the top level must be a mapping of fields, got {_kind(raw)}")
    # As Drake's loader: top-level keys starting with '_' are private (YAML anchors and templates).
    raw = {k: v for k, v in raw.items() if not (isinstance(k, str) and k.startswith("_"))}
    try:
        _check(raw, TaskFile, "")
        spec = _build(raw, TaskFile)
        overrides = run_overrides(spec.run)
        if spec.robot is not None:
            if spec.run.robot is not None:
                raise BadInput("robot: the file gives both a robot section and run.robot; keep one")
            overrides["robot"] = _register_robot(spec.robot, path)
        task = task_from_spec(spec, default_name=path.stem)
        _check_points_of_run(task, overrides)
        return task, overrides
    except BadInput as err:
        raise BadInput(f"{prefix}: {err}") from None


def _check_points_of_run(task: Task, overrides: dict) -> None:
    """The file's run section against its own task: run.reference_point and run.faults.occlusions name points
    (0-based) the task has (BadInput naming the field; drakevs.config.check_run checks the final config too)."""
    n = task.n_points
    point = overrides.get("reference_point")
    if point is not None and point >= n:
        raise BadInput(f"run.reference_point (0-based) is {shown(point)}, but the task has {n} points "
                       f"(0 to {n - 1})")
    faults = overrides.get("faults")
    for k, (point, _, _) in enumerate(faults.occlusions if faults is not None else ()):
        if point >= n:
            raise BadInput(f"run.faults.occlusions[{k}]: point {point} (0-based) does not exist; the task has {n} "
                           f"points (0 to {n - 1})")


def task_from_spec(spec: TaskFile, default_name: str = "task") -> Task:
    intrinsics = check_intrinsics(Intrinsics, {f.name: getattr(spec.intrinsics, f.name)
                                               for f in fields(IntrinsicsFile)})
    rows = {name: check_pose_row(name, getattr(spec, name))
            for name in ("initial_camera", "desired_camera", "object_pose", "placement")}
    scale = check_scale("scale", spec.scale)
    target_motion = None
    if spec.target_motion is not None:
        m = spec.target_motion
        target_motion = _section("target_motion", TargetMotion, dict(
            linear_velocity=tuple(m.linear_velocity), angular_velocity=tuple(m.angular_velocity), until_s=m.until_s))
    task = task_from_rows(spec.name or default_name, rows["initial_camera"], rows["desired_camera"],
                          rows["object_pose"], spec.object_points, intrinsics, spec.description,
                          scale=scale, placement_row=rows["placement"], target_motion=target_motion)
    return task


def run_overrides(run: RunFile) -> dict:
    """The fields the file gives, as RunConfig.replace keyword arguments; RunConfig checks their values."""
    changes = {f.name: getattr(run, f.name) for f in fields(RunFile)
               if getattr(run, f.name) is not None
               and f.name not in ("weights", "estimation", "faults", "constraints")}
    if run.weights is not None:
        given = {f.name: getattr(run.weights, f.name) for f in fields(WeightsFile)
                 if getattr(run.weights, f.name) is not None}
        changes["weights"] = _section("run.weights", WeightParams, given)
    if run.estimation is not None:
        given = {f.name: getattr(run.estimation, f.name) for f in fields(EstimationFile)
                 if getattr(run.estimation, f.name) is not None}
        if "principal_offset_px" in given:
            given["principal_offset_px"] = tuple(given["principal_offset_px"])
        changes["estimation"] = _section("run.estimation", Estimation, given)
    if run.faults is not None:
        given = {f.name: getattr(run.faults, f.name) for f in fields(FaultsFile)
                 if getattr(run.faults, f.name) is not None}
        if "occlusions" in given:
            given["occlusions"] = tuple(tuple(o) for o in given["occlusions"])
        changes["faults"] = _section("run.faults", Faults, given)
    if run.constraints is not None:
        given = {f.name: getattr(run.constraints, f.name) for f in fields(ConstraintsFile)
                 if getattr(run.constraints, f.name) is not None}
        changes["constraints"] = _section("run.constraints", ConstraintParams, given)
    try:
        RunConfig().replace(**changes)
    except BadInput as err:
        raise BadInput(f"run: {err}") from None
    return changes


def _register_robot(robot: "RobotFile", path: Path) -> str:
    """The task file's robot section as a robot drakevs.robots.arms knows (RunConfig.robot = its key)."""
    from drakevs.robots.arms import description_from_dict, register_description
    data = {f.name: getattr(robot, f.name) for f in fields(RobotFile) if getattr(robot, f.name) is not None}
    try:
        description = description_from_dict(data, source=str(path))
        return register_description(f"{path.resolve()}#robot", description)
    except ValueError as err:  # "robot description FILE: ..." -> "robot: ..."
        raise BadInput("robot: " + str(err).split(": ", 1)[-1]) from None


def _section(name, cls, given):
    from drakevs.config import WEIGHT_RANGES, check_real
    try:
        if cls is WeightParams:  # checked here too, so that the message names the file's key (sigma_d)
            for key, value in given.items():
                low, high = WEIGHT_RANGES[key]
                check_real(key, value, low, high, low_open=key.startswith("sigma"), high_open=key == "rho")
        return cls(**given)
    except ValueError as err:  # BadInput from the section's own checks
        raise BadInput(f"{name}: {err}") from None


# --- Reading YAML: once, safely, with positions.

MERGE_TAG = "tag:yaml.org,2002:merge"


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """Safe YAML (no Python tags) with LibYAML's parser when available, rejecting duplicate keys. Merge keys
    (`<<: *anchor`, or a list of anchors) are YAML's: the mapping's own keys override the merged ones, and only
    its own keys are checked for duplicates."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == MERGE_TAG:  # flattened by the base class (SafeConstructor.flatten_mapping)
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:  # an unhashable key: the base class reports it with its position
                    break
                if first is not key_node:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {shown(key)} (first at line {first.start_mark.line + 1})",
                        key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


_Loader.add_constructor("tag:yaml.org,2002:map", _Loader.construct_yaml_map)


def read_yaml(path, what: str = "file"):
    """The plain data of a YAML file, read once; BadInput naming the file, and the line and column, if it cannot
    be read or parsed (missing, a directory, unreadable, not UTF-8, a syntax error, a duplicate key, a tag)."""
    path = Path(path)
    prefix = f"{what} {shown_path(path)}"
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise BadInput(f"{prefix}: no such file") from None
    except IsADirectoryError:
        raise BadInput(f"{prefix}: is a directory, not a file") from None
    except OSError as err:
        raise BadInput(f"{prefix}: cannot read it ({err.strerror or type(err).__name__})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise BadInput(f"{prefix}: not UTF-8 text (byte 0x{data[err.start]:02x} at line {line})") from None
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = err.problem or err.context or type(err).__name__
        raise BadInput(f"{prefix}: {where}not valid YAML ({_first_line(problem)})") from None
    except (yaml.YAMLError, RecursionError) as err:
        raise BadInput(f"{prefix}: not valid YAML ({_first_line(err)})") from None


def _build(value, schema):
    """The dataclass instance (or list, number, string) of a value `_check` accepted."""
    origin = typing.get_origin(schema)
    if origin is typing.Union:
        if value is None:
            return None
        (inner,) = [a for a in typing.get_args(schema) if a is not type(None)]
        return _build(value, inner)
    if is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return schema(**{name: _build(v, hints[name]) for name, v in value.items()})
    if origin is list:
        (item,) = typing.get_args(schema)
        return [_build(v, item) for v in value]
    if schema is float:
        return float(value)
    return value


# --- The walk of the plain YAML against the schema: one message per problem, naming the field.

def check_schema(value, schema) -> None:
    """BadInput naming the field (dotted, as `camera_offset[2]`) if the plain data `value` does not fit the
    dataclass `schema` (unknown or missing fields, wrong types, wrong list lengths)."""
    _check(value, schema, "")


def _check(value, schema, where: str, length=None, inf_is_none=False) -> None:
    origin = typing.get_origin(schema)
    if origin is typing.Union:  # Optional[X]: null is allowed
        if value is None:
            return
        (inner,) = [a for a in typing.get_args(schema) if a is not type(None)]
        return _check(value, inner, where, length, inf_is_none)
    if is_dataclass(schema):
        if not isinstance(value, dict):
            raise BadInput(f"{where or 'the file'} must be a mapping of fields, got {_kind(value)}")
        known = {f.name: f for f in fields(schema)}
        extra = [k for k in value if k not in known]
        if extra:
            raise BadInput(f"unknown field {shown(_join(where, extra[0]))}"
                           f" (expected one of: {', '.join(known)})")
        hints = typing.get_type_hints(schema)
        for name, f in known.items():
            if name not in value:
                if f.metadata.get(REQUIRED):
                    raise BadInput(f"missing field {_join(where, name)!r}")
                continue
            _check(value[name], hints[name], _join(where, name), f.metadata.get(LENGTH),
                   f.metadata.get(INF_IS_NONE, False))
        return
    if origin is list:
        (item,) = typing.get_args(schema)
        if not isinstance(value, list):
            raise BadInput(f"{where} must be a list, got {_kind(value)}")
        nested = typing.get_origin(item) is list
        if length is not None and not nested and len(value) != length:
            raise BadInput(f"{where} must have {length} numbers, got {len(value)}")
        if nested and where.endswith("object_points") and len(value) < 4:
            raise BadInput(f"{where} has {len(value)} points; every method needs at least 4")
        for k, v in enumerate(value):
            _check(v, item, f"{where}[{k}]", length if nested else None)
        return
    if schema is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            hint = ""
            if isinstance(value, str) and _looks_numeric(value):
                exponent_only = "e" in value.lower() and "." not in value  # YAML 1.1: 1e3 is text, 1.0e+3 a number
                if value.strip().lstrip("+-").lower() in ("inf", "infinity", "nan"):
                    hint = " (YAML spells these .inf, -.inf and .nan)"
                elif exponent_only:
                    hint = " (YAML reads 1e3 as text: write 1.0e+3)"
                else:
                    hint = " (a number in quotes is text: drop the quotes)"
            raise BadInput(f"{where} must be a number, got {_kind(value)}{hint}")
        try:
            finite = math.isfinite(value)
        except OverflowError:  # an integer past float's range
            finite = False
        if not finite and not (inf_is_none and value == math.inf):
            raise BadInput(f"{where} must be finite{' or .inf (no bound)' if inf_is_none else ''}, "
                           f"got {shown(value)}")
        return
    if schema is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise BadInput(f"{where} must be an integer, got {_kind(value)}")
        return
    if schema is str:
        if not isinstance(value, str):
            raise BadInput(f"{where} must be a string, got {_kind(value)}")
        return
    raise TypeError(f"task file schema: unsupported type {schema} at {where}")  # a bug here, not in the file


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _join(where, name):
    return f"{where}.{name}" if where else name


def _kind(value) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, (dict, list)):
        return f"a {'mapping' if isinstance(value, dict) else 'list'}"
    return f"{type(value).__name__} {shown(value)}"


def _first_line(err) -> str:
    text = str(err).strip() or type(err).__name__
    return text.splitlines()[0]
