"""Real-time factor of the full iiwa closed loop (vision chain, controller, TwistToJoints, joint loop).

    OPENBLAS_NUM_THREADS=1 python3 tests/benchmarks/bench_iiwa_closed_loop.py [--task seed2]
        [--methods pbvs ibvs] [--repeats 5] [--time-step 0 1e-3] [--omega 200]

Each run is ``drakevs.runner.run(seed_task(task), RunConfig(method=M, robot='iiwa'))`` (50 Hz
vision, analytic camera, 20 s simulated); the RTF is sim_time over the whole run's wall time and
over its CPU time (``time.process_time``; build, IK and the run's metrics included), and over
the wall time spent in the Simulator alone (``Result.simulation_wall_s``: the closed loop itself).
``--time-step`` picks the plant (0: continuous, error-controlled RK3; 1e-3: the 1 ms discrete
plant, the default) through ``RunConfig.plant_time_step``. Other processes share the CPU, so each
configuration is repeated and the best of each measure is reported, with the range of the wall
times.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from drakevs.config import DEFAULT_PLANT_TIME_STEP, RunConfig  # noqa: E402
from drakevs.robots import iiwa  # noqa: E402
from drakevs.runner import run  # noqa: E402
from drakevs.scenarios import seed_task  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="seed2")
    parser.add_argument("--methods", nargs="+", default=["pbvs", "ibvs", "hybrid"])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--time-step", nargs="+", type=float, default=[DEFAULT_PLANT_TIME_STEP],
                        help="plant time steps to compare (0: continuous)")
    parser.add_argument("--omega", type=float, default=None, help="joint-loop natural frequency (rad/s)")
    args = parser.parse_args()
    if args.omega is not None:
        iiwa.add_iiwa_station = functools.partial(iiwa.add_iiwa_station, omega=args.omega)
    omega = args.omega if args.omega is not None else iiwa.DEFAULT_OMEGA
    print(f"task {args.task}, joint loop omega {omega:g} rad/s, best of {args.repeats}")
    for time_step in args.time_step:
        plant = "continuous" if time_step == 0 else f"discrete {time_step * 1e3:g} ms"
        for method in args.methods:
            walls, cpus, loops = [], [], []
            for _ in range(args.repeats):
                wall, cpu = time.perf_counter(), time.process_time()
                result = run(seed_task(args.task), RunConfig(method=method, robot="iiwa", plant_time_step=time_step))
                walls.append(time.perf_counter() - wall)
                cpus.append(time.process_time() - cpu)
                loops.append(result.simulation_wall_s)
            sim = result.sim_time_s
            print(f"{plant:16s} {method:12s} {result.status:10s} sim {sim:6.2f} s  "
                  f"wall {min(walls):5.2f} s  RTF {sim / min(walls):6.2f} "
                  f"(range {sim / max(walls):.2f}-{sim / min(walls):.2f}, median {sim / statistics.median(walls):.2f})  "
                  f"cpu {min(cpus):5.2f} s  RTF(cpu) {sim / min(cpus):6.2f}  "
                  f"simulator alone: RTF {sim / min(loops):6.2f} (median {sim / statistics.median(loops):.2f})",
                  flush=True)


if __name__ == "__main__":
    main()
