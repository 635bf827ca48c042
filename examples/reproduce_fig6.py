"""Abdul Hafez, Fig. 6: task 2 (Cartesian path) with PBVS, 2.5D and the hybrid law.

Writes image_trajectories.png (PBVS pushes a point out of the image) and camera_path.png (the hybrid keeps near
the straight line), plus velocities, weights and metrics.md, into --out.   python3 examples/reproduce_fig6.py --out fig6
"""
import argparse
from pathlib import Path

from drakevs.compare import compare
from drakevs.config import RunConfig
from drakevs.scenarios.tasks import seed_task

METHODS = ("pbvs", "2.5d", "hybrid")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("fig6"))
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    args = parser.parse_args(argv)
    results = compare(seed_task("seed2"), [RunConfig(method=m, duration=args.duration) for m in METHODS],
                      args.out, progress=True)
    for r in results:
        m = r.metrics
        print(f"{r.method:8s} {r.status:14s} min border {m['min_border_distance_px']:7.1f} px, "
              f"max path deviation {m['max_path_deviation_m']:.3f} m")
    print(f"figures in {args.out}/image_trajectories.png and {args.out}/camera_path.png")
    return results


if __name__ == "__main__":
    main()
