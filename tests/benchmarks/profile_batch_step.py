"""Where a task-step of the batch engine goes: the compiled loop timed with one piece of the step left out.

Run: OPENBLAS_NUM_THREADS=1 python tests/benchmarks/profile_batch_step.py [--method hybrid] [--tasks 3000]
     [--variants all,law_once,...] [--repeats 3]

numba gives perf no symbols, so this compiles variants of the loop instead: the source of
`batch._free_camera_steps` (and of the step's `_weights_one`, `_stack_into` it inlines) with one edit, compiled
as the project compiles it (core.jit: fused multiply-adds, no reference counting), and timed on
`_FreeCameraBatch.advance()` alone (the Python around the loop is not included), in CPU ns per task-step. The
state still evolves under every variant, so the task-steps stay comparable; a piece's cost is the difference to
`all`. A task's steps form one chain of dependent operations, so a piece on that chain costs its latency, and
pieces off it may cost nothing. Nothing here is used by the package.
"""
from __future__ import annotations

import argparse
import inspect
import textwrap
import time

import numba
import numpy as np

import drakevs.batch as batch
import drakevs.core.step as step
from drakevs.config import RunConfig
from drakevs.core.jit import COMPILE_OPTIONS
from drakevs.scenarios.benchmarks import random_tasks

_LAW = "            status, law[6] = _law_one("
_WEIGHTS = "            w[size], w[size + 1] = _weights_one("
# name: (function, text, replacement)
VARIANTS = {
    "all": (),
    # the same loop compiled here rather than loaded from numba's cache
    "recompiled": ("_free_camera_steps", "            if move:", "            if move:"),
    "law_once": ("_free_camera_steps", _LAW, "            if k == 0: status, law[6] = _law_one("),
    "weights_once": ("_free_camera_steps", _WEIGHTS, "            if k == 0: w[size], w[size + 1] = _weights_one("),
    "no_stop_rule": ("_free_camera_steps", "            reason, seen = stop_reason(",
                     "            reason, seen = RUNNING, n\n                if k < 0: reason, seen = stop_reason("),
    "no_metrics": ("_free_camera_steps", "            accumulate_one(acc[b]",
                   "            if k < 0: accumulate_one(acc[b]"),
    "camera_frozen": ("_free_camera_steps", "            if move:", "            if move and k < 0:"),
    "theta_u_frozen": ("_stack_into", "theta_u_into(X, tu)", "1.0 + 0.0 * X[0, 0]"),
    # qp, hybrid-qp: neither the check of the unconstrained twist nor the constrained solve (as if no row ever bound)
    "no_constrained_solve": ("_law_one", "        if not (full_rank and unconstrained_optimum_holds(",
                             "        if math.isnan(gain) and not (full_rank and unconstrained_optimum_holds("),
    # qp, hybrid-qp: only the check (where it fails, the unconstrained twist is kept and the solve not called)
    "check_only": ("_law_one", "            bits = constrained_solve(",
                   "            if math.isnan(gain): bits = constrained_solve("),
}


def _compiled(function: str, text: str, replacement: str):
    """The batch loop with `text` replaced in `function`'s source (the step's inlined callees recompiled too)."""
    options = COMPILE_OPTIONS
    inline = lambda f=None, **kw: (lambda g: numba.njit(**options, **kw)(g)) if f is None else numba.njit(**options)(f)
    step_globals = dict(step.__dict__, njit=inline)
    for name in ("_stack_into", "_weights_one", "_law_one"):
        source = textwrap.dedent(inspect.getsource(getattr(step, name).py_func))
        source = source.replace("inline=True", "inline='always'")
        if name == function:
            assert text in source, text
            source = source.replace(text, replacement)
        exec(compile(source, f"<{name}>", "exec"), step_globals)
    loop_globals = dict(batch.__dict__, _law_one=step_globals["_law_one"], _weights_one=step_globals["_weights_one"])
    source = textwrap.dedent(inspect.getsource(batch._free_camera_steps))
    if function == "_free_camera_steps":
        assert text in source, text
        source = source.replace(text, replacement)
    exec(compile(source, "<_free_camera_steps>", "exec"), loop_globals)
    return numba.njit(**options, _nrt=False)(loop_globals["_free_camera_steps"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", default="hybrid")
    ap.add_argument("--tasks", type=int, default=3000)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    tasks = random_tasks(args.tasks, seed=0)
    config = RunConfig(method=args.method, duration=args.duration)
    original = batch._steps
    try:
        for name in args.variants.split(","):
            batch._steps = _compiled(*VARIANTS[name]) if VARIANTS[name] else original
            batch.evaluate_batch(tasks[:2], config, stability=False)  # compiles the variant
            best = np.inf
            for _ in range(args.repeats):
                loop = batch._FreeCameraBatch(tasks, config, False, False, None, 1)
                start = time.process_time()
                loop.advance()
                cpu = time.process_time() - start
                steps = int(np.where(loop.stop[:, 0] == batch.RUNNING, loop.n_steps, loop.stop[:, 1]).sum())
                best = min(best, cpu / steps)
            print(f"{args.method} {name:15s} {best * 1e9:6.0f} ns per task-step", flush=True)
    finally:
        batch._steps = original


if __name__ == "__main__":
    main()
