"""Run parameters as dataclasses with defaults (SPEC §7); task files map onto them one to one."""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from drakevs.core.features import INTERACTION_CHOICES
from drakevs.core.law import get_method
from drakevs.core.weights import WeightParams

ROBOTS = ("free", "iiwa")
VISION_MODES = ("ideal", "rendered")
POSE_MODES = ("ground-truth", "pnp")


@dataclass(frozen=True)
class Estimation:
    """What the controller believes, against the truth: the knobs that break the stability condition.

    depth_scale multiplies every depth estimate; focal_scale and principal_offset_px give the intrinsics the
    controller uses (the camera itself keeps the true ones).
    """

    depth_scale: float = 1.0
    focal_scale: float = 1.0
    principal_offset_px: tuple = (0.0, 0.0)

    def __post_init__(self):
        values = [self.depth_scale, self.focal_scale, *self.principal_offset_px]
        if not np.all(np.isfinite(values)):
            raise ValueError(f"estimation parameters must be finite, got {values}")
        if self.depth_scale <= 0 or self.focal_scale <= 0:
            raise ValueError("depth_scale and focal_scale must be positive")


@dataclass(frozen=True)
class RunConfig:
    method: str = "hybrid"
    robot: str = "free"
    gain: float = 0.5
    period: float = 0.02
    duration: float = 20.0
    interaction: str = "current"
    reference_point: int = 0
    vision: str = "ideal"
    pose: str = "ground-truth"
    weights: WeightParams = field(default_factory=WeightParams)
    estimation: Estimation = field(default_factory=Estimation)

    def __post_init__(self):
        get_method(self.method)
        for name in ("gain", "period", "duration"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value}")
        if self.robot not in ROBOTS:
            raise ValueError(f"unknown robot {self.robot!r}; expected one of {', '.join(ROBOTS)}")
        if self.interaction not in INTERACTION_CHOICES:
            raise ValueError(f"unknown interaction {self.interaction!r}; expected one of {INTERACTION_CHOICES}")
        if self.vision not in VISION_MODES:
            raise ValueError(f"unknown vision mode {self.vision!r}; expected one of {', '.join(VISION_MODES)}")
        if self.pose not in POSE_MODES:
            raise ValueError(f"unknown pose mode {self.pose!r}; expected one of {', '.join(POSE_MODES)}")

    def replace(self, **changes) -> "RunConfig":
        known = {f.name for f in fields(self)}
        unknown = set(changes) - known
        if unknown:
            raise ValueError(f"unknown run parameter(s): {', '.join(sorted(unknown))}")
        from dataclasses import replace
        return replace(self, **changes)
