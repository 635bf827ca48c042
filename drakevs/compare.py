"""Every method on one task: figures of the paper's Figs. 5 and 6, and the metrics table."""
from __future__ import annotations

import csv
import sys
from pathlib import Path

from drakevs import plots
from drakevs.config import RunConfig
from drakevs.core.law import METHODS
from drakevs.core.metrics import METRIC_NAMES
from drakevs.runner import run
from drakevs.scenarios.tasks import SEED_TASKS, Task, seed_task

TABLE_COLUMNS = ("method", "status") + METRIC_NAMES


def compare(task: Task, configs: list[RunConfig], out_dir: Path, progress: bool = False) -> list:
    out_dir = Path(out_dir)
    results = []
    for k, config in enumerate(configs):
        result = run(task, config)
        results.append((result, task))
        if progress:
            print(f"[{k + 1}/{len(configs)}] {task.name} {config.method}: {result.status} "
                  f"({result.wall_time_s:.2f} s)", file=sys.stderr)
    out_dir.mkdir(parents=True, exist_ok=True)
    plots.image_trajectories(results, out_dir / "image_trajectories.png", f"{task.name}: image trajectories")
    plots.velocity_screw(results, out_dir / "velocity_screw.png", f"{task.name}: camera velocity screw")
    plots.camera_paths(results, out_dir / "camera_path.png", f"{task.name}: camera path")
    plots.weights_over_time(results, out_dir / "weights.png", f"{task.name}: weights λ1, λ2")
    if results[0][0].log.joint_positions is not None:
        from drakevs.robots.iiwa import Q_LOWER, Q_UPPER
        plots.joint_positions(results, out_dir / "joints.png", Q_LOWER, Q_UPPER,
                              f"{task.name}: joint positions")
    write_metrics_table([r for r, _ in results], out_dir)
    return [r for r, _ in results]


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_metrics_table(results, out_dir: Path) -> None:
    rows = [[r.method, r.status] + [r.metrics.get(k) for k in METRIC_NAMES] for r in results]
    with open(out_dir / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TABLE_COLUMNS)
        w.writerows([["" if v is None else v for v in row] for row in rows])
    lines = [f"Task `{results[0].task}` on robot `{results[0].robot}` (scale {results[0].scale:g}).", "",
             "| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "---|" * len(TABLE_COLUMNS)]
    lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in rows]
    (out_dir / "metrics.md").write_text("\n".join(lines) + "\n")


def demo(out_dir: Path, robot: str = "free") -> None:
    """The main job: both seed tasks with every method, their figures and tables."""
    out_dir = Path(out_dir)
    for name in SEED_TASKS:
        configs = [RunConfig(method=m, robot=robot) for m in METHODS]
        task = seed_task(name)
        results = compare(task, configs, out_dir / name, progress=True)
        if name == "seed2":
            _demo_extras(task, configs[list(METHODS).index("hybrid")], results[list(METHODS).index("hybrid")],
                         out_dir)
    print(f"results in {out_dir}/ (figures, metrics.md per task; diagram.svg, replay.html)")


def _demo_extras(task: Task, config: RunConfig, result, out_dir: Path) -> None:
    """The loop's block diagram and a 3D replay page of the hybrid run on seed2."""
    from drakevs.diagrams import write_diagram
    from drakevs.replay import write_replay_html
    write_replay_html(task, result, out_dir / "replay.html")
    try:
        write_diagram(task, config, out_dir, stem="diagram")
    except ValueError as err:  # no Graphviz `dot`: the results stand without the picture
        print(f"note: no diagram.svg: {err}", file=sys.stderr)
