"""drakevs.VisualServo: the law alone, in a plain Python loop, reproduces the diagram's run step for step."""
import numpy as np
import pytest

import drakevs
from drakevs.config import RunConfig
from drakevs.core.camera import view
from drakevs.core.law import METHODS
from drakevs.core.step import NOT_FINITE
from drakevs.errors import BadInput
from drakevs.core.se3 import exp_twist, inverse
from drakevs.runner import run
from drakevs.scenarios import get_task
from test_step_one import _misshapen


def servo_loop(task, servo, steps, period=0.02):
    """A user's loop: an ideal camera moved by the twist, the law computed from its view."""
    X_WC, X_CdesW = task.X_WC_initial.copy(), inverse(task.X_WC_desired)
    trajectory = []
    for _ in range(steps):
        pixels, depths = view(X_WC, task.points_W, task.intrinsics)
        trajectory.append(pixels)
        V_C = servo.compute(pixels, depths, X_CdesW @ X_WC)
        X_WC = X_WC @ exp_twist(V_C, period)
    return np.array(trajectory)


@pytest.mark.parametrize("method", ["hybrid", "kc2011", "pbvs", "2.5d"])
def test_a_plain_loop_around_visual_servo_reproduces_the_diagram_on_seed2(method):
    task = get_task("seed2")
    reference = run(task, RunConfig(method=method))
    xy_des_pixels, Z_des = task.view(task.X_WC_desired)
    servo = drakevs.VisualServo(method, xy_des_pixels, Z_des, gain=0.5)
    pixels = servo_loop(task, servo, reference.log.n_steps)
    np.testing.assert_allclose(pixels, reference.log.pixels, atol=1e-9, rtol=0.0)


def test_compute_exposes_the_error_jacobian_and_weights_of_the_call():
    task = get_task("seed2")
    servo = drakevs.VisualServo.for_task(task, method="hybrid")
    pixels, depths = task.view(task.X_WC_initial)
    V = servo.compute(pixels, depths, task.X_CdesC_initial)
    n = task.n_points
    assert servo.e.shape == (2 * n + 6,) and servo.J.shape == (2 * n + 6, 6)
    w = servo.row_weights[servo.rows]
    # The returned twist is the weighted least-squares solution of J V = −μ e with weights w.
    expected = -0.5 * np.linalg.lstsq(servo.J * w[:, None], servo.e * w, rcond=None)[0]
    np.testing.assert_allclose(V, expected, atol=1e-10)
    assert servo.lambda1 + servo.lambda2 == pytest.approx(1.0)
    # The error rows are x − x* of the points and then t, θu of X_C*C.
    xy = (pixels - task.intrinsics.center) / task.intrinsics.focal
    np.testing.assert_allclose(servo.e[:2 * n], (xy - servo.desired_features).ravel(), atol=1e-14)
    np.testing.assert_allclose(servo.e[2 * n:2 * n + 3], task.X_CdesC_initial[:3, 3], atol=1e-14)


def test_features_and_pixels_give_the_same_twist():
    task = get_task("seed1")
    pixels, depths = task.view(task.X_WC_initial)
    a = drakevs.VisualServo.for_task(task, method="kc2011").compute(pixels, depths, task.X_CdesC_initial)
    xy = (pixels - task.intrinsics.center) / task.intrinsics.focal
    b = drakevs.VisualServo.for_task(task, method="kc2011").compute(features=xy, depths=depths,
                                                                      X_CdesC=task.X_CdesC_initial)
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_bad_arguments_name_the_problem():
    with pytest.raises(ValueError, match="unknown method"):
        drakevs.VisualServo("ibvs2", np.zeros((4, 2)), np.ones(4))
    with pytest.raises(ValueError, match="desired_depths"):
        drakevs.VisualServo("ibvs", np.zeros((4, 2)), np.ones(3))


def _seed2_measurement():
    task = get_task("seed2")
    pixels_des, Z_des = task.view(task.X_WC_desired)
    pixels, Z = task.view(task.X_WC_initial)
    return task, pixels_des, Z_des, pixels, Z, task.X_CdesC_initial.copy()


@pytest.mark.parametrize("robot", [False, True])
def test_compute_refuses_every_misshapen_argument_naming_it_and_keeps_its_state(robot):
    """Each argument of compute replaced by each of its wrong shapes (`_misshapen`, and a scalar): BadInput naming
    the argument, and the servo's last results are those of the call before (nothing was computed). A wrong
    length of `visible` once read past the array's end."""
    task, pixels_des, Z_des, pixels, Z, X = _seed2_measurement()
    limits = (-np.ones(7), np.ones(7)) if robot else None
    servo = drakevs.VisualServo("hybrid-ibvs" if robot else "hybrid", pixels_des, Z_des, joint_limits=limits)
    args = dict(pixels=pixels, depths=Z, X_CdesC=X, visible=np.ones(task.n_points))
    if robot:
        args["joint_positions"] = np.linspace(-0.5, 0.5, 7)
    V = servo.compute(**args).copy()
    for name, value in args.items():
        for bad in _misshapen(value) + [np.float64(1.0)]:
            if name != "X_CdesC" and bad.size == value.size and (value.ndim == 1 or bad.ndim == 1):
                continue  # the same numbers in another layout: N numbers as a row or a column, (N, 2) as 2N
            with pytest.raises(BadInput, match=name):
                servo.compute(**{**args, name: bad})
            np.testing.assert_array_equal(servo.V_C, V)


@pytest.mark.parametrize("field, value", [
    ("gain", 0.0), ("gain", -0.5), ("gain", float("nan")), ("gain", float("inf")), ("gain", "fast"),
    ("length_scale", 0.0), ("length_scale", -1.0), ("length_scale", float("nan")),
    ("reference_point", -1), ("reference_point", 6), ("reference_point", 1.5),
    ("interaction", "Current"), ("interaction", None),
    ("desired_depths", "negative"), ("desired_depths", "nan"), ("desired_depths", "short"),
    ("desired_pixels", "empty"), ("desired_pixels", "odd"), ("desired_pixels", "nan"),
    ("segment_start", np.zeros(2)), ("segment_start", np.full(3, np.nan)),
    ("joint_limits", (np.zeros(3), np.ones(2))), ("joint_limits", (np.ones(7), np.zeros(7))),
    ("joint_limits", np.zeros(7)), ("joint_limits", (np.full(7, np.nan), np.ones(7))),
    ("intrinsics", "cam"), ("intrinsics", {"fx": 800.0}), ("weights", {"sigma_d": 30.0}),
])
def test_the_constructor_refuses_each_argument_out_of_its_range_naming_it(field, value):
    _, pixels_des, Z_des, _, _, _ = _seed2_measurement()
    special = {"negative": -Z_des, "nan": np.where(np.arange(Z_des.size) == 2, np.nan, Z_des), "short": Z_des[:-1]}
    if field == "desired_depths":
        value = special[value]
    elif field == "desired_pixels":
        value = {"empty": np.zeros((0, 2)), "odd": pixels_des.ravel()[:-1],
                 "nan": np.where(np.arange(pixels_des.size).reshape(-1, 2) == 3, np.nan, pixels_des)}[value]
    kwargs = {"desired_pixels": pixels_des, "desired_depths": Z_des, field: value}
    with pytest.raises(BadInput, match=field):
        drakevs.VisualServo("2.5d", **kwargs)


def test_for_task_refuses_a_config_that_is_not_a_run_config():
    with pytest.raises(BadInput, match="RunConfig"):
        drakevs.VisualServo.for_task("seed2", {"method": "ibvs"})


def test_joint_positions_without_joint_limits_are_refused():
    _, pixels_des, Z_des, pixels, Z, X = _seed2_measurement()
    with pytest.raises(BadInput, match="joint_limits"):
        drakevs.VisualServo("hybrid-ibvs", pixels_des, Z_des).compute(pixels, Z, X, np.zeros(7))


@pytest.mark.parametrize("method", [m for m in METHODS if not METHODS[m].constrained])
@pytest.mark.parametrize("entry", [None, (0, 3), (1, 3), (2, 3), (0, 0), (1, 2), (2, 1)])
def test_a_non_finite_pose_gives_a_nan_twist_exactly_where_a_pose_row_is_in_use(method, entry):
    """X_CdesC with NaN (everywhere, or in one entry of t or R): either the twist is NaN with status NOT_FINITE, or
    the NaN reached no row in use and the twist is the finite pose's, to the bit. The hybrid and the laws with a
    pose row at weight one take the pose wherever it is, so a NaN anywhere in it gives NaN (the hybrid once
    took a NaN path distance as λ1 = 1 and ran as IBVS)."""
    _, pixels_des, Z_des, pixels, Z, X = _seed2_measurement()
    reference = drakevs.VisualServo(method, pixels_des, Z_des, segment_start=X[:3, 3]).compute(pixels, Z, X).copy()
    X_nan = X.copy()
    if entry is None:
        X_nan[:] = np.nan
    else:
        X_nan[entry] = np.nan
    servo = drakevs.VisualServo(method, pixels_des, Z_des, segment_start=X[:3, 3])
    V = servo.compute(pixels, Z, X_nan)
    if np.all(np.isnan(V)):
        assert servo.status == NOT_FINITE
    else:
        np.testing.assert_array_equal(V, reference)
        assert servo.status != NOT_FINITE
    if method in ("pbvs", "kc2011", "hybrid", "hybrid-pbvs"):  # t/s and θu rows in use at a non-zero weight
        assert np.all(np.isnan(V))


def _as_strings(value):
    """The numbers of `value` as strings, in every form a caller could pass them: a numpy array of numeric
    strings, the same as nested lists, one string for a single number, and one of the numbers turned into a
    string among floats (a mixed list)."""
    a = np.asarray(value, dtype=float)
    texts = a.astype(str)
    mixed = a.astype(object)
    mixed.flat[0] = str(a.flat[0])
    return {"numpy-strings": texts, "list-of-strings": texts.tolist(), "one-string": str(a.ravel()[0]),
            "mixed-list": mixed.tolist(), "bytes": texts.astype(bytes)}


CONSTRUCTOR_ARRAYS = ("desired_pixels", "desired_features", "desired_depths", "segment_start", "joint_limits")
COMPUTE_ARRAYS = ("pixels", "features", "depths", "X_CdesC", "visible", "joint_positions")
STRING_FORMS = ("numpy-strings", "list-of-strings", "one-string", "mixed-list", "bytes")


def _constructor_args(task, pixels_des, Z_des):
    xy_des = (pixels_des - task.intrinsics.center) / task.intrinsics.focal
    return {"desired_pixels": pixels_des, "desired_features": xy_des, "desired_depths": Z_des,
            "segment_start": task.X_CdesC_initial[:3, 3], "joint_limits": (-np.ones(7), np.ones(7))}


@pytest.mark.parametrize("form", STRING_FORMS)
@pytest.mark.parametrize("name", CONSTRUCTOR_ARRAYS + ("joint_limits lower", "joint_limits upper"))
def test_the_constructor_refuses_numbers_given_as_strings(name, form):
    """Numeric strings ("1.0", ["1", "2"]) were read as numbers by VisualServo's array checks."""
    task, pixels_des, Z_des, _, _, _ = _seed2_measurement()
    args = _constructor_args(task, pixels_des, Z_des)
    goal = "desired_pixels" if name != "desired_features" else "desired_features"
    kwargs = {goal: args[goal], "desired_depths": Z_des, "joint_limits": args["joint_limits"]}
    if name.startswith("joint_limits "):
        lower, upper = args["joint_limits"]
        bad = _as_strings(lower if name.endswith("lower") else upper)[form]
        kwargs["joint_limits"] = (bad, upper) if name.endswith("lower") else (lower, bad)
    else:
        kwargs[name] = _as_strings(args[name])[form] if name != "joint_limits" else tuple(
            _as_strings(limit)[form] for limit in args[name])
    with pytest.raises(BadInput) as err:
        drakevs.VisualServo("hybrid-ibvs", **kwargs)
    message = str(err.value)
    assert "\n" not in message and name.split()[0] in message and "array of numbers" in message, message


@pytest.mark.parametrize("form", STRING_FORMS)
@pytest.mark.parametrize("name", COMPUTE_ARRAYS)
def test_compute_refuses_numbers_given_as_strings_and_keeps_its_state(name, form):
    task, pixels_des, Z_des, pixels, Z, X = _seed2_measurement()
    servo = drakevs.VisualServo("hybrid-ibvs", pixels_des, Z_des, joint_limits=(-np.ones(7), np.ones(7)))
    args = dict(pixels=pixels, depths=Z, X_CdesC=X, visible=np.ones(task.n_points),
                joint_positions=np.linspace(-0.5, 0.5, 7))
    V = servo.compute(**args).copy()
    if name == "features":
        args["features"] = (args.pop("pixels") - task.intrinsics.center) / task.intrinsics.focal
    with pytest.raises(BadInput) as err:
        servo.compute(**{**args, name: _as_strings(args[name])[form]})
    message = str(err.value)
    assert "\n" not in message and name in message and "array of numbers" in message, message
    np.testing.assert_array_equal(servo.V_C, V)


@pytest.mark.parametrize("value, kind", [
    ([1.0, None, 1.0, 1.0, 1.0, 1.0], "a None"), ([[1.0, 1.0], [1.0]], "ragged"),
    ([1 + 0j] * 6, "complex"), (np.ones(6, dtype=bool), "booleans"), ([object()] * 6, "objects")])
def test_desired_depths_that_are_not_an_array_of_numbers_are_refused(value, kind):
    """Also the other non-numbers: None (once read as NaN), complex numbers (once cast to their real part),
    booleans for a depth (a mask is only `visible`), ragged lists (once a raw numpy error)."""
    _, pixels_des, _, _, _, _ = _seed2_measurement()
    with pytest.raises(BadInput, match="desired_depths must be an array of numbers"):
        drakevs.VisualServo("hybrid", pixels_des, value)


@pytest.mark.parametrize("name", ["pixels", "depths", "X_CdesC"])
def test_compute_refuses_booleans_where_a_measurement_is_a_number(name):
    _, pixels_des, Z_des, pixels, Z, X = _seed2_measurement()
    args = dict(pixels=pixels, depths=Z, X_CdesC=X)
    with pytest.raises(BadInput, match=f"{name} must be an array of numbers"):
        drakevs.VisualServo("hybrid", pixels_des, Z_des).compute(**{**args, name: np.ones_like(args[name], bool)})


def test_visible_as_a_boolean_mask_is_the_same_as_zeros_and_ones():
    task, pixels_des, Z_des, pixels, Z, X = _seed2_measurement()
    mask = np.arange(task.n_points) != 2
    servo = drakevs.VisualServo("hybrid", pixels_des, Z_des, segment_start=X[:3, 3])
    V_mask = servo.compute(pixels, Z, X, visible=mask).copy()
    V_list = servo.compute(pixels, Z, X, visible=mask.tolist()).copy()
    V_float = servo.compute(pixels, Z, X, visible=mask.astype(float))
    np.testing.assert_array_equal(V_mask, V_float)
    np.testing.assert_array_equal(V_list, V_float)


# VisualServo.compute's pose and the number of points (probe 3, I5)

def _seed2():
    from drakevs.core.se3 import inverse
    from drakevs.scenarios import get_task
    task = get_task("seed2")
    pixels_des, Z_des = task.view(task.X_WC_desired)
    pixels, Z = task.view(task.X_WC_initial)
    return pixels_des, Z_des, pixels, Z, inverse(task.X_WC_desired) @ task.X_WC_initial


def _not_rigid(X, how):
    Y = X.copy()
    if how == "doubled":
        return 2 * Y
    if how == "bottom_row":
        Y[3] = (1.0, 2.0, 3.0, 4.0)
    elif how == "reflected":
        Y[:3, 0] *= -1.0
    elif how == "sheared":
        Y[0, 1] += 0.05
    elif how == "scaled_rotation":
        Y[:3, :3] *= 1.01
    return Y


@pytest.mark.parametrize("how", ["doubled", "bottom_row", "reflected", "sheared", "scaled_rotation"])
@pytest.mark.parametrize("method", ["ibvs", "pbvs", "hybrid", "2.5d"])
def test_visual_servo_refuses_a_pose_that_is_not_rigid(method, how):
    import drakevs
    pixels_des, Z_des, pixels, Z, X = _seed2()
    servo = drakevs.VisualServo(method, pixels_des, Z_des)
    servo.compute(pixels, Z, X)  # the rigid pose is taken
    with pytest.raises(BadInput, match="X_CdesC is not a rigid transform"):
        servo.compute(pixels, Z, _not_rigid(X, how))


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("method", ["ibvs", "pbvs", "hybrid", "2.5d", "kc2011"])
def test_visual_servo_needs_four_points_as_a_task_does(method, n):
    import drakevs
    pixels_des, Z_des, _, _, _ = _seed2()
    with pytest.raises(BadInput, match="at least 4"):
        drakevs.VisualServo(method, pixels_des[:n], Z_des[:n])
