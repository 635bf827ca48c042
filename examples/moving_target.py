"""Servo onto a moving target (examples/moving_target.yaml): the object slides and turns for 10 s, then stops.

Prints, for each method: status, the tracking error while the target moves (the largest mean pixel error and
camera-to-goal distance over the second half of the motion) and the final errors against the moved goal.
    python examples/moving_target.py [--methods hybrid,pbvs] [--duration S]
"""
import argparse
from pathlib import Path

from drakevs.config import RunConfig
from drakevs.core.law import METHODS
from drakevs.runner import run
from drakevs.scenarios import get_task

TASK_FILE = Path(__file__).resolve().parent / "moving_target.yaml"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated methods (default: all)")
    parser.add_argument("--duration", type=float, default=25.0, help="simulated time, s (default 25)")
    args = parser.parse_args(argv)
    task = get_task(str(TASK_FILE))
    print("| method | status | tracking error (px) | tracking error (m) | final pixel error (px) | "
          "final position error (m) |")
    print("|---|---|---|---|---|---|")
    results = []
    for method in args.methods.split(","):
        r = run(task, RunConfig(method=method, duration=args.duration))
        m = r.metrics
        print(f"| {method} | {r.status} | {m['tracking_error_px']:.1f} | {m['tracking_error_m']:.3f} | "
              f"{m['final_pixel_error_px']:.3f} | {m['final_position_error_m']:.1e} |")
        results.append(r)
    return results


if __name__ == "__main__":
    main()
