"""Speed of the hybrid law and of a whole free-camera run (issues 2, 12). Plain script: python3 bench_control_law.py

One control-law evaluation = what the diagram does per step for `hybrid` with 6 points: the row weights
(visibility + straight-path weights), the feature stack and the weighted law, through ControlStep's B = 1 methods
with the arrays the blocks pass (weight_computer: the ports' 1-D values and X_C*C's translation; hybrid_controller:
those and X_C*C as RigidTransform.GetAsMatrix4 gives it). Also printed: the same two compiled calls from a compiled
loop (no Python, no call overhead: what the step itself costs). The run is seed2, 20 s simulated, every system of
the diagram, the log sinks included; build + simulate in wall and CPU time (time.process_time), and run() with the
post-run analyses.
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
    hybrid_controller call them (median of single calls, median of the means of repeats of `number` calls, and
    the best mean of the compiled loop)."""
    from pydrake.math import RigidTransform
    task = seed_task("seed2")
    intr = task.intrinsics
    pixels, Z = task.view(task.X_WC_initial)
    pix_d, Z_d = task.view(task.X_WC_desired)
    xy, xy_d = normalize(pixels, intr), normalize(pix_d, intr)
    X_CdesC = RigidTransform(inverse(task.X_WC_desired) @ task.X_WC_initial)
    start = task.X_CdesC_initial[:3, 3]
    step = ControlStep("hybrid", xy_d[None], Z_d[None], intrinsics=intr, segment_start=start[None])
    # The ports' values: flat float vectors; the pose as the blocks read it.
    pixels, xy, visible = pixels.ravel(), xy.ravel(), np.ones(task.n_points)
    p, X = X_CdesC.translation(), X_CdesC.GetAsMatrix4()
    w_out = np.zeros(3 * task.n_points + 8)  # weight_computer's cache value
    w = w_out[:-2].copy()  # hybrid_controller's row_weights input (a copy of the output port's value)

    def per_step():  # as weight_computer and hybrid_controller call the step
        step.weights_one(pixels, visible, p, None, w_out)
        return step.law_one(xy, Z, X, w)

    per_step()  # the first call loads the compiled kernels
    per_call = []
    for _ in range(20000):  # each call timed alone: the median of single evaluations, timer overhead included
        t0 = time.perf_counter_ns()
        per_step()
        per_call.append(time.perf_counter_ns() - t0)
    in_loop = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _compiled_steps(step.plan, step.const, step.buf, w_out, pixels, visible, p, np.zeros(0), xy, Z, X, w, 20000)
        in_loop.append((time.perf_counter() - t0) / 20000 * 1e6)
    return (statistics.median(per_call) / 1e3,
            statistics.median(timeit.repeat(per_step, number=number, repeat=repeats)) / number * 1e6, min(in_loop))


def _compiled_steps(*args):
    # Not cached (numba would key a cache on this file only and keep running an edited step); the arrays as 'A'
    # views, so the two calls are the entry points' own compiled code (loaded from drakevs' cache).
    global _compiled_loop
    if _compiled_loop is None:
        import numba

        from drakevs.core.step import law_one, weights_one

        @numba.njit(nogil=True)
        def loop(plan, const, buf, w_out, pixels, visible, p, q, xy, Z, X, w, count):
            w_out, pixels, visible, p, q = w_out[::1], pixels[::1], visible[::1], p[::1], q[::1]
            xy, Z, X, w = xy[::1], Z[::1], X[::1, ::1], w[::1]
            for _ in range(count):
                weights_one(plan, const, buf, w_out, pixels, visible, p, q)
                law_one(plan, const, buf, xy, Z, X, w)
        _compiled_loop = loop
    _compiled_loop(*args)


_compiled_loop = None


def run_wall_s(method: str = "hybrid", repeats: int = 5):
    """(median, best) of build + simulate in wall seconds, the same in CPU seconds, and of run() (wall); warm:
    one untimed run first."""
    task, config = seed_task("seed2"), RunConfig(method=method)
    run(task, config)
    sim_only, sim_cpu, whole = [], [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        loop = build_closed_loop(task, config)
        simulator = Simulator(loop.diagram)
        simulator.Initialize()
        simulator.AdvanceTo(config.duration + config.period)
        sim_only.append(time.perf_counter() - t0)
        sim_cpu.append(time.process_time() - c0)
        whole.append(run(task, config).wall_time_s)
    return (statistics.median(sim_only), min(sim_only), statistics.median(sim_cpu), min(sim_cpu),
            statistics.median(whole), min(whole))


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--run-only", action="store_true",
                        help="only the 20 s runs (also works on a tree without the B = 1 step, to compare)")
    args = parser.parse_args()
    if not args.run_only:
        single_us, step_us, compiled_us = law_evaluation_us()
        print(f"hybrid law, 6 points, weights included: median {single_us:.2f} us per evaluation timed alone, "
              f"{step_us:.2f} us per evaluation in runs of 2000; the same compiled calls from a compiled loop "
              f"{compiled_us:.2f} us (best of 7)")
    for method in ("hybrid", "ibvs"):
        med, best, cpu_med, cpu_best, whole_med, whole_best = run_wall_s(method, args.repeats)
        print(f"seed2 {method}, 20 s on the free camera: build + simulate median {med:.3f} s (best {best:.3f} s), "
              f"CPU median {cpu_med:.3f} s (best {cpu_best:.3f} s); run() with metrics and stability analysis "
              f"median {whole_med:.3f} s (best {whole_best:.3f} s)")


if __name__ == "__main__":
    main()
