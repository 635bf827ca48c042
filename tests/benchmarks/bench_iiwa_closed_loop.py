"""Real-time factor of the full iiwa closed loop (vision chain, controller, TwistToJoints, joint loop).

    python3 tests/benchmarks/bench_iiwa_closed_loop.py [--task seed2] [--methods pbvs ibvs] [--repeats 3]
        [--omega 200]

Each run is ``drakevs.runner.run(seed_task(task), RunConfig(method=M, robot='iiwa'))``; the RTF is
sim_time / wall_time of the whole run (build and IK included). Other processes share the CPU, so
each method is repeated and the best is reported.
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from drakevs.config import RunConfig  # noqa: E402
from drakevs.robots import iiwa  # noqa: E402
from drakevs.runner import run  # noqa: E402
from drakevs.scenarios import seed_task  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="seed2")
    parser.add_argument("--methods", nargs="+", default=["pbvs", "ibvs", "hybrid"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--omega", type=float, default=None, help="joint-loop natural frequency (rad/s)")
    args = parser.parse_args()
    if args.omega is not None:
        iiwa.add_iiwa_station = functools.partial(iiwa.add_iiwa_station, omega=args.omega)
    omega = args.omega if args.omega is not None else iiwa.DEFAULT_OMEGA
    print(f"task {args.task}, joint loop omega {omega:g} rad/s, best of {args.repeats}")
    for method in args.methods:
        best = None
        for _ in range(args.repeats):
            result = run(seed_task(args.task), RunConfig(method=method, robot="iiwa"))
            if best is None or result.wall_time_s < best.wall_time_s:
                best = result
        rtf = best.sim_time_s / best.wall_time_s
        print(f"{method:12s} {best.status:10s} sim {best.sim_time_s:6.2f} s  wall {best.wall_time_s:6.2f} s"
              f"  RTF {rtf:6.2f}", flush=True)


if __name__ == "__main__":
    main()
