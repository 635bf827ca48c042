"""Task-steps per second of the iiwa batch engine (drakevs.arm_batch) on one core.

    OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python3 tests/benchmarks/bench_arm_batch.py [--tasks 200]
        [--methods hybrid ibvs] [--duration 20]

Random tasks (drakevs.scenarios.benchmarks 'random:N'); the joint IK of every task is solved first and not
timed (it is cached per process, as a sweep's methods share it). A task-step is one control period of one task
(the camera's FK and Jacobian, the control step, TwistToJoints' command, the joint reference), counted up to
where each task stops. CPU time of the process (time.process_time) and wall time, best of `repeats`.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from drakevs.arm_batch import evaluate_arm_batch, initial_joints  # noqa: E402
from drakevs.config import RunConfig  # noqa: E402
from drakevs.scenarios.benchmarks import get_task_set  # noqa: E402
from drakevs.scenarios.placement import place_for_iiwa  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=200)
    ap.add_argument("--methods", nargs="+", default=["hybrid", "ibvs"])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    tasks = []
    for task in get_task_set(f"random:{args.tasks}"):
        try:
            initial_joints(place_for_iiwa(task))
            tasks.append(task)
        except ValueError:
            pass  # unreachable start or goal: an `error` row in a sweep, no steps
    print(f"{len(tasks)} reachable random tasks of {args.tasks}, {args.duration:g} s each, best of {args.repeats}")
    for method in args.methods:
        config = RunConfig(method=method, robot="iiwa", duration=args.duration)
        best = None
        for _ in range(args.repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            results = evaluate_arm_batch(tasks, config, stability=False)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            steps = sum(int(round(r.sim_time_s / config.period)) for r in results)
            if best is None or cpu < best[1]:
                best = (wall, cpu, steps)
        wall, cpu, steps = best
        print(f"{method:12s} {steps} task-steps: {steps / cpu:9.0f} task-steps/s CPU ({1e6 * cpu / steps:6.1f} us each), "
              f"{steps / wall:9.0f} wall", flush=True)


if __name__ == "__main__":
    main()
