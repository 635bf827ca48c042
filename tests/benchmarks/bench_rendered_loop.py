"""Real-time factor of the closed loop through rendered images at 30 Hz (issue 5; target >= 1).

    python3 tests/benchmarks/bench_rendered_loop.py [--duration 10] [--robot free|iiwa] [--method hybrid]
                                                    [--task seed2] [--repeats 3]

The loop: RgbdSensor (RenderEngineVtk, 640x480) → ImageFeatureExtractor (one render + detection per period) →
PnpPoseEstimator → weights → controller, period 1/30 s. Building the diagram and the first render (VTK pipeline,
~1 s) are not timed: only Simulator.AdvanceTo. Reports the wall-clock RTF (sim time / wall time) and the CPU RTF
(sim time / CPU time of the process, all threads): on a shared machine the wall figure depends on the load, the
CPU one does not. Run with LP_NUM_THREADS=1 to keep Mesa's llvmpipe on one thread.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


from drakevs.config import RunConfig  # noqa: E402
from drakevs.loop import build_closed_loop  # noqa: E402
from drakevs.runner import make_simulator  # noqa: E402
from drakevs.scenarios.placement import place_for_iiwa  # noqa: E402
from drakevs.scenarios.tasks import seed_task  # noqa: E402

PERIOD = 1.0 / 30.0


def once(task, config, duration):
    loop = build_closed_loop(task, config)
    simulator = make_simulator(loop)
    simulator.Initialize()  # renders the first frame: VTK set-up, not timed
    w0, c0 = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(duration)
    return duration / (time.perf_counter() - w0), duration / (time.process_time() - c0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--robot", default="free", choices=("free", "iiwa"))
    ap.add_argument("--method", default="hybrid")
    ap.add_argument("--task", default="seed2")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    task = seed_task(args.task)
    if args.robot == "iiwa":
        task = place_for_iiwa(task)
    config = RunConfig(method=args.method, robot=args.robot, vision="rendered", pose="pnp", period=PERIOD,
                       duration=args.duration)
    results = [once(task, config, args.duration) for _ in range(args.repeats)]
    wall = max(r[0] for r in results)
    cpu = max(r[1] for r in results)
    print(f"rendered loop, {args.robot} camera, {args.method} on {args.task}, 30 Hz, {args.duration:g} s simulated, "
          f"best of {args.repeats}")
    print(f"real-time factor (wall)  {wall:6.2f}   all: {', '.join(f'{r[0]:.2f}' for r in results)}")
    print(f"real-time factor (CPU)   {cpu:6.2f}   all: {', '.join(f'{r[1]:.2f}' for r in results)}")
    print(f"per control period: {1e3 * PERIOD / wall:.1f} ms wall, {1e3 * PERIOD / cpu:.1f} ms CPU "
          f"(budget {1e3 * PERIOD:.1f} ms)")


if __name__ == "__main__":
    main()
