"""Diagram-engine sweep throughput: runs per minute with K local worker processes.

Run: OPENBLAS_NUM_THREADS=1 python3 tests/benchmarks/bench_sweep.py [--workers 1,2] [--tasks canonical]
     [--methods ibvs,pbvs] [--duration 20]
Each measurement sweeps into a fresh temporary directory (nothing is skipped); the pool's start-up (spawning
workers that import Drake) is included, as a user would see it.
"""
from __future__ import annotations

import argparse
import tempfile
import time

from drakevs.config import RunConfig
from drakevs.scenarios.benchmarks import get_task_set
from drakevs.sweep import read_runs, run_sweep


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--tasks", default="canonical")
    ap.add_argument("--methods", default="ibvs,pbvs")
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    tasks = get_task_set(args.tasks)
    for k in (int(w) for w in args.workers.split(",")):
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            run_sweep(tasks, args.methods, out_dir=out, workers=k, progress=False,
                      config=RunConfig(duration=args.duration))
            wall = time.perf_counter() - t0
            n = len(read_runs(f"{out}/runs.csv"))
        print(f"workers={k}: {n} runs in {wall:6.1f} s = {60 * n / wall:6.1f} runs/min")


if __name__ == "__main__":
    main()
