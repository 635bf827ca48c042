"""A task with many object points on the free camera: wall time, CPU time and peak RSS of one run, with and
without the always-on stability analysis (the difference is the analysis's own peak).

Run: python3 tests/benchmarks/bench_many_points.py [--points 1000] [--duration 20] [--method hybrid]
Each measurement runs in a fresh process (peak RSS is per process: resource.getrusage(RUSAGE_SELF).ru_maxrss).
The points form a seeded random cloud inside the seed object's box (0.5 x 0.5 x 0.3 m), seen by both seed-2
cameras; the task is written as a task file and run through the command line's loader, as a user would.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

CHILD = textwrap.dedent("""
    import json, resource, sys, time
    import drakevs.runner as runner
    from drakevs.config import RunConfig
    from drakevs.scenarios.files import load_task_file
    path, method, duration, stability = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4] == "1"
    task = load_task_file(path)
    if not stability:  # the analysis the run calls (its name before and after the streamed analysis)
        for name in ("stability_of", "analyse_run"):
            if hasattr(runner, name):
                setattr(runner, name, lambda *a, **k: None)
        runner.stability_metrics = lambda analysis: {}
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    w, c = time.perf_counter(), time.process_time()
    result = runner.run(task, RunConfig(method=method, duration=duration))
    print(json.dumps({"wall_s": time.perf_counter() - w, "cpu_s": time.process_time() - c,
                      "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "rss_before_run_mib": rss0 / 1024, "status": result.status,
                      "steps": int(result.log.n_steps), "simulation_wall_s": result.simulation_wall_s}))
""")


def write_task(path: Path, n: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    points = np.column_stack([rng.uniform(-0.25, 0.25, n), rng.uniform(-0.25, 0.25, n), rng.uniform(-0.2, 0.1, n)])
    rows = ",\n  ".join(f"[{x:.6f}, {y:.6f}, {z:.6f}]" for x, y, z in points)
    path.write_text("initial_camera: [2.15, -2.09, 0.0, 0.8, -0.6, -1.57]\n"
                    "desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\n"
                    f"name: cloud{n}\nobject_points: [\n  {rows}]\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--method", default="hybrid")
    ap.add_argument("--task-file", type=Path, default=Path("/tmp/drakevs_many_points.yaml"))
    args = ap.parse_args()
    write_task(args.task_file, args.points)
    print(f"{args.points} points, {args.duration} s, {args.method}, free camera")
    out = {}
    for stability in (False, True):
        proc = subprocess.run([sys.executable, "-c", CHILD, str(args.task_file), args.method, str(args.duration),
                               "1" if stability else "0"], capture_output=True, text=True)
        if proc.returncode != 0:
            print(f"stability={stability}: failed: {proc.stderr.strip().splitlines()[-1:]}")
            continue
        out[stability] = json.loads(proc.stdout.strip().splitlines()[-1])
        print(f"stability={stability}: {out[stability]}")
    if len(out) == 2:
        print(f"stability analysis: +{out[True]['peak_rss_mib'] - out[False]['peak_rss_mib']:.0f} MiB peak RSS, "
              f"+{out[True]['cpu_s'] - out[False]['cpu_s']:.1f} s CPU")


if __name__ == "__main__":
    main()
