"""Abdul Hafez, Fig. 5: task 1 (camera retreat) with IBVS, 2.5D and the hybrid law.

Writes image_trajectories.png (the points in the image) and velocity_screw.png (v, ω of the camera), plus the
camera path, weights and metrics.md, into --out.   python3 examples/reproduce_fig5.py --out fig5
"""
import argparse
from pathlib import Path

from drakevs.compare import compare
from drakevs.config import RunConfig
from drakevs.scenarios.tasks import seed_task

METHODS = ("ibvs", "2.5d", "hybrid")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("fig5"))
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    args = parser.parse_args(argv)
    results = compare(seed_task("seed1"), [RunConfig(method=m, duration=args.duration) for m in METHODS],
                      args.out, progress=True)
    for r in results:
        print(f"{r.method:8s} {r.status:10s} camera retreat {r.metrics['camera_retreat_m']:.3f} m")
    print(f"figures in {args.out}/image_trajectories.png and {args.out}/velocity_screw.png")
    return results


if __name__ == "__main__":
    main()
