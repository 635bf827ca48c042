"""Speed of the per-step QP of the constrained laws. Plain script: python tests/benchmarks/bench_qp.py

The problems are the ones `qp` meets on seed task 2 (6 points): the PBVS objective ‖J V + μ e‖² over the pose
rows and the 24 visibility rows (4 per point, 40 px margin), with and without the 12 twist-bound rows, at every
control instant of the PBVS run (the constraint binds where PBVS would push P5 out; elsewhere nothing is active).
Each instant is solved by:

- core.qp (compiled, warm-started from the previous instant's active set, and cold),
- Drake's MathematicalProgram with OsqpSolver (warm-started from the previous solution through the initial
  guess) and with ClarabelSolver (no warm start in Drake's interface), the program built once and its cost and
  constraint coefficients updated in place at each instant (the fastest way through MathematicalProgram).

Reports the median and 90th percentile of single solves in µs (perf_counter_ns, the Python call included; best of
`--repeat` passes), the median over the instants with an active constraint, the CPU time per solve over a whole
pass (process_time, the loop's Python included), the largest difference from core.qp's twist over the instants
every solver solved, and how many instants a solver failed (infeasible: core.qp relaxes those).
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
import statistics
import time

import numpy as np

from drakevs.batch import evaluate_batch
from drakevs.config import RunConfig
from drakevs.core.camera import normalize
from drakevs.core.constraints import (ConstraintParams, constraint_rows, n_constraint_rows, objective_rows,
                                      visibility_bounds)
from drakevs.core.features import RowLayout
from drakevs.core.step import stack as feature_stack
from drakevs.core.qp import QP_RELAXED, qp_scratch_size, solve_least_squares_qp
from drakevs.runner import poses_from_vectors
from drakevs.scenarios import seed_task


def seed2_problems(twist_bounds: bool, params: ConstraintParams = ConstraintParams(margin_px=40.0)):
    """(A, b, G, h, soft) of every control instant of PBVS on seed 2."""
    task = seed_task("seed2")
    config = RunConfig(method="pbvs")
    result = evaluate_batch([task], config, keep_logs=True, stability=False)[0]
    log = result.log
    intr = task.intrinsics
    pixels_des, Z_des = task.view(task.X_WC_desired)
    xy_des = normalize(pixels_des, intr)
    bounds = visibility_bounds(pixels_des, intr, params.margin_px)
    p, R = poses_from_vectors(log.X_CdesC_estimate)
    n = task.n_points
    pose = RowLayout(n).pose
    focal = np.array([intr.fx, intr.fy])
    limits = np.array([0.3] * 3 + [0.3] * 3) if twist_bounds else params.twist_limits()
    k = n_constraint_rows(n)
    none = np.zeros(0)
    problems = []
    for step in range(log.n_steps):
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R[step], p[step]
        e, J = feature_stack(log.features[step], log.depth_estimates[step], xy_des, Z_des, X)
        w = np.ones(6)
        A, b = np.empty((6, 6)), np.empty(6)
        objective_rows(np.ascontiguousarray(e[pose]), np.ascontiguousarray(J[pose]), w, config.gain, A, b)
        G, h, soft = np.empty((k, 6)), np.empty(k), np.empty(k)
        pixels = log.features[step] * focal + intr.center
        constraint_rows(pixels, np.ones(n), log.features[step], log.depth_estimates[step], focal, bounds,
                        config.period, params.visibility_rate, limits, np.zeros((0, 6)), none, none, none, none,
                        params.joint_rate, G, h, soft)
        problems.append((A, b, G, h, soft))
    return problems


# Tolerances: OSQP's defaults (1e-3) leave errors of ~1e-3 in V; these are tight yet met on every instant.
DRAKE_OPTIONS = {"osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": 1, "max_iter": 20000},
                 "clarabel": {}}


@contextlib.contextmanager
def _quiet_stdout():
    """OSQP prints from C to the process's stdout ("Polishing not needed ..."): send fd 1 to /dev/null."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def time_core(problems, warm_start: bool, penalty=1e6):
    k = problems[0][2].shape[0]
    warm = np.zeros(k, dtype=np.int64)
    V, lam = np.empty(6), np.empty(k)
    scratch = np.empty(qp_scratch_size(max(p[0].shape[0] for p in problems), 6, k))
    out, times, active, relaxed = [], [], [], 0
    cpu0 = time.process_time()
    for A, b, G, h, soft in problems:
        if not warm_start:
            warm[:] = 0
        t0 = time.perf_counter_ns()
        status, _, _ = solve_least_squares_qp(A, b, G, h, soft, penalty, warm, V, lam, scratch)
        times.append(time.perf_counter_ns() - t0)
        relaxed += bool(status & QP_RELAXED)
        out.append(V.copy())
        active.append(int(warm.sum()))
    return np.array(out), np.array(times) / 1e3, (time.process_time() - cpu0) / len(problems) * 1e6, active, relaxed


def time_drake(problems, solver_name: str, tolerances=None):
    from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions

    solver = OsqpSolver() if solver_name == "osqp" else ClarabelSolver()
    options = SolverOptions()
    for key, value in (DRAKE_OPTIONS[solver_name] if tolerances is None else tolerances).items():
        options.SetOption(solver.solver_id(), key, value)
    A, b, G, h, _ = problems[0]
    rows = np.isfinite(h)
    prog = MathematicalProgram()
    V = prog.NewContinuousVariables(6, "V")
    cost = prog.AddQuadraticCost(A.T @ A, A.T @ b, V, is_convex=True)
    constraint = prog.AddLinearConstraint(G[rows], np.full(rows.sum(), -np.inf), h[rows], V)
    guess = np.full(6, np.nan)
    out, times, failures = [], [], 0
    cpu0 = time.process_time()
    for A, b, G, h, _ in problems:
        t0 = time.perf_counter_ns()
        cost.evaluator().UpdateCoefficients(A.T @ A, A.T @ b)
        constraint.evaluator().UpdateCoefficients(G[rows], np.full(rows.sum(), -np.inf), h[rows])
        result = solver.Solve(prog, guess if solver_name == "osqp" else None, options)
        x = result.GetSolution(V)
        times.append(time.perf_counter_ns() - t0)
        if not result.is_success():
            failures += 1
            x = np.full(6, np.nan)
        guess = x if np.all(np.isfinite(x)) else np.full(6, np.nan)
        out.append(x)
    return np.array(out), np.array(times) / 1e3, (time.process_time() - cpu0) / len(problems) * 1e6, failures


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="passes over the problems; the best is reported")
    args = parser.parse_args()
    for twist_bounds in (False, True):
        problems = seed2_problems(twist_bounds)
        print(f"\nseed2, 6 points, {len(problems)} control instants, 24 visibility rows"
              + (" + 12 twist bounds (|v|, |w| <= 0.3)" if twist_bounds else ""))
        reference, _, _, active, relaxed = time_core(problems, True)
        n_active = sum(a > 0 for a in active)
        print(f"  instants with an active constraint: {n_active}; infeasible (core.qp relaxed them, Drake's "
              f"solvers report failure): {relaxed}")
        print(f"  {'solver':34s} {'median µs':>10s} {'p90 µs':>8s} {'active med':>10s} {'cpu µs':>7s} "
              f"{'max |dV|':>9s} {'failed':>6s}")
        rows = [("core.qp, warm start", lambda: time_core(problems, True)[:3] + (0,)),
                ("core.qp, cold", lambda: time_core(problems, False)[:3] + (0,)),
                ("MathematicalProgram + OSQP (warm)", lambda: time_drake(problems, "osqp")),
                ("MathematicalProgram + Clarabel", lambda: time_drake(problems, "clarabel"))]
        mask = np.array([a > 0 for a in active])
        for name, fn in rows:
            best = None
            for _ in range(args.repeat):
                with _quiet_stdout():
                    V, times, cpu, failures = fn()
                if best is None or statistics.median(times) < statistics.median(best[1]):
                    best = (V, times, cpu, failures)
            V, times, cpu, failures = best
            ok = np.all(np.isfinite(V), axis=1)
            active_median = statistics.median(times[mask]) if mask.any() else float("nan")
            print(f"  {name:34s} {statistics.median(times):10.2f} {np.percentile(times, 90):8.2f} "
                  f"{active_median:10.2f} {cpu:7.2f} {np.abs(V[ok] - reference[ok]).max():9.1e} {failures:6d}")


if __name__ == "__main__":
    main()
