"""Run parameters as dataclasses with defaults (docs/conventions.md); task files map onto them one to one.

This module is the one validator of run parameters: task files (drakevs.scenarios.files), the command line and
the Python API all construct these dataclasses, whose checks raise drakevs.errors.BadInput naming the field and
its value. `check_run(task, config)` adds the checks that need the task (point indices, the image size).

Ranges: every number is checked where it enters, against the range in which the arithmetic downstream stays
finite and meaningful (the constants below). `max_control_steps` bounds the work of one run; raise it for longer
runs.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

from drakevs.core.constraints import ConstraintParams
from drakevs.core.features import INTERACTION_CHOICES
from drakevs.core.law import METHODS
from drakevs.core.weights import WEIGHT_RANGES, WeightParams  # noqa: F401 (WEIGHT_RANGES re-exported)
from drakevs.errors import BadInput, check_integer, check_real, shown  # noqa: F401 (check_* re-exported)

ROBOTS = ("free", "iiwa", "ur5e")  # and any robot description / model file (drakevs.robots.arms)
# RunConfig.robot may also name a robot description or model file, or a task file's robot section (#robot).
ROBOT_FILE_ENDINGS = (".yaml", ".yml", ".urdf", ".sdf", "#robot")
VISION_MODES = ("ideal", "rendered")
POSE_MODES = ("ground-truth", "pnp")
# Render engines of --vision rendered: auto = gl when an X display or Xvfb is at hand, else vtk
# (drakevs.systems.rendering).
RENDERERS = ("auto", "vtk", "gl")


def x_display_available() -> bool:
    """Whether the gl renderer can get an X display here: DISPLAY is set, or Xvfb is installed (started on demand)."""
    import os
    import shutil
    return bool(os.environ.get("DISPLAY")) or shutil.which("Xvfb") is not None


# Where the controller's depth estimates come from (docs/stability.md, "Estimation models").
DEPTH_MODELS = ("true", "desired", "fixed", "pnp")
# estimation.fixed_depth_m (m): below a millimetre the assumed depths scale the law's translation like a
# depth_scale past ESTIMATION_SCALE_RANGE (the run diverges at once); beyond MAX_LENGTH_M of a task it is a typo.
FIXED_DEPTH_RANGE_M = (1e-3, 1e6)
MAX_FIXED_DEPTH_M = FIXED_DEPTH_RANGE_M[1]
# The robot plant's time step (s) unless a run asks for another: the 1 ms discrete MultibodyPlant. 0 selects
# the continuous plant (error-controlled RK3).
DEFAULT_PLANT_TIME_STEP = 1e-3
# The shortest discrete plant step (s): the iiwa's joint reference ramps over a few ms in steps of it, with a dense
# (n, n) matrix of n = ramp / step (1e-7 s would take 27 GB).
MIN_PLANT_TIME_STEP_S = 1e-5

DEFAULT_MAX_CONTROL_STEPS = 100_000  # 2000 s at the default 0.02 s period; RunConfig.max_control_steps
MAX_CONTROL_STEPS_LIMIT = 10**9      # the largest max_control_steps accepted
MIN_PERIOD_S = 1e-4                  # below this a period is a typo (the iiwa plant steps every 1 ms)
ESTIMATION_SCALE_RANGE = (1e-3, 1e3)  # depth_scale, focal_scale: beyond it the law's matrices lose all precision
MAX_PIXEL_OFFSET_PX = 1e6            # principal_offset_px, pixel_noise_px
MAX_LATENCY_STEPS = 10**6
MAX_SEED = 2**63 - 1
MAX_HAND_EYE_M = 1e3      # faults.hand_eye translation: a mount error beyond a kilometre is a typo
MAX_HAND_EYE_RAD = 1e4    # faults.hand_eye angles
# The deepest max_depth of a block diagram (drakevs diagram): Drake's GetGraphvizString takes a C int. The loop
# nests a few levels; any depth past its nesting expands every level.
MAX_DIAGRAM_DEPTH = 2**31 - 1


def check_choice(where: str, value, choices) -> str:
    if not isinstance(value, str) or value not in choices:
        raise BadInput(f"unknown {where} {shown(value)}; expected one of {', '.join(choices)}")
    return value


@dataclass(frozen=True)
class Estimation:
    """What the controller believes, against the truth: the knobs that break the stability condition.

    depth: where the depth estimates come from (docs/stability.md): "true" (the true depths), "desired" (each
    point's desired depth Z*, the classic constant-depth IBVS), "fixed" (fixed_depth_m for every point, the goal
    included), "pnp" (the model points under a PnP pose estimate); None: the pose source's ("pnp" with pose pnp,
    else "true"). depth_scale multiplies every depth estimate (and the goal's); focal_scale and
    principal_offset_px give the intrinsics the controller uses (the camera itself keeps the true ones).
    """

    depth_scale: float = 1.0
    focal_scale: float = 1.0
    principal_offset_px: tuple = (0.0, 0.0)
    depth: str | None = None
    fixed_depth_m: float | None = None

    def __post_init__(self):
        low, high = ESTIMATION_SCALE_RANGE
        for name in ("depth_scale", "focal_scale"):
            object.__setattr__(self, name, check_real(f"estimation.{name}", getattr(self, name), low, high))
        offset = self.principal_offset_px
        if not isinstance(offset, (tuple, list)) or len(offset) != 2:
            raise BadInput(f"estimation.principal_offset_px must be two numbers (du, dv), got {shown(offset)}")
        object.__setattr__(self, "principal_offset_px", tuple(
            check_real("estimation.principal_offset_px", v, -MAX_PIXEL_OFFSET_PX, MAX_PIXEL_OFFSET_PX)
            for v in offset))
        if self.depth is not None:
            check_choice("estimation.depth", self.depth, DEPTH_MODELS)
        if self.depth == "fixed":
            if self.fixed_depth_m is None:
                raise BadInput("estimation.depth: fixed needs estimation.fixed_depth_m (m)")
            object.__setattr__(self, "fixed_depth_m", check_real("estimation.fixed_depth_m", self.fixed_depth_m,
                                                                 *FIXED_DEPTH_RANGE_M))
        elif self.fixed_depth_m is not None:
            raise BadInput(f"estimation.fixed_depth_m = {shown(self.fixed_depth_m)} is only used with "
                           "estimation.depth: fixed")


@dataclass(frozen=True)
class Faults:
    """Faults injected into a run, all off by default; every random draw derives from `seed`.

    pixel_noise_px: σ of Gaussian noise on every measured pixel. latency_steps: the twist reaches the robot this
    many control periods late. occlusions: ((point, t0, t1), ...), point 0-based, hidden for t0 <= t < t1.
    hand_eye: pose row (Tx, Ty, Tz, R, P, Y) of the modelled camera frame in the true one (the mount error); the
    twist is executed in the modelled frame. nan_from_s: from this time on point 1's pixel is NaN (a corrupted
    measurement, from t = 0 when 0), to check that a run stops as `diverged`.
    """

    pixel_noise_px: float = 0.0
    latency_steps: int = 0
    occlusions: tuple = ()
    hand_eye: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    nan_from_s: float | None = None
    seed: int = 0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "pixel_noise_px", check_real("faults.pixel_noise_px", self.pixel_noise_px, 0.0,
                                                MAX_PIXEL_OFFSET_PX))
        set_(self, "latency_steps", check_integer("faults.latency_steps", self.latency_steps, 0, MAX_LATENCY_STEPS))
        if not isinstance(self.occlusions, (tuple, list)):
            raise BadInput(f"faults.occlusions must be a list of (point, t0, t1), got {shown(self.occlusions)}")
        occlusions = []
        for k, occ in enumerate(self.occlusions):
            where = f"faults.occlusions[{k}]"
            if not isinstance(occ, (tuple, list)) or len(occ) != 3:
                raise BadInput(f"{where}: an occlusion is (point, t0, t1), got {shown(occ)}")
            point = check_integer(f"{where} point (0-based)", occ[0], 0)
            t0, t1 = check_real(f"{where} t0", occ[1]), check_real(f"{where} t1", occ[2])
            if not t0 < t1:
                raise BadInput(f"{where}: the interval needs t0 < t1, got [{t0:g}, {t1:g}]")
            occlusions.append((point, t0, t1))
        set_(self, "occlusions", tuple(occlusions))
        if not isinstance(self.hand_eye, (tuple, list)) or len(self.hand_eye) != 6:
            raise BadInput(f"faults.hand_eye must be 6 numbers (Tx, Ty, Tz, R, P, Y), got {shown(self.hand_eye)}")
        set_(self, "hand_eye", tuple(check_real(f"faults.hand_eye[{k}]", x, -bound, bound) for k, (x, bound) in
                                     enumerate(zip(self.hand_eye, (MAX_HAND_EYE_M,) * 3 + (MAX_HAND_EYE_RAD,) * 3))))
        if self.nan_from_s is not None:
            set_(self, "nan_from_s", check_real("faults.nan_from_s", self.nan_from_s, 0.0))
        set_(self, "seed", check_integer("faults.seed", self.seed, 0, MAX_SEED))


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
    renderer: str = "auto"  # vision rendered: the render engine, one of RENDERERS
    weights: WeightParams = field(default_factory=WeightParams)
    estimation: Estimation = field(default_factory=Estimation)
    faults: Faults = field(default_factory=Faults)
    max_control_steps: int = DEFAULT_MAX_CONTROL_STEPS  # duration / period may not exceed it (bounded work)
    constraints: ConstraintParams = field(default_factory=ConstraintParams)  # qp, hybrid-qp (docs/qp.md)

    def __post_init__(self):
        set_ = object.__setattr__
        check_choice("method", self.method, METHODS)
        if isinstance(self.robot, str) and self.robot not in ROBOTS and self.robot.endswith(ROBOT_FILE_ENDINGS):
            from drakevs.robots.arms import get_arm  # an arm of the user's: loaded (and checked) once per process
            get_arm(self.robot)
        else:
            check_choice("robot", self.robot, ROBOTS)
        check_choice("interaction", self.interaction, INTERACTION_CHOICES)
        check_choice("vision", self.vision, VISION_MODES)
        check_choice("pose", self.pose, POSE_MODES)
        check_choice("renderer", self.renderer, RENDERERS)
        if self.vision == "rendered" and self.renderer == "gl" and not x_display_available():
            raise BadInput("renderer gl needs an X display: DISPLAY is not set and Xvfb is not installed "
                           "(apt-get install xvfb); use renderer vtk")
        set_(self, "gain", check_real("gain", self.gain, 0.0, low_open=True))
        set_(self, "period", check_real("period", self.period, MIN_PERIOD_S))
        set_(self, "duration", check_real("duration", self.duration, 0.0, low_open=True))
        set_(self, "reference_point", check_integer("reference_point (0-based)", self.reference_point, 0))
        set_(self, "max_control_steps", check_integer("max_control_steps", self.max_control_steps, 1,
                                                      MAX_CONTROL_STEPS_LIMIT))
        step = check_real("plant_time_step", self.plant_time_step, 0.0)
        set_(self, "plant_time_step", step)
        if not (step == 0.0 or MIN_PLANT_TIME_STEP_S <= step <= self.period / 2):
            raise BadInput(f"plant_time_step must be 0 (continuous) or a step in [{MIN_PLANT_TIME_STEP_S:g}, "
                           f"period/2 = {self.period / 2:g}] s, got {shown(step)}")
        if self.period > self.duration:
            raise BadInput(f"period {self.period:g} s is longer than the duration {self.duration:g} s")
        steps = self.duration / self.period
        if steps > self.max_control_steps:
            raise BadInput(f"duration {self.duration:g} s at period {self.period:g} s is {steps:.3g} control steps, "
                           f"more than max_control_steps = {self.max_control_steps}; raise max_control_steps "
                           "for a longer run")
        for name, cls in (("weights", WeightParams), ("estimation", Estimation), ("faults", Faults),
                          ("constraints", ConstraintParams)):
            if not isinstance(getattr(self, name), cls):
                raise BadInput(f"{name} must be a {cls.__module__}.{cls.__name__}, "
                               f"got {type(getattr(self, name)).__name__}")
        if self.method == "2.5d" and self.depth_model in ("desired", "fixed"):
            raise BadInput(f"estimation.depth: {self.depth_model} gives 2.5d a constant log(Z/Z*) row; it needs a "
                           "measured depth (true or pnp)")

    @property
    def depth_model(self) -> str:
        """Where the depth estimates come from: estimation.depth, or the pose source's ("pnp" or "true")."""
        return self.estimation.depth or ("pnp" if self.pose == "pnp" else "true")

    def replace(self, **changes) -> "RunConfig":
        known = {f.name for f in fields(self)}
        unknown = set(changes) - known
        if unknown:
            raise BadInput(f"unknown run parameter(s): {shown(', '.join(sorted(unknown)))}")
        from dataclasses import replace
        return replace(self, **changes)


def check_run(task, config: RunConfig) -> None:
    """The checks of a run that need its task (BadInput naming the field): point indices within the task's
    points, the safe area inside the image, and what rendered vision needs of the camera."""
    from drakevs.scenarios.tasks import Task
    if not isinstance(task, Task):
        raise BadInput(f"task must be a drakevs Task (drakevs.scenarios.get_task gives one by name), got "
                       f"{type(task).__name__}")
    if not isinstance(config, RunConfig):
        raise BadInput(f"config must be a drakevs RunConfig, got {type(config).__name__}")
    n = task.n_points
    if config.reference_point >= n:
        raise BadInput(f"reference_point (0-based) is {config.reference_point}, but the task has {n} points "
                       f"(0 to {n - 1})")
    for k, (point, _, _) in enumerate(config.faults.occlusions):
        if point >= n:
            raise BadInput(f"faults.occlusions[{k}]: point {point} (0-based) does not exist; the task has {n} "
                           f"points (0 to {n - 1})")
    intrinsics = task.intrinsics
    for name, size in (("margin_u", intrinsics.width), ("margin_v", intrinsics.height)):
        if not 2.0 * getattr(config.weights, name) < size:
            raise BadInput(f"weights.{name} = {getattr(config.weights, name):g} px leaves no safe area in an image "
                           f"{size} px across")
    if config.vision == "rendered":
        # Drake's CameraInfo takes the centre cx + 0.5 (its pixel-centre convention) strictly inside the image.
        if not (0.0 < intrinsics.cx + 0.5 < intrinsics.width and 0.0 < intrinsics.cy + 0.5 < intrinsics.height):
            raise BadInput(f"rendered vision needs the principal point inside the image: intrinsics cx, cy = "
                           f"{intrinsics.cx:g}, {intrinsics.cy:g} for a {intrinsics.width} x {intrinsics.height} "
                           "image")
        from drakevs.vision.markers import MARKER_COLORS
        if n > len(MARKER_COLORS):
            raise BadInput(f"rendered vision has {len(MARKER_COLORS)} marker colours; the task has {n} points")
