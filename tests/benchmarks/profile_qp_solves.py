"""The constrained laws' per-step pieces, timed on the problems the batch engine meets on random tasks.

Run: OPENBLAS_NUM_THREADS=1 python tests/benchmarks/profile_qp_solves.py [--method qp] [--tasks 100] [--repeats 15]

Each task's logged run is replayed through a B = 1 ControlStep (its twists checked against the log), and the inputs
of every instant are kept: those of the feasibility check of the unconstrained twist (every instant), and, where
that check fails, the rows (written here), the law's L D Lᵀ factor, the unconstrained twist and the warm start.
Then each piece is timed over all of them in a compiled loop built as the batch engine's is (no reference
counting), best of --repeats, in ns per call:

- `meets_every_row` at every instant (the check);
- `constraint_rows` where the check failed (writing the rows);
- `solve_factored_qp` where the check failed, from the instant's warm start (the QP);
- `_on_the_last_row` there (the single-row shortcut the step tries before the QP), and how often it answers.

It also counts the QP's active-set iterations and how often the warm start of one row is already the optimal
active set (the case core.constraints' single-row shortcut answers without the QP). Nothing here is used by the
package.
"""
from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from drakevs.batch import _FreeCameraBatch, evaluate_batch
from drakevs.config import RunConfig
from drakevs.core.constraints import _FX, _FY, _CX, _CY, _PENALTY, _PERIOD, _RATE, _JOINT_RATE, _TWIST, \
    constraint_rows, meets_every_row
from drakevs.core.qp import qp_scratch_size, solve_factored_qp
try:  # (absent before d5dde04: this script also times older revisions, PYTHONPATH=<a worktree of one>)
    from drakevs.core.constraints import _on_the_last_row
except ImportError:
    _on_the_last_row = None
from drakevs.core.step import LAW_COLUMNS_CONSTRAINED
from drakevs.scenarios.benchmarks import random_tasks


def capture(method: str, n_tasks: int) -> dict:
    """The inputs of every instant (check) and of every failed check (rows, QP), as arrays."""
    tasks = random_tasks(n_tasks, seed=0)
    no_joints = (np.zeros(0), np.zeros((0, 6)), np.zeros((3, 0)))  # q, P, q_limits on the free camera
    config = RunConfig(method=method, duration=2.0)
    checks, solves = {name: [] for name in ("xy", "Z", "seen", "bounds", "V")}, \
        {name: [] for name in ("xy", "Z", "seen", "bounds", "F", "V", "G", "h", "soft", "warm")}
    for task, result in zip(tasks, evaluate_batch(tasks, config, keep_logs=True, stability=False)):
        step = _FreeCameraBatch([task], config, False, False, None, 1).step
        log, k, R, shared = result.log, step.warm.shape[1], len(step.rows), step.qp_shared
        out = np.zeros((1, LAW_COLUMNS_CONSTRAINED))
        for i in range(len(log.t)):
            X = np.eye(4)
            X[:3, 3], X[:3, :3] = log.X_CdesC_estimate[i, :3], log.X_CdesC_estimate[i, 3:].reshape(3, 3)
            warm = step.warm[0].copy()
            seen = log.visible[i].astype(float)
            step.law_into(log.features[i][None], log.depth_estimates[i][None], X[None], log.row_weights[i][None],
                          out, visibility=seen[None])
            assert np.allclose(out[0, :6], log.V_C[i], rtol=0, atol=1e-12)
            V = -config.gain * step.work[R + 12]  # the unconstrained twist (the law's L D Lᵀ solve)
            inputs = dict(xy=log.features[i], Z=log.depth_estimates[i], seen=seen, bounds=step.bounds[0], V=V)
            for name, value in inputs.items():
                checks[name].append(np.array(value))
            if not meets_every_row(V, inputs["xy"], inputs["Z"], seen, inputs["bounds"], shared, *no_joints):
                G, h, soft = np.zeros((k, 6)), np.zeros(k), np.zeros(k)
                _rows((inputs["xy"][None], inputs["Z"][None], seen[None], inputs["bounds"][None]), shared,
                      *no_joints, np.zeros((len(seen), 2)), G, h, soft, 1)
                inputs.update(F=step.work[R + 6:R + 12], G=G, h=h, soft=soft, warm=warm)
                for name in solves:
                    solves[name].append(np.array(inputs[name]))
    stack = lambda d: {name: np.ascontiguousarray(np.array(v)) for name, v in d.items()}
    return dict(checks=stack(checks), solves=stack(solves), shared=shared.copy())


@numba.njit(_nrt=False)
def _checks(c, shared, q, P, q_limits, out, repeats):
    for _ in range(repeats):
        for i in range(c[0].shape[0]):
            out[i] = meets_every_row(c[4][i], c[0][i], c[1][i], c[2][i], c[3][i], shared, q, P, q_limits)


@numba.njit(_nrt=False)
def _rows(s, shared, q, P, q_limits, pixels, G, h, soft, repeats):
    for _ in range(repeats):
        for i in range(s[0].shape[0]):
            for j in range(pixels.shape[0]):
                pixels[j, 0] = shared[_FX] * s[0][i, j, 0] + shared[_CX]
                pixels[j, 1] = shared[_FY] * s[0][i, j, 1] + shared[_CY]
            constraint_rows(pixels, s[2][i], s[0][i], s[1][i], shared[_FX:_FY + 1], s[3][i], shared[_PERIOD],
                            shared[_RATE], shared[_TWIST:_TWIST + 6], P, q, q_limits[0], q_limits[1], q_limits[2],
                            shared[_JOINT_RATE], G, h, soft)


@numba.njit(_nrt=False)
def _load(p, warm0, V0, warm, V):
    """warm, V = warm0[p], V0[p]."""
    for j in range(warm.shape[0]):
        warm[j] = warm0[p, j]
    for c in range(V.shape[0]):
        V[c] = V0[p, c]


@numba.njit(_nrt=False)
def _solves(F, V0, G, h, soft, warm0, penalty, warm, V, lam, scratch, iterations, optimal_warm, repeats):
    for _ in range(repeats):
        for p in range(F.shape[0]):
            _load(p, warm0, V0, warm, V)
            status, _, iterations[p] = solve_factored_qp(F[p], G[p], h[p], soft[p], penalty, warm, V, lam, scratch)
            same = status == 0
            for j in range(warm.shape[0]):
                same = same and warm[j] == warm0[p, j]
            optimal_warm[p] = same


@numba.njit(_nrt=False)
def _shortcuts(s, F, V0, warm0, shared, q, P, q_limits, warm, g, x, V, V_row, answered, repeats):
    for _ in range(repeats):
        for p in range(F.shape[0]):
            _load(p, warm0, V0, warm, V)
            answered[p] = _on_the_last_row(V, F[p], s[0][p], s[1][p], s[2][p], s[3][p], shared, q, P, q_limits,
                                           warm, g, x, V_row)


def best_ns(run, calls: int, repeats: int) -> float:
    run(1)  # compiles
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        run(20)
        best = min(best, time.perf_counter() - start)
    return best / (20 * calls) * 1e9


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", default="qp")
    ap.add_argument("--tasks", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    data = capture(args.method, args.tasks)
    c, s, shared = data["checks"], data["solves"], data["shared"]
    q, P, q_limits = np.zeros(0), np.zeros((0, 6)), np.zeros((3, 0))
    N, n, k = c["V"].shape[0], c["xy"].shape[1], s["h"].shape[1]
    m = s["F"].shape[0]
    print(f"{args.method}: {N} instants of {args.tasks} tasks; the check fails at {m} ({m / N:.1%})")
    passed = np.zeros(N, dtype=np.bool_)
    check_inputs = (c["xy"], c["Z"], c["seen"], c["bounds"], c["V"])
    ns = best_ns(lambda r: _checks(check_inputs, shared, q, P, q_limits, passed, r), N, args.repeats)
    print(f"meets_every_row    {ns:6.0f} ns per instant")
    rows = (np.zeros((n, 2)), np.zeros((k, 6)), np.zeros(k), np.zeros(k))
    row_inputs = (s["xy"], s["Z"], s["seen"], s["bounds"])
    ns = best_ns(lambda r: _rows(row_inputs, shared, q, P, q_limits, *rows, r), m, args.repeats)
    print(f"constraint_rows    {ns:6.0f} ns per failed check")
    iterations, optimal_warm = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.bool_)
    work = (np.zeros(k, dtype=np.int64), np.zeros(6), np.zeros(k), np.zeros(qp_scratch_size(0, 6, k)))
    ns = best_ns(lambda r: _solves(s["F"], s["V"], s["G"], s["h"], s["soft"], s["warm"].astype(np.int64),
                                   float(shared[_PENALTY]), *work, iterations, optimal_warm, r), m, args.repeats)
    print(f"solve_factored_qp  {ns:6.0f} ns per failed check")
    answered = np.zeros(m, dtype=np.bool_)
    scratch = (np.zeros(k, dtype=np.int64),) + tuple(np.zeros(6) for _ in range(4))  # warm, g, x, V, V_row
    shortcut = lambda r: _shortcuts(row_inputs, s["F"], s["V"], s["warm"].astype(np.int64), shared, q, P, q_limits,
                                    *scratch, answered, r)
    ns = np.nan if _on_the_last_row is None else best_ns(shortcut, m, args.repeats)
    print(f"_on_the_last_row   {ns:6.0f} ns per failed check (it answers {answered.mean():.1%} of them)")
    one_row = s["warm"].sum(axis=1) == 1
    optimal = (one_row & optimal_warm).sum() / max(1, one_row.sum())
    print(f"active-set iterations per solve: {np.bincount(iterations).tolist()} (0, 1, ...); warm start of one row: "
          f"{one_row.mean():.1%}, of which already optimal: {optimal:.1%}")


if __name__ == "__main__":
    main()
