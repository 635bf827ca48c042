"""Every method on your own task: copy examples/seed2.yaml, edit the poses and points, and pass it here.

    python3 examples/compare_my_task.py --task my_task.yaml --out my_results
The file's `run:` section (gain, period, weights, ...) applies to every method; figures and metrics.md go to --out.
"""
import argparse
from pathlib import Path

from drakevs.compare import compare
from drakevs.config import RunConfig
from drakevs.core.law import METHODS
from drakevs.scenarios.files import load_run_file

HERE = Path(__file__).resolve().parent


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", type=Path, default=HERE / "seed2.yaml", help="a YAML task file")
    parser.add_argument("--out", type=Path, default=Path("my_results"))
    parser.add_argument("--duration", type=float, help="simulated seconds per run (default: the file's, or 20)")
    parser.add_argument("--methods", default=",".join(METHODS))
    args = parser.parse_args(argv)
    task, overrides = load_run_file(args.task)
    overrides.pop("method", None)  # every method, not the file's one
    if args.duration is not None:
        overrides["duration"] = args.duration
    configs = [RunConfig(method=m).replace(**overrides) for m in args.methods.split(",")]
    results = compare(task, configs, args.out, progress=True)
    print((args.out / "metrics.md").read_text())
    return results


if __name__ == "__main__":
    main()
