"""Compiles drakevs's heaviest numba functions once, in two processes side by side, before the tests start.

numba compiles a function on its first call and caches it beside the source, and on a fresh clone nearly all of
the suite's time is that compilation. Two pytest-xdist workers that both start cold compile the same functions at
the same time, each for itself. `tests/conftest.py` runs this first instead: each part below compiles a different
set of the functions (a part calls the library as the tests do, on tiny inputs), the two parts run side by side,
and the workers then load the compiled code from the cache. Anything a part does not reach is compiled by the
worker that first needs it, as before.

Run: python tests/precompile.py PART   (PART 0 or 1; each prints what it compiled and how long it took)
"""
from __future__ import annotations

import sys
import time

import numpy as np


def _batch(method: str) -> None:
    """The batch engine's compiled loop for `method`'s kind (one specialisation with and without the stability
    evaluation: the constrained laws' and the others'), the stability step included."""
    from drakevs.batch import evaluate_batch
    from drakevs.config import RunConfig
    from drakevs.scenarios.benchmarks import random_tasks
    evaluate_batch(random_tasks(2, seed=0), RunConfig(method=method, duration=0.2), stability=True)


def _diagram(method: str) -> None:
    """The diagram's B = 1 step, the blocks' compiled callbacks and the runner's stability analysis."""
    from drakevs.config import RunConfig
    from drakevs.runner import run
    from drakevs.scenarios.tasks import seed_task
    run(seed_task("seed2"), RunConfig(method=method, duration=0.2))


def _control_step(method: str) -> None:
    """ControlStep's batch calls (weights_batch, law_batch) as the step's tests make them, free and on a robot."""
    from drakevs.core.camera import normalize
    from drakevs.core.se3 import inverse
    from drakevs.core.step import ControlStep
    from drakevs.core.weights import WeightParams
    from drakevs.scenarios.tasks import seed_task
    task = seed_task("seed2")
    pixels_des, Z_des = task.view(task.X_WC_desired)
    X = task.X_WC_desired.copy()
    X[:3, 3] += [0.01, -0.02, 0.03]
    pixels, Z = task.view(X)
    X_CdesC = inverse(task.X_WC_desired) @ X
    visibility = np.ones((1, task.n_points))
    for q_limits in (None, np.array([[-1.0] * 7, [1.0] * 7])):
        step = ControlStep(method, normalize(pixels_des, task.intrinsics)[None], Z_des[None],
                           intrinsics=task.intrinsics, params=WeightParams(), gain=0.5,
                           segment_start=task.X_CdesC_initial[None, :3, 3], length_scale=task.scale,
                           joint_limits=q_limits)
        q = None if q_limits is None else np.zeros((1, 7))
        w, _ = step.weights(pixels[None], visibility, X_CdesC[None, :3, 3], q)
        extra = {}
        if step.constrained:
            extra = {"visibility": visibility}
            if q is not None:
                extra.update(joint_positions=q, joint_velocity_map=np.zeros((1, 7, 6)))
        step.law(normalize(pixels, task.intrinsics)[None], Z[None], X_CdesC[None], w, **extra)


# The two parts, balanced by the compile times measured on a fresh clone (examples/measurements/one_step.md,
# "Fourteenth session"). Shared callees are compiled by the part that reaches them first and loaded by the other:
# part 1 compiles the stability step before part 0's batch loop needs it, part 0 the constrained law before part
# 1's qp diagram.
PARTS = (
    (("ControlStep qp", _control_step, "qp"), ("batch qp", _batch, "qp")),
    (("batch hybrid", _batch, "hybrid"), ("diagram hybrid", _diagram, "hybrid"),
     ("ControlStep hybrid", _control_step, "hybrid"), ("diagram qp", _diagram, "qp")),
)


def main(part: int) -> None:
    for name, function, method in PARTS[part]:
        start = time.perf_counter()
        function(method)
        print(f"precompile part {part}: {name} {time.perf_counter() - start:.1f} s", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]))
