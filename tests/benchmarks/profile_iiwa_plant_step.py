"""CPU time per plant step of the iiwa closed loop, for a sampling profiler.

    OPENBLAS_NUM_THREADS=1 python3 tests/benchmarks/profile_iiwa_plant_step.py [PLANT_STEP_S] [SIMULATED_S]
    perf record -e cpu-clock -F 1000 -g python3 tests/benchmarks/profile_iiwa_plant_step.py 1e-3 10
    perf report --children --sort sym -g none        # shares inside drake::systems::Simulator::AdvanceTo

seed2, pbvs, on the plant with that time step (default 1 ms); builds, initialises, runs 0.1 s, then times the
next SIMULATED_S seconds (default 1) and prints the CPU per simulated second and per plant step.
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from drakevs.config import RunConfig  # noqa: E402
from drakevs.loop import build_closed_loop  # noqa: E402
from drakevs.runner import make_simulator  # noqa: E402
from drakevs.scenarios import seed_task  # noqa: E402
from drakevs.scenarios.placement import place_for_iiwa  # noqa: E402

step = float(sys.argv[1]) if len(sys.argv) > 1 else 1e-3
duration = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
config = RunConfig(method="pbvs", robot="iiwa", plant_time_step=step)
loop = build_closed_loop(place_for_iiwa(seed_task("seed2")), config)
simulator = make_simulator(loop)
simulator.Initialize()
simulator.AdvanceTo(0.1)
c0 = time.process_time()
simulator.AdvanceTo(0.1 + duration)
cpu = time.process_time() - c0
print(f"plant step {step:g} s: {cpu / duration:.3f} s CPU per simulated s, "
      f"{1e6 * cpu * step / duration:.1f} us per plant step" if step > 0 else f"{cpu / duration:.3f} s CPU per s")
