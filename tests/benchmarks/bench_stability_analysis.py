"""CPU time of the runner's stability analysis of a logged run (drakevs.runner.analyse_run).

Run: OPENBLAS_NUM_THREADS=1 python tests/benchmarks/bench_stability_analysis.py [--repeats 5]
The log: seed2, hybrid, 20 s on the free camera, depth estimates x 0.7 (1001 steps; the diagram run is not
timed). keep_series=True is the report's analysis (every summary quantity, LAPACK for the rank, condition number,
Eq. 35 range and loop radius); keep_series=False what runner.run evaluates for its metrics (the metrics only).
Best of --repeats, time.process_time.
"""
from __future__ import annotations

import argparse
import time

from drakevs.config import Estimation, RunConfig
from drakevs.runner import analyse_run, finite_prefix, run
from drakevs.scenarios import seed_task


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    task = seed_task("seed2")
    config = RunConfig(method="hybrid", duration=20.0, estimation=Estimation(depth_scale=0.7))
    log = finite_prefix(run(task, config).log)
    for keep in (True, False):
        analyse_run(task, config, log, keep_series=keep)  # compiles
        best = float("inf")
        for _ in range(args.repeats):
            c0 = time.process_time()
            acc = analyse_run(task, config, log, keep_series=keep)
            best = min(best, time.process_time() - c0)
        print(f"keep_series={keep}: {log.n_steps} steps, best {best * 1e3:.1f} ms CPU "
              f"({best / log.n_steps * 1e6:.1f} µs a step); metrics {acc.metrics(0)}")


if __name__ == "__main__":
    main()
