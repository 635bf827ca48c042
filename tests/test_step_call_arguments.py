"""Bad arguments of the control step's call methods (probe 3, I4): wrong shapes, a visibility outside [0, 1] and
gain / sigma_d / sigma_r overrides that are not positive and finite are BadInput (a ValueError) naming the argument."""
import numpy as np
import pytest

from drakevs.core.step import ControlStep
from drakevs.errors import BadInput
from drakevs.scenarios.tasks import SEED_OBJECT_POINTS

POINTS = np.array(SEED_OBJECT_POINTS)

GOAL = 0.5 * POINTS[None, :4, :2]  # four points in a square (normalised image coordinates)
N_GOAL = GOAL.shape[1]


def _step(method="ibvs"):
    return ControlStep(method, GOAL, np.ones((1, N_GOAL)))


def _law_arguments(step):
    return [1.1 * GOAL, np.ones((1, N_GOAL)), np.eye(4)[None], np.ones((1, step.size))]


@pytest.mark.parametrize("index, name, bad", [
    (0, "features", np.zeros((N_GOAL, 2))), (0, "features", np.zeros((1, N_GOAL - 1, 2))),
    (1, "depths", np.ones(N_GOAL)), (1, "depths", np.ones((1, N_GOAL + 1))),
    (2, "X_CdesC", np.eye(4)), (2, "X_CdesC", np.eye(3)[None]),
    (3, "w", np.ones((1, 24))), (3, "w", np.ones(3 * N_GOAL + 6)),
])
@pytest.mark.parametrize("call", ["law", "law_into"])
def test_the_law_calls_refuse_a_wrong_shape_naming_the_argument(call, index, name, bad):
    step = _step()
    arguments = _law_arguments(step)
    arguments[index] = bad
    if call == "law_into":
        arguments.append(np.zeros((1, 8)))
    with pytest.raises(BadInput, match=name):
        getattr(step, call)(*arguments)


def _weights_arguments():
    return [np.full((1, N_GOAL, 2), 300.0), np.ones((1, N_GOAL)), np.zeros((1, 3))]


@pytest.mark.parametrize("index, name, bad", [
    (0, "pixels", np.zeros((N_GOAL, 2))), (1, "visibility", np.ones(N_GOAL)), (2, "camera_position", np.zeros(3)),
])
@pytest.mark.parametrize("call", ["weights", "weights_into"])
def test_the_weight_calls_refuse_a_wrong_shape_naming_the_argument(call, index, name, bad):
    step = _step("hybrid")
    arguments = _weights_arguments()
    arguments[index] = bad
    arguments.append(None)
    if call == "weights_into":
        arguments.append(np.zeros((1, step.size + 2)))
    with pytest.raises(BadInput, match=name):
        getattr(step, call)(*arguments)


@pytest.mark.parametrize("value", [5.0, 1.0 + 1e-9, -0.1, float("nan"), float("inf")])
@pytest.mark.parametrize("call", ["weights", "weights_into"])
def test_the_weight_calls_refuse_a_visibility_outside_zero_one(call, value):
    step = _step("hybrid")
    pixels, visibility, position = _weights_arguments()
    visibility[0, 2] = value
    extra = (np.zeros((1, step.size + 2)),) if call == "weights_into" else ()
    with pytest.raises(BadInput, match="visibility"):
        getattr(step, call)(pixels, visibility, position, None, *extra)


BAD_OVERRIDES = [0.0, -0.5, float("nan"), float("inf"), "0.5"]


@pytest.mark.parametrize("value", BAD_OVERRIDES)
@pytest.mark.parametrize("call", ["law_into", "law_one"])
def test_the_law_calls_refuse_a_gain_override_that_is_not_positive_and_finite(call, value):
    step = _step()
    if call == "law_into":
        with pytest.raises(BadInput, match="gain"):
            step.law_into(*_law_arguments(step), np.zeros((1, 8)), gain=value)
    else:
        with pytest.raises(BadInput, match="gain"):
            step.law_one(np.zeros(2 * N_GOAL), np.ones(N_GOAL), np.eye(4), np.ones(step.size), value)


@pytest.mark.parametrize("value", BAD_OVERRIDES)
@pytest.mark.parametrize("name", ["sigma_d", "sigma_r"])
@pytest.mark.parametrize("call", ["weights_into", "weights_one"])
def test_the_weight_calls_refuse_a_sigma_override_that_is_not_positive_and_finite(call, name, value):
    step = _step("hybrid")
    with pytest.raises(BadInput, match=name):
        if call == "weights_into":
            step.weights_into(*_weights_arguments(), None, np.zeros((1, step.size + 2)), **{name: value})
        else:
            step.weights_one(np.full(2 * N_GOAL, 300.0), np.ones(N_GOAL), np.zeros(3), None, np.zeros(step.size + 2),
                             **{name: value})


def test_a_good_gain_override_still_scales_the_twist():
    step = _step("ibvs")
    base = step.law(*_law_arguments(step))[0].copy()
    assert np.all(np.isfinite(base)) and np.any(base != 0)
    out = np.zeros((1, 8))
    step.law_into(*_law_arguments(step), out, gain=1.0)
    np.testing.assert_allclose(out[0, :6], 2 * base[0])
