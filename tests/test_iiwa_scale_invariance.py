"""Issue 3: with no limit binding, the iiwa's image trajectory is the free camera's (scale invariance).

The iiwa runs the task placed in front of the arm at scale 0.2, the free camera runs it at scale 1;
pinhole images are invariant to that scaling, so ``log.pixels`` must agree at every control step
within TOLERANCE_PX (1e-4 px, 25 times the largest difference measured on the 1 ms plant). Once a joint limit binds (``twist_scale`` < 1) the iiwa realises a shorter twist and
the runs legitimately part, so only the steps up to the first binding one are compared.

Two comparisons: the iiwa against the free camera on the same placed (scaled) scene isolates the
robot (TwistToJoints' exact step, the joint loop); against the free camera on the full-size scene it
is the issue's claim, which also needs the control law itself to be scale invariant (the laws take
the task's length scale). Measured (``python3 tests/test_iiwa_scale_invariance.py``): below 4e-6 px
for every method and task on the 1 ms plant (it tracks its reference to rounding error and the
reference ends each period on the exact step's target), below 0.04 px on the continuous plant
(the error-controlled integrator's error).

    python3 tests/test_iiwa_scale_invariance.py   # prints the largest difference per method and task
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drakevs.config import RunConfig  # noqa: E402
from drakevs.core.law import METHODS  # noqa: E402
from drakevs.runner import run  # noqa: E402
from drakevs.scenarios import seed_task  # noqa: E402
from drakevs.scenarios.placement import place_for_iiwa  # noqa: E402

TOLERANCE_PX = 1e-4  # the 1 ms plant (the default); measured below 4e-6 px (module docstring)
UNSCALED = 1.0 - 1e-6  # TwistToJoints.UNSCALED_TOLERANCE
TASKS = ("seed1", "seed2")


def compare(task: str, method: str, duration: float | None = None, free_scene: str = "full"):
    """(largest pixel difference over the compared steps, steps compared, steps in the run, iiwa result).

    free_scene "full": the free camera runs the task as given; "placed": the iiwa's scaled scene.
    """
    config = RunConfig(method=method)
    if duration is not None:
        config = replace(config, duration=duration)
    scene = seed_task(task)
    free = run(scene if free_scene == "full" else place_for_iiwa(scene), config)
    iiwa = run(seed_task(task), replace(config, robot="iiwa"))
    assert iiwa.status == free.status, (iiwa.status, iiwa.message, free.status, free.message)
    steps = min(iiwa.log.n_steps, free.log.n_steps)
    # Row k of twist_scale is the command applied over [t_k, t_k+1): pixels up to row k are unaffected.
    bound = np.flatnonzero(iiwa.log.extra["twist_scale"][:steps] < UNSCALED)
    compared = steps if bound.size == 0 else int(bound[0]) + 1
    diff = np.abs(iiwa.log.pixels[:compared] - free.log.pixels[:compared])
    visible = iiwa.log.visible[:compared] & free.log.visible[:compared]
    assert np.array_equal(iiwa.log.visible[:compared], free.log.visible[:compared])
    return float(np.max(diff[visible])), compared, steps, iiwa


def test_fast_pbvs_seed2_matches_the_free_camera():
    # seed2's first seconds: the largest joint speeds, where DiffIK alone was 3 px off.
    worst, compared, steps, iiwa = compare("seed2", "pbvs", duration=4.0)
    assert compared == steps == 201  # nothing binds
    assert worst < TOLERANCE_PX, worst


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_matches_the_full_size_free_camera(task, method):
    worst, compared, steps, _ = compare(task, method)
    if compared == 1:  # seed2 ibvs, 2.5d, hybrid-ibvs: the first twists exceed the joint speed limits
        pytest.skip(f"{task} {method}: a limit binds from the first step, the claim does not apply")
    assert worst < TOLERANCE_PX, f"{task} {method}: {worst:.3f} px over {compared}/{steps} steps"


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_matches_the_free_camera_on_the_same_scene(task, method):
    worst, compared, steps, _ = compare(task, method, free_scene="placed")
    if compared == 1:  # seed2 ibvs, 2.5d, hybrid-ibvs: the first twists exceed the joint speed limits
        pytest.skip(f"{task} {method}: a limit binds from the first step, the claim does not apply")
    assert worst < TOLERANCE_PX, f"{task} {method}: {worst:.3f} px over {compared}/{steps} steps"


if __name__ == "__main__":
    for task in TASKS:
        for method in METHODS:
            row = [f"{task} {method:12s}"]
            for free_scene in ("full", "placed"):
                worst, compared, steps, iiwa = compare(task, method, free_scene=free_scene)
                row.append(f"vs {free_scene} {worst:8.4f} px ({compared}/{steps} steps)")
            row.append(f"{iiwa.status}, RTF {iiwa.sim_time_s / iiwa.wall_time_s:.2f}")
            print("  ".join(row), flush=True)
