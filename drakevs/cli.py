"""The drakevs command line: run, compare, report, sweep, diagram, demo.

Bad input ends with one line on stderr naming the problem and exit status 2; nothing is left behind as if whole.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from drakevs.config import POSE_MODES, ROBOTS, VISION_MODES, RunConfig
from drakevs.core.features import INTERACTION_CHOICES
from drakevs.core.law import METHODS

EXIT_BAD_INPUT = 2


class UsageError(ValueError):
    """Input the user can fix: reported in one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage block
        raise UsageError(message)


def _float_pair(text: str):
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers 'DU,DV', got {text!r}") from None
    return (a, b)


def _occlusion(text: str):
    """'K:T0:T1' -> (point index from 0, t0, t1); K counts from 1 like P1..PN and the log's u1, v1."""
    try:
        k, t0, t1 = text.split(":")
        k, t0, t1 = int(k), float(t0), float(t1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'K:T0:T1' (point from 1, seconds), got {text!r}") from None
    if k < 1:
        raise argparse.ArgumentTypeError(f"occluded point counts from 1, got {k}")
    return (k - 1, t0, t1)


def _pose_row(text: str):
    try:
        row = tuple(float(x) for x in text.split(","))
    except ValueError:
        row = ()
    if len(row) != 6:
        raise argparse.ArgumentTypeError(f"expected a pose row 'TX,TY,TZ,R,P,Y' (m, rad), got {text!r}")
    return row


def _add_run_options(p: argparse.ArgumentParser, method: bool = True) -> None:
    p.add_argument("--task", default="seed2", help="seed1, seed2 or a task file (.yaml)")
    if method:
        p.add_argument("--method", help=f"one of {', '.join(METHODS)} (default hybrid, or the task file's)")
    p.add_argument("--robot", help=f"one of {', '.join(ROBOTS)} (default free, or the task file's)")
    p.add_argument("--gain", type=float, help="μ of the law (default 0.5)")
    p.add_argument("--duration", type=float, help="simulated seconds (default 20)")
    p.add_argument("--period", type=float, help="control period in s (default 0.02)")
    p.add_argument("--interaction", help=f"interaction matrix: {', '.join(INTERACTION_CHOICES)}")
    p.add_argument("--vision", help=f"{', '.join(VISION_MODES)} (default ideal)")
    p.add_argument("--pose", help=f"pose estimate: {', '.join(POSE_MODES)} (default ground-truth)")
    p.add_argument("--depth-scale", type=float, help="depth estimates = true depths x this factor")
    p.add_argument("--focal-scale", type=float, help="controller's focal length = true x this factor")
    p.add_argument("--principal-offset", type=_float_pair, help="controller's principal point error 'DU,DV' px")
    faults = p.add_argument_group("faults (issue 8)")
    faults.add_argument("--pixel-noise", type=float, metavar="PX", help="Gaussian pixel noise σ in px")
    faults.add_argument("--latency", type=int, metavar="K", help="the twist reaches the robot K periods late")
    faults.add_argument("--occlude", type=_occlusion, action="append", metavar="K:T0:T1",
                        help="hide point K (from 1) for T0 <= t < T1 s; repeatable")
    faults.add_argument("--hand-eye", type=_pose_row, metavar="ROW",
                        help="camera mount error: pose row 'TX,TY,TZ,R,P,Y' of the modelled camera in the true one")
    faults.add_argument("--seed", type=int, help="seed of the injected noise (default 0)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="drakevs", description="Visual servo control on Drake: IBVS, PBVS, 2.5D, "
                     "Kermorgant-Chaumette 2011 and the weighted 2D/3D hybrid of Abdul Hafez.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("run", help="one method on one task")
    _add_run_options(p)
    p.add_argument("--out", type=Path, help="write log.csv and result.json here")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--meshcat", action="store_true", help="replay the run in Meshcat on localhost (Ctrl-C ends)")
    p.add_argument("--html", type=Path, metavar="FILE", help="write a self-contained 3D replay page of the run")

    p = sub.add_parser("compare", help="every method on one task: figures and metrics table")
    _add_run_options(p, method=False)
    p.add_argument("--methods", default=",".join(METHODS), help="comma-separated methods (default: all)")
    p.add_argument("--out", type=Path, required=True)

    p = sub.add_parser("report", help="stability report of one run")
    _add_run_options(p)
    p.add_argument("--out", type=Path, required=True)

    p = sub.add_parser("diagram", help="the closed loop's block diagram as .dot and .svg")
    _add_run_options(p)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--max-depth", type=int, default=1, help="levels of nested diagrams to expand (default 1)")
    p.add_argument("--loggers", action="store_true", help="also draw the log sinks")

    p = sub.add_parser("sweep", help="every (task, method) pair of a campaign; resumable; success table")
    p.add_argument("--tasks", default="canonical", help="canonical | seed | random:N[:SEED] | FILE.yaml")
    p.add_argument("--methods", default=",".join(METHODS), help="comma-separated methods (default: all)")
    p.add_argument("--robot", default="free", help=f"one of {', '.join(ROBOTS)}")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--scheduler", help="address of an existing Dask distributed scheduler (tcp://host:port)")
    p.add_argument("--engine", default="diagram", help="diagram (Drake simulation) or batch (vectorised, free camera)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")

    p = sub.add_parser("demo", help="the main job: both seed tasks, every method, figures, tables")
    p.add_argument("--out", type=Path, default=Path("drakevs-results"))
    p.add_argument("--robot", default="free", help=f"one of {', '.join(ROBOTS)}")
    return parser


def config_from_args(args, method: str | None = None) -> RunConfig:
    """RunConfig defaults, then a task file's `run:` section, then the command line's options."""
    base = RunConfig()
    task_name = getattr(args, "task", None)
    if task_name and task_name.endswith((".yaml", ".yml")):
        from drakevs.scenarios.files import load_run_file
        base = base.replace(**load_run_file(task_name)[1])
    changes = {k: getattr(args, k) for k in ("robot", "gain", "duration", "period", "interaction", "vision", "pose")
               if getattr(args, k, None) is not None}
    chosen_method = method or getattr(args, "method", None)
    if chosen_method is not None:
        changes["method"] = chosen_method
    est = {}
    for arg, name in (("depth_scale", "depth_scale"), ("focal_scale", "focal_scale"),
                      ("principal_offset", "principal_offset_px")):
        if getattr(args, arg, None) is not None:
            est[name] = getattr(args, arg)
    faults = {}
    for arg, name in (("pixel_noise", "pixel_noise_px"), ("latency", "latency_steps"), ("occlude", "occlusions"),
                      ("hand_eye", "hand_eye"), ("seed", "seed")):
        if getattr(args, arg, None) is not None:
            faults[name] = getattr(args, arg)
    if est:
        changes["estimation"] = dataclasses.replace(base.estimation, **est)
    if faults:
        changes["faults"] = dataclasses.replace(base.faults, **faults)
    return base.replace(**changes)


def _task(name: str):
    from drakevs.scenarios.tasks import get_task
    return get_task(name)


def cmd_run(args) -> int:
    from drakevs.runner import run
    config = config_from_args(args)
    task = _task(args.task)
    if args.meshcat:
        from drakevs.replay import serve_live
        result, _ = serve_live(task, lambda: run(task, config))
    else:
        result = run(task, config)
    if args.out:
        result.write(args.out)
    if args.html:
        from drakevs.replay import write_replay_html
        write_replay_html(task, result, args.html)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        m = result.metrics
        print(f"{result.task} / {result.method} / {result.robot}: {result.status}"
              f"{' (' + result.message + ')' if result.message else ''}; "
              f"final pixel error {m['final_pixel_error_px']:.3g} px, path {m['path_length_m']:.3f} m, "
              f"retreat {m['camera_retreat_m']:.3f} m, min border {m['min_border_distance_px']:.1f} px, "
              f"wall {result.wall_time_s:.2f} s")
        for note in result.notes:
            print(f"note: {note}")
    return 0 if result.status != "error" else 1


def cmd_compare(args) -> int:
    from drakevs.compare import compare
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    configs = [config_from_args(args, method=m) for m in methods]
    compare(_task(args.task), configs, args.out, progress=True)
    return 0


def cmd_report(args) -> int:
    from drakevs.report import make_report
    make_report(_task(args.task), config_from_args(args), args.out)
    print(f"report written to {args.out}/report.md and report.html")
    return 0


def cmd_diagram(args) -> int:
    from drakevs.diagrams import write_diagram
    dot_path, svg_path = write_diagram(_task(args.task), config_from_args(args), args.out,
                                       max_depth=args.max_depth, loggers=args.loggers)
    print(f"diagram written to {dot_path} and {svg_path}")
    return 0


def cmd_sweep(args) -> int:
    from drakevs.sweep import format_summary, sweep_from_args
    summary = sweep_from_args(args)
    print(format_summary(summary))
    return 0


def cmd_demo(args) -> int:
    from drakevs.compare import demo
    demo(args.out, robot=args.robot)
    return 0


COMMANDS = {"run": cmd_run, "compare": cmd_compare, "report": cmd_report, "diagram": cmd_diagram,
            "sweep": cmd_sweep, "demo": cmd_demo}


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except (UsageError, ValueError, FileNotFoundError) as err:
        message = err.args[0] if err.args else str(err)
        print(f"drakevs: error: {message}".splitlines()[0], file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("drakevs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
