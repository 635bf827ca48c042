"""Task-steps per second of the batch evaluator on one core (target >= 200,000 with B = 10^4).

Run: OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python3 tests/benchmarks/bench_batch.py [--tasks 10000]
     [--duration 2] [--methods ibvs,hybrid] [--no-stability]
A task-step is one control period of one task: B tasks for duration/period + 1 steps. Task generation is not timed.
"""
from __future__ import annotations

import argparse
import os
import time

from drakevs.batch import evaluate_batch
from drakevs.config import RunConfig
from drakevs.core.law import METHODS
from drakevs.scenarios.benchmarks import random_tasks


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", type=int, default=10_000)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per task (20 for a full run)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--no-stability", action="store_true", help="skip the SPEC §6 metrics (pinv per step)")
    args = ap.parse_args()
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, B={args.tasks}, "
          f"duration={args.duration} s, stability={not args.no_stability}")
    tasks = random_tasks(args.tasks, seed=0)
    for method in args.methods.split(","):
        cfg = RunConfig(method=method, duration=args.duration)
        t0 = time.perf_counter()
        results = evaluate_batch(tasks, cfg, stability=not args.no_stability)
        wall = time.perf_counter() - t0
        # Count the steps actually taken: a stopped task leaves the batch.
        steps = sum(round(r.sim_time_s / cfg.period) for r in results)
        print(f"{method:12s} {steps:9d} task-steps in {wall:7.2f} s: {steps / wall:10.0f} task-steps/s")


if __name__ == "__main__":
    main()
