"""Numbers for examples/measurements/stability.md (issue 4): run `python3 examples/stability_investigations.py [--out FILE.json]`.

1. IBVS on a rotation of π about the optical axis (Chaumette 1998).
2. The depth-estimate factor at which sym(Ĵ_h⁺J_h) > 0 first fails, per seed task and method.
3. The size of the weight-rate term the paper neglects, along the seed runs of the time-varying-weight methods.
"""
from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from drakevs.config import Estimation, RunConfig
from drakevs.core.law import METHODS
from drakevs.core.se3 import make_pose, rot_z
from drakevs.runner import run, stability_of
from drakevs.scenarios.tasks import SEED_TASKS, seed_task, task_from_rows

DOWN = (0.8, 0.6, 0.5, 0.4, 0.3, 0.2, 0.15, 0.1, 0.05)
UP = (1.5, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0)
BISECTIONS = 6


def rotation_pi_task():
    desired = (0.0, -1.7, 0.0, 0.0, 0.0, -1.57)
    task = task_from_rows("rot-pi", desired, desired, description="rotation of π about the optical axis")
    # Rz in the camera frame: the optical axis is the camera's z (world +y for this row).
    return replace(task, X_WC_initial=task.X_WC_desired @ make_pose(rot_z(math.pi), np.zeros(3)))


def investigate_rotation_pi():
    task = rotation_pi_task()
    config = RunConfig(method="ibvs")
    r = run(task, config)
    a = stability_of(task, config, r.log)
    V = r.log.V_C
    k = min(25, V.shape[0])  # first half second
    norm = np.linalg.norm(V[:k], axis=-1)
    z0 = r.log.R_WC[0][:, 2]
    along_axis = (r.log.p_WC - r.log.p_WC[0]) @ z0
    s = a.summary
    return {
        "status": r.status, "message": r.message, "steps": int(r.log.n_steps),
        "t_end_s": float(r.log.t[-1]),
        "vz_share_of_twist_first_0.5s": float(np.min(np.abs(V[:k, 2]) / norm)),
        "max_rotation_rate_first_0.5s": float(np.max(np.linalg.norm(V[:k, 3:], axis=-1))),
        "initial_twist": V[0].tolist(),
        "camera_retreat_m": r.metrics["camera_retreat_m"],
        "displacement_along_initial_axis_end_m": float(along_axis[-1]),
        "final_pixel_error_px": r.metrics["final_pixel_error_px"],
        "min_stability_eig": s["min_stability_eig"], "condition_holds_fraction": s["condition_holds_fraction"],
        "lyapunov_decrease_fraction": s["lyapunov_decrease_fraction"],
        "L_initial": s["L_initial"], "L_final": s["L_final"],
        "condition_number_initial": float(a.condition[0]), "max_condition_number": s["max_condition_number"],
    }


def _fails(task_name, method, c):
    task = seed_task(task_name)
    config = RunConfig(method=method, estimation=Estimation(depth_scale=c))
    r = run(task, config)
    a = stability_of(task, config, r.log)
    bad = ~a.holds
    if not np.any(bad):
        return False, None
    k = int(np.argmax(bad))
    kind = "rank-deficient (points lost)" if a.rank[k] < 6 else "negative eigenvalue"
    return True, {"t_s": float(a.t[k]), "kind": kind, "min_eig": float(np.min(a.min_eig)), "status": r.status}


def depth_threshold(args):
    """First factor below and above 1 at which the condition fails somewhere along the run (grid, then bisection
    in log scale between the last passing and the first failing factor)."""
    task_name, method = args
    out = {}
    for label, grid in (("below", DOWN), ("above", UP)):
        ok = 1.0
        found = None
        for c in grid:
            fail, info = _fails(task_name, method, c)
            if fail:
                found = (c, info)
                break
            ok = c
        if found is None:
            out[label] = {"factor": None, "searched_to": grid[-1]}
            continue
        bad, info = found
        for _ in range(BISECTIONS):
            mid = math.sqrt(ok * bad)
            fail, mid_info = _fails(task_name, method, mid)
            if fail:
                bad, info = mid, mid_info
            else:
                ok = mid
        out[label] = {"factor": round(bad, 4), "last_passing": round(ok, 4), **info}
    return task_name, method, out


def investigate_depth(workers=2):
    jobs = [(t, m) for t in SEED_TASKS for m in METHODS]
    with ProcessPoolExecutor(workers) as pool:
        results = list(pool.map(depth_threshold, jobs))
    return {f"{t}/{m}": out for t, m, out in results}


def investigate_weight_rate():
    out = {}
    for task_name in SEED_TASKS:
        for method in ("hybrid", "hybrid-pbvs", "kc2011"):
            task = seed_task(task_name)
            config = RunConfig(method=method)
            r = run(task, config)
            s = stability_of(task, config, r.log).summary
            out[f"{task_name}/{method}"] = {k: s.get(k) for k in (
                "weight_rate_ratio_median", "weight_rate_ratio_p95", "weight_rate_ratio_max",
                "weight_rate_ratio_max_time_s", "weight_rate_integral_ratio", "weight_rate_dominant_fraction",
                "lyapunov_decrease_fraction", "min_stability_eig")}
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", help="write the numbers as JSON here")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    numbers = {"rotation_pi_ibvs": investigate_rotation_pi(), "weight_rate": investigate_weight_rate(),
               "depth_threshold": investigate_depth(args.workers)}
    text = json.dumps(numbers, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
