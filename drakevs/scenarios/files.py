"""YAML task files: a task's scene and, optionally, its run parameters (SPEC §1, §7).

The file is read with Drake's typed loader into the dataclasses below. Drake's loader errors are multi-line or
do not name the field ("could not convert string to float: 'x'"), so the plain YAML is first walked against the
same schema: every malformed file gets one ValueError line naming the field.
"""
# No `from __future__ import annotations`: Drake's typed loader reads the field types as objects, not strings.

import math
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Optional

from pydrake.common.yaml import yaml_load, yaml_load_typed

from drakevs.config import Estimation, Faults, RunConfig
from drakevs.core.camera import Intrinsics
from drakevs.core.se3 import pose_from_row
from drakevs.core.weights import WeightParams
from drakevs.scenarios.target_motion import TargetMotion
from drakevs.scenarios.tasks import SEED_OBJECT_POINTS, SEED_OBJECT_POSE, Task, task_from_rows

REQUIRED = "required"  # field metadata: the file must give it
LENGTH = "length"      # field metadata: exact length of a list (pose rows 6, points 3)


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
    weights: Optional[WeightsFile] = None
    estimation: Optional[EstimationFile] = None
    faults: Optional[FaultsFile] = None


@dataclass
class TargetMotionFile:
    """drakevs.scenarios.target_motion.TargetMotion: the object moves at a constant velocity until until_s."""

    linear_velocity: list[float] = _row(3, (0.0, 0.0, 0.0))  # of the object origin, in the scene frame (m/s)
    angular_velocity: list[float] = _row(3, (0.0, 0.0, 0.0))  # in the scene frame, about the origin (rad/s)
    until_s: Optional[float] = None  # when it stops (s); absent: never


@dataclass
class TaskFile:
    """The top level of a task file. Pose rows are SPEC §1 rows (Tx, Ty, Tz, R, P, Y), metres and radians."""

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
    run: RunFile = field(default_factory=RunFile)


def load_task_file(path) -> Task:
    """The Task a YAML task file defines (its `run:` section is checked but not returned)."""
    return load_run_file(path)[0]


def load_run_file(path) -> tuple[Task, dict]:
    """(Task, run overrides): the overrides are keyword arguments of RunConfig.replace, already validated."""
    path = Path(path)
    prefix = f"task file {path}"
    if not path.is_file():
        raise ValueError(f"{prefix}: no such file")
    try:
        raw = yaml_load(filename=str(path))
    except Exception as err:  # yaml syntax errors: several lines with a caret diagram
        raise ValueError(f"{prefix}: not valid YAML ({_first_line(err)})") from None
    if not isinstance(raw, dict):
        raise ValueError(f"{prefix}: the top level must be a mapping of fields, got {_kind(raw)}")
    try:
        _check(raw, TaskFile, "")
    except ValueError as err:
        raise ValueError(f"{prefix}: {err}") from None
    try:
        spec = yaml_load_typed(schema=TaskFile, filename=str(path), allow_schema_with_no_yaml=True)
    except Exception as err:  # what the walk above did not foresee, condensed
        raise ValueError(f"{prefix}: {_first_line(err)}") from None
    try:
        return task_from_spec(spec, default_name=path.stem), run_overrides(spec.run)
    except ValueError as err:
        raise ValueError(f"{prefix}: {_first_line(err)}") from None


def task_from_spec(spec: TaskFile, default_name: str = "task") -> Task:
    try:
        intrinsics = Intrinsics(**{f.name: getattr(spec.intrinsics, f.name) for f in fields(IntrinsicsFile)})
    except ValueError as err:
        raise ValueError(f"intrinsics: {err}") from None
    task = task_from_rows(spec.name or default_name, spec.initial_camera, spec.desired_camera, spec.object_pose,
                          spec.object_points, intrinsics, spec.description)
    if spec.target_motion is not None:
        m = spec.target_motion
        task = replace(task, target_motion=_section("target_motion", TargetMotion, dict(
            linear_velocity=tuple(m.linear_velocity), angular_velocity=tuple(m.angular_velocity), until_s=m.until_s)))
    if not (math.isfinite(spec.scale) and spec.scale > 0):
        raise ValueError(f"scale must be a positive finite number, got {spec.scale}")
    if spec.scale != 1.0 or any(spec.placement):
        task = task.scaled(spec.scale, X_RW=pose_from_row(spec.placement))
    return task


def run_overrides(run: RunFile) -> dict:
    """The fields the file gives, as RunConfig.replace keyword arguments; RunConfig checks their values."""
    changes = {f.name: getattr(run, f.name) for f in fields(RunFile)
               if getattr(run, f.name) is not None and f.name not in ("weights", "estimation", "faults")}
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
    try:
        RunConfig().replace(**changes)
    except ValueError as err:
        raise ValueError(f"run: {err}") from None
    return changes


def _section(name, cls, given):
    try:
        return cls(**given)
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None


# --- The walk of the plain YAML against the schema: one message per problem, naming the field.

def _check(value, schema, where: str, length=None) -> None:
    origin = typing.get_origin(schema)
    if origin is typing.Union:  # Optional[X]: null is allowed
        if value is None:
            return
        (inner,) = [a for a in typing.get_args(schema) if a is not type(None)]
        return _check(value, inner, where, length)
    if is_dataclass(schema):
        if not isinstance(value, dict):
            raise ValueError(f"{where or 'the file'} must be a mapping of fields, got {_kind(value)}")
        known = {f.name: f for f in fields(schema)}
        extra = [k for k in value if k not in known]
        if extra:
            raise ValueError(f"unknown field {_join(where, extra[0])!r}"
                             f" (expected one of: {', '.join(known)})")
        hints = typing.get_type_hints(schema)
        for name, f in known.items():
            if name not in value:
                if f.metadata.get(REQUIRED):
                    raise ValueError(f"missing field {_join(where, name)!r}")
                continue
            _check(value[name], hints[name], _join(where, name), f.metadata.get(LENGTH))
        return
    if origin is list:
        (item,) = typing.get_args(schema)
        if not isinstance(value, list):
            raise ValueError(f"{where} must be a list, got {_kind(value)}")
        nested = typing.get_origin(item) is list
        if length is not None and not nested and len(value) != length:
            raise ValueError(f"{where} must have {length} numbers, got {len(value)}")
        if nested and where.endswith("object_points") and len(value) < 4:
            raise ValueError(f"{where} has {len(value)} points; every method needs at least 4")
        for k, v in enumerate(value):
            _check(v, item, f"{where}[{k}]", length if nested else None)
        return
    if schema is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            hint = ""
            if isinstance(value, str) and _looks_numeric(value):
                hint = " (YAML reads 1e3 as text: write 1.0e+3)"
            raise ValueError(f"{where} must be a number, got {_kind(value)}{hint}")
        if not math.isfinite(value):
            raise ValueError(f"{where} must be finite, got {value}")
        return
    if schema is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} must be an integer, got {_kind(value)}")
        return
    if schema is str:
        if not isinstance(value, str):
            raise ValueError(f"{where} must be a string, got {_kind(value)}")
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
    return f"{type(value).__name__} {value!r}"


def _first_line(err) -> str:
    text = str(err).strip() or type(err).__name__
    return text.splitlines()[0]
