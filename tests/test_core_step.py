"""The compiled control step (core.step) equals the textbook oracle (tests/reference.py) at random states: every
method and interaction, scales 0.2, 1 and 3, near θ = π, rank-deficient stacks, lost points; B > 1 equals B = 1."""
import numpy as np
import pytest

import reference
from drakevs.core.camera import normalize
from drakevs.core.features import INTERACTION_CHOICES
from drakevs.core.law import METHODS
from drakevs.core.se3 import exp_twist, inverse
from drakevs.core.step import CONSTRAINED, NOT_FINITE, PSEUDO_INVERSE, RELAXED, SOLVED, ControlStep, stack
from drakevs.core.weights import WeightParams
from drakevs.scenarios import seed_task

Q_LIMITS = (-np.ones(7) * 2.9, np.ones(7) * 2.9)
PARAMS = WeightParams()


def states(task, count=10, seed=0):
    """Camera poses around the task's start, some with points near or past the border, some with a point lost."""
    rng = np.random.default_rng(seed)
    for k in range(count):
        X = task.X_WC_initial @ exp_twist(rng.normal(scale=[0.3, 0.3, 0.2, 0.15, 0.15, 0.4])
                                          * np.r_[[task.scale] * 3, [1.0] * 3])
        pixels, Z = task.view(X)
        visibility = np.clip(rng.uniform(0.5, 3.0, task.n_points), 0.0, 1.0)
        if k % 4 == 3:
            visibility[k % task.n_points] = 0.0
            pixels[k % task.n_points] = np.nan  # lost: NaN like an undetected marker
        yield X, pixels, Z * rng.uniform(0.7, 1.4), visibility, rng.uniform(-2.5, 2.5, 7)


def make_step(task, method, interaction="current", robot=False):
    pix_d, Z_d = task.view(task.X_WC_desired)
    return ControlStep(method, normalize(pix_d, task.intrinsics)[None], Z_d[None], intrinsics=task.intrinsics,
                       params=PARAMS, gain=0.5, interaction=interaction,
                       segment_start=task.X_CdesC_initial[None, :3, 3], length_scale=task.scale,
                       joint_limits=Q_LIMITS if robot else None)


def oracle(task, method, interaction, X, pixels, Z, visibility, q=None):
    pix_d, Z_d = task.view(task.X_WC_desired)
    X_CdesC = inverse(task.X_WC_desired) @ X
    e, J = reference.stack(normalize(pixels, task.intrinsics), Z, normalize(pix_d, task.intrinsics), Z_d, X_CdesC,
                           task.scale, interaction)
    w = reference.weights(method, pixels, visibility, X_CdesC[:3, 3], task.X_CdesC_initial[:3, 3], task.scale,
                          PARAMS, task.intrinsics.width, task.intrinsics.height, q, Q_LIMITS if q is not None else None)
    return w, e, J, reference.law(e, J, w, 0.5)


def run_step(step, task, X, pixels, Z, visibility, q=None):
    X_CdesC = inverse(task.X_WC_desired) @ X
    w, lambdas = step.weights(pixels[None], visibility[None], X_CdesC[None, :3, 3], None if q is None else q[None])
    extra = {}
    if step.constrained:  # the constrained laws read the visibility and, on a robot, q and q̇ = P V
        extra["visibility"] = visibility[None]
        if q is not None:
            extra["joint_positions"] = q[None]
            extra["joint_velocity_map"] = np.random.default_rng(0).normal(size=(1, q.size, 6))
    V, error_norm, status = step.law(normalize(pixels, task.intrinsics)[None], Z[None], X_CdesC[None], w, **extra)
    return w[0], lambdas[0], V[0], error_norm[0], status[0]


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("interaction", INTERACTION_CHOICES)
@pytest.mark.parametrize("scale", [0.2, 1.0, 3.0])
def test_step_equals_the_textbook_oracle(method, interaction, scale):
    task = seed_task("seed2").scaled(scale)
    for robot in (False, True):
        step = make_step(task, method, interaction, robot)
        for X, pixels, Z, visibility, q in states(task, seed=int(10 * scale)):
            q = q if robot else None
            w_ref, e, _, V_ref = oracle(task, method, interaction, X, pixels, Z, visibility, q)
            w, lambdas, V, error_norm, status = run_step(step, task, X, pixels, Z, visibility, q)
            np.testing.assert_allclose(w, w_ref, rtol=1e-12, atol=1e-15)  # λ2 = 1 − λ1 near λ1 = 1
            if step.constrained and status in (CONSTRAINED, RELAXED):
                # A constraint binds: V is the QP's optimum (tests/test_qp.py, tests/test_constraints.py).
                assert np.all(np.isfinite(V))
                continue
            np.testing.assert_allclose(V, V_ref, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(V_ref).max()))
            assert status == SOLVED
            assert error_norm == pytest.approx(np.linalg.norm(e[w_ref != 0]), rel=1e-12)
            if method == "hybrid":  # λ1 = the point rows' weight over their visibility; λ1 + λ2 = 1
                i = int(np.argmax(visibility))
                assert lambdas[0] == pytest.approx(w_ref[2 * i] / visibility[i], rel=1e-12)
                assert lambdas.sum() == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("method", ["pbvs", "2.5d", "hybrid", "kc2011"])
@pytest.mark.parametrize("angle", [3.0, 3.13, np.pi - 1e-7, np.pi])
def test_step_equals_the_oracle_near_a_half_turn(method, angle):
    task = seed_task("seed2")
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    X_CdesC = exp_twist(np.concatenate([[0.05, -0.02, 0.1], angle * axis]))
    X = task.X_WC_desired @ X_CdesC
    pix_d, Z_d = task.view(task.X_WC_desired)
    # The law does not need the points to agree with the pose: points near the goal keep ΛJ well conditioned.
    pixels = pix_d + 10 * np.cos(np.arange(pix_d.size)).reshape(pix_d.shape)
    Z = Z_d * 1.1
    _, e, _, V_ref = oracle(task, method, "current", X, pixels, Z, np.ones(task.n_points))
    _, _, V, _, status = run_step(make_step(task, method), task, X, pixels, Z, np.ones(task.n_points))
    assert status == SOLVED
    np.testing.assert_allclose(V, V_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(e[-3:]), angle, rtol=1e-12)


@pytest.mark.parametrize("interaction", INTERACTION_CHOICES)
def test_step_takes_the_pseudo_inverse_when_the_stack_is_rank_deficient(interaction):
    """IBVS with two points seen (4 rows, rank 4 < 6): the normal equations are singular, V = −μ (ΛJ)⁺ Λe."""
    task = seed_task("seed1")
    X = task.X_WC_initial
    pixels, Z = task.view(X)
    visibility = np.array([1.0, 0.5, 0, 0, 0, 0])
    pixels[2:] = np.nan  # the unseen points may be NaN
    _, _, _, V_ref = oracle(task, "ibvs", interaction, X, pixels, Z, visibility)
    _, _, V, _, status = run_step(make_step(task, "ibvs", interaction), task, X, pixels, Z, visibility)
    assert status == PSEUDO_INVERSE
    np.testing.assert_allclose(V, V_ref, rtol=1e-10, atol=1e-12)


def test_step_gives_nan_when_a_row_in_use_is_not_finite():
    task = seed_task("seed2")
    X = task.X_WC_initial
    pixels, Z = task.view(X)
    Z[0] = np.nan  # a corrupted depth of a point in use
    w, _, V, _, status = run_step(make_step(task, "ibvs"), task, X, pixels, Z, np.ones(task.n_points))
    assert status == NOT_FINITE and np.all(np.isnan(V)) and w[0] == 1.0


@pytest.mark.parametrize("method", list(METHODS))
def test_a_batch_gives_each_task_what_it_gets_alone(method):
    """B tasks of other scales and goals at once: each row equals the task's B = 1 step, bit for bit."""
    tasks = [seed_task("seed2").scaled(s) for s in (0.2, 1.0, 3.0)] + [seed_task("seed1")]
    singles, inputs = [], []
    for i, task in enumerate(tasks):
        X, pixels, Z, visibility, _ = list(states(task, count=4, seed=i))[i]
        singles.append(run_step(make_step(task, method, "mean"), task, X, pixels, Z, visibility))
        X_CdesC = inverse(task.X_WC_desired) @ X
        inputs.append((pixels, visibility, X_CdesC, normalize(pixels, task.intrinsics), Z))
    goals = [t.view(t.X_WC_desired) for t in tasks]
    step = ControlStep(method, np.stack([normalize(p, t.intrinsics) for (p, _), t in zip(goals, tasks)]),
                       np.stack([Z for _, Z in goals]), intrinsics=tasks[0].intrinsics, params=PARAMS,
                       interaction="mean", segment_start=np.stack([t.X_CdesC_initial[:3, 3] for t in tasks]),
                       length_scale=np.array([t.scale for t in tasks]))
    pixels, visibility, X_CdesC, xy, Z = (np.stack(a) for a in zip(*inputs))
    w, lambdas = step.weights(pixels, visibility, np.ascontiguousarray(X_CdesC[:, :3, 3]))
    V, error_norm, status = step.law(xy, Z, X_CdesC, w)
    for b, single in enumerate(singles):
        for got, want in zip((w[b], lambdas[b], V[b], error_norm[b], status[b]), single):
            np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("interaction", INTERACTION_CHOICES)
def test_full_stack_equals_the_oracle(interaction):
    task = seed_task("seed2").scaled(0.2)
    pix_d, Z_d = task.view(task.X_WC_desired)
    for X, pixels, Z, _, _ in states(task, count=3):
        args = (normalize(pixels, task.intrinsics), Z, normalize(pix_d, task.intrinsics), Z_d)
        X_CdesC = inverse(task.X_WC_desired) @ X
        e, J = stack(*args, X_CdesC, interaction, task.scale)
        e_ref, J_ref = reference.stack(*args, X_CdesC, task.scale, interaction)
        np.testing.assert_allclose(e, e_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(J, J_ref, rtol=1e-12, atol=1e-12)


# --- the constructor's arguments: BadInput naming the argument, for every class of bad value

_N = 6
_XY = np.linspace(-0.2, 0.2, 2 * _N).reshape(1, _N, 2)
_Z = np.linspace(0.8, 1.2, _N)[None]
_NAN_XY, _INF_Z = _XY.copy(), _Z.copy()
_NAN_XY[0, 2, 1], _INF_Z[0, 3] = np.nan, np.inf
_BAD_ARGUMENTS = {
    "method": ["ibvs2", "", None, 3, ["ibvs"], METHODS["ibvs"].record],
    "features_desired": [_NAN_XY, _XY * np.inf, _XY.astype(str), _XY.astype(str).tolist(), _XY.astype(bool),
                         _XY[0], _XY[..., :1], np.concatenate([_XY, _XY[..., :1]], axis=2), np.zeros((1, 0, 2)),
                         [[[0.0, 0.0], [0.1]]], None, "xy"],
    "depths_desired": [np.where(np.arange(_N) == 1, np.nan, _Z), _INF_Z, np.zeros((1, _N)), -_Z, _Z.astype(str),
                       _Z.astype(bool), _Z[:, :-1], _Z[0], [[1.0] * (_N - 1) + ["1.0"]], None],
    "gain": [np.nan, np.inf, -np.inf, 0.0, -0.5, "0.5", True, None, [0.5], 1 + 0j],
    "interaction": ["Current", "", None, 0, ["current"], True],
    "reference_point": [-1, _N, 1.5, "0", True, np.nan, None, [0]],
    "segment_start": [np.full(3, np.nan), np.array([0.0, np.inf, 0.0]), np.zeros(2), np.zeros((1, 4)),
                      np.zeros((2, 3)), np.zeros((1, 1, 3)), ["0", "0", "0"], np.zeros(3, dtype=bool), "origin",
                      [[0.0, 0.0], [0.0]]],
    "length_scale": [0.0, -1.0, np.nan, np.inf, "1", True, None, np.ones(2), np.ones((1, 1)), [], [1.0, "1"]],
    "period": [0.0, -0.02, np.nan, np.inf, "0.02", True, None, [0.02]],
    "joint_limits": [(np.zeros(3), np.ones(2)), (np.ones(7), np.zeros(7)), (np.zeros(7), np.zeros(7)),
                     (np.full(7, np.nan), np.ones(7)), (-np.ones(7), np.full(7, np.inf)), np.zeros(7),
                     (np.zeros(0), np.zeros(0)), (-np.ones(7), np.ones(7), np.ones(7)), ("-1", "1"),
                     (np.full(7, "-1"), np.full(7, "1")), (np.zeros(7, bool), np.ones(7, bool)), 3.0, "limits",
                     ([[-1.0, -1.0], [-1.0]], np.ones(3))],
    "joint_velocity_limits": [np.full(7, np.nan), np.full(7, np.inf), np.zeros(7), -np.ones(7), np.ones(6),
                              np.ones(8), np.ones((1, 7)), 1.0, np.ones(0), np.full(7, "1.0"), np.ones(7, bool),
                              [1.0] * 6 + [[1.0]], "fast"],
    "intrinsics": ["cam", {"fx": 800.0}, (800.0, 800.0, 320.0, 240.0)],
    "params": [{"sigma_d": 30.0}, "default", 1.0],
    "constraints": [{"margin_px": 10.0}, "qp", 1.0],
}


def _case_id(name, k, value):
    return f"{name}-{k}-{type(value).__name__}"


@pytest.mark.parametrize("name, value", [pytest.param(name, value, id=_case_id(name, k, value))
                                         for name, values in _BAD_ARGUMENTS.items()
                                         for k, value in enumerate(values)])
def test_the_constructor_refuses_each_bad_argument_with_bad_input_naming_it(name, value):
    """NaN goals, a gain or scale that is NaN, infinite or not positive, numbers as strings, wrong shapes: all once
    accepted or a plain ValueError/TypeError; BadInput now, one line naming the argument (a goal's shapes are
    named together), before anything is computed."""
    from drakevs.errors import BadInput
    args = dict(method="hybrid-ibvs", features_desired=_XY, depths_desired=_Z, joint_limits=Q_LIMITS)
    args[name] = value
    method, xy, Z = args.pop("method"), args.pop("features_desired"), args.pop("depths_desired")
    with pytest.raises(BadInput) as err:
        ControlStep(method, xy, Z, **args)
    message = str(err.value)
    named = {"features_desired": "features_desired", "depths_desired": "depths_desired"}.get(name, name)
    assert "\n" not in message and len(message) <= 300 and named in message, message
    if name in ("gain", "period", "reference_point", "interaction") and isinstance(value, (str, float)):
        assert repr(value) in message or f"{value:g}" in message, message


@pytest.mark.parametrize("name, value", [
    ("gain", np.float32(0.5)), ("gain", 2), ("reference_point", np.int64(5)), ("reference_point", 2.0),
    ("segment_start", np.zeros(3)), ("segment_start", [[0.0, 0.0, 1.0]]), ("segment_start", None),
    ("length_scale", 3), ("length_scale", np.float32(0.2)), ("length_scale", [2.0]),
    ("joint_limits", np.stack(Q_LIMITS)), ("joint_limits", [list(Q_LIMITS[0]), list(Q_LIMITS[1])]),
    ("joint_limits", None), ("joint_velocity_limits", np.full(7, 1.5)), ("joint_velocity_limits", [1] * 7),
    ("period", 0.001), ("method", METHODS["qp"]),
])
def test_the_constructor_accepts_every_good_form_of_an_argument(name, value):
    args = dict(method="hybrid-ibvs", features_desired=_XY, depths_desired=_Z, joint_limits=Q_LIMITS)
    args[name] = value
    step = ControlStep(args.pop("method"), args.pop("features_desired"), args.pop("depths_desired"), **args)
    assert step.batch == 1 and step.n == _N
    if name == "joint_limits" and value is not None:
        np.testing.assert_array_equal(step.q_limits, np.stack(Q_LIMITS))


def test_a_batch_takes_one_segment_start_and_scale_per_task_or_one_for_all():
    xy, Z = np.repeat(_XY, 3, axis=0), np.repeat(_Z, 3, axis=0)
    step = ControlStep("hybrid", xy, Z, segment_start=np.zeros((3, 3)), length_scale=[1.0, 2.0, 3.0])
    np.testing.assert_array_equal(step.task[:, 0], [1.0, 2.0, 3.0])
    ControlStep("hybrid", xy, Z, segment_start=np.zeros(3), length_scale=2.0)
    from drakevs.errors import BadInput
    with pytest.raises(BadInput, match=r"length_scale must be a number or one per task \(3\)"):
        ControlStep("hybrid", xy, Z, length_scale=[1.0, 2.0])
    with pytest.raises(BadInput, match=r"segment_start must have shape \(3,\) or \(3, 3\)"):
        ControlStep("hybrid", xy, Z, segment_start=np.zeros((2, 3)))


@pytest.mark.parametrize("method", ["qp", "hybrid-qp"])
@pytest.mark.parametrize("half_range, margin, refused", [
    (2.9, 2.9, True), (2.9, 3.0, True), (2.9, 1e4, True), (2.9, 2.9 - 1e-9, False), (2.9, 0.2, False),
    (0.1, 0.1, True), (0.1, 0.0999, False), (0.1, 0.0, False), (2.0 ** -20, 2.0 ** -20, True)])
@pytest.mark.parametrize("narrow_joint", [0, 6])
def test_a_joint_margin_that_leaves_a_joint_no_room_is_refused_naming_it(method, half_range, margin, refused,
                                                                          narrow_joint):
    """constraints.joint_margin_rad at or past half of a joint's range empties that joint's box (no position
    meets it): BadInput naming the field and the joint, when the step is built; below it, the step is built."""
    from drakevs.core.constraints import ConstraintParams
    from drakevs.errors import BadInput
    lower, upper = -np.full(7, 1e4 + 1.0), np.full(7, 1e4 + 1.0)  # the other joints: room for any margin
    lower[narrow_joint], upper[narrow_joint] = 0.5 - half_range, 0.5 + half_range
    build = lambda: ControlStep(method, _XY, _Z, joint_limits=(lower, upper),
                                constraints=ConstraintParams(joint_margin_rad=margin))
    if not refused:
        build()
        return
    with pytest.raises(BadInput, match=rf"^constraints\.joint_margin_rad = .* leaves joint {narrow_joint + 1} no "
                                       r"room[^\n]*$"):
        build()
