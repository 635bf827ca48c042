"""Real-time factor of a whole `drakevs run --vision rendered --pose pnp`, and where each control period goes.

    python3 tests/benchmarks/bench_rendered_loop.py [--task seed2] [--method hybrid] [--robot free|iiwa]
        [--rate 50 30] [--renderer vtk gl] [--duration 20] [--repeats 3]

Each run is ``drakevs.runner.run`` (build with the desired view's render, the simulation, metrics and stability
analysis: everything a user waits for). Reported per configuration, best of `repeats` (and the median): the
wall-clock RTF, the CPU RTF (sim time / CPU time of the process, all threads: on a shared machine the wall
figure depends on the load, the CPU one much less), and the period's profile in CPU ms per control period:
render (evaluating the camera's colour image), detection (marker search + fault model), PnP (every solve), the
rest of the simulation (Python blocks, Drake), then build and post-run analysis spread over the periods.
drakevs renders in the calling thread (LP_NUM_THREADS=0) unless LP_NUM_THREADS is set; older trees used Mesa's default.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import fields
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import drakevs.runner as runner  # noqa: E402
import drakevs.systems.image_feature_extractor as ife  # noqa: E402
import drakevs.systems.pnp_pose_estimator as pnp  # noqa: E402
from drakevs.config import RunConfig  # noqa: E402
from drakevs.scenarios.tasks import seed_task  # noqa: E402


class Timers:
    """CPU seconds and calls of the instrumented stages of one run."""

    def __init__(self):
        self.cpu = {}
        self.calls = {}

    def wrap(self, name, fn):
        def timed(*args, **kwargs):
            c0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0
                self.calls[name] = self.calls.get(name, 0) + 1
        return timed


# (module, function name, stage): the instrumented calls (older trees: measure_image instead of the tracked one).
DETECT = "measure_image_tracked" if hasattr(ife, "measure_image_tracked") else "measure_image"
STAGES = ((ife.ImageFeatureExtractor, "_detect", "render+detect"), (ife, DETECT, "detect"), (pnp, "track_pose", "pnp"),
          (runner, "build_closed_loop", "build"))


def once(task, config):
    timers = Timers()
    saved = [getattr(owner, name) for owner, name, _ in STAGES]
    for (owner, name, stage), fn in zip(STAGES, saved):
        setattr(owner, name, timers.wrap(stage, fn))
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        result = runner.run(task, config)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    finally:
        for (owner, name, _), fn in zip(STAGES, saved):
            setattr(owner, name, fn)
    return result, wall, cpu, timers


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="seed2")
    ap.add_argument("--method", default="hybrid")
    ap.add_argument("--robot", default="free", choices=("free", "iiwa"))
    ap.add_argument("--rate", type=float, nargs="+", default=[50.0, 30.0], help="control rates (Hz)")
    ap.add_argument("--renderer", nargs="+", default=["vtk", "gl"],
                    help="render engines, each in its own process is best (VTK after GL in one process warns)")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    task = seed_task(args.task)
    print(f"{args.method} on {args.task}, {args.robot} camera, rendered + PnP, {args.duration:g} s simulated, "
          f"best of {args.repeats} (median)")
    for renderer in args.renderer:
        for rate in args.rate:
            extra = {"renderer": renderer} if "renderer" in {f.name for f in fields(RunConfig)} else {}
            config = RunConfig(method=args.method, robot=args.robot, vision="rendered", pose="pnp",
                               period=1.0 / rate, duration=args.duration, **extra)
            runs = [once(task, config) for _ in range(args.repeats)]
            walls = [r[1] for r in runs]
            cpus = [r[2] for r in runs]
            result, _, cpu, timers = min(runs, key=lambda r: r[2])
            sim = result.sim_time_s
            periods = round(sim * rate) + 1
            ms = {k: 1e3 * v / periods for k, v in timers.cpu.items()}
            render = ms.get("render+detect", 0.0) - ms.get("detect", 0.0)
            sim_cpu = 1e3 * (cpu - timers.cpu.get("build", 0.0)) / periods  # simulation + analysis
            print(f"{renderer:4s} {rate:4.0f} Hz {result.status:10s} RTF wall {sim / min(walls):5.2f} "
                  f"(median {sim / statistics.median(walls):5.2f})  RTF cpu {sim / min(cpus):5.2f} "
                  f"(median {sim / statistics.median(cpus):5.2f})  CPU per period {1e3 * cpu / periods:5.2f} ms: "
                  f"render {render:5.2f}, detect {ms.get('detect', 0.0):5.2f}, "
                  f"pnp {ms.get('pnp', 0.0):5.2f} ({timers.calls.get('pnp', 0) / periods:.1f} solves), "
                  f"other sim+analysis {sim_cpu - render - ms.get('detect', 0.0) - ms.get('pnp', 0.0):5.2f}, "
                  f"build {ms.get('build', 0.0):5.2f}", flush=True)


if __name__ == "__main__":
    main()
