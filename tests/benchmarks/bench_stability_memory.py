"""Peak RSS and CPU time of the stability analysis of a 1000-point free-camera run (the streamed accumulator).

    python tests/benchmarks/bench_stability_memory.py make   # run the task once (~13 s CPU), pickle its log
    python tests/benchmarks/bench_stability_memory.py new    # analyse the pickled log in a fresh process

Task: seed1 with 1000 random object points (a disc of radius 0.25 m, ±0.1 m deep), ibvs, depths x 1.3, 20 s.
The numbers before the streamed analysis were measured at commit f91fafb with its core/stability.py
(examples/measurements/stability.md).
"""
import pickle
import resource
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

LOG = Path(tempfile.gettempdir()) / "drakevs_bench_log1000.pkl"


def task1000():
    from drakevs.scenarios import seed_task
    rng = np.random.default_rng(0)
    r = 0.25 * np.sqrt(rng.uniform(size=1000))
    a = rng.uniform(0, 2 * np.pi, 1000)
    points = np.column_stack([r * np.cos(a), r * np.sin(a), rng.uniform(-0.1, 0.1, 1000)])
    return replace(seed_task("seed1"), name="seed1-1000pts", points_O=points)


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(mode: str) -> None:
    if mode == "make":
        from drakevs.config import Estimation, RunConfig
        from drakevs.runner import run
        task, config = task1000(), RunConfig(method="ibvs", estimation=Estimation(depth_scale=1.3))
        cpu = time.process_time()
        result = run(task, config)
        print(f"run: {result.status}, CPU {time.process_time() - cpu:.1f} s, peak RSS {peak_rss_mb():.0f} MB")
        LOG.write_bytes(pickle.dumps((task, config, result.log)))
        return
    from drakevs.runner import analyse_run
    task, config, log = pickle.loads(LOG.read_bytes())
    before = peak_rss_mb()
    cpu = time.process_time()
    acc = analyse_run(task, config, log, keep_series=True)
    print(f"analysis of {log.n_steps} steps x {3 * task.n_points + 6} rows: CPU {time.process_time() - cpu:.2f} s, "
          f"peak RSS {peak_rss_mb():.0f} MB ({before:.0f} MB with the log loaded), min eig "
          f"{acc.metrics(0)['min_stability_eig']}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "new")
