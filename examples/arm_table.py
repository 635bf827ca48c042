"""Every method on both seed tasks on an arm (default the bundled UR5e): the table of
examples/measurements/library.md (status, min joint margin, final pixel error, min border distance).
    python examples/arm_table.py [--robot ur5e|iiwa|ROBOT.yaml] [--methods a,b] [--duration S]
"""
import argparse

from drakevs.compare import status_label
from drakevs.config import RunConfig
from drakevs.core.law import METHODS
from drakevs.runner import run
from drakevs.scenarios import seed_task


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="ur5e", help="ur5e, iiwa, or a robot description file (default ur5e)")
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated methods (default: all)")
    parser.add_argument("--tasks", default="seed1,seed2", help="comma-separated tasks (default seed1,seed2)")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated time, s (default 20)")
    args = parser.parse_args(argv)
    print("| task | method | status | min joint margin (rad) | final pixel error (px) | min border (px) | "
          "conv. time (s) |")
    print("|---|---|---|---|---|---|---|")
    results = []
    for task in args.tasks.split(","):
        for method in args.methods.split(","):
            r = run(seed_task(task), RunConfig(method=method, robot=args.robot, duration=args.duration))
            m = r.metrics
            t = m["convergence_time_s"]
            print(f"| {task} | {method} | {status_label(r.status, m).replace('_', ' ')} | "
                  f"{m['min_joint_margin_rad']:.3f} | {m['final_pixel_error_px']:.3g} | "
                  f"{m['min_border_distance_px']:.1f} | {'–' if t is None else f'{t:.2f}'} |", flush=True)
            results.append(r)
    return results


if __name__ == "__main__":
    main()
