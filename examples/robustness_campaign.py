"""Robustness campaign (issue 8): success rate of each method under each fault at three levels.

    PYTHONPATH=. python3 examples/robustness_campaign.py --tasks seed --out examples/measurements/robustness-seed.csv
    PYTHONPATH=. python3 examples/robustness_campaign.py --tasks random --n-random 200 --out examples/measurements/robustness-random.csv
    PYTHONPATH=. python3 examples/robustness_campaign.py --tasks random --n-random 200 --engine batch --out examples/measurements/robustness-random-batch.csv

Every run is one row of the CSV (task, method, fault, level, status, convergence time, final pixel error, min
border distance, largest pixel-error jump); the summary table (success = status `converged`) is printed.
Runs go to a process pool (--jobs, default 2). `--engine batch` steps all tasks of one (method, fault, level)
together through drakevs.batch instead (same runs: each task keeps its own noise seed, the task index).
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from collections import Counter
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from drakevs.batch import evaluate_batch
from drakevs.config import Estimation, Faults, RunConfig
from drakevs.runner import run
from drakevs.scenarios.benchmarks import random_tasks
from drakevs.scenarios.tasks import SEED_TASKS, seed_task

METHODS = ("hybrid", "kc2011", "ibvs", "pbvs", "2.5d")
OCCLUSION_WINDOW = (3.0, 5.0)  # s: mid-run, while every method is still far from the goal


def fault_config(fault: str, level: int, seed: int = 0) -> dict:
    """RunConfig changes of fault `fault` at level 1, 2 or 3 (level 0: nominal)."""
    if fault == "nominal":
        return {}
    i = level - 1
    if fault == "noise":  # px
        return {"faults": Faults(pixel_noise_px=(0.5, 1.0, 2.0)[i], seed=seed)}
    if fault == "calibration":  # focal length and principal point of the controller's model
        return {"estimation": Estimation(focal_scale=(0.95, 0.9, 0.8)[i],
                                         principal_offset_px=((5.0, 5.0), (10.0, -10.0), (20.0, 20.0))[i])}
    if fault == "depth":  # every depth estimate times this
        return {"estimation": Estimation(depth_scale=(1.25, 1.5, 2.0)[i])}
    if fault == "latency":  # control periods of 0.02 s
        return {"faults": Faults(latency_steps=(2, 5, 10)[i])}
    if fault == "occlusion":  # 1, 2 or 3 points hidden together over the window
        t0, t1 = OCCLUSION_WINDOW
        return {"faults": Faults(occlusions=tuple((k, t0, t1) for k in range(level)))}
    if fault == "hand_eye":  # mount error: (translation m, rotation rad about every axis)
        d, a = ((0.01, 0.02), (0.02, 0.05), (0.05, 0.1))[i]
        return {"faults": Faults(hand_eye=(d, -d, d, a, -a, a))}
    raise ValueError(f"unknown fault {fault!r}")


FAULTS = ("noise", "calibration", "depth", "latency", "occlusion", "hand_eye")
LEVEL_TEXT = {
    "noise": ("σ 0.5 px", "σ 1 px", "σ 2 px"),
    "calibration": ("f x0.95, c +5 px", "f x0.9, c ±10 px", "f x0.8, c +20 px"),
    "depth": ("Z x1.25", "Z x1.5", "Z x2"),
    "latency": ("2 periods", "5 periods", "10 periods"),
    "occlusion": ("P1 for 2 s", "P1-P2 for 2 s", "P1-P3 for 2 s"),
    "hand_eye": ("1 cm, 0.02 rad", "2 cm, 0.05 rad", "5 cm, 0.1 rad"),
}


def _one(job):
    task_kind, task_index, n_random, random_seed, method, fault, level = job
    task = seed_task(SEED_TASKS[task_index]) if task_kind == "seed" else _RANDOM[task_index]
    config = RunConfig(method=method).replace(**fault_config(fault, level, seed=task_index))
    return _row(task, method, fault, level, run(task, config))


def _batch_rows(tasks, method, fault, level):
    """One (method, fault, level) for every task at once; noise seed = task index, as _one uses."""
    config = RunConfig(method=method).replace(**fault_config(fault, level, seed=0))
    results = evaluate_batch(tasks, config, keep_logs=True, stability=False, noise_seeds=range(len(tasks)))
    return [_row(task, method, fault, level, r) for task, r in zip(tasks, results)]


def _row(task, method, fault, level, result):
    log, m = result.log, result.metrics
    err = np.nanmean(np.linalg.norm(log.pixels - task.view(task.X_WC_desired)[0], axis=-1), axis=1)
    jump = float(np.nanmax(np.abs(np.diff(err)))) if err.size > 1 else 0.0
    return {"task": task.name, "method": method, "fault": fault, "level": level, "status": result.status,
            "convergence_time_s": m.get("convergence_time_s"), "final_pixel_error_px": m["final_pixel_error_px"],
            "min_border_distance_px": m["min_border_distance_px"], "max_pixel_error_jump_px": jump,
            "wall_time_s": round(result.wall_time_s, 3)}


_RANDOM = []  # the random tasks, built once per worker process


def _init(n_random, random_seed):
    global _RANDOM
    _RANDOM = random_tasks(n_random, random_seed) if n_random else []


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", choices=("seed", "random"), default="seed")
    p.add_argument("--n-random", type=int, default=200)
    p.add_argument("--random-seed", type=int, default=0)
    p.add_argument("--levels", default="1,2,3", help="comma-separated fault levels to run (1-3)")
    p.add_argument("--faults", default=",".join(FAULTS))
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--engine", choices=("diagram", "batch"), default="diagram",
                   help="diagram: drakevs.runner.run per run; batch: drakevs.batch, all tasks of a cell together")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    levels = [int(x) for x in args.levels.split(",")]
    methods = args.methods.split(",")
    n_tasks = len(SEED_TASKS) if args.tasks == "seed" else args.n_random
    n_random = 0 if args.tasks == "seed" else args.n_random
    grid = [("nominal", 0)] + [(f, lv) for f in args.faults.split(",") for lv in levels]
    jobs = [(args.tasks, i, n_random, args.random_seed, m, f, lv) for (f, lv) in grid for m in methods
            for i in range(n_tasks)]
    t0 = time.perf_counter()
    rows = []
    if args.engine == "batch":
        tasks = ([seed_task(name) for name in SEED_TASKS] if args.tasks == "seed"
                 else random_tasks(args.n_random, args.random_seed))
        for f, lv in grid:
            for m in methods:
                rows += _batch_rows(tasks, m, f, lv)
            print(f"{len(rows)}/{len(jobs)} runs, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    else:
        with Pool(args.jobs, initializer=_init, initargs=(n_random, args.random_seed)) as pool:
            for k, row in enumerate(pool.imap_unordered(_one, jobs, chunksize=4)):
                rows.append(row)
                if (k + 1) % 50 == 0:
                    print(f"{k + 1}/{len(jobs)} runs, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(sorted(rows, key=lambda r: (r["fault"], r["level"], r["method"], r["task"])))
    print(summary(rows, methods, grid))
    print(f"{len(rows)} runs in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


def summary(rows, methods, grid) -> str:
    """Markdown table: success rate (converged / runs, as a percentage past 10 runs) per fault level and
    method, with the most frequent other status and its count."""
    lines = ["| fault | level | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for fault, level in grid:
        cells = []
        for m in methods:
            sel = [r for r in rows if r["fault"] == fault and r["level"] == level and r["method"] == m]
            ok = sum(r["status"] == "converged" for r in sel)
            if not sel:
                cells.append("")
                continue
            cell = f"{100.0 * ok / len(sel):.1f} %" if len(sel) > 10 else f"{ok}/{len(sel)}"
            failures = Counter(r["status"] for r in sel if r["status"] != "converged")
            if failures:
                status, count = failures.most_common(1)[0]
                cell += f" ({status} {count})"
            cells.append(cell)
        text = "—" if fault == "nominal" else LEVEL_TEXT[fault][level - 1]
        lines.append(f"| {fault} | {text} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
