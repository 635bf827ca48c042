"""The drakevs command line: run, compare, plot, report, sweep, diagram, demo.

Exit status: 0 done; 2 bad input (one line on stderr naming the option or field and the value, before any work,
nothing written); 1 an internal error ("internal error, please report"; `--debug` shows the traceback) or a run
that ended in `error`; 130 interrupted (Ctrl-C; no partial result files are left).

Adding an option (see `add_run_options` and friends): one `add_argument` with a help text in the function of its
group; if it sets a RunConfig field, one entry in RUN_OPTION_FIELDS (option dest -> dotted field), and
`config_from_args` applies it, after the task file's `run:` section. Raise drakevs.errors.BadInput for input the
user can fix; anything else is reported as an internal error.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import traceback
from pathlib import Path

from drakevs.config import DEFAULT_PLANT_TIME_STEP, DEPTH_MODELS, MAX_DIAGRAM_DEPTH, POSE_MODES, RENDERERS, ROBOTS, \
    VISION_MODES, RunConfig
from drakevs.core.features import INTERACTION_CHOICES
from drakevs.core.law import METHODS
from drakevs.errors import BadInput, one_line, shown, shown_path
from drakevs.outputs import OutputPlan
from drakevs.precompile import ahead_of_runs

EXIT_OK = 0
EXIT_INTERNAL_ERROR = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
INTERNAL_ERROR = "internal error, please report; rerun with --debug for the traceback"
# run --meshcat --rate: 0 (as fast as it goes) or at least this many simulated seconds per wall second (below it
# a short run takes hours, and the wall-clock deadlines of Meshcat's pacing overflow).
MIN_RATE = 1e-3

UsageError = BadInput  # the former name


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)  # '--task' must not silently mean sweep's '--tasks'
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line, not argparse's usage block
        raise BadInput(one_line(message, 300))


# ---------------------------------------------------------------- option values

def _float_pair(text: str):
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers 'DU,DV', got {shown(text)}") from None
    return (a, b)


def _occlusion(text: str):
    """'K:T0:T1' -> (point index K, 0-based as in task files, t0, t1)."""
    try:
        k, t0, t1 = text.split(":")
        k, t0, t1 = int(k), float(t0), float(t1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'K:T0:T1' (point K from 0, seconds), got {shown(text)}") from None
    return (k, t0, t1)


def _pose_row(text: str):
    try:
        row = tuple(float(x) for x in text.split(","))
    except ValueError:
        row = ()
    if len(row) != 6:
        raise argparse.ArgumentTypeError(f"expected a pose row 'TX,TY,TZ,R,P,Y' (m, rad), got {shown(text)}")
    return row


def _path(text: str) -> Path:
    if not text.strip():
        raise argparse.ArgumentTypeError("is empty; give a path")
    return Path(text)


_path.__name__ = "path"


def _count(low: int, high: int | None = None):
    """An option type: an integer in [low, high] (no upper bound if high is None)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {shown(text)}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, got {value}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be at most {high}, got {shown(value)}")
        return value
    parse.__name__ = "integer"
    return parse


def _method_items(text: str) -> list[str]:
    """'a,b,...' (each once, in order) or 'all' (every method); at least one."""
    if text.strip() == "all":
        return list(METHODS)
    items = list(dict.fromkeys(m.strip() for m in text.split(",") if m.strip()))
    if not items:
        raise argparse.ArgumentTypeError(f"no method given; expected some of {', '.join(METHODS)}")
    return items


def _method_list(text: str) -> list[str]:
    """'a,b,...' or 'all' -> method names, each known (BadInput naming the first unknown one)."""
    methods = _method_items(text)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown method {shown(unknown[0])}; expected some of "
                                         f"{', '.join(METHODS)}")
    return methods


def _methods_or_runs(text: str) -> list[str]:
    """compare's list: method names and finished run directories (run --out, or a compare's runs/NN-method/)."""
    from drakevs.run_files import is_run_dir
    items = _method_items(text)
    unknown = [m for m in items if m not in METHODS and not is_run_dir(m)]
    if unknown:
        raise argparse.ArgumentTypeError(f"{shown(unknown[0])} is neither a method ({', '.join(METHODS)}) nor a "
                                         "finished run directory (log.csv, result.json, setup.json)")
    return items


# ---------------------------------------------------------------- option groups

# Options that set a RunConfig field: argparse dest -> dotted field of RunConfig.
RUN_OPTION_FIELDS = {
    "method": "method", "robot": "robot", "gain": "gain", "duration": "duration", "period": "period",
    "interaction": "interaction", "reference_point": "reference_point", "max_control_steps": "max_control_steps",
    "vision": "vision", "pose": "pose", "renderer": "renderer", "plant_time_step": "plant_time_step",
    "depth_scale": "estimation.depth_scale", "focal_scale": "estimation.focal_scale",
    "principal_offset": "estimation.principal_offset_px", "depth": "estimation.depth",
    "fixed_depth": "estimation.fixed_depth_m",
    "pixel_noise": "faults.pixel_noise_px", "latency": "faults.latency_steps", "occlude": "faults.occlusions",
    "hand_eye": "faults.hand_eye", "nan_from": "faults.nan_from_s", "seed": "faults.seed",
    "margin_px": "constraints.margin_px", "visibility_rate": "constraints.visibility_rate",
    "max_linear_speed": "constraints.max_linear_speed", "max_angular_speed": "constraints.max_angular_speed",
    "joint_margin": "constraints.joint_margin_rad",
}


def add_task_option(p) -> None:
    p.add_argument("--task", default="seed2", metavar="TASK",
                   help="seed1, seed2 or a task file (.yaml) (default seed2)")


def add_method_option(p) -> None:
    p.add_argument("--method", metavar="METHOD",
                   help=f"one of {', '.join(METHODS)} (default hybrid, or the task file's)")


def add_robot_option(p, default=None) -> None:
    text = f"(default {default})" if default else "(default free, or the task file's)"
    p.add_argument("--robot", default=default, metavar="ROBOT",
                   help=f"one of {', '.join(ROBOTS)}, or your arm: a robot description (.yaml) or a model file "
                   f"(.urdf, .sdf) {text}")


def add_vision_options(p) -> None:
    p.add_argument("--vision", metavar="MODE", help=f"features from {' or '.join(VISION_MODES)} vision "
                   "(default ideal: the analytic projection)")
    p.add_argument("--pose", metavar="MODE", help=f"pose estimate: {' or '.join(POSE_MODES)} (default ground-truth)")
    p.add_argument("--renderer", metavar="ENGINE",
                   help=f"render engine of rendered vision: {', '.join(RENDERERS)} (default auto: gl when an X "
                   "display or Xvfb is at hand, else vtk)")


def add_robot_plant_option(p) -> None:
    p.add_argument("--plant-time-step", type=float, metavar="S",
                   help=f"the robot plant's time step in s: 0 continuous, else at most period/2 "
                   f"(default {DEFAULT_PLANT_TIME_STEP:g})")


def add_law_options(p) -> None:
    g = p.add_argument_group("control law")
    g.add_argument("--gain", type=float, metavar="MU", help="gain μ of the law, > 0 (default 0.5)")
    g.add_argument("--duration", type=float, metavar="S", help="simulated seconds (default 20)")
    g.add_argument("--period", type=float, metavar="S", help="control period in s (default 0.02)")
    g.add_argument("--interaction", metavar="CHOICE",
                   help=f"depths in the interaction matrix: {', '.join(INTERACTION_CHOICES)} (default current)")
    g.add_argument("--reference-point", type=int, metavar="K",
                   help="the 2.5d method's reference point, 0-based (default 0)")
    g.add_argument("--max-control-steps", type=int, metavar="N",
                   help="refuse a run of more than N control steps, duration / period (default 100000)")


def add_estimation_options(p) -> None:
    g = p.add_argument_group("estimation errors (what the controller believes)")
    g.add_argument("--depth-scale", type=float, metavar="F", help="depth estimates = true depths x F (default 1)")
    g.add_argument("--focal-scale", type=float, metavar="F",
                   help="the controller's focal lengths = true x F (default 1)")
    g.add_argument("--principal-offset", type=_float_pair, metavar="DU,DV",
                   help="the controller's principal point error in px (default 0,0)")
    g.add_argument("--depth", metavar="MODEL", help=f"depth estimates: {', '.join(DEPTH_MODELS)} (default: the "
                   "pose source's, true or pnp; desired = each point's Z*, the classic constant-depth IBVS; "
                   "docs/stability.md)")
    g.add_argument("--fixed-depth", type=float, metavar="M", help="with --depth fixed: the one depth (m) "
                   "the controller assumes for every point")


def add_fault_options(p) -> None:
    g = p.add_argument_group("faults")
    g.add_argument("--pixel-noise", type=float, metavar="PX", help="Gaussian pixel noise σ in px (default 0)")
    g.add_argument("--latency", type=int, metavar="K", help="the twist reaches the robot K periods late (default 0)")
    g.add_argument("--occlude", type=_occlusion, action="append", metavar="K:T0:T1",
                   help="hide point K (0-based, as in task files) for T0 <= t < T1 s; repeatable")
    g.add_argument("--hand-eye", type=_pose_row, metavar="ROW",
                   help="camera mount error: pose row 'TX,TY,TZ,R,P,Y' of the modelled camera in the true one")
    g.add_argument("--nan-from", type=float, metavar="S", help="from S seconds on, point 0's pixel is NaN")
    g.add_argument("--seed", type=int, help="seed of the injected noise (default 0)")


def add_constraint_options(p) -> None:
    g = p.add_argument_group("constraints of the qp and hybrid-qp methods (docs/qp.md)")
    g.add_argument("--margin-px", type=float, metavar="PX",
                   help="every point stays PX inside each image border, or as far as its goal is (default 40)")
    g.add_argument("--visibility-rate", type=float, metavar="G",
                   help="barrier rate in (0, 1]: the distance to a bound shrinks by at most G per period; "
                        "1: one-step prediction (default 0.2)")
    g.add_argument("--max-linear-speed", type=float, metavar="V", help="bound on each |v_i| in m/s (default none)")
    g.add_argument("--max-angular-speed", type=float, metavar="W", help="bound on each |ω_i| in rad/s (default none)")
    g.add_argument("--joint-margin", type=float, metavar="RAD",
                   help="robot runs: joints stay RAD inside their limits (default 0.2)")


def add_run_options(p) -> None:
    """Every option of a run beyond task, method and robot: vision, law, estimation errors, faults, constraints."""
    add_vision_options(p)
    add_robot_plant_option(p)
    add_law_options(p)
    add_estimation_options(p)
    add_fault_options(p)
    add_constraint_options(p)


def _add_common(p) -> None:
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the full traceback of an error")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="drakevs", description="Visual servo control on Drake: IBVS, PBVS, 2.5D, "
                     "Kermorgant-Chaumette 2011 and the weighted 2D/3D hybrid of Abdul Hafez.",
                     epilog="Run 'drakevs COMMAND --help' for a command's options. Exit status: 0 done, "
                     "2 bad input, 1 internal error or a run that ended in error, 130 interrupted.")
    parser.add_argument("--version", action="version", version=f"drakevs {_version()}",
                        help="print the version and exit")
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("run", help="one method on one task")
    add_task_option(p)
    add_method_option(p)
    add_robot_option(p)
    add_run_options(p)
    g = p.add_argument_group("output")
    g.add_argument("--out", type=_path, metavar="DIR", help="write log.csv and result.json into DIR")
    g.add_argument("--json", action="store_true", help="print the result as one JSON object")
    g.add_argument("--meshcat", action="store_true",
                   help="show the run live in Meshcat on localhost while it simulates, with sliders for the gain, "
                        "sigma_d and sigma_r, a button per method and a stop button; closes when the run ends")
    g.add_argument("--keep-open", action="store_true",
                   help="with --meshcat: keep serving the page after the run, until Ctrl-C or its stop button")
    g.add_argument("--rate", type=float, metavar="R",
                   help=f"with --meshcat: simulated seconds per wall second, 0 or at least {MIN_RATE:g} (default 1: "
                        "real time; 0: as fast as it goes)")
    g.add_argument("--html", type=_path, metavar="FILE", help="write a self-contained 3D replay page of the run")
    _add_common(p)

    p = sub.add_parser("compare", help="every method on one task: figures and metrics table")
    add_task_option(p)
    p.add_argument("--methods", type=_methods_or_runs, default=list(METHODS), metavar="M1,M2,...",
                   help="comma-separated methods and finished run directories (read, not rerun), or all "
                   "(default all)")
    add_robot_option(p)
    add_run_options(p)
    p.add_argument("--out", type=_path, required=True, metavar="DIR",
                   help="write the figures, metrics.csv and metrics.md into DIR")
    _add_common(p)

    p = sub.add_parser("plot", help="redraw a finished run's (or compare's) figures from its files")
    p.add_argument("run_dir", type=Path, metavar="DIR",
                   help="a run directory (run --out) or a compare directory (compare --out)")
    p.add_argument("--out", type=Path, metavar="DIR", help="write the figures into DIR (default: into DIR itself)")
    _add_common(p)

    p = sub.add_parser("report", help="stability report of one run")
    add_task_option(p)
    add_method_option(p)
    add_robot_option(p)
    add_run_options(p)
    p.add_argument("--out", type=_path, required=True, metavar="DIR",
                   help="write report.md, report.html, stability.json and the run's log into DIR")
    g = p.add_argument_group("stability map (docs/stability.md)")
    g.add_argument("--map", nargs=2, metavar=("PARAM1", "PARAM2"),
                   help="instead of one run, a grid over two error parameters (depth_scale, focal_scale, "
                        "hand_eye_angle, latency_steps, pixel_noise_px, gain): writes map.csv, map.png, map.md")
    g.add_argument("--grid1", metavar="V,V,...", help="with --map: values of PARAM1 (default: its built-in grid)")
    g.add_argument("--grid2", metavar="V,V,...", help="with --map: values of PARAM2 (default: its built-in grid)")
    g.add_argument("--engine", choices=("diagram", "batch"),
                   help="with --map: what runs each cell (default diagram; batch: free camera, ideal vision, true "
                   "pose only)")
    _add_common(p)

    p = sub.add_parser("diagram", help="the closed loop's block diagram as .dot and .svg")
    add_task_option(p)
    add_method_option(p)
    add_robot_option(p)
    add_vision_options(p)
    p.add_argument("--out", type=_path, required=True, metavar="DIR", help="write the .dot and .svg into DIR")
    p.add_argument("--max-depth", type=_count(0, MAX_DIAGRAM_DEPTH), default=1, metavar="N",
                   help=f"levels of nested diagrams to expand, 0 to {MAX_DIAGRAM_DEPTH} (default 1; a depth past the "
                   "nesting expands every level)")
    p.add_argument("--loggers", action="store_true", help="also draw the log sinks")
    _add_common(p)

    p = sub.add_parser("sweep", help="every (task, method) pair of a campaign; resumable; success table")
    p.add_argument("--tasks", default="canonical", metavar="SPEC",
                   help="canonical | seed | random:N[:SEED] | FILE.yaml, or several joined by commas "
                   "(default canonical)")
    p.add_argument("--methods", type=_method_list, default=list(METHODS), metavar="M1,M2,...",
                   help="comma-separated methods, or all (default all)")
    add_robot_option(p, default="free")
    add_run_options(p)
    g = p.add_argument_group("execution")
    g.add_argument("--out", type=_path, required=True, metavar="DIR",
                   help="write runs.csv, summary.md and summary.csv into DIR; a rerun skips finished runs")
    g.add_argument("--workers", type=_count(1), metavar="K",
                   help="local worker processes (default 1; not with --scheduler)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="address of a running Dask distributed scheduler (tcp://host:port)")
    g.add_argument("--engine", default="diagram", metavar="ENGINE",
                   help="diagram (the Drake simulation, default) or batch (vectorised: free camera, or the "
                   "kinematic iiwa; ideal vision and ground-truth poses)")
    g.add_argument("--quiet", action="store_true", help="no progress lines")
    _add_common(p)

    p = sub.add_parser("demo", help="the main job: both seed tasks, every method, figures, tables")
    p.add_argument("--out", type=_path, default=Path("drakevs-results"), metavar="DIR",
                   help="write seed1/, seed2/, diagram.svg and replay.html into DIR (default drakevs-results)")
    add_robot_option(p, default="free")
    _add_common(p)
    return parser


def _version() -> str:
    import drakevs
    version = getattr(drakevs, "__version__", None)
    if version:
        return version
    try:
        from importlib.metadata import version as installed_version
        return installed_version("drakevs")
    except Exception:  # not installed: a source tree on PYTHONPATH
        return "unknown"


# ---------------------------------------------------------------- from options to a RunConfig

def config_from_args(args, method: str | None = None, file_overrides: dict | None = None) -> RunConfig:
    """RunConfig defaults, then a task file's `run:` section, then the command line's options (RUN_OPTION_FIELDS).

    file_overrides: the `run:` section already read (drakevs.scenarios.files.load_run_file), so that a task file is
    parsed once; None reads it here if --task names a file. Raises BadInput for a value out of range."""
    base = RunConfig()
    if file_overrides is None:
        task_name = getattr(args, "task", None)
        if task_name and str(task_name).endswith((".yaml", ".yml")):
            from drakevs.scenarios.files import load_run_file
            file_overrides = load_run_file(task_name)[1]
    if file_overrides:
        base = base.replace(**file_overrides)
    top, sections = {}, {}
    for dest, path in RUN_OPTION_FIELDS.items():
        value = getattr(args, dest, None)
        if dest == "method" and method is not None:
            value = method
        if value is None:
            continue
        section, _, name = path.rpartition(".")
        if section:
            sections.setdefault(section, {})[name] = value
        else:
            top[name] = value
    for section, given in sections.items():
        top[section] = dataclasses.replace(getattr(base, section), **given)
    return base.replace(**top)


def _say(line: str) -> None:
    print(line, file=sys.stderr)


def _task_and_config(args, methods=(None,)):
    """The task and one RunConfig per method (None: the --method option), checked together before any work;
    a task file is read once."""
    from drakevs.config import check_run
    name = args.task
    if str(name).endswith((".yaml", ".yml")):
        from drakevs.scenarios.files import load_run_file
        task, overrides = load_run_file(name)
    else:
        from drakevs.scenarios import get_task
        task, overrides = get_task(name), {}
    configs = [config_from_args(args, method=m, file_overrides=overrides) for m in methods]
    for config in configs:
        check_run(task, config)
    _refuse_unused_options(args, [c.method for c in configs], [c.robot for c in configs], [c.vision for c in configs])
    return task, configs


# Options of the constrained laws (docs/qp.md): argparse dest -> option.
CONSTRAINT_OPTIONS = {"margin_px": "--margin-px", "visibility_rate": "--visibility-rate",
                      "max_linear_speed": "--max-linear-speed", "max_angular_speed": "--max-angular-speed",
                      "joint_margin": "--joint-margin"}


def _refuse_unused_options(args, methods, robots, visions) -> None:
    """BadInput naming an option given on the command line that none of the runs would use (an option that would
    do nothing is refused, not ignored): --renderer without rendered vision, --plant-time-step on the free camera,
    the constraint options without a constrained method (qp, hybrid-qp), --joint-margin on the free camera.
    methods, robots, visions: those of the runs (RunConfig.method, .robot, .vision), after the task file's
    `run:` section. run --meshcat switches methods live, so there every method counts."""
    from drakevs.core.law import METHODS as METHOD_TABLE
    def given(dest):
        return getattr(args, dest, None) is not None

    if given("renderer") and "rendered" not in visions:
        raise BadInput(f"--renderer {shown(args.renderer)} is only used with --vision rendered (this run's vision "
                       f"is {visions[0] if visions else 'none'})")
    on_arm = any(robot != "free" for robot in robots)
    if given("plant_time_step") and not on_arm:
        raise BadInput(f"--plant-time-step {args.plant_time_step:g} is only used on a robot (--robot iiwa, ur5e or "
                       "your arm); the free camera has no plant step")
    live = bool(getattr(args, "meshcat", False))  # any method may be picked in the page
    constrained = [(m, r) for m, r in zip(methods, robots) if live or METHOD_TABLE[m].constrained]
    for dest, option in CONSTRAINT_OPTIONS.items():
        if given(dest) and not constrained:
            raise BadInput(f"{option} {getattr(args, dest):g} is only used by the constrained methods "
                           f"({', '.join(m for m in METHOD_TABLE if METHOD_TABLE[m].constrained)}); the method here "
                           f"is {', '.join(dict.fromkeys(methods))}")
    if given("joint_margin") and not any(r != "free" for _, r in constrained):
        raise BadInput(f"--joint-margin {args.joint_margin:g} is only used on a robot (--robot iiwa, ur5e or your "
                       "arm); the free camera has no joints")


# ---------------------------------------------------------------- commands

def _same_file(a, b) -> bool:
    """Whether paths a and b name one file (the same path once resolved, or one file under two names)."""
    try:
        a, b = Path(a), Path(b)
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
    except (OSError, RuntimeError):  # a path too long to resolve, a symlink loop: not one the run reads or writes
        return False


def _check_html(args) -> None:
    """run --html must name a file of its own: BadInput if it is the task file, a robot file or one of the files
    the run writes into --out (each would be overwritten by the replay page)."""
    from drakevs.run_files import RUN_FILES
    if args.html is None:
        return
    inputs = {"the task file": args.task if str(args.task).endswith((".yaml", ".yml")) else None,
              "the robot file": args.robot if args.robot not in (None, *ROBOTS) else None}
    for what, path in inputs.items():
        if path is not None and _same_file(args.html, path):
            raise BadInput(f"--html {shown_path(args.html)} is {what}; give the replay page a file of its own")
    for name in RUN_FILES if args.out is not None else ():
        if _same_file(args.html, args.out / name):
            raise BadInput(f"--html {shown_path(args.html)} is one of the run's outputs ({name} of --out); give the "
                           "replay page a file of its own")


def _only_with(args, option: str, dependents: dict) -> None:
    """BadInput naming the first of `dependents` (argparse dest -> option name) given while `option` is not: an
    option that would do nothing is refused, not ignored."""
    if getattr(args, option.lstrip("-").replace("-", "_")):
        return
    for dest, name in dependents.items():
        value = getattr(args, dest)
        if value is not None and value is not False:
            raise BadInput(f"{name} is only used with {option}{'' if value is True else f' (got {shown(value)})'}")


def check_rate(rate) -> None:
    """run --rate: None (not given), 0 (as fast as it goes) or at least MIN_RATE simulated s per wall s."""
    if rate is not None and not (math.isfinite(rate) and (rate == 0 or rate >= MIN_RATE)):
        raise BadInput(f"--rate must be 0 (as fast as it goes) or at least {MIN_RATE:g} simulated seconds per "
                       f"second, got {shown(rate)}")


def cmd_run(args) -> int:
    from drakevs.run_files import RUN_FILES
    from drakevs.runner import run
    check_rate(args.rate)
    _only_with(args, "--meshcat", {"keep_open": "--keep-open", "rate": "--rate"})
    _check_html(args)
    task, (config,) = _task_and_config(args)
    with OutputPlan() as outputs:
        out = outputs.directory(args.out, "--out", writes=RUN_FILES)
        html = outputs.file(args.html, "--html")
        if args.meshcat:
            from drakevs.live import run_live
            rate = 1.0 if args.rate is None else args.rate  # 0: as fast as it goes
            result, _ = run_live(task, config, rate=rate or None, keep_open=args.keep_open,
                                 out=_say)
        else:
            ahead_of_runs([config.method], _say)  # (the task and config checked above)
            result = run(task, config)
        if out:
            result.write(out)
        if html:
            from drakevs.replay import write_replay_html
            write_replay_html(task, result, html)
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
    return EXIT_OK if result.status != "error" else EXIT_INTERNAL_ERROR


def cmd_compare(args) -> int:
    from drakevs.compare import COMPARE_OUTPUTS, compare
    methods = [m for m in args.methods if m in METHODS]
    run_dirs = [Path(m) for m in args.methods if m not in METHODS]
    task, configs = _task_and_config(args, methods=methods) if methods else (None, [])
    with OutputPlan() as outputs:
        out = outputs.directory(args.out, "--out", writes=COMPARE_OUTPUTS)
        compare(task, configs, out, progress=True, run_dirs=run_dirs,
                before_runs=lambda: ahead_of_runs(methods, _say))
    return EXIT_OK


def cmd_plot(args) -> int:
    from drakevs.compare import FIGURE_FILES, plot_run_dirs
    if not args.run_dir.is_dir():
        raise BadInput(f"plot: {shown_path(args.run_dir)}: no such directory")
    with OutputPlan() as outputs:  # in place too: a failure leaves no figure of a partial set in DIR
        out = outputs.directory(args.run_dir if args.out is None else args.out, "DIR" if args.out is None else "--out",
                                writes=FIGURE_FILES)
        written = plot_run_dirs(args.run_dir, out)
    print(f"{len(written)} figures written to {written[0].parent}")
    return EXIT_OK


def cmd_report(args) -> int:
    from drakevs.report import REPORT_OUTPUTS, make_report
    from drakevs.stability_map import MAP_FILES
    _only_with(args, "--map", {"grid1": "--grid1", "grid2": "--grid2", "engine": "--engine"})
    task, (config,) = _task_and_config(args)
    if args.map:  # the grid checked before any output exists
        from drakevs.stability_map import check_map, stability_map
        (a, b), engine = args.map, args.engine or "diagram"
        values = check_map(config, a, b, args.grid1, args.grid2)
        if engine == "batch":
            from drakevs.batch import check_batch_config
            check_batch_config(config)
    with OutputPlan() as outputs:
        out_dir = outputs.directory(args.out, "--out", writes=MAP_FILES if args.map else REPORT_OUTPUTS)
        if args.map:
            out = stability_map(task, config, a, b, values[0], values[1], out_dir, engine=engine,
                                progress=_say)
            s = out["summary"]
            print(f"stability map written to {args.out}/map.png, map.csv and map.md: condition held in "
                  f"{s['condition_holds']} of {s['cells']} cells, converged in {s['converged']}")
            return EXIT_OK
        make_report(task, config, out_dir)
    print(f"report written to {args.out}/report.md and report.html")
    return EXIT_OK


def cmd_diagram(args) -> int:
    from drakevs.diagrams import diagram_files, write_diagram
    task, (config,) = _task_and_config(args)
    with OutputPlan() as outputs:
        out = outputs.directory(args.out, "--out", writes=diagram_files(config))
        dot_path, svg_path = write_diagram(task, config, out,
                                           max_depth=args.max_depth, loggers=args.loggers)
    print(f"diagram written to {dot_path} and {svg_path}")
    return EXIT_OK


def cmd_sweep(args) -> int:
    from drakevs.sweep import SWEEP_FILES, format_summary, run_sweep
    if args.scheduler is not None and args.workers is not None:
        raise BadInput(f"--workers {args.workers} is only used without --scheduler (the Dask cluster's workers run "
                       "the sweep)")
    config = config_from_args(args)
    _refuse_unused_options(args, args.methods, [config.robot] * len(args.methods), [config.vision])
    with OutputPlan(keep={"runs.csv", "sweep.json"}) as outputs:  # finished runs and their options: kept
        out = outputs.directory(args.out, "--out", writes=SWEEP_FILES)
        summary = run_sweep(args.tasks, args.methods, robot=args.robot, out_dir=out, workers=args.workers or 1,
                            scheduler=args.scheduler, progress=not args.quiet, engine=args.engine, config=config)
    print(format_summary(summary))
    return EXIT_OK


def cmd_demo(args) -> int:
    from drakevs.compare import DEMO_OUTPUTS, demo
    RunConfig(robot=args.robot)  # checks the robot before any work
    with OutputPlan() as outputs:
        out = outputs.directory(args.out, "--out", writes=DEMO_OUTPUTS)
        ahead_of_runs(METHODS, _say)
        demo(out, robot=args.robot)
    return EXIT_OK


COMMANDS = {"run": cmd_run, "compare": cmd_compare, "plot": cmd_plot, "report": cmd_report, "diagram": cmd_diagram,
            "sweep": cmd_sweep, "demo": cmd_demo}


# ---------------------------------------------------------------- the one path for errors

def _error(text: str) -> None:
    print(f"drakevs: error: {one_line(text)}", file=sys.stderr)


def _printable_streams() -> None:
    """stdout and stderr that print any text: a character their encoding lacks (PYTHONIOENCODING=ascii, a C
    locale) is written as a backslash escape, so that printing never fails after the work is done."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError):  # not a text stream of io (replaced by the caller), closed
            pass


def main(argv=None) -> int:
    """The `drakevs` command; returns the exit status (see the module docstring)."""
    _printable_streams()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    parser = build_parser()
    if not [a for a in argv if a != "--debug"]:
        parser.print_help()
        return EXIT_OK
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            raise BadInput("no command given; expected one of " + ", ".join(COMMANDS))
        return COMMANDS[args.command](args)
    except BadInput as err:
        if debug:
            traceback.print_exc()
        _error(str(err))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print("drakevs: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as err:  # the machine, not the program: a disk that filled up, a file that went away
        if debug:
            traceback.print_exc()
        where = f"{shown_path(err.filename)}: " if err.filename else ""
        _error(f"{where}{err.strerror or type(err).__name__}")
        return EXIT_INTERNAL_ERROR
    except SystemExit as err:  # --help, --version: argparse exits with 0
        return err.code if isinstance(err.code, int) else EXIT_OK
    except Exception as err:  # a bug: never a raw traceback unless asked
        if debug:
            traceback.print_exc()
        print(f"drakevs: {INTERNAL_ERROR} ({type(err).__name__}: {one_line(str(err), 200)})", file=sys.stderr)
        return EXIT_INTERNAL_ERROR


if __name__ == "__main__":
    sys.exit(main())
