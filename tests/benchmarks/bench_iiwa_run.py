"""Real-time factor of whole `drakevs run --robot iiwa --json` processes, the figure a user waits on.

    python3 tests/benchmarks/bench_iiwa_run.py [--tree PATH ...] [--method hybrid] [--task seed2]
        [--plant-time-step 0.001 0.002] [--repeats 5]

Each repeat is a fresh process (`python -m drakevs.cli run --robot iiwa --json`, the package imported from each
--tree, default this checkout); trees and plant steps alternate within each repeat so that a slower minute of a
shared machine hits every configuration alike. Reported per configuration: the run's RTF (sim time over the
JSON's wall_time_s: build, IK, simulation, metrics and stability analysis), best and median of the repeats, the
process's CPU time (user + system: imports included) and the tracking error. Set OPENBLAS_NUM_THREADS=1.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]


def once(tree: str, args, step: float):
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "drakevs.cli", "run", "--robot", "iiwa", "--task", args.task, "--method",
               args.method, "--plant-time-step", repr(step), "--json", "--out", out]
        env = dict(os.environ, PYTHONPATH=tree)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        text = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd=tree).stdout
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = json.loads(text.strip().splitlines()[-1])
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return result, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", nargs="+", default=[str(HERE)])
    ap.add_argument("--method", default="hybrid")
    ap.add_argument("--task", default="seed2")
    ap.add_argument("--plant-time-step", type=float, nargs="+", default=[1e-3])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    configs = [(tree, step) for step in args.plant_time_step for tree in args.tree]
    runs = {c: [] for c in configs}
    for _ in range(args.repeats):
        for c in configs:
            runs[c].append(once(c[0], args, c[1]))
    print(f"{args.method} on {args.task}, iiwa, best / median of {args.repeats} processes")
    for (tree, step), rs in runs.items():
        rtf = [r["sim_time_s"] / r["wall_time_s"] for r, _ in rs]
        cpu = [c for _, c in rs]
        r0 = rs[0][0]
        print(f"{tree:24s} plant {1e3 * step:g} ms  {r0['status']:9s} run RTF best {max(rtf):5.2f} median "
              f"{statistics.median(rtf):5.2f}  process CPU best {min(cpu):5.2f} s  "
              f"max |q - q_d| {r0['metrics'].get('max_tracking_error_rad')}", flush=True)


if __name__ == "__main__":
    main()
