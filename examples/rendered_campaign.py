"""Issue 5 campaign: every method on both seed tasks, free camera and iiwa, ideal vision vs rendered images + PnP.

    python3 examples/rendered_campaign.py [--out examples/measurements/rendered_campaign.json] [--jobs 2] [--duration 20]

Both columns run at the 30 Hz rendered-camera period (1/30 s), so the only difference is the vision front end:
ideal = analytic pixels and ground-truth pose; rendered = RgbdSensor images, marker detection, PnP pose and PnP
depths. Also reports the PnP pose error along each rendered run: X̂_C*C (from the two PnP estimates) against the
true X_C*C, translation error in mm of the full-size scene (robot runs divided by the scene scale) and rotation
error in mrad. Writes a JSON file and prints the Markdown tables of examples/measurements/rendered.md.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drakevs.config import RunConfig  # noqa: E402
from drakevs.core.law import METHODS  # noqa: E402
from drakevs.core.se3 import inverse, rotation_distance  # noqa: E402
from drakevs.scenarios.tasks import SEED_TASKS, seed_task  # noqa: E402
from drakevs.systems.pose_vector import poses_from_vectors  # noqa: E402

PERIOD = 1.0 / 30.0
MODES = {"ideal": ("ideal", "ground-truth"), "rendered": ("rendered", "pnp")}
METRICS = ("converged", "final_pixel_error_px", "path_length_m", "min_border_distance_px", "convergence_time_s")


def pose_errors(result, task_scale: float):
    """(translation error (T,) in full-size metres, rotation error (T,) rad) of the logged X̂_C*C."""
    log = result.log
    task = result.loop.task if result.loop is not None else None
    p_est, R_est = poses_from_vectors(log.X_CdesC_estimate)
    X_WCdes = task.X_WC_desired
    X_CdesW = inverse(X_WCdes)
    p_true = log.p_WC @ X_CdesW[:3, :3].T + X_CdesW[:3, 3]
    R_true = X_CdesW[:3, :3] @ log.R_WC
    dt = np.linalg.norm(p_est - p_true, axis=1) / task_scale
    dr = rotation_distance(R_est, R_true)
    return dt, dr


def one(job):
    robot, task_name, method, mode, duration = job
    from drakevs.runner import run
    vision, pose = MODES[mode]
    config = RunConfig(method=method, robot=robot, vision=vision, pose=pose, period=PERIOD, duration=duration)
    cpu0 = time.process_time()
    result = run(seed_task(task_name), config, keep_loop=True)
    cpu = time.process_time() - cpu0
    out = {"robot": robot, "task": task_name, "method": method, "mode": mode, "status": result.status,
           "message": result.message, "wall_time_s": result.wall_time_s, "cpu_time_s": cpu,
           "sim_time_s": result.sim_time_s, "scale": result.scale,
           "metrics": {k: result.metrics.get(k) for k in METRICS}}
    if mode == "rendered":
        dt, dr = pose_errors(result, result.scale)
        ok = np.isfinite(dt) & np.isfinite(dr)
        out["pnp"] = {"max_translation_error_mm": float(1e3 * dt[ok].max()) if ok.any() else None,
                      "median_translation_error_mm": float(1e3 * np.median(dt[ok])) if ok.any() else None,
                      "final_translation_error_mm": float(1e3 * dt[ok][-1]) if ok.any() else None,
                      "max_rotation_error_mrad": float(1e3 * dr[ok].max()) if ok.any() else None,
                      "median_rotation_error_mrad": float(1e3 * np.median(dr[ok])) if ok.any() else None,
                      "fallbacks": int(result.log.extra["pose_fallbacks"][-1])}
    return out


def _f(v, digits=2):
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    return f"{v:.{digits}f}"


def tables(rows) -> str:
    by = {(r["robot"], r["task"], r["method"], r["mode"]): r for r in rows}
    lines = []
    for robot in ("free", "iiwa"):
        for task in SEED_TASKS:
            lines += [f"\n### {robot} camera, {task}\n" if robot == "free" else f"\n### iiwa, {task}\n",
                      "| method | converged ideal / rendered | final px error | path length (m) | "
                      "min border (px) | convergence time (s) | PnP max dt (mm) / dR (mrad) | fallbacks |",
                      "|---|---|---|---|---|---|---|---|"]
            for method in METHODS:
                a, b = by.get((robot, task, method, "ideal")), by.get((robot, task, method, "rendered"))
                if a is None or b is None:
                    continue
                ma, mb = a["metrics"], b["metrics"]
                pnp = b.get("pnp", {})
                lines.append(
                    f"| {method} | {_f(ma['converged'])} / {_f(mb['converged'])} ({b['status']}) "
                    f"| {_f(ma['final_pixel_error_px'], 3)} / {_f(mb['final_pixel_error_px'], 3)} "
                    f"| {_f(ma['path_length_m'], 3)} / {_f(mb['path_length_m'], 3)} "
                    f"| {_f(ma['min_border_distance_px'], 1)} / {_f(mb['min_border_distance_px'], 1)} "
                    f"| {_f(ma['convergence_time_s'])} / {_f(mb['convergence_time_s'])} "
                    f"| {_f(pnp.get('max_translation_error_mm'), 1)} / {_f(pnp.get('max_rotation_error_mrad'), 1)} "
                    f"| {pnp.get('fallbacks', '–')} |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="examples/measurements/rendered_campaign.json")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--robots", default="free,iiwa")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--tables", help="only print the tables of an existing JSON (or .partial.jsonl) file")
    args = ap.parse_args()
    if args.tables:
        text = Path(args.tables).read_text()
        rows = [json.loads(line) for line in text.splitlines() if line.strip()] if args.tables.endswith("l") \
            else json.loads(text)
        print(tables(rows))
        return
    jobs = [(robot, task, method, mode, args.duration) for robot in args.robots.split(",") for task in SEED_TASKS
            for method in args.methods.split(",") for mode in ("rendered", "ideal")]
    rows = []
    partial = Path(args.out).with_suffix(".partial.jsonl")  # one line per finished run: a long campaign keeps its rows
    partial.parent.mkdir(parents=True, exist_ok=True)
    partial.write_text("")
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for row in pool.map(one, jobs):
            rows.append(row)
            with open(partial, "a") as f:
                f.write(json.dumps(row) + "\n")
            print(f"{row['robot']} {row['task']} {row['method']} {row['mode']}: {row['status']} "
                  f"(wall {row['wall_time_s']:.1f} s, cpu {row['cpu_time_s']:.1f} s)", file=sys.stderr, flush=True)
    Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")
    partial.unlink()
    print(tables(rows))


if __name__ == "__main__":
    main()
