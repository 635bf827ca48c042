"""`VisualServo`: the control law alone, for a loop of your own (ViSP's vpServo: features in, twist out).

It calls the very control step the diagram's weight_computer and hybrid_controller call (drakevs.core.step's
ControlStep, B = 1), so a plain Python loop around it reproduces a drakevs run step for step. No pydrake needed.
"""
from __future__ import annotations

import numpy as np

from drakevs.config import check_choice, check_integer, check_real
from drakevs.core.camera import Intrinsics, in_image, normalize
from drakevs.core.faults import border_fade
from drakevs.core.features import INTERACTION_CHOICES
from drakevs.core.law import Method, get_method
from drakevs.core.status import MIN_IMAGE_POINTS
from drakevs.core.step import ControlStep, check_joint_limits, stack
from drakevs.core.weights import WeightParams
from drakevs.errors import BadInput, check_array, check_instance, shown
from drakevs.scenarios.tasks import check_pose


class VisualServo:
    """V_C = −μ (ΛJ)⁺ Λe for one camera, with the method's row weights Λ (docs: the law, the weights).

    Construct it with a method, the goal and a gain; call `compute` once per control period:

        servo = VisualServo("hybrid", desired_pixels, desired_depths, gain=0.5)
        V_C = servo.compute(pixels, depths, X_CdesC)      # [v; ω] in the camera frame (m/s, rad/s)
        servo.e, servo.J, servo.row_weights, servo.lambda1, servo.lambda2   # of that call

    Args:
      method: a method name ("ibvs", "pbvs", "2.5d", "kc2011", "hybrid", "hybrid-ibvs", "hybrid-pbvs") or a
        drakevs.core.law.Method.
      desired_pixels: (N, 2) goal pixels (px), what the camera sees at the desired pose; or `desired_features`,
        (N, 2) normalised (x, y). N >= 4 (core.status.MIN_IMAGE_POINTS), as a task's object points: the image-point
        laws' ΛJ has rank < 6 below four points.
      desired_depths: (N,) depths of the points at the desired pose (m).
      gain: μ (1/s).
      intrinsics: the camera's intrinsics as the controller believes them (drakevs.core.camera.Intrinsics).
      weights: drakevs.core.weights.WeightParams (σ_d, σ_r, σ_q, margins, ρ, kc_h_max).
      segment_start: the camera's position at the start in the desired camera frame (3, m), where the straight
        path of the hybrid's 3D weight begins; None: the position at the first `compute` call with a finite pose.
      interaction: "current", "desired" or "mean" interaction matrices.
      length_scale: the scene's scale s (translation rows are t/s; σ_r is scaled by s).
      reference_point: the point of 2.5d (0-based).
      joint_limits: (lower, upper) (rad) for hybrid-ibvs's joint-limit weight; `compute` then takes the joints.
    Every argument is checked: BadInput (a ValueError) names the one that is not of its shape or range.
    """

    def __init__(self, method: str | Method, desired_pixels=None, desired_depths=None, gain: float = 0.5, *,
                 desired_features=None, intrinsics: Intrinsics | None = None, weights: WeightParams | None = None,
                 segment_start=None, interaction: str = "current", length_scale: float = 1.0,
                 reference_point: int = 0, joint_limits=None):
        self.method = method if isinstance(method, Method) else get_method(method)
        check_instance("intrinsics", intrinsics, Intrinsics, allow_none=True)
        check_instance("weights", weights, WeightParams, allow_none=True)
        self.intrinsics = intrinsics or Intrinsics()
        self.params = weights or WeightParams()
        if (desired_pixels is None) == (desired_features is None):
            raise BadInput("give the goal as desired_pixels or as desired_features (one of them)")
        if desired_depths is None:
            raise BadInput("desired_depths is required (the depths of the points at the desired pose, m)")
        if desired_features is None:
            desired_features = normalize(_points("desired_pixels", desired_pixels), self.intrinsics)
        self.desired_features = _points("desired_features", desired_features)
        self.n_points = n = self.desired_features.shape[0]
        if n < MIN_IMAGE_POINTS:
            raise BadInput(f"desired_pixels (or desired_features) has {n} points; every method needs at least "
                           f"{MIN_IMAGE_POINTS}")
        self.desired_depths = _vector("desired_depths", desired_depths, n)
        if not np.all(self.desired_depths > 0):
            raise BadInput(f"desired_depths must be positive (the points in front of the desired camera), got "
                           f"{shown(self.desired_depths.tolist())}")
        self.gain = check_real("gain", gain, 0.0, low_open=True)
        self.interaction = check_choice("interaction", interaction, INTERACTION_CHOICES)
        self.length_scale = check_real("length_scale", length_scale, 0.0, low_open=True)
        self.reference_point = check_integer("reference_point", reference_point, 0, n - 1)
        self.joint_limits = None if joint_limits is None else tuple(check_joint_limits("joint_limits", joint_limits))
        self._segment_given = segment_start is not None
        self._step = self._make_step(_vector("segment_start", segment_start, 3)) if self._segment_given else None
        self.e = self.J = self.row_weights = self.rows = self.V_C = None
        self.lambda1 = self.lambda2 = self.error_norm = float("nan")
        self.status = None

    @classmethod
    def for_task(cls, task, config=None, **run_parameters) -> "VisualServo":
        """The law a drakevs run of `task` (a Task or a task name) under `config` (a RunConfig) uses: the same goal
        (the desired view through the controller's camera model), weights and segment as add_visual_servo's."""
        from drakevs.builders import desired_features
        from drakevs.config import RunConfig
        from drakevs.scenarios import get_task
        from drakevs.scenarios.tasks import Task
        if not isinstance(task, Task):
            task = get_task(task)
        if config is not None and not isinstance(config, RunConfig):
            raise BadInput(f"config must be a drakevs RunConfig, got {type(config).__name__}")
        config = (config or RunConfig()).replace(**run_parameters) if run_parameters else (config or RunConfig())
        xy_des, Z_des = desired_features(task, config)
        est = config.estimation
        return cls(config.method, desired_features=xy_des, desired_depths=Z_des, gain=config.gain,
                   intrinsics=task.intrinsics.with_errors(est.focal_scale, est.principal_offset_px),
                   weights=config.weights, segment_start=task.X_CdesC_initial[:3, 3],
                   interaction=config.interaction, length_scale=task.scale, reference_point=config.reference_point)

    def _make_step(self, segment_start) -> ControlStep:
        return ControlStep(self.method, self.desired_features[None], self.desired_depths[None],
                           intrinsics=self.intrinsics, params=self.params, gain=self.gain,
                           interaction=self.interaction, reference_point=self.reference_point,
                           segment_start=np.asarray(segment_start, dtype=float)[None],
                           length_scale=self.length_scale, joint_limits=self.joint_limits)

    def compute(self, pixels=None, depths=None, X_CdesC=None, joint_positions=None, *, features=None,
                visible=None) -> np.ndarray:
        """The twist V_C (6,) = [v; ω] in the camera frame (m/s, rad/s) for this measurement.

        Args:
          pixels: (N, 2) measured pixels (px); or `features`, (N, 2) normalised (x, y) through `intrinsics`.
          depths: (N,) estimated depths Z in the camera frame (m).
          X_CdesC: the camera C in the desired camera frame C*: a RigidTransform or a 4x4 array (m), a rigid
            transform (drakevs.scenarios.tasks.check_pose) when finite; a non-finite entry means "no estimate".
          joint_positions: the arm's q (rad), with `joint_limits` (hybrid-ibvs); None on a free camera.
          visible: (N,) visibility in [0, 1]; None: in front and inside the image, with the 2 px border fade of
            drakevs's camera front end (what the diagram's blocks see with no faults).
        After the call: e and J (the method's rows, current interaction unless configured otherwise), rows (their
        indices in the 3N+6 stack), row_weights (3N+6), lambda1, lambda2 and error_norm of this step.
        A non-finite row in use gives a NaN twist (status core.step.NOT_FINITE).
        """
        if (pixels is None) == (features is None):
            raise BadInput("give the measurement as pixels or as features (one of them)")
        if depths is None or X_CdesC is None:
            raise BadInput("compute needs the depths and X_CdesC")
        n = self.n_points
        if pixels is None:
            xy = _points("features", features, n, finite=False)
            pixels = xy * self.intrinsics.focal + self.intrinsics.center
        else:
            pixels = _points("pixels", pixels, n, finite=False)
            xy = normalize(pixels, self.intrinsics)
        Z = _vector("depths", depths, n, finite=False)
        X = X_CdesC.GetAsMatrix4() if hasattr(X_CdesC, "GetAsMatrix4") else \
            check_array("X_CdesC", X_CdesC, (4, 4), finite=False)
        if np.all(np.isfinite(X)):  # a NaN pose is the estimator's "no estimate": a NaN twist, not bad input
            check_pose("X_CdesC", X)
        if visible is None:
            visible = in_image(pixels, Z, self.intrinsics) * border_fade(pixels, self.intrinsics)
        visible = _vector("visible", visible, n, finite=False, bools=True)
        if joint_positions is not None and self.joint_limits is None:
            raise BadInput("joint_positions given, but this VisualServo has no joint_limits")
        q = None if joint_positions is None else \
            _vector("joint_positions", joint_positions, self.joint_limits[0].size, finite=False)[None]
        step = self._step
        if step is None:  # the straight segment starts where the first call with a finite pose finds the camera
            if np.all(np.isfinite(X[:3, 3])):
                step = self._step = self._make_step(X[:3, 3].copy())
            else:  # no position: the path weight reads NaN at any segment start (the step refuses a NaN one)
                step = self._make_step(np.zeros(3))
        w, lambdas = step.weights(pixels[None], visible[None], np.ascontiguousarray(X[None, :3, 3]), q)
        V, error_norm, status = step.law(np.ascontiguousarray(xy[None]), Z[None], np.ascontiguousarray(X[None]), w)
        self.row_weights, self.lambda1, self.lambda2 = w[0], float(lambdas[0, 0]), float(lambdas[0, 1])
        self.V_C, self.error_norm, self.status = V[0], float(error_norm[0]), int(status[0])
        # e and J of the method's rows, with the step's own writers (the whole stack, then the method's rows).
        self.rows = np.asarray(step.rows)
        e, J = stack(xy, Z, self.desired_features, self.desired_depths, X, self.interaction, self.length_scale)
        self.e, self.J = e[self.rows], J[self.rows]
        return self.V_C

    def reset(self) -> None:
        """Forget the segment start taken from the first call (when none was given)."""
        if not self._segment_given:
            self._step = None


def _points(name: str, value, n: int | None = None, finite: bool = True) -> np.ndarray:
    """(N, 2) points (or 2N numbers [x1, y1, ...]); N = n when given, at least one point."""
    a = check_array(name, value, finite=False)
    if a.size == 0 or a.size % 2 or (n is not None and a.size != 2 * n):
        expected = "(N, 2) with N >= 1" if n is None else f"({n}, 2)"
        raise BadInput(f"{name} must have shape {expected}, got {a.shape}")
    return check_array(name, a.reshape(-1, 2) if a.ndim <= 1 else a, (a.size // 2, 2), finite=finite)


def _vector(name: str, value, n: int, finite: bool = True, bools: bool = False) -> np.ndarray:
    """(n,) numbers (any array of n numbers, flattened)."""
    a = check_array(name, value, finite=False, bools=bools)
    if a.size != n:
        raise BadInput(f"{name} must have {n} entries, got shape {a.shape}")
    return check_array(name, a.ravel(), (n,), finite=finite)
