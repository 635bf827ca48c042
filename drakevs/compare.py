"""Every method on one task: figures of the paper's Figs. 5 and 6, and the metrics table."""
from __future__ import annotations

import csv
import math
import shutil
import sys
from pathlib import Path

from drakevs import plots
from drakevs.config import RunConfig, check_run
from drakevs.core.law import METHODS
from drakevs.core.metrics import METRIC_NAMES
from drakevs.errors import BadInput
from drakevs.outputs import PARTIAL_SUFFIX
from drakevs.runner import run
from drakevs.scenarios.tasks import SEED_TASKS, Task, seed_task

TABLE_COLUMNS = ("method", "status") + METRIC_NAMES
# metrics.md: what a reader compares at a glance (the full table is metrics.csv), with the unit in the header.
KEY_COLUMNS = (("convergence_time_s", "conv. time (s)"), ("final_pixel_error_px", "final error (px)"),
               ("path_length_m", "path (m)"), ("max_path_deviation_m", "off the line (m)"),
               ("camera_retreat_m", "retreat (m)"), ("min_border_distance_px", "min border (px)"),
               ("min_stability_eig", "min eig sym(Ĵ⁺JM)"))


def compare(task: Task | None, configs: list[RunConfig], out_dir: Path, progress: bool = False,
            run_dirs=(), before_runs=None) -> list:
    """Run every config on the task and read every finished run directory of `run_dirs` (Result.read); write the
    figures, metrics.csv (every metric), metrics.md (key ones) and each run's files under runs/NN-<method>/, from
    which `drakevs plot` redraws the figures. `task` may be None when every run comes from a directory.

    An out_dir that already holds a compare is overwritten, as `run --out` overwrites a run directory: its runs/
    is replaced as a whole by this compare's (written beside it and swapped in), so that runs/ and metrics.csv
    describe exactly this compare; run directories of `run_dirs` inside the old runs/ are read before.
    `before_runs()`, if given, is called after every check, before the first run (the command line's compilation
    ahead of the runs, drakevs.precompile)."""
    from drakevs.outputs import check_output_directory
    from drakevs.runner import Result
    out_dir = check_output_directory(out_dir, "out_dir")  # before the runs, not after
    finished = [(r, r.scene) for r in map(Result.read, run_dirs)]  # a damaged directory: BadInput before the runs
    check_one_task([r.task for r, _ in finished] + ([task.name] if configs else []))
    # The same scene on the same robot (the task as run: placed for an arm), before the runs.
    check_comparable([(str(d), r.robot, scene) for d, (r, scene) in zip(run_dirs, finished)]
                     + [(f"{config.method} on {config.robot}", config.robot, _scene_as_run(task, config.robot))
                        for config in configs])
    for config in configs:
        check_run(task, config)
    if before_runs is not None and configs:
        before_runs()
    results = []
    for k, config in enumerate(configs):
        result = run(task, config)
        # The run's log is in the frame of the task it ran: on the robot, the task placed in front of the arm.
        results.append((result, result.scene))
        if progress:
            print(f"[{k + 1}/{len(configs)}] {task.name} {config.method}: {result.status} "
                  f"({result.wall_time_s:.2f} s)", file=sys.stderr)
    results += finished
    out_dir.mkdir(parents=True, exist_ok=True)
    write_runs([r for r, _ in results], out_dir)
    write_figures(results, out_dir)
    write_metrics_table([r for r, _ in results], out_dir)
    return [r for r, _ in results]


RUNS_DIR = "runs"  # compare --out DIR: DIR/runs/01-<method>/, ... hold each run's log.csv, result.json, setup.json


def run_labels(results) -> list[str]:
    """One directory name per run, in compare's order: 01-hybrid, 02-pbvs, ..."""
    return [f"{k + 1:02d}-{r.method}" for k, r in enumerate(results)]


def write_runs(results, out_dir: Path) -> Path:
    """out_dir/runs/NN-<method>/ of every result and nothing else: the runs are written into runs.partial/ and
    swapped in for an existing runs/ (whose stale runs would otherwise be plotted); returns out_dir/runs."""
    runs, staged, old = (out_dir / (RUNS_DIR + suffix) for suffix in ("", PARTIAL_SUFFIX, ".old" + PARTIAL_SUFFIX))
    for leftover in (staged, old):  # of a compare killed mid-write
        if leftover.is_dir():
            shutil.rmtree(leftover)
    for label, result in zip(run_labels(results), results):
        result.write(staged / label)
    if runs.is_dir():
        runs.rename(old)
    staged.rename(runs)
    if old.is_dir():
        shutil.rmtree(old)
    return runs


def check_one_task(names) -> None:
    """BadInput unless the runs to compare (their task names) are of one task."""
    names = sorted(set(names))
    if len(names) > 1:
        raise BadInput(f"the runs compared are of different tasks ({', '.join(names)})")


def _scene_as_run(task: Task, robot: str) -> Task:
    """The task as a run on `robot` runs it (runner.run: placed in front of the arm off the free camera)."""
    if robot == "free":
        return task
    from drakevs.robots.arms import place_for_arm
    return place_for_arm(task, robot)


# What a run's scene holds besides its name and description (run_files.task_to_dict's fields): runs whose scenes
# differ in one of them are not of one task, whatever their names.
SCENE_FIELDS = ("scale", "X_WC_initial", "X_WC_desired", "X_WO", "points_O", "intrinsics", "X_RW", "target_motion")


def check_comparable(runs) -> None:
    """BadInput naming two runs and what differs, unless every run of `runs` ((label, robot, scene as run), ...)
    is on the same robot and of the same scene (SCENE_FIELDS, numbers equal to 1e-9 relative): compare's figures
    draw every run in one frame and metrics.md heads them with one task, robot and scale."""
    from drakevs.run_files import task_to_dict
    runs = [run for run in runs if run[2] is not None]  # a Result built by hand may carry no scene
    if len(runs) < 2:
        return
    first_label, first_robot, first_scene = runs[0]
    first = task_to_dict(first_scene)
    for label, robot, scene in runs[1:]:
        if robot != first_robot:
            raise BadInput(f"the runs compared are on different robots: {first_label} on {first_robot}, "
                           f"{label} on {robot}")
        other = task_to_dict(scene)
        differ = [name for name in SCENE_FIELDS if not _same(first[name], other[name])]
        if differ:
            raise BadInput(f"the runs compared are of different scenes: {first_label} and {label} differ in "
                           f"{', '.join(differ)}")


def _same(a, b) -> bool:
    """Equal values of task_to_dict (numbers to 1e-9 relative, nested lists and dicts alike)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) or a == b
    return a == b


JOINTS_FIGURE = "joints.png"  # drawn for runs on an arm only
FIGURE_FILES = ("image_trajectories.png", "velocity_screw.png", "camera_path.png", "retreat.png", "errors.png",
                "weights.png", JOINTS_FIGURE)  # what write_figures writes into its directory
METRICS_FILES = ("metrics.csv", "metrics.md")  # what write_metrics_table writes
COMPARE_OUTPUTS = (*FIGURE_FILES, *METRICS_FILES, RUNS_DIR + "/")  # what compare writes into out_dir
DEMO_OUTPUTS = (*(f"{name}/{item}" for name in SEED_TASKS for item in ("", *COMPARE_OUTPUTS)),
                "replay.html", "diagram.dot", "diagram.svg")  # what demo writes into out_dir


def write_figures(results, out_dir: Path) -> list[Path]:
    """compare's figures of (Result, Task) pairs of one task (the task as run; the results carry their config);
    a joints.png left in out_dir by an earlier compare on an arm is removed when these runs have no joints."""
    out_dir = Path(out_dir)
    result, task = results[0]
    check_one_task(r.task for r, _ in results)
    check_comparable([(f"{k + 1:02d}-{r.method}", r.robot, scene) for k, (r, scene) in enumerate(results)])
    weights = result.config.weights if result.config is not None else RunConfig().weights
    written = [
        plots.image_trajectories(results, out_dir / "image_trajectories.png", f"{task.name}: image trajectories",
                                 margins=(weights.margin_u, weights.margin_v)),
        plots.velocity_screw(results, out_dir / "velocity_screw.png", f"{task.name}: camera velocity screw V_C"),
        plots.camera_paths(results, out_dir / "camera_path.png", f"{task.name}: camera path"),
        plots.retreat(results, out_dir / "retreat.png",
                      f"{task.name}: camera position along its initial optical axis"),
        plots.error_norms(results, out_dir / "errors.png", f"{task.name}: errors to the goal (log scale)"),
        plots.weights_over_time(results, out_dir / "weights.png", f"{task.name}: weights λ1, λ2"),
    ]
    joints = out_dir / JOINTS_FIGURE
    if result.log.joint_positions is not None:
        from drakevs.robots.arms import get_arm
        arm = get_arm(result.robot).model
        written.append(plots.joint_positions(results, joints, arm.q_lower, arm.q_upper,
                                             f"{task.name}: joint positions"))
    elif joints.is_file():  # of an earlier compare on an arm: not a figure of these runs
        joints.unlink()
    return written


def plot_run_dirs(path: Path, out_dir: Path | None = None) -> list[Path]:
    """Redraw the figures of finished runs from their files: `path` is a run directory (run --out) or a compare
    directory (its runs/NN-<method>/); figures go to out_dir (default: path)."""
    from drakevs.run_files import is_run_dir
    from drakevs.runner import Result
    path = Path(path)
    if is_run_dir(path):
        dirs = [path]
    else:
        runs = path / RUNS_DIR
        dirs = sorted(d for d in runs.iterdir() if is_run_dir(d)) if runs.is_dir() else []  # compare's order
        if not dirs:
            raise BadInput(f"{path}: no finished run here (a run directory holds log.csv, result.json and "
                             f"setup.json; a compare directory holds them under {RUNS_DIR}/NN-<method>/)")
    results = [(r, r.scene) for r in map(Result.read, dirs)]
    out_dir = Path(out_dir) if out_dir is not None else path
    out_dir.mkdir(parents=True, exist_ok=True)
    return write_figures(results, out_dir)


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def status_label(status: str, metrics: dict) -> str:
    """The status a table shows: a convergence during which a point left the image is told apart."""
    if status == "converged" and metrics.get("features_left_image"):
        return "converged_with_visibility_loss"
    return status


NOT_APPLICABLE = "n/a (Ĵ = J by construction)"


def _metric_cell(result, name):
    """A metric's table cell; the stability eigenvalue of a run where nothing is estimated is not applicable."""
    if name == "min_stability_eig" and result.metrics.get("stability_applicable") is False:
        return NOT_APPLICABLE
    return result.metrics.get(name)


def write_metrics_table(results, out_dir: Path) -> None:
    """metrics.csv: every metric of every run; metrics.md: the key columns, readable on a laptop screen."""
    rows = [[r.method, status_label(r.status, r.metrics)] + [_metric_cell(r, k) for k in METRIC_NAMES]
            for r in results]
    with open(out_dir / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TABLE_COLUMNS)
        w.writerows([["" if v is None else v for v in row] for row in rows])
    head = ["method", "status"] + [h for _, h in KEY_COLUMNS]
    lines = [f"Task `{results[0].task}` on robot `{results[0].robot}` (scale {results[0].scale:g}). "
             "Key metrics; every metric is in metrics.csv.", "",
             "| " + " | ".join(head) + " |", "|---|---|" + "---:|" * len(KEY_COLUMNS)]
    for r in results:
        cells = [r.method, status_label(r.status, r.metrics).replace("_", " ")]
        cells += [_fmt_key(k, _metric_cell(r, k)) for k, _ in KEY_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "min border: the closest any point came to the image border over the run (< 0: outside the "
              "image). off the line: the largest distance of the camera from the straight segment to its goal. "
              "min eig: the stability condition along the run (docs/stability.md); n/a where nothing is estimated "
              "and the camera executes the command, so Ĵ = J by construction."]
    (out_dir / "metrics.md").write_text("\n".join(lines) + "\n")


def _fmt_key(name: str, v) -> str:
    if v is None:
        return "–"
    if isinstance(v, str):
        return v
    if name == "final_pixel_error_px":
        return f"{v:.2g}"
    if name.endswith("_px"):
        return f"{v:.1f}"
    if name.endswith("_s"):
        return f"{v:.2f}"
    return f"{v:.3f}"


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
