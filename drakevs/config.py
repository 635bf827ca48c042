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
# The robot plant's time step (s) unless a run asks for another: the 1 ms discrete MultibodyPlant. 0 selects
# the continuous plant (error-controlled RK3).
DEFAULT_PLANT_TIME_STEP = 1e-3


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
class Faults:
    """Faults injected into a run (issue 8), all off by default; every random draw derives from `seed`.

    pixel_noise_px: σ of Gaussian noise on every measured pixel. latency_steps: the twist reaches the robot this
    many control periods late. occlusions: ((point, t0, t1), ...), point 0-based, hidden for t0 <= t < t1.
    hand_eye: pose row (Tx, Ty, Tz, R, P, Y) of the modelled camera frame in the true one (the mount error); the
    twist is executed in the modelled frame. nan_from_s: from this time on point 1's pixel is NaN (a corrupted
    measurement), to check that a run stops as `diverged`.
    """

    pixel_noise_px: float = 0.0
    latency_steps: int = 0
    occlusions: tuple = ()
    hand_eye: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    nan_from_s: float | None = None
    seed: int = 0

    def __post_init__(self):
        if not (np.isfinite(self.pixel_noise_px) and self.pixel_noise_px >= 0):
            raise ValueError(f"faults: pixel_noise_px must be a non-negative finite number, got {self.pixel_noise_px}")
        if isinstance(self.latency_steps, bool) or int(self.latency_steps) != self.latency_steps \
                or self.latency_steps < 0:
            raise ValueError(f"faults: latency_steps must be a non-negative integer, got {self.latency_steps}")
        object.__setattr__(self, "latency_steps", int(self.latency_steps))
        occlusions = []
        for occ in self.occlusions:
            if len(occ) != 3:
                raise ValueError(f"faults: an occlusion is (point, t0, t1), got {occ!r}")
            point, t0, t1 = occ
            if isinstance(point, bool) or int(point) != point or point < 0:
                raise ValueError(f"faults: occluded point must be a non-negative index, got {point!r}")
            if not (np.isfinite(t0) and np.isfinite(t1) and t0 < t1):
                raise ValueError(f"faults: occlusion interval must be finite with t0 < t1, got [{t0}, {t1}]")
            occlusions.append((int(point), float(t0), float(t1)))
        object.__setattr__(self, "occlusions", tuple(occlusions))
        hand_eye = tuple(float(x) for x in self.hand_eye)
        if len(hand_eye) != 6 or not np.all(np.isfinite(hand_eye)):
            raise ValueError(f"faults: hand_eye must be 6 finite numbers (Tx, Ty, Tz, R, P, Y), got {self.hand_eye}")
        object.__setattr__(self, "hand_eye", hand_eye)
        if self.nan_from_s is not None and not np.isfinite(self.nan_from_s):
            raise ValueError(f"faults: nan_from_s must be finite, got {self.nan_from_s}")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed:
            raise ValueError(f"faults: seed must be an integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))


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
    plant_time_step: float = DEFAULT_PLANT_TIME_STEP  # s, robot runs: 0 continuous, > 0 the discrete step
    weights: WeightParams = field(default_factory=WeightParams)
    estimation: Estimation = field(default_factory=Estimation)
    faults: Faults = field(default_factory=Faults)

    def __post_init__(self):
        get_method(self.method)
        if not isinstance(self.faults, Faults):
            raise ValueError(f"faults must be a drakevs.config.Faults, got {type(self.faults).__name__}")
        for name in ("gain", "period", "duration"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value}")
        step = self.plant_time_step
        if isinstance(step, bool) or not (np.isfinite(step) and 0.0 <= step <= self.period / 2):
            raise ValueError(f"plant_time_step must be 0 (continuous) or a step in (0, period/2] s, got {step}")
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
