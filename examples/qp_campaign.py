"""The measurements behind examples/measurements/qp.md: the constrained laws qp and hybrid-qp against pbvs, kc2011
and hybrid. Plain script:

    python examples/qp_campaign.py seeds            # seed tasks on the free camera (margins, path, retreat)
    python examples/qp_campaign.py sweep N OUT       # N random tasks x 5 methods, the sweep's batch engine
    python examples/qp_campaign.py canonical OUT     # the canonical tasks (rotz-180 included), batch engine
    python examples/qp_campaign.py speed [N]         # batch-engine task-steps/s per method (CPU time)
    python examples/qp_campaign.py iiwa              # seed tasks, rotz-180 and two random tasks on the iiwa (diagram)
    python examples/qp_campaign.py iiwa-search [N]   # N random tasks on the iiwa, batch engine: hybrid vs qp
    python examples/qp_campaign.py iiwa-figure OUT.png  # joint margins over time on random-0-00093 (diagram)
    python examples/qp_campaign.py nullspace [--method=M] TASK...  # probe: the arm's self-motion as a 7th variable
    python examples/qp_campaign.py rates             # visibility_rate 1 vs 0.2 on 200 random tasks
    python examples/qp_campaign.py margins [N]       # task by task: slack to the bounds over N random tasks
"""
from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

import numpy as np

from drakevs.batch import evaluate_batch
from drakevs.config import RunConfig
from drakevs.core.constraints import ConstraintParams, visibility_bounds
from drakevs.scenarios import get_task
from drakevs.scenarios.benchmarks import get_task_set, random_tasks

METHODS = ("pbvs", "kc2011", "hybrid", "qp", "hybrid-qp")


def bound_slack(task, log, margin_px: float) -> float:
    """Smallest distance of any point to its own visibility bound over the run (px; < 0: inside the margin)."""
    pixels_des, _ = task.view(task.X_WC_desired)
    b = visibility_bounds(pixels_des, task.intrinsics, margin_px)
    px = log.pixels
    return float(np.nanmin(np.minimum(np.minimum(px[..., 0] - b[:, 0], b[:, 1] - px[..., 0]),
                                      np.minimum(px[..., 1] - b[:, 2], b[:, 3] - px[..., 1]))))


def seeds():
    margin = ConstraintParams().margin_px
    print(f"| task | method | status | path ratio | max deviation (m) | retreat (mm) | min border (px) | "
          f"min slack to the {margin:g} px bounds (px) | conv. time (s) | active steps | relaxed steps |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in ("seed2", "seed1"):
        task = get_task(name)
        for method in METHODS:
            r = evaluate_batch([task], RunConfig(method=method), keep_logs=True, stability=False)[0]
            m = r.metrics
            straight = m["straight_line_distance_m"]
            ratio = f"{m['path_length_m'] / straight:.5f}" if straight > 1e-6 else "— (rotation)"
            print(f"| {name} | {method} | {r.status} | {ratio} | {m['max_path_deviation_m']:.4f} | "
                  f"{1e3 * m['camera_retreat_m']:.2f} | {m['min_border_distance_px']:.2f} | "
                  f"{bound_slack(task, r.log, margin):.3f} | {m['convergence_time_s']} | "
                  f"{m['constraint_active_steps']} | {m['constraint_relaxed_steps']} |")


def _sweep(tasks, out: str):
    from drakevs.sweep import run_sweep
    t0 = time.perf_counter()
    run_sweep(tasks, list(METHODS), robot="free", out_dir=out, engine="batch", progress=False)
    wall = time.perf_counter() - t0
    rows = list(csv.DictReader(open(Path(out) / "runs.csv")))
    print(f"sweep of {len(tasks)} tasks x {len(METHODS)} methods: {wall:.0f} s wall\n")
    print("| method | converged % | features left image % | median path ratio | median conv. time (s) | "
          "relaxed steps (tasks) | active steps (median per task) | min border (px) |")
    print("|---|---|---|---|---|---|---|---|")
    for method in METHODS:
        mine = [r for r in rows if r["method"] == method]
        conv = np.mean([r["status"] == "converged" or r["converged"] == "True" for r in mine]) * 100
        left = np.mean([r["features_left_image"] == "True" for r in mine]) * 100
        ratios = [float(r["path_length_ratio"]) for r in mine if r["path_length_ratio"] not in ("", "None")]
        times = [float(r["convergence_time_s"]) for r in mine if r["convergence_time_s"] not in ("", "None")]
        relaxed = [int(r["constraint_relaxed_steps"]) for r in mine if r["constraint_relaxed_steps"] not in ("", "None")]
        active = [int(r["constraint_active_steps"]) for r in mine if r["constraint_active_steps"] not in ("", "None")]
        border = min(float(r["min_border_distance_px"]) for r in mine)
        rel = f"{sum(relaxed)} ({sum(x > 0 for x in relaxed)})" if relaxed else "—"
        act = f"{np.median(active):.0f}" if active else "—"
        print(f"| {method} | {conv:.1f} | {left:.1f} | {np.median(ratios):.4f} | {np.median(times):.2f} | {rel} | "
              f"{act} | {border:.2f} |")
    statuses = {}
    for r in rows:
        statuses.setdefault(r["method"], {}).setdefault(r["status"], 0)
        statuses[r["method"]][r["status"]] += 1
    print("\nstatuses:", statuses)


def speed(n: int = 200):
    tasks = random_tasks(n)
    print("| method | task-steps/s (CPU) | CPU s for the batch |")
    print("|---|---|---|")
    for method in ("pbvs", "hybrid", "qp", "hybrid-qp"):
        config = RunConfig(method=method)
        evaluate_batch(tasks[:2], config, stability=False)  # compiled code loaded
        best = None
        for _ in range(3):
            cpu0 = time.process_time()
            results = evaluate_batch(tasks, config, stability=False)
            cpu = time.process_time() - cpu0
            best = cpu if best is None else min(best, cpu)
        steps = sum(int(round(r.sim_time_s / config.period)) for r in results)
        print(f"| {method} | {steps / best:,.0f} | {best:.2f} |")


def iiwa():
    from drakevs.robots.iiwa import Q_LOWER, Q_UPPER
    from drakevs.runner import run
    margin = ConstraintParams().joint_margin_rad
    print(f"| task | method | status | min joint margin (rad; configured {margin}) | final position error (m) | "
          "active steps | relaxed steps | max deviation (m) | min border (px) |")
    print("|---|---|---|---|---|---|---|---|---|")
    # random-0-00032 and -00093: two of the random tasks where the hybrid ends at a joint limit (iiwa_search)
    named = {t.name: t for t in list(get_task_set("canonical")) + random_tasks(100)}
    for name in ("seed1", "seed2", "rotz-180", "random-0-00032", "random-0-00093"):
        task = get_task(name) if name.startswith("seed") else named[name]
        for method in ("hybrid", "qp", "hybrid-qp"):
            r = run(task, RunConfig(method=method, robot="iiwa"))
            m = r.metrics
            q = r.log.joint_positions
            worst = int(np.argmin(np.min(np.minimum(q - Q_LOWER, Q_UPPER - q), axis=0)))
            print(f"| {name} | {method} | {r.status} | {m['min_joint_margin_rad']:.4f} (joint {worst + 1}) | "
                  f"{m['final_position_error_m']:.2e} | {m['constraint_active_steps']} | "
                  f"{m['constraint_relaxed_steps']} | {m['max_path_deviation_m']:.4f} | "
                  f"{m['min_border_distance_px']:.2f} |", flush=True)


def iiwa_search(n: int = 200):
    """The batch engine on the iiwa over n random tasks: where the hybrid ends at a joint limit, what qp and
    hybrid-qp do (status, min joint margin)."""
    from drakevs.arm_batch import evaluate_arm_batch
    tasks = random_tasks(n)
    res = {}
    for method in ("hybrid", "qp", "hybrid-qp"):
        cpu0 = time.process_time()
        res[method] = evaluate_arm_batch(tasks, RunConfig(method=method, robot="iiwa"), stability=False)
        statuses = [r.status for r in res[method]]
        print(f"{method}: {dict((s, statuses.count(s)) for s in sorted(set(statuses)))} "
              f"({time.process_time() - cpu0:.0f} s CPU)", flush=True)
    print("\n| task | hybrid | qp | hybrid-qp |\n|---|---|---|---|")
    for i, task in enumerate(tasks):
        if res["hybrid"][i].status == "joint_limit":
            cell = [f"{res[m][i].status}, {res[m][i].metrics['min_joint_margin_rad']:.4f} rad" for m in res]
            print(f"| {task.name} | " + " | ".join(cell) + " |")


def iiwa_figure(out: str, name: str = "random-0-00093"):
    """Each method's smallest joint margin over time on a task where the hybrid ends at a joint limit."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from drakevs.plots import METHOD_COLORS
    from drakevs.robots.iiwa import Q_LOWER, Q_UPPER
    from drakevs.runner import run
    task = random_tasks(int(name.rsplit("-", 1)[1]) + 1)[-1]
    margin = ConstraintParams().joint_margin_rad
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    for method in ("hybrid", "qp", "hybrid-qp"):
        r = run(task, RunConfig(method=method, robot="iiwa"))
        q = r.log.joint_positions
        per_joint = np.minimum(q - Q_LOWER, Q_UPPER - q)
        label = f"{method}: {r.status}, min {r.metrics['min_joint_margin_rad']:.3f} rad"
        ax.plot(r.log.t, per_joint.min(axis=1), color=METHOD_COLORS[method], label=label)
        bx.semilogy(r.log.t, np.maximum(r.log.error_norm, 1e-12), color=METHOD_COLORS[method], label=method)
    ax.axhline(margin, color="k", ls="--", lw=1, label=f"configured margin {margin} rad")
    ax.axhline(0.0, color="r", lw=1, label="joint limit")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("smallest joint margin (rad)")
    ax.set_title(f"{name} on the iiwa: distance of the nearest joint to its limit")
    ax.legend(fontsize=8)
    bx.set_xlabel("t (s)")
    bx.set_ylabel("‖e‖ (the law's error norm)")
    bx.set_title("error norm")
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def nullspace(names, method: str = "qp", eps: float = 1e-4, duration: float = 20.0):
    """A probe of a joint-space formulation (not a method of the package): qp on a kinematic iiwa (q ← q + h q̇,
    no joint loop), the decision variables [V; ζ] with q̇ = P V + n ζ, n the unit null vector of the camera
    Jacobian (the arm's self-motion, which leaves the camera still), ζ costing eps·ζ² and entering the joint rows.
    Without an active joint row ζ = 0 and V is the method's (qp or hybrid-qp). Prints, per task, the outcome with
    and without ζ, and the smallest joint margin over the run."""
    from drakevs.arm_batch import initial_joints
    from drakevs.core.camera import normalize
    from drakevs.core.constraints import constraint_rows, n_constraint_rows
    from drakevs.core.kinematics import camera_kinematics
    from drakevs.core.qp import solve_qp
    from drakevs.core.se3 import inverse
    from drakevs.core.step import ControlStep, stack
    from drakevs.robots.iiwa import IIWA14, Q_LOWER, Q_UPPER, V_LIMIT
    from drakevs.scenarios.placement import place_for_iiwa
    named = {t.name: t for t in list(get_task_set("canonical")) + random_tasks(200)}
    c, h, mu = ConstraintParams(), 0.02, 0.5
    chain = IIWA14.chain()
    for name in names:
        task = place_for_iiwa(named[name])
        K = task.intrinsics
        pix_des, Z_des = task.view(task.X_WC_desired)
        xy_des = normalize(pix_des, K)
        n = len(xy_des)
        step = ControlStep(method, xy_des[None], Z_des[None], intrinsics=K, gain=mu, length_scale=task.scale)
        bounds = visibility_bounds(pix_des, K, c.margin_px)
        lo, hi = Q_LOWER + c.joint_margin_rad, Q_UPPER - c.joint_margin_rad
        k = n_constraint_rows(n, 7)
        X_WR, X_CdesW = inverse(task.X_RW), inverse(task.X_WC_desired)
        for self_motion in (False, True):
            q = initial_joints(task)[0].copy()
            smallest = np.inf
            warm = np.zeros(k, dtype=np.int64)
            outcome = "timeout"
            for it in range(int(round(duration / h))):
                X_RC, J = camera_kinematics(chain, q)
                X = X_WR @ X_RC
                pix, Z = task.view(X)
                xy = normalize(pix, K)
                X_CdesC = X_CdesW @ X
                if np.linalg.norm(X_CdesC[:3, 3]) < 1e-3 and np.abs(pix - pix_des).max() < 0.5:
                    outcome = f"converged at {it * h:.2f} s"
                    break
                w, _ = step.weights(pix[None], np.ones((1, n)), np.ascontiguousarray(X_CdesC[None, :3, 3]))
                e, Js = stack(xy, Z, xy_des, Z_des, X_CdesC, length_scale=task.scale)
                sel = w[0] != 0
                A, b = w[0][sel][:, None] * Js[sel], mu * w[0][sel] * e[sel]
                P = J.T @ np.linalg.inv(J @ J.T)
                G, hh, soft = np.zeros((k, 6)), np.zeros(k), np.zeros(k)
                constraint_rows(pix, np.ones(n), xy, Z, np.array([K.fx, K.fy]), bounds, h, c.visibility_rate,
                                c.twist_limits(), P, q, lo, hi, V_LIMIT.astype(float), c.joint_rate, G, hh, soft)
                if self_motion:
                    null = np.linalg.svd(J)[2][-1]
                    G7 = np.zeros((k, 7))
                    G7[:, :6] = G
                    r0 = 4 * n + 12
                    G7[r0::4, 6], G7[r0 + 1::4, 6] = h * null, -h * null
                    G7[r0 + 2::4, 6], G7[r0 + 3::4, 6] = null, -null
                    A7 = np.zeros((A.shape[0] + 1, 7))
                    A7[:-1, :6], A7[-1, 6] = A, np.sqrt(eps)
                    res = solve_qp(A7, np.append(b, 0.0), G7, hh, soft, warm=warm)
                    qd = P @ res.V[:6] + null * res.V[6]
                else:
                    res = solve_qp(A, b, G, hh, soft, warm=warm)
                    qd = P @ res.V
                warm = res.active
                q = q + h * qd
                smallest = min(smallest, float(np.min(np.minimum(q - Q_LOWER, Q_UPPER - q))))
            margins = np.minimum(q - Q_LOWER, Q_UPPER - q)
            print(f"{name} {method} {'[V; ζ]' if self_motion else 'V'}: {outcome}, "
                  f"{1e2 * np.linalg.norm(X_CdesC[:3, 3]):.1f} cm from the goal, smallest joint margin {smallest:.7f} "
                  f"rad, final joint margins {np.round(margins, 3)} rad", flush=True)


def rates(n: int = 200):
    tasks = random_tasks(n)
    print("| visibility_rate | method | converged % | left image % | median path ratio | median conv. time (s) | "
          "relaxed steps |")
    print("|---|---|---|---|---|---|---|")
    for rate in (1.0, 0.2):
        for method in ("qp", "hybrid-qp"):
            res = evaluate_batch(tasks, RunConfig(method=method, constraints=ConstraintParams(visibility_rate=rate)),
                                 stability=False)
            m = [r.metrics for r in res]
            ratios = [x["path_length_m"] / x["straight_line_distance_m"] for x in m]
            times = [x["convergence_time_s"] for x in m if x["convergence_time_s"] is not None]
            print(f"| {rate} | {method} | {100 * np.mean([r.status == 'converged' for r in res]):.1f} | "
                  f"{100 * np.mean([x['features_left_image'] for x in m]):.1f} | {np.median(ratios):.4f} | "
                  f"{np.median(times):.2f} | {sum(x['constraint_relaxed_steps'] for x in m)} |")


def margins(n: int = 1000, chunk: int = 100):
    """Per task, the smallest slack of any point to its own bound over the run: never negative for tasks that
    start outside the margin band; for the others, how long the barrier takes to bring the point back."""
    margin = ConstraintParams().margin_px
    tasks = random_tasks(n)
    for method in ("qp", "hybrid-qp"):
        worst_outside, got_worse, recovery, n_outside = np.inf, 0, [], 0
        for c in range(0, n, chunk):
            part = tasks[c:c + chunk]
            for task, r in zip(part, evaluate_batch(part, RunConfig(method=method), keep_logs=True,
                                                    stability=False)):
                b = visibility_bounds(task.view(task.X_WC_desired)[0], task.intrinsics, margin)
                px = r.log.pixels
                slack = np.minimum(np.minimum(px[..., 0] - b[:, 0], b[:, 1] - px[..., 0]),
                                   np.minimum(px[..., 1] - b[:, 2], b[:, 3] - px[..., 1])).min(axis=1)
                if slack[0] >= 0:
                    n_outside += 1
                    worst_outside = min(worst_outside, slack.min())
                else:
                    got_worse += slack.min() < slack[0] - 1e-9
                    back = np.flatnonzero(slack >= 0)
                    recovery.append(back[0] * r.log.t[1] if back.size else np.inf)
        print(f"{method}: {n_outside} tasks start outside the {margin:g} px band, min slack over their runs "
              f"{worst_outside:.4f} px; {n - n_outside} start inside: slack ever below its start value in "
              f"{got_worse}, back at the bounds after {np.median(recovery):.2f} s (median), {np.max(recovery):.2f} s "
              "(max)", flush=True)


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "seeds"
    if what == "seeds":
        seeds()
    elif what == "sweep":
        _sweep(random_tasks(int(sys.argv[2])), sys.argv[3])
    elif what == "canonical":
        _sweep(get_task_set("canonical"), sys.argv[2])
    elif what == "speed":
        speed(int(sys.argv[2]) if len(sys.argv) > 2 else 200)
    elif what == "iiwa":
        iiwa()
    elif what == "iiwa-search":
        iiwa_search(int(sys.argv[2]) if len(sys.argv) > 2 else 200)
    elif what == "iiwa-figure":
        iiwa_figure(sys.argv[2])
    elif what == "nullspace":
        args = sys.argv[2:]
        method = next((a.split("=", 1)[1] for a in args if a.startswith("--method=")), "qp")
        nullspace([a for a in args if not a.startswith("--method=")], method)
    elif what == "rates":
        rates()
    elif what == "margins":
        margins(int(sys.argv[2]) if len(sys.argv) > 2 else 1000)
    else:
        raise SystemExit(__doc__)
