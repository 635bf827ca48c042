"""The stability map (docs/stability.md): over a grid of two error parameters, where the sufficient condition holds
at every step against where the run converges. `drakevs report --map PARAM1 PARAM2` writes map.csv, map.png and
map.md.

Each cell is one run of the task with the base configuration and the two parameters set, on the Drake diagram
(engine "diagram", the default: its analysis is streamed in chunks of steps, ~1.1 s of CPU for a 20 s seed run)
or the batch engine ("batch": the same numbers, tests/test_batch.py, but one task at a time it pays the per-step
analysis for B = 1, ~2.5 s).
"""
from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from drakevs.config import MAX_LATENCY_STEPS, RunConfig, check_integer
from drakevs.errors import BadInput, shown

MAP_FILES = ("map.csv", "map.png", "map.md")  # what stability_map writes into out_dir

# name: (how it sets a RunConfig, default grid, log axis)
MAP_PARAMETERS = {
    "depth_scale": ("estimation.depth_scale", (0.2, 0.35, 0.6, 1.0, 1.7, 3.0, 5.0), True),
    "focal_scale": ("estimation.focal_scale", (0.5, 0.65, 0.8, 1.0, 1.25, 1.6, 2.0), True),
    "hand_eye_angle": ("faults.hand_eye", (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0), False),
    "latency_steps": ("faults.latency_steps", (0, 1, 2, 3, 5, 8, 12, 20), False),
    "pixel_noise_px": ("faults.pixel_noise_px", (0.0, 0.25, 0.5, 1.0, 2.0, 4.0), False),
    "gain": ("gain", (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0), True),
}
# The command-line option that sets each map parameter (named when both are given: the map would override it).
MAP_OPTIONS = {"depth_scale": "--depth-scale", "focal_scale": "--focal-scale", "hand_eye_angle": "--hand-eye",
               "latency_steps": "--latency", "pixel_noise_px": "--pixel-noise", "gain": "--gain"}
HAND_EYE_ANGLE_INDEX = 3  # the component of the hand_eye row that hand_eye_angle sets
# The four outcomes of a cell, in legend order.
OUTCOMES = ("holds, converges", "fails, converges (conservative)", "holds, does not converge",
            "fails, does not converge")
OUTCOME_COLORS = ("#4daf4a", "#377eb8", "#ff7f00", "#e41a1c")
MAX_CELLS = 2500
STATUS_LETTERS = {"converged": "C", "timeout": "T", "features_lost": "L", "diverged": "D", "joint_limit": "J",
                  "error": "E"}


def parse_grid(name: str, text: str | None, option: str = "--grid") -> tuple:
    """The values of a map parameter: the default grid, or a comma-separated list given as `option` (named in a
    BadInput). latency_steps values must be whole numbers of periods, as --latency's: never truncated."""
    if name not in MAP_PARAMETERS:
        raise BadInput(f"unknown map parameter {shown(name)}; expected one of {', '.join(MAP_PARAMETERS)}")
    if text is None:
        return MAP_PARAMETERS[name][1]
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise BadInput(f"{option} for {name}: expected comma-separated numbers, got {shown(text)}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise BadInput(f"{option} for {name}: expected finite numbers, got {shown(text)}")
    if name == "latency_steps":
        values = tuple(check_integer(f"{option} value for latency_steps", v, 0, MAX_LATENCY_STEPS) for v in values)
    return values


def check_map(config: RunConfig, name1: str, name2: str, text1: str | None = None, text2: str | None = None):
    """The two grids of a map (parse_grid of --grid1 and --grid2), each value checked as its parameter's own option
    checks it (BadInput naming the grid and the value), then every cell's configuration, before any work.
    A configuration that sets a mapped parameter itself (away from RunConfig's default; for hand_eye_angle, the
    hand_eye row's angle component) is BadInput naming both: the map would override it in every cell. The other
    components of the hand_eye row are kept in every cell."""
    if name1 == name2:
        raise BadInput(f"--map needs two different parameters, got {name1} twice")
    values1, values2 = parse_grid(name1, text1, "--grid1"), parse_grid(name2, text2, "--grid2")
    for name in (name1, name2):
        check_not_set(config, name)
    for option, name, values in (("--grid1", name1, values1), ("--grid2", name2, values2)):
        for value in values:
            try:
                configure(config, name, value)
            except BadInput as err:
                raise BadInput(f"{option} value {value:g} for {name}: {err}") from None
    if len(values1) * len(values2) > MAX_CELLS:
        raise BadInput(f"the map has {len(values1) * len(values2)} cells, more than {MAX_CELLS}")
    for a in values1:
        for b in values2:
            configure(configure(config, name1, a), name2, b)
    return values1, values2


def _mapped_value(config: RunConfig, name: str):
    """The value of map parameter `name` in config (hand_eye_angle: the hand_eye row's angle component)."""
    value = config
    for part in MAP_PARAMETERS[name][0].split("."):
        value = getattr(value, part)
    return value[HAND_EYE_ANGLE_INDEX] if name == "hand_eye_angle" else value


def check_not_set(config: RunConfig, name: str) -> None:
    """BadInput naming map parameter `name` and its option unless config leaves it at RunConfig's default: a
    value of its own would be overridden by the map in every cell."""
    given, default = _mapped_value(config, name), _mapped_value(RunConfig(), name)
    if given != default:
        what = f"{MAP_OPTIONS[name]} {given:g}"
        if name == "hand_eye_angle":
            what = f"{MAP_OPTIONS[name]} (its component {HAND_EYE_ANGLE_INDEX}, {given:g})"
        raise BadInput(f"--map {name} varies what {what} sets (the map would override it in every cell): "
                       f"give one of them")


def configure(config: RunConfig, name: str, value) -> RunConfig:
    """config with map parameter `name` set to `value` (hand_eye_angle: a mount rotation about the optical axis,
    the hand_eye row's other components kept)."""
    path = MAP_PARAMETERS[name][0]
    section, _, field = path.rpartition(".")
    if name == "hand_eye_angle":
        row = list(config.faults.hand_eye)
        row[HAND_EYE_ANGLE_INDEX] = float(value)
        value = tuple(row)
    if not section:
        return config.replace(**{field: value})
    return config.replace(**{section: dataclasses.replace(getattr(config, section), **{field: value})})


def evaluate_cell(task, config: RunConfig, engine: str = "diagram") -> dict:
    """One cell: the run's status, convergence, and the stability condition along it. A cell whose run fails
    (an exception in the simulation or the vision, e.g. PnP on a degenerate view) is an `error` cell with its
    message; the map goes on."""
    try:
        if engine == "batch":
            from drakevs.batch import evaluate_batch
            result = evaluate_batch([task], config)[0]
        else:
            from drakevs.runner import run
            result = run(task, config)
    except BadInput:
        raise
    except Exception as err:  # noqa: BLE001 - one cell's failure is that cell's result, as a sweep's row
        return {"status": "error", "converged": False, "min_stability_eig": None, "condition_holds": None,
                "final_pixel_error_px": None, "lyapunov_decrease_fraction": None,
                "message": f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"}
    m = result.metrics
    if result.status == "error" or "converged" not in m:
        return {"status": "error", "converged": False, "min_stability_eig": None, "condition_holds": None,
                "final_pixel_error_px": None, "lyapunov_decrease_fraction": None, "message": result.message}
    eig = m.get("min_stability_eig")
    applicable = m.get("stability_applicable", True)
    return {"status": result.status, "converged": bool(m["converged"]), "min_stability_eig": eig,
            "condition_holds": (None if not applicable else bool(eig is not None and eig > 0)),
            "final_pixel_error_px": m["final_pixel_error_px"],
            "lyapunov_decrease_fraction": m.get("lyapunov_decrease_fraction")}


def outcome(cell: dict) -> int | None:
    """Index into OUTCOMES (None where the condition is not applicable: nothing estimated in that cell)."""
    holds = cell["condition_holds"]
    if holds is None:
        return None
    return (0 if holds else 1) if cell["converged"] else (2 if holds else 3)


def stability_map(task, config: RunConfig, name1: str, name2: str, values1=None, values2=None, out_dir=".",
                  engine: str = "diagram", progress=None) -> dict:
    """Run the grid, write map.csv, map.png and map.md into out_dir; return {"cells": [...], "summary": {...}}.
    BadInput (before any work) where config sets a mapped parameter itself (check_not_set)."""
    for name in (name1, name2):
        if name not in MAP_PARAMETERS:
            raise BadInput(f"unknown map parameter {shown(name)}; expected one of {', '.join(MAP_PARAMETERS)}")
        check_not_set(config, name)
    if values1 is None or values2 is None:
        d1, d2 = check_map(config, name1, name2)
        values1, values2 = (d1 if values1 is None else tuple(values1)), (d2 if values2 is None else tuple(values2))
    configs = [[configure(configure(config, name1, a), name2, b) for a in values1] for b in values2]  # check first
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cells = []
    for j, b in enumerate(values2):
        for i, a in enumerate(values1):
            cell = {name1: a, name2: b, **evaluate_cell(task, configs[j][i], engine)}
            cells.append(cell)
            if progress:
                progress(f"[{len(cells)}/{len(values1) * len(values2)}] {name1}={a:g} {name2}={b:g}: "
                         f"{cell['status']}, min eig {cell['min_stability_eig']}")
    summary = summarise_map(cells)
    summary.update(task=task.name, method=config.method, robot=config.robot, depth_model=config.depth_model,
                   parameters=[name1, name2])
    _write_csv(cells, name1, name2, out_dir / "map.csv")
    _write_png(cells, name1, name2, values1, values2, summary, out_dir / "map.png")
    (out_dir / "map.md").write_text(_markdown(summary, name1, name2) + "\n")
    return {"cells": cells, "summary": summary}


def summarise_map(cells: list) -> dict:
    counts = [0] * len(OUTCOMES)
    not_applicable = errors = 0
    for c in cells:
        k = outcome(c)
        if c["status"] == "error":
            errors += 1
        elif k is None:
            not_applicable += 1
        else:
            counts[k] += 1
    holds = counts[0] + counts[2]
    converges = counts[0] + counts[1]
    return {"cells": len(cells), "outcomes": dict(zip(OUTCOMES, counts)), "not_applicable": not_applicable,
            "errors": errors,
            "condition_holds": holds, "converged": sum(c["converged"] for c in cells),
            "converged_where_applicable": converges,
            # Sufficient: holding implies converging. Conservative: converging cells where it fails.
            "holds_but_not_converged": counts[2], "converged_but_fails": counts[1],
            "conservative_fraction": (counts[1] / converges) if converges else None}


def _write_csv(cells, name1, name2, path: Path) -> None:
    cols = [name1, name2, "status", "converged", "min_stability_eig", "condition_holds", "outcome",
            "final_pixel_error_px", "lyapunov_decrease_fraction", "message"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for c in cells:
            k = outcome(c)
            label = "run failed" if c["status"] == "error" else "not applicable" if k is None else OUTCOMES[k]
            row = {"message": None, **c, "outcome": label}
            w.writerow(["" if row[k2] is None else row[k2] for k2 in cols])


def _markdown(s: dict, name1: str, name2: str) -> str:
    lines = [f"# Stability map: {s['task']}, {s['method']} ({s['robot']}, depths {s['depth_model']}), "
             f"{name1} x {name2}", "",
             f"{s['cells']} runs. The condition sym(Ĵ_h⁺J_hM) > 0 held at every step in {s['condition_holds']} cells, "
             f"the run converged in {s['converged']}.", "", "| outcome | cells |", "|---|---:|"]
    lines += [f"| {k} | {v} |" for k, v in s["outcomes"].items()]
    if s["not_applicable"]:
        lines.append(f"| not applicable (nothing estimated) | {s['not_applicable']} |")
    if s.get("errors"):
        lines.append(f"| run failed (error; its message in map.csv) | {s['errors']} |")
    lines.append("")
    if s["holds_but_not_converged"] == 0:
        lines.append("Sufficient on this grid: wherever the condition held, the run converged.")
    else:
        lines.append(f"In {s['holds_but_not_converged']} cells the condition held and the run still did not "
                     "converge (a local condition: e.g. points lost, a local minimum, too short a duration).")
    if s["conservative_fraction"] is not None:
        lines.append(f"Conservative by {s['converged_but_fails']} of {s['converged_where_applicable']} converging "
                     f"cells ({100 * s['conservative_fraction']:.0f} %): there the run converged although the "
                     "condition failed at some step.")
    return "\n".join(lines)


def _write_png(cells, name1, name2, values1, values2, summary, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    grid = np.full((len(values2), len(values1)), np.nan)
    for idx, c in enumerate(cells):
        k = outcome(c)
        grid[idx // len(values1), idx % len(values1)] = np.nan if k is None else k
    fig, ax = plt.subplots(figsize=(max(6.4, 1.2 + 0.8 * len(values1)), 2.4 + 0.55 * len(values2)),
                           constrained_layout=True)
    ax.set_facecolor("#dddddd")  # not applicable cells (NaN) show the background
    ax.imshow(grid, cmap=ListedColormap(OUTCOME_COLORS), vmin=-0.5, vmax=3.5, origin="lower", aspect="auto")
    for idx, c in enumerate(cells):
        e = c["min_stability_eig"]
        letter = STATUS_LETTERS.get(c["status"], "?")
        text = "error E" if c["status"] == "error" else f"n/a {letter}" if c["condition_holds"] is None else (f"– {letter}" if e is None else
                                                                        f"{e:.2f} {letter}")
        ax.text(idx % len(values1), idx // len(values1), text, ha="center", va="center", fontsize=7,
                color="black" if outcome(c) in (0, None) else "white")
    ax.set_xticks(range(len(values1)), [f"{v:g}" for v in values1])
    ax.set_yticks(range(len(values2)), [f"{v:g}" for v in values2])
    ax.set_xlabel(name1)
    ax.set_ylabel(name2)
    ax.set_title(f"{summary['task']} / {summary['method']} (depths {summary['depth_model']}): condition vs "
                 "convergence\ncell: min eig of sym(Ĵ_h⁺J_hM) along the run, and the status:\nC converged, T timeout, "
                 "L features lost, D diverged, J joint limit, E run failed", fontsize=8)
    handles = [Patch(color=col, label=lab) for col, lab in zip(OUTCOME_COLORS, OUTCOMES)]
    handles.append(Patch(color="#dddddd", label="not applicable (nothing estimated), or run failed (E)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=3 if len(values1) >= 6 else 2, fontsize=7,
               frameon=False)
    fig.savefig(path, dpi=110)
    plt.close(fig)
