"""The Python API in about ten lines: a task, a configuration, a run, its metrics, its log, a replay page."""
import argparse
from pathlib import Path

from drakevs.config import RunConfig
from drakevs.replay import write_replay_html
from drakevs.runner import run
from drakevs.scenarios import get_task


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("api_demo"))
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args(argv)

    task = get_task("seed2")                                   # or get_task("my_task.yaml")
    config = RunConfig(method="hybrid", gain=0.5, duration=args.duration)
    result = run(task, config)                                 # builds the Drake diagram and simulates it
    print(result.status, result.metrics["final_pixel_error_px"], result.metrics["max_path_deviation_m"])
    print(result.log.p_WC[-1], result.log.V_C.shape)           # camera path (N, 3), twists (N, 6)
    result.write(args.out)                                     # log.csv and result.json
    write_replay_html(task, result, args.out / "replay.html")  # open in a browser: 3D replay
    return result


if __name__ == "__main__":
    main()
