"""The stability analysis of one run (SPEC §6): where Ĵ⁺J > 0 holds along the trajectory, and by how much.

    python3 examples/stability_report.py --out stability --depth-scale 1.5
Writes report.md, report.html and stability.json (plus the run's log.csv and result.json) into --out.
"""
import argparse
from pathlib import Path

from drakevs.config import Estimation, RunConfig
from drakevs.scenarios import get_task


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("stability"))
    parser.add_argument("--task", default="seed2", help="seed1, seed2 or a .yaml task file")
    parser.add_argument("--method", default="hybrid")
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--depth-scale", type=float, default=1.0, help="depth estimates = true depths x this")
    args = parser.parse_args(argv)
    try:
        from drakevs.report import make_report
    except ImportError:
        raise SystemExit("this drakevs has no drakevs.report module (stability reports)") from None
    config = RunConfig(method=args.method, duration=args.duration,
                       estimation=Estimation(depth_scale=args.depth_scale))
    out = make_report(get_task(args.task), config, args.out)
    print(f"report in {args.out}/report.md and {args.out}/report.html")
    return out


if __name__ == "__main__":
    main()
