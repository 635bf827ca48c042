"""Bad parameters given through the Python API: Intrinsics, WeightParams, ConstraintParams and Task reject them
when built, with drakevs.errors.BadInput (a ValueError) in one line naming the field and the value, and accept
what a task file accepts."""
import dataclasses
import math

import numpy as np
import pytest

from drakevs.core.camera import Intrinsics
from drakevs.core.constraints import ConstraintParams
from drakevs.core.step import step_parameters, task_parameters
from drakevs.core.weights import WEIGHT_RANGES, WeightParams
from drakevs.errors import BadInput, shown
from drakevs.scenarios.tasks import SCALE_RANGE, Task, seed_task

# The classes of bad number every numeric field is tried with (name: value).
VALUES = {"zero": 0, "negative": -1, "nan": math.nan, "inf": math.inf, "string": "1", "none": None, "bool": True,
          "huge": 1e300, "tiny": 1e-300}
# Per field: the classes of VALUES it accepts (all others must be refused), and extra bad values.
FIELDS = {
    Intrinsics: {
        "fx": ((), (0.5,)), "fy": ((), (0.5,)),
        "cx": (("zero", "negative", "tiny"), (1.5e7,)), "cy": (("zero", "negative", "tiny"), (-1.5e7,)),
        "width": ((), (640.5, 1, 100_001, np.float64(2.5))), "height": ((), (480.5, 1, 10**30)),
    },
    WeightParams: {
        **{name: ((), ()) for name in ("sigma_d", "sigma_r", "sigma_q", "kc_h_max")},
        "margin_u": (("zero", "tiny"), ()), "margin_v": (("zero", "tiny"), ()),
        "rho": (("zero", "tiny"), (0.5, 0.7)),
    },
    ConstraintParams: {
        "margin_px": (("zero", "tiny"), (100_001.0,)), "joint_margin_rad": (("zero", "tiny"), ()),
        "visibility_rate": (("tiny",), (1.5,)), "joint_rate": (("tiny",), (1.0000001,)),
        "max_linear_speed": (("inf", "huge", "tiny"), (-math.inf,)),
        "max_angular_speed": (("inf", "huge", "tiny"), (-math.inf,)),
        "slack_penalty": (("huge", "tiny"), ()),
    },
}


def _cases(accepted: bool):
    for cls, fields in FIELDS.items():
        for name, (good, extra) in fields.items():
            for kind, value in VALUES.items():
                if (kind in good) == accepted:
                    yield pytest.param(cls, name, value, id=f"{cls.__name__}.{name}-{kind}")
            if not accepted:
                for k, value in enumerate(extra):
                    yield pytest.param(cls, name, value, id=f"{cls.__name__}.{name}-extra{k}")


def _one_line_naming(err, *words):
    message = str(err.value)
    assert "\n" not in message and len(message) <= 200, message
    for word in words:
        assert word in message, (word, message)


@pytest.mark.parametrize("cls, name, value", list(_cases(accepted=False)))
def test_a_bad_number_is_bad_input_naming_field_and_value(cls, name, value):
    with pytest.raises(BadInput) as err:
        cls(**{name: value})
    _one_line_naming(err, name)
    message = str(err.value)
    shows = (shown(value), repr(float(value)), f"{value:g}") if isinstance(value, float) else (shown(value),)
    assert any(text in message for text in shows), (shows, message)


@pytest.mark.parametrize("cls, name, value", list(_cases(accepted=True)))
def test_an_unusual_good_number_is_accepted_as_a_float(cls, name, value):
    built = cls(**{name: value})
    assert type(getattr(built, name)) is float and getattr(built, name) == value


def test_whole_float_image_sizes_are_stored_as_ints():
    intr = Intrinsics(width=640.0, height=np.int64(480), fx=np.float32(800.0))
    assert (type(intr.width), type(intr.height), type(intr.fx)) == (int, int, float)
    assert intr == Intrinsics(width=640, height=480, fx=800.0)


def test_the_ranges_are_those_of_task_files():
    from drakevs.core.camera import FOCAL_RANGE_PX, IMAGE_SIZE_RANGE_PX
    from drakevs.scenarios import tasks
    assert (tasks.FOCAL_RANGE_PX, tasks.IMAGE_SIZE_RANGE_PX) == (FOCAL_RANGE_PX, IMAGE_SIZE_RANGE_PX)
    Intrinsics(fx=FOCAL_RANGE_PX[0], fy=FOCAL_RANGE_PX[1], width=IMAGE_SIZE_RANGE_PX[0],
               height=IMAGE_SIZE_RANGE_PX[1])
    ConstraintParams(margin_px=IMAGE_SIZE_RANGE_PX[1])


def test_estimated_intrinsics_out_of_range_name_the_estimation():
    with pytest.raises(BadInput, match="estimation.focal_scale 0.5.*intrinsics.fx must be at least 1"):
        Intrinsics(fx=1.0).with_errors(focal_scale=0.5)
    assert Intrinsics().with_errors(1.25, (3.0, -2.0)).fx == 1250.0


@pytest.mark.parametrize("name", ["sigma_d", "sigma_r", "sigma_q"])
def test_the_smallest_sigmas_keep_the_step_weights_finite(name):
    """Just above each sigma's lower bound (σ_r on the smallest task scale), core.step's 1/(2σ²) is finite."""
    params = WeightParams(**{name: WEIGHT_RANGES[name][0] * (1 + 1e-12)})
    shared = step_parameters(Intrinsics(), params, 0.5, "current", 0)
    task = task_parameters(np.zeros((1, 4, 2)), np.ones((1, 4)), None, SCALE_RANGE[0], params)
    assert np.all(np.isfinite(shared)) and np.all(np.isfinite(task))


# --- Task

SEED = seed_task("seed1")
_R_SCALED = SEED.X_WO.copy()
_R_SCALED[:3, :3] *= 2.0
_BOTTOM = SEED.X_WO.copy()
_BOTTOM[3] = [1.0, 2.0, 3.0, 4.0]
_REFLECTED = SEED.X_WO.copy()
_REFLECTED[:3, 0] *= -1.0
_NAN = SEED.X_WO.copy()
_NAN[0, 3] = math.nan
_FAR = SEED.X_WO.copy()
_FAR[0, 3] = 1e300
BAD_POSES = {"3x4": (SEED.X_WO[:3], "shape"), "rotation-scaled": (_R_SCALED, "rigid"),
             "bottom-row": (_BOTTOM, "bottom row"), "reflection": (_REFLECTED, "rigid"),
             "nan": (_NAN, "non-finite"), "far": (_FAR, "beyond"), "none": (None, "None"),
             "string": ("eye", "'eye'"), "ragged": ([[1, 0, 0, 0], [0, 1]], "array of numbers"),
             "bools": (np.eye(4, dtype=bool), "array of numbers"), "scalar": (1.0, "shape")}


@pytest.mark.parametrize("pose", ["X_WC_initial", "X_WC_desired", "X_WO", "X_RW"])
@pytest.mark.parametrize("kind", list(BAD_POSES))
def test_a_pose_that_is_not_a_rigid_4x4_transform_is_bad_input(pose, kind):
    value, word = BAD_POSES[kind]
    with pytest.raises(BadInput) as err:
        dataclasses.replace(SEED, **{pose: value})
    _one_line_naming(err, pose, word)


def test_a_rigid_pose_within_the_tolerance_is_accepted():
    X = SEED.X_RW.copy()
    X[:3, :3] *= 1 + 1e-8
    assert dataclasses.replace(SEED, X_RW=X.tolist()).X_RW.dtype == float


@pytest.mark.parametrize("kind", [k for k in VALUES if k != "tiny"] + ["above-range", "below-range"])
def test_a_bad_scale_is_bad_input(kind):
    value = {"above-range": SCALE_RANGE[1] * 2, "below-range": SCALE_RANGE[0] / 2}.get(kind, VALUES.get(kind))
    with pytest.raises(BadInput) as err:
        dataclasses.replace(SEED, scale=value)
    _one_line_naming(err, "scale")


@pytest.mark.parametrize("value", [None, "", 3, b"seed", ["seed"]], ids=repr)
def test_a_name_that_is_not_a_non_empty_string_is_bad_input(value):
    with pytest.raises(BadInput) as err:
        dataclasses.replace(SEED, name=value)
    _one_line_naming(err, "name", shown(value))


@pytest.mark.parametrize("value", [{"fx": 1000}, None, (1000.0, 1000.0, 320.0, 240.0, 640, 480)], ids=repr)
def test_intrinsics_that_are_not_an_intrinsics_are_bad_input(value):
    with pytest.raises(BadInput) as err:
        dataclasses.replace(SEED, intrinsics=value)
    _one_line_naming(err, "intrinsics", type(value).__name__)


def test_array_likes_become_float_arrays():
    task = Task(SEED.name, SEED.X_WC_initial.tolist(), SEED.X_WC_desired.tolist(), SEED.X_WO.tolist(),
                SEED.points_O.tolist(), X_RW=np.eye(4, dtype=int))
    for name in ("X_WC_initial", "X_WC_desired", "X_WO", "X_RW", "points_O"):
        assert isinstance(getattr(task, name), np.ndarray) and getattr(task, name).dtype == float, name
    assert task.n_points == SEED.n_points and task.points_W.shape == (SEED.n_points, 3)


@pytest.mark.parametrize("value, word", [(None, "None"), ("points", "'points'"), ([[0, 0], [1, 1, 1]], "array"),
                                         (np.ones((6, 3), dtype=bool), "array"), (np.ones((6, 2)), "shape")],
                         ids=["none", "string", "ragged", "bools", "six-by-two"])
def test_bad_object_points_are_bad_input(value, word):
    with pytest.raises(BadInput) as err:
        dataclasses.replace(SEED, points_O=value)
    _one_line_naming(err, word)
