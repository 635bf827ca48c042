"""Task-steps per second of the batch engine (target: >= 1,000,000 on one core for every method, stability off).

Run: OPENBLAS_NUM_THREADS=1 python tests/benchmarks/bench_batch.py [--tasks 10000] [--duration 2]
     [--methods ibvs,hybrid] [--stability] [--threads 2 [--scaling]] [--repeats 3]
A task-step is one control period of one task: B tasks for duration/period + 1 steps (a stopped task stops
counting). Task generation and the first (compiling) call are not timed. On a shared machine wall time means
little: the figure reported is task-steps per CPU second of this process (time.process_time, all its threads),
best of --repeats, and the wall-clock figure beside it. With --threads 2 the wall figure is the two-core one on
an idle machine; the CPU figure then shows what splitting costs (equal to the one-core figure: nothing serial).
--scaling runs one thread and --threads threads in turn, --repeats times each, and prints the best wall figure of
each and their ratio: on a noisy host, the two figures of the same minutes.
"""
from __future__ import annotations

import argparse
import os
import time

from drakevs.batch import evaluate_batch
from drakevs.config import RunConfig
from drakevs.core.law import METHODS
from drakevs.scenarios.benchmarks import random_tasks


def measure(tasks, config, stability: bool, threads: int, repeats: int):
    """(best task-steps per CPU second, best per wall second, steps) over `repeats` runs."""
    best_cpu = best_wall = 0.0
    steps = 0
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        results = evaluate_batch(tasks, config, stability=stability, threads=threads)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        steps = sum(round(r.sim_time_s / config.period) + (r.status in ("converged", "timeout")) for r in results)
        best_cpu, best_wall = max(best_cpu, steps / cpu), max(best_wall, steps / wall)
    return best_cpu, best_wall, steps


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", type=int, default=10_000)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per task (20 for a full run)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--stability", action="store_true", help="with the SPEC §6 metrics (pinv per task-step)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scaling", action="store_true", help="one thread and --threads in turn: the speed-up")
    args = ap.parse_args()
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, B={args.tasks}, "
          f"duration={args.duration} s, stability={args.stability}, threads={args.threads}, "
          f"best of {args.repeats}; load average {os.getloadavg()[0]:.1f}")
    tasks = random_tasks(args.tasks, seed=0)
    for method in args.methods.split(","):
        cfg = RunConfig(method=method, duration=args.duration)
        evaluate_batch(tasks[:2], cfg, stability=args.stability, threads=args.threads)  # compiles / loads the code
        if args.scaling:
            one = many = 0.0
            for _ in range(args.repeats):
                one = max(one, measure(tasks, cfg, args.stability, 1, 1)[1])
                many = max(many, measure(tasks, cfg, args.stability, args.threads, 1)[1])
            print(f"{method:12s} one thread {one:11.0f}, {args.threads} threads {many:11.0f} task-steps per wall s: "
                  f"{many / one:.2f}x")
            continue
        cpu, wall, steps = measure(tasks, cfg, args.stability, args.threads, args.repeats)
        print(f"{method:12s} {steps:9d} task-steps: {cpu:11.0f} task-steps per CPU s, {wall:11.0f} per wall s")


if __name__ == "__main__":
    main()
