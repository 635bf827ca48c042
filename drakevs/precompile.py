"""Compiling drakevs's numba code before a command needs it, in processes side by side (one per core).

numba compiles each function the first time a process calls it and caches the result beside the source
(drakevs.core.jit). On a fresh install, a command's first run is mostly that compilation, in one process: the
diagram's step, the stability analysis and the constrained law one after the other. `ahead(groups)` runs each group
of the parts below in a process of its own, all groups at once, and waits for them; the command then loads the
compiled code from the cache. A marker beside core.jit's stamp of the compiled sources records the parts done, so
this happens once for each version of the sources. A part that fails changes nothing: whatever it did not compile,
the command compiles itself, as it would without this.

Run: python -m drakevs.precompile PART [PART ...]   (in one process, in turn; each prints its time)
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _step(method: str) -> None:
    """ControlStep as the diagram's blocks call it: weights_one and law_one at B = 1 (the methods without
    constraints), or the batch calls (weights_batch, law_batch) free and on a robot (the constrained laws)."""
    from drakevs.core.camera import normalize
    from drakevs.core.se3 import inverse
    from drakevs.core.step import ControlStep
    from drakevs.scenarios.tasks import seed_task
    task = seed_task("seed2")
    pixels_des, Z_des = task.view(task.X_WC_desired)
    X = task.X_WC_desired.copy()
    X[:3, 3] += [0.01, -0.02, 0.03]
    pixels, Z = task.view(X)
    X_CdesC = inverse(task.X_WC_desired) @ X
    xy, visibility = normalize(pixels, task.intrinsics), np.ones((1, task.n_points))

    def control_step(joint_limits):
        return ControlStep(method, normalize(pixels_des, task.intrinsics)[None], Z_des[None],
                           intrinsics=task.intrinsics, segment_start=task.X_CdesC_initial[None, :3, 3],
                           length_scale=task.scale, joint_limits=joint_limits)

    step = control_step(None)
    if not step.constrained:
        out = np.zeros(step.size + 2)
        step.weights_one(pixels.ravel(), visibility[0], X_CdesC[:3, 3].copy(), None, out)
        step.law_one(xy.ravel(), Z, X_CdesC, out[:-2].copy())
        return
    w, _ = step.weights(pixels[None], visibility, X_CdesC[None, :3, 3])
    step.law(xy[None], Z[None], X_CdesC[None], w, visibility=visibility)
    step, q = control_step(np.array([[-1.0] * 7, [1.0] * 7])), np.zeros((1, 7))  # on a robot
    w, _ = step.weights(pixels[None], visibility, X_CdesC[None, :3, 3], q)
    step.law(xy[None], Z[None], X_CdesC[None], w, visibility=visibility, joint_positions=q,
             joint_velocity_map=np.zeros((1, 7, 6)))


def _stability(method: str) -> None:
    """The runner's stability analysis of a run's log (runner.analyse_run), on a made-up log of three steps."""
    from drakevs.batch import _to_run_log
    from drakevs.config import RunConfig
    from drakevs.core.camera import normalize
    from drakevs.core.se3 import inverse
    from drakevs.runner import analyse_run
    from drakevs.scenarios.tasks import seed_task
    task = seed_task("seed2")
    n = task.n_points
    pixels, Z = task.view(task.X_WC_initial)
    X_CdesC = inverse(task.X_WC_desired) @ task.X_WC_initial
    rows = [dict(t=0.02 * k, p=task.X_WC_initial[:3, 3], R=task.X_WC_initial[:3, :3], pixels=pixels,
                 V=np.full(6, 0.01), lambdas=np.array([0.5, 0.5]), error_norm=1.0,
                 features=normalize(pixels, task.intrinsics), depths=Z, visible=np.ones(n, dtype=bool),
                 w=np.ones(3 * n + 6), X_CdesC=np.concatenate([X_CdesC[:3, 3], X_CdesC[:3, :3].ravel()]),
                 V_applied=np.full(6, 0.01), report=None) for k in range(3)]
    config = RunConfig(method=method)
    analyse_run(task, config, _to_run_log(rows, n, False, False))


def _batch(method: str) -> None:
    """The batch engine's compiled loop for `method`'s kind (the constrained laws' or the others'), with the
    stability evaluation (one specialisation serves it on and off)."""
    from drakevs.batch import evaluate_batch
    from drakevs.config import RunConfig
    from drakevs.scenarios.benchmarks import random_tasks
    evaluate_batch(random_tasks(2, seed=0), RunConfig(method=method, duration=0.2), stability=True)


def _diagram(method: str) -> None:
    """A short seed-2 diagram run: the step, the blocks' own compiled callbacks and the stability analysis."""
    from drakevs.config import RunConfig
    from drakevs.runner import run
    from drakevs.scenarios.tasks import seed_task
    run(seed_task("seed2"), RunConfig(method=method, duration=0.2))


TIMEOUT_S = 1800.0  # a part's process is stopped after this long (a fresh clone's longest part: ~90-170 s)

# name: (function, method). The heaviest compilations, measured on a fresh clone (examples/measurements/
# one_step.md, "Fifteenth session"): step-qp ~120 s, stability ~60 s, batch and batch-qp ~60 s each, step ~25 s.
PARTS = {
    "step": (_step, "hybrid"), "step-qp": (_step, "qp"), "stability": (_stability, "hybrid"),
    "batch": (_batch, "hybrid"), "batch-qp": (_batch, "qp"), "diagram": (_diagram, "hybrid"),
    "diagram-qp": (_diagram, "qp"),
}


def for_runs(methods) -> list[list[str]]:
    """The groups of parts ahead of diagram runs of `methods` (run, compare, demo): the step and the stability
    analysis in one process, the constrained law (if a method has constraints) in another; without it, the two
    apart."""
    from drakevs.core.law import get_method
    if any(get_method(m).constrained for m in methods):
        return [["step-qp"], ["stability", "step"]]
    return [["stability"], ["step"]]


def _marker() -> tuple[Path, str] | None:
    """(the marker's path, its first line for these sources and cache), or None without numba or a stamp."""
    try:
        import numba  # noqa: F401

        from drakevs.core.jit import STAMP  # (its import writes the stamp of the compiled sources)
    except ImportError:  # pragma: no cover - plain Python: nothing to compile
        return None
    if not STAMP.exists():
        return None
    return STAMP.with_name("precompiled.txt"), f"{STAMP.read_text()} {os.environ.get('NUMBA_CACHE_DIR', '')}"


def done_parts() -> set[str]:
    """The parts compiled for the current sources (the marker's)."""
    marker = _marker()
    try:
        lines = marker[0].read_text().splitlines() if marker is not None else []
    except (OSError, UnicodeError):  # none yet, or one that cannot be read
        return set()
    return set(lines[1:]) if lines and lines[0] == marker[1] else set()


def ahead(groups: list[list[str]], say=None) -> bool:
    """Compiles the parts of `groups` not compiled yet, each group in a process of its own, all at once; returns
    whether every part ran. `say(line)` gets what the processes print (None: nothing). Without numba, or where the
    marker cannot be written (a read-only install), nothing is done and False returned."""
    marker = _marker()
    done = done_parts()
    groups = [[p for p in group if p not in done] for group in groups]
    groups = [group for group in groups if group]
    if marker is None or not groups:
        return marker is not None
    try:
        marker[0].write_text("\n".join([marker[1], *sorted(done)]) + "\n")
    except OSError:
        return False
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")])))
    processes = []
    try:
        for group in groups:
            processes.append(subprocess.Popen([sys.executable, "-m", "drakevs.precompile", *group], env=env,
                                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    except OSError as err:  # no process to be had: the command compiles for itself
        if say:
            say(f"precompile: no process started ({err})")
    ran = []
    for group, process in zip(groups, processes):
        try:
            output, _ = process.communicate(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            output, _ = process.communicate()
        lines = output.strip().splitlines()
        if process.returncode == 0:
            ran += group
        else:
            lines = [f"precompile {' '.join(group)} failed (exit {process.returncode}); its last lines:", *lines[-15:]]
        for line in lines if say else ():
            say(line)
    if done_parts() == done:  # no one else changed the marker meanwhile
        try:
            marker[0].write_text("\n".join([marker[1], *sorted(done | set(ran))]) + "\n")
        except OSError:  # pragma: no cover
            pass
    return len(ran) == sum(map(len, groups))


def ahead_of_runs(methods, announce=None) -> None:
    """ahead(for_runs(methods)) if a part of it is not compiled yet, after `announce(line)` (None: silently): what
    the command line does before its first diagram runs. The environment variable DRAKEVS_PRECOMPILE=0 turns it
    off (each process then compiles what it calls, in turn)."""
    groups = for_runs(methods)
    if os.environ.get("DRAKEVS_PRECOMPILE") == "0" or _marker() is None \
            or done_parts() >= {part for group in groups for part in group}:
        return
    if announce is not None:
        announce("compiling drakevs's numba code in two processes, once for this version of drakevs "
                 "(1-4 minutes; the compiled code is cached) ...")
    ahead(groups)


def main(names: list[str]) -> int:
    unknown = [name for name in names if name not in PARTS]
    if not names or unknown:
        print(f"usage: python -m drakevs.precompile PART [PART ...], PART one of {', '.join(PARTS)}; got "
              f"{' '.join(unknown) or 'none'}", file=sys.stderr)
        return 2
    for name in names:
        start = time.perf_counter()
        function, method = PARTS[name]
        function(method)
        print(f"precompile {name}: {time.perf_counter() - start:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
