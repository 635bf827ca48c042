"""Where a control period of the diagram goes: every Python callback of drakevs' systems counted and timed.

Run: OPENBLAS_NUM_THREADS=1 python tests/benchmarks/profile_diagram_callbacks.py [--method hybrid] [--task seed2]

Builds the closed loop of `task` (free camera, the run's defaults but the method) with each callback method of
drakevs' LeafSystems (output and cache calcs, update events) wrapped in a counter and a timer, simulates
duration + one period once untimed (compiles, warms up) and once timed, and prints per control period: how often
each callback ran and its exclusive time (µs, the callbacks it caused through port Evals subtracted; Drake's
work between them stays in the caller's figure). The wrappers add about 1 µs a callback, so the AdvanceTo
figure printed is above bench_control_law.py's. Nothing here is used by the package.
"""
from __future__ import annotations

import argparse
import collections
import functools
import time

from pydrake.systems.analysis import Simulator

import drakevs.systems as systems
from drakevs.config import RunConfig
from drakevs.loop import build_closed_loop
from drakevs.robots.free_camera import FreeFlyingCamera
from drakevs.scenarios import get_task

CALLBACK_PREFIXES = ("_calc", "_update", "_advance", "_measure_visible", "_copy")


def wrap_callbacks(classes, counts, times):
    """Replace each callback method of `classes` (before any instance is built: ports bind them) with a timed one."""
    stack = []

    def wrap(key, function):
        @functools.wraps(function)
        def timed(*args):
            stack.append(0)
            t0 = time.perf_counter_ns()
            result = function(*args)
            elapsed = time.perf_counter_ns() - t0
            inner = stack.pop()
            times[key] += elapsed - inner
            if stack:
                stack[-1] += elapsed
            counts[key] += 1
            return result
        return timed

    for cls in classes:
        for name, function in list(vars(cls).items()):
            if callable(function) and name.startswith(CALLBACK_PREFIXES):
                setattr(cls, name, wrap(f"{cls.__name__}.{name}", function))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", default="hybrid")
    parser.add_argument("--task", default="seed2")
    args = parser.parse_args()
    counts, times = collections.Counter(), collections.Counter()
    wrap_callbacks([getattr(systems, name) for name in systems.__all__] + [FreeFlyingCamera], counts, times)
    task, config = get_task(args.task), RunConfig(method=args.method)

    def simulate():
        loop = build_closed_loop(task, config)
        simulator = Simulator(loop.diagram)
        simulator.Initialize()
        t0 = time.perf_counter()
        simulator.AdvanceTo(config.duration + config.period)
        return time.perf_counter() - t0

    simulate()
    counts.clear()
    times.clear()
    wall = simulate()
    periods = int(round(config.duration / config.period)) + 1
    for key in sorted(counts, key=lambda k: -times[k]):
        print(f"{key:45s} {counts[key] / periods:5.2f} per period {times[key] / counts[key] / 1e3:7.2f} us each")
    print(f"{sum(counts.values()) / periods:.2f} callbacks per period, {sum(times.values()) / periods / 1e3:.1f} us "
          f"in them (exclusive); AdvanceTo {wall / periods * 1e6:.1f} us per period")


if __name__ == "__main__":
    main()
