"""ControlStep's B = 1 methods (weights_one, law_one: the diagram's blocks) give what the B = N methods give for
that one task, to the bit, for every method without constraints, with tuned parameters, and refuse wrong shapes
(as the B = N methods do)."""
import numpy as np
import pytest

from drakevs.core.camera import normalize
from drakevs.core.law import METHODS
from drakevs.core.se3 import exp_twist, inverse
from drakevs.core.step import ControlStep
from drakevs.scenarios import seed_task

UNCONSTRAINED = [name for name, m in METHODS.items() if not m.constrained]


def _state(seed):
    task = seed_task("seed2")
    rng = np.random.default_rng(seed)
    X_WC = task.X_WC_initial @ exp_twist(rng.normal(0, 0.05, 6))
    pixels, Z = task.view(X_WC)
    visible = rng.uniform(0.2, 1.0, task.n_points)
    visible[rng.integers(task.n_points)] = 0.0
    pixels[visible == 0.0] = np.nan  # a lost point
    X = inverse(task.X_WC_desired) @ X_WC
    return task, pixels, Z, visible, X


@pytest.mark.parametrize("method", UNCONSTRAINED)
@pytest.mark.parametrize("seed", [0, 1])
def test_b1_methods_equal_the_batch_methods_to_the_bit(method, seed):
    task, pixels, Z, visible, X = _state(seed)
    pix_d, Z_d = task.view(task.X_WC_desired)
    step = ControlStep(method, normalize(pix_d, task.intrinsics)[None], Z_d[None], intrinsics=task.intrinsics,
                       segment_start=task.X_CdesC_initial[None, :3, 3], length_scale=0.5, reference_point=2,
                       interaction="mean")
    xy = normalize(pixels, task.intrinsics)
    for sigma_d, sigma_r, gain in ((None, None, None), (30.0, 0.2, 0.8)):
        w_out = np.empty((1, step.size + 2))
        step.weights_into(pixels[None], visible[None], X[None, :3, 3], None, w_out, sigma_d=sigma_d, sigma_r=sigma_r)
        law_out = np.empty((1, 8))
        step.law_into(xy[None], Z[None], X[None], w_out[:, :-2], law_out, gain=gain)
        one = np.full(step.size + 2, -1.0)
        step.weights_one(pixels.ravel(), visible, X[:3, 3].copy(), None, one, sigma_d, sigma_r)
        np.testing.assert_array_equal(one, w_out[0])
        # X in column-major order, as RigidTransform.GetAsMatrix4 gives it
        law = step.law_one(xy.ravel(), Z, np.asfortranarray(X), one[:-2].copy(), gain)
        np.testing.assert_array_equal(law, law_out[0])
        assert np.isfinite(law[:6]).all() or law[7] != 0


def test_b1_methods_refuse_wrong_shapes_and_constrained_laws():
    task, pixels, Z, visible, X = _state(0)
    pix_d, Z_d = task.view(task.X_WC_desired)
    step = ControlStep("hybrid", normalize(pix_d, task.intrinsics)[None], Z_d[None], intrinsics=task.intrinsics)
    out = np.zeros(step.size + 2)
    with pytest.raises(ValueError, match="shapes"):
        step.weights_one(pixels[None], visible, X[:3, 3], None, out)  # (1, N, 2): the B = N layout
    with pytest.raises(ValueError, match="shapes"):
        step.weights_one(pixels.ravel(), visible, X[:3, 3], None, out[:-1])
    with pytest.raises(ValueError, match="shapes"):
        step.law_one(normalize(pixels, task.intrinsics), Z, X, out[:-2])
    qp = ControlStep("qp", normalize(pix_d, task.intrinsics)[None], Z_d[None], intrinsics=task.intrinsics)
    with pytest.raises(ValueError, match="constrained"):
        qp.law_one(pixels.ravel(), Z, X, out[:-2])
    two = ControlStep("hybrid", np.repeat(normalize(pix_d, task.intrinsics)[None], 2, 0), np.repeat(Z_d[None], 2, 0))
    with pytest.raises(ValueError, match="B = 1"):
        two.weights_one(pixels.ravel(), visible, X[:3, 3], None, out)


def _misshapen(a):
    """Every wrong shape of `a` a caller could pass: one element short and one over along each axis, one axis
    more in front and behind, one axis less (a 0-d or flattened array)."""
    out = []
    for axis in range(a.ndim):
        out.append(np.take(a, range(a.shape[axis] - 1), axis=axis))
        out.append(np.concatenate([a, np.take(a, [0], axis=axis)], axis=axis))
    out += [a[None], a[..., None], np.asarray(a.ravel()[0]) if a.ndim == 1 else a.ravel()]
    return out


@pytest.mark.parametrize("robot", [False, True])
def test_b1_methods_refuse_every_misshapen_argument_and_write_nothing(robot):
    """Each argument of weights_one and law_one replaced by each of its wrong shapes (`_misshapen`): a ValueError
    naming the shapes, and neither the output nor the step's own buffer is written. On a robot (7 joints) the
    joint positions too."""
    task, pixels, Z, visible, X = _state(0)
    pix_d, Z_d = task.view(task.X_WC_desired)
    limits = (-np.ones(7), np.ones(7)) if robot else None
    step = ControlStep("hybrid", normalize(pix_d, task.intrinsics)[None], Z_d[None], intrinsics=task.intrinsics,
                       joint_limits=limits)
    q = np.linspace(-0.5, 0.5, 7) if robot else None
    weights_args = [pixels.ravel(), visible, X[:3, 3].copy(), q, np.zeros(step.size + 2)]
    law_args = [normalize(pixels, task.intrinsics).ravel(), Z, X, np.ones(step.size)]
    step.weights_one(*weights_args)
    step.law_one(*law_args)
    for call, args in ((step.weights_one, weights_args), (step.law_one, law_args)):
        for i, a in enumerate(args):
            for bad in ([] if a is None else _misshapen(a)):
                changed = list(args)
                changed[i] = bad
                out, buf = np.copy(changed[-1]), step.buf.copy()
                with pytest.raises(ValueError, match="shapes"):
                    call(*changed)
                np.testing.assert_array_equal(changed[-1], out)
                np.testing.assert_array_equal(step.buf, buf)


@pytest.mark.parametrize("method, robot", [("hybrid", False), ("hybrid-ibvs", True), ("qp", False),
                                           ("hybrid-qp", True)])
def test_batch_methods_refuse_every_misshapen_argument_and_write_nothing(method, robot):
    """weights_into and law_into with B = 2 tasks: each argument replaced by each of its wrong shapes (`_misshapen`:
    also B + 1 or B − 1 tasks): a ValueError naming the argument, and the output is not written (the compiled step
    would read or write as many numbers as the step's shapes say)."""
    task, pixels, Z, visible, X = _state(0)
    pix_d, Z_d = task.view(task.X_WC_desired)
    B, nq = 2, 7 if robot else 0
    limits = (-np.ones(7), np.ones(7)) if robot else None
    step = ControlStep(method, np.repeat(normalize(pix_d, task.intrinsics)[None], B, 0), np.repeat(Z_d[None], B, 0),
                       intrinsics=task.intrinsics, joint_limits=limits)
    batch = lambda a: np.repeat(np.asarray(a)[None], B, 0)
    q = batch(np.linspace(-0.5, 0.5, 7)) if robot else None
    weights_args = dict(pixels=batch(pixels), visibility=batch(visible), camera_position=batch(X[:3, 3]),
                        joint_positions=q, out=np.zeros((B, step.size + 2)))
    law_args = dict(features=batch(normalize(pixels, task.intrinsics)), depths=batch(Z), X_CdesC=batch(X),
                    w=np.ones((B, step.size)), out=np.zeros((B, 11 if step.constrained else 8)))
    if step.constrained:
        law_args.update(visibility=batch(visible))
        if robot:
            law_args.update(joint_positions=q, joint_velocity_map=batch(np.ones((nq, 6))))
    step.weights_into(**weights_args)
    step.law_into(**law_args)
    for call, args in ((step.weights_into, weights_args), (step.law_into, law_args)):
        for name, a in args.items():
            if a is None:
                continue
            for bad in _misshapen(a):
                changed = {**args, name: bad}
                out = changed["out"].copy()
                with pytest.raises(ValueError, match=f"wrong shapes: {name} "):
                    call(**changed)
                np.testing.assert_array_equal(changed["out"], out)
