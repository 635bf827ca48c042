"""Speed of the hybrid law and of a whole free-camera run (issue 2). Plain script: python3 bench_control_law.py

One control-law evaluation = what the diagram does per step for `hybrid` with 6 points: the row weights
(visibility + straight-path weights), the feature stack and the weighted law. The run is seed2, 20 s simulated,
every system of the diagram, the log sinks included; reported with and without the post-run analyses.
"""
from __future__ import annotations

import argparse
import statistics
import time
import timeit

import numpy as np
from pydrake.systems.analysis import Simulator

from drakevs.config import RunConfig
from drakevs.core.camera import normalize
from drakevs.core.se3 import inverse
from drakevs.core.step import ControlStep
from drakevs.loop import build_closed_loop
from drakevs.runner import run
from drakevs.scenarios import seed_task


def law_evaluation_us(repeats: int = 7, number: int = 2000):
    """µs of the diagram's per-step path: the compiled step's weights and law at B = 1, as weight_computer and
    hybrid_controller call them (median of single calls, median of the means of repeats of `number` calls)."""
    task = seed_task("seed2")
    intr = task.intrinsics
    pixels, Z = task.view(task.X_WC_initial)
    pix_d, Z_d = task.view(task.X_WC_desired)
    xy, xy_d = normalize(pixels, intr), normalize(pix_d, intr)
    X_CdesC = inverse(task.X_WC_desired) @ task.X_WC_initial
    start = task.X_CdesC_initial[:3, 3]
    step = ControlStep("hybrid", xy_d[None], Z_d[None], intrinsics=intr, segment_start=start[None])
    visible_b, p_b = np.ones((1, task.n_points)), X_CdesC[None, :3, 3]

    w_out, law_out = np.zeros((1, 3 * task.n_points + 8)), np.zeros((1, 8))

    def per_step():  # as weight_computer and hybrid_controller call the step: into their own arrays
        step.weights_into(pixels.reshape(1, -1, 2), visible_b, p_b, None, w_out)
        step.law_into(xy.reshape(1, -1, 2), Z.reshape(1, -1), X_CdesC[None], w_out[:, :-2], law_out)
        return law_out

    per_step()  # the first call loads the compiled kernels
    per_call = []
    for _ in range(20000):  # each call timed alone: the median of single evaluations, timer overhead included
        t0 = time.perf_counter_ns()
        per_step()
        per_call.append(time.perf_counter_ns() - t0)
    return (statistics.median(per_call) / 1e3,
            statistics.median(timeit.repeat(per_step, number=number, repeat=repeats)) / number * 1e6)


def run_wall_s(method: str = "hybrid", repeats: int = 5):
    task, config = seed_task("seed2"), RunConfig(method=method)
    sim_only, whole = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        loop = build_closed_loop(task, config)
        simulator = Simulator(loop.diagram)
        simulator.Initialize()
        simulator.AdvanceTo(config.duration + config.period)
        sim_only.append(time.perf_counter() - t0)
        whole.append(run(task, config).wall_time_s)
    return statistics.median(sim_only), min(sim_only), statistics.median(whole), min(whole)


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    single_us, step_us = law_evaluation_us()
    print(f"hybrid law, 6 points, weights included: median {single_us:.2f} us per evaluation timed alone, "
          f"{step_us:.2f} us per evaluation in runs of 2000")
    for method in ("hybrid", "ibvs"):
        med, best, whole_med, whole_best = run_wall_s(method, args.repeats)
        print(f"seed2 {method}, 20 s on the free camera: build + simulate median {med:.3f} s (best {best:.3f} s); "
              f"run() with metrics and stability analysis median {whole_med:.3f} s (best {whole_best:.3f} s)")


if __name__ == "__main__":
    main()
