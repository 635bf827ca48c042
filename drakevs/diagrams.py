"""The closed loop's block diagram as Graphviz .dot and .svg (Drake's GetGraphvizString, Debian's `dot`)."""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

from drakevs.config import MAX_DIAGRAM_DEPTH, RunConfig, check_integer
from drakevs.errors import BadInput
from drakevs.scenarios.tasks import Task

# A top-level leaf node of Drake's Graphviz output: "sN [shape=none, ... >];" over several lines.
_NODE = re.compile(r"^(s\d+) \[shape=none.*?^>\];\n", re.S | re.M)
# Bookkeeping blocks: the log sinks and the pose-to-vector converters that only feed them.
_BOOKKEEPING = re.compile(r"name=(log_\w+|camera_pose_vector|X_CdesC_vector|\w+_log)\b")


def closed_loop_dot(task: Task, config: RunConfig, max_depth: int = 1, loggers: bool = False) -> str:
    """The Graphviz text of the closed loop for this task and configuration, nested diagrams expanded `max_depth`
    levels deep (an integer in [0, MAX_DIAGRAM_DEPTH]; BadInput otherwise)."""
    from drakevs.loop import build_closed_loop
    max_depth = check_integer("max_depth", max_depth, 0, MAX_DIAGRAM_DEPTH)
    if config.robot != "free":  # as runner.run does: the scene scaled and placed in the robot's workspace
        from drakevs.robots.arms import place_for_arm
        task = place_for_arm(task, config.robot)
    try:
        loop = build_closed_loop(task, config)
    except NotImplementedError as err:
        raise BadInput(f"no diagram for robot {config.robot!r} with {config.vision} vision: "
                         f"{str(err).splitlines()[0]}") from None
    loop.diagram.set_name(f"drakevs closed loop: {config.method}, {config.robot} robot, {config.vision} vision")
    dot = loop.diagram.GetGraphvizString(max_depth=max_depth)
    if config.vision == "rendered" and "color_image" not in dot:
        # A loop that ignores the vision mode would give a picture of the ideal chain under a wrong title.
        raise BadInput("rendered vision is not wired into the closed loop yet (no color_image port)")
    return dot if loggers else _without_bookkeeping(dot)


def _without_bookkeeping(dot: str) -> str:
    hidden = {m.group(1) for m in _NODE.finditer(dot) if _BOOKKEEPING.search(m.group(0))}
    if not hidden:
        return dot
    dot = _NODE.sub(lambda m: "" if m.group(1) in hidden else m.group(0), dot)
    edge = re.compile(r"^(s\d+):\S+ -> (s\d+):\S+\n", re.M)
    return edge.sub(lambda m: "" if {m.group(1), m.group(2)} & hidden else m.group(0), dot)


def render_svg(dot: str) -> bytes:
    exe = shutil.which("dot")
    if exe is None:
        raise BadInput("Graphviz `dot` is not installed (apt-get install graphviz); the .dot file needs it "
                         "to become an .svg")
    proc = subprocess.run([exe, "-Tsvg"], input=dot.encode(), capture_output=True, timeout=60)
    if proc.returncode != 0:
        raise RuntimeError(f"dot failed: {proc.stderr.decode(errors='replace').strip().splitlines()[:1]}")
    return proc.stdout


def diagram_files(config: RunConfig, stem: str | None = None) -> tuple[str, str]:
    """The names write_diagram writes: <stem>.dot and <stem>.svg (stem defaults to closed_loop_<robot>_<vision>)."""
    stem = stem or f"closed_loop_{config.robot}_{config.vision}"
    return f"{stem}.dot", f"{stem}.svg"


def write_diagram(task: Task, config: RunConfig, out_dir, stem: str | None = None, max_depth: int = 1,
                  loggers: bool = False) -> tuple[Path, Path]:
    """Write <stem>.dot and <stem>.svg into out_dir; stem defaults to closed_loop_<robot>_<vision>."""
    out_dir = Path(out_dir)
    stem = stem or f"closed_loop_{config.robot}_{config.vision}"
    dot = closed_loop_dot(task, config, max_depth=max_depth, loggers=loggers)
    svg = render_svg(dot)  # before writing anything: a missing `dot` leaves no half-written pair
    out_dir.mkdir(parents=True, exist_ok=True)
    dot_path, svg_path = out_dir / f"{stem}.dot", out_dir / f"{stem}.svg"
    dot_path.write_text(dot)
    svg_path.write_bytes(svg)
    return dot_path, svg_path
