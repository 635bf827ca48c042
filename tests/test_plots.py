"""Figures and tables: what they show is what the runs did (legends, safe area, retreat, coinciding runs)."""
import dataclasses
import json
import shutil

import numpy as np
import pytest

from drakevs import plots
from drakevs.cli import main
from drakevs.compare import KEY_COLUMNS, status_label, write_metrics_table
from drakevs.config import RunConfig
from drakevs.runner import run
from drakevs.scenarios.tasks import seed_task


@pytest.fixture(scope="module")
def seed1_runs():
    task = seed_task("seed1")
    return [(run(task, RunConfig(method=m, duration=4.0)), task) for m in ("ibvs", "hybrid", "hybrid-ibvs")]


@pytest.fixture(scope="module")
def seed2_pbvs():
    task = seed_task("seed2")
    return [(run(task, RunConfig(method=m)), task) for m in ("pbvs", "hybrid")]


@pytest.fixture
def figures(monkeypatch):
    """The figures the plot functions save, kept open for inspection."""
    kept = []
    save = plots._save

    def keep(fig, path, title):
        fig.canvas.draw()
        kept.append(fig)
        return save(fig, path, title)

    monkeypatch.setattr(plots, "_save", keep)
    monkeypatch.setattr(plots.plt, "close", lambda fig=None: None)
    yield kept
    for fig in kept:
        plots.plt.close(fig)


def _texts(fig):
    return [t.get_text() for legend in fig.legends + [a.get_legend() for a in fig.axes if a.get_legend()]
            for t in legend.get_texts()]


def test_hybrid_ibvs_on_the_free_camera_is_found_coinciding_with_ibvs(seed1_runs):
    assert plots.coinciding_with(seed1_runs) == {2: 0}


def test_retreat_curve_reaches_the_metric(seed1_runs):
    for res, _ in seed1_runs:
        s = plots.optical_axis_position(res.log)
        assert -min(0.0, float(s.min())) == pytest.approx(res.metrics["camera_retreat_m"], abs=1e-15)
    assert seed1_runs[0][0].metrics["camera_retreat_m"] > 0.1  # IBVS backs away (the paper's Fig. 5)


def test_retreat_figure_names_every_run_and_the_coinciding_one(seed1_runs, figures, tmp_path):
    plots.retreat(seed1_runs, tmp_path / "retreat.png")
    labels = _texts(figures[0])
    assert any(t.startswith("ibvs (retreat 0.1") for t in labels)
    retreat = seed1_runs[2][0].metrics["camera_retreat_m"]
    assert f"hybrid-ibvs (= ibvs; retreat {retreat:.3f} m)" in labels
    dashed = [line for line in figures[0].axes[0].get_lines() if line.get_label().startswith("hybrid-ibvs")]
    assert dashed[0].get_linestyle() == "--" and dashed[0].get_zorder() > 2  # drawn over ibvs, both show
    assert (tmp_path / "retreat.png").stat().st_size > 0


def test_image_trajectories_legend_safe_band_and_no_label_overlap(seed1_runs, figures, tmp_path):
    results = seed1_runs + seed1_runs[:2]  # five panels: two rows
    plots.image_trajectories(results, tmp_path / "img.png", margins=(40.0, 30.0))
    fig = figures[0]
    labels = _texts(fig)
    n = seed1_runs[0][1].n_points
    assert [f"P{i + 1}" for i in range(n)] == labels[:n]
    assert "start" in labels and "goal" in labels and any("m0 = 40, n0 = 30" in t for t in labels)
    ax = fig.axes[0]
    intr = seed1_runs[0][1].intrinsics
    band = [p for p in ax.patches if p.get_facecolor()[:3] == pytest.approx(plots.matplotlib.colors.to_rgb(
        plots.SAFE_BAND_COLOR))]
    area = sum(p.get_width() * p.get_height() for p in band)
    assert area == pytest.approx(intr.width * intr.height - (intr.width - 80) * (intr.height - 60))
    top_xlabel = fig.axes[0].xaxis.label.get_window_extent()
    bottom_title = fig.axes[4].title.get_window_extent()
    assert top_xlabel.y0 > bottom_title.y1 or not top_xlabel.overlaps(bottom_title)


def test_every_compare_figure_is_written(seed1_runs, tmp_path):
    for name in ("image_trajectories", "velocity_screw", "camera_paths", "retreat", "error_norms",
                 "weights_over_time"):
        path = getattr(plots, name)(seed1_runs, tmp_path / f"{name}.png")
        assert path.stat().st_size > 10_000, name


def test_a_convergence_with_a_point_out_of_the_image_is_told_apart(seed2_pbvs, tmp_path):
    pbvs, hybrid = (r for r, _ in seed2_pbvs)
    assert pbvs.status == "converged" and pbvs.metrics["min_border_distance_px"] < -30
    assert status_label(pbvs.status, pbvs.metrics) == "converged_with_visibility_loss"
    assert status_label(hybrid.status, hybrid.metrics) == "converged"
    write_metrics_table([pbvs, hybrid], tmp_path)
    table = [line for line in (tmp_path / "metrics.md").read_text().splitlines() if line.startswith("|")]
    assert all(line.count("|") == len(KEY_COLUMNS) + 3 for line in table)  # method, status + key columns
    assert "| pbvs | converged with visibility loss |" in table[2]
    assert "| hybrid | converged |" in table[3]
    csv_head = (tmp_path / "metrics.csv").read_text().splitlines()[0].split(",")
    assert len(csv_head) > len(KEY_COLUMNS) + 2  # every metric stays in the CSV


# ---- A metric a run left undefined (None after a divergence, NaN, absent) is drawn as n/a, never a failure.
FORMATTED_METRICS = {  # figure function -> the metrics it writes into titles and legends
    "image_trajectories": ("min_border_distance_px",), "velocity_screw": ("max_abs_vz",),
    "camera_paths": ("max_path_deviation_m",), "retreat": ("camera_retreat_m",),
}
UNDEFINED = [None, float("nan"), float("inf"), "absent"]


def _without_metric(runs, name, value):
    out = []
    for res, task in runs:
        metrics = {k: v for k, v in res.metrics.items() if k != name}
        if value != "absent":
            metrics[name] = value
        out.append((dataclasses.replace(res, metrics=metrics), task))
    return out


@pytest.mark.parametrize("value", UNDEFINED, ids=repr)
@pytest.mark.parametrize("figure,name", [(f, n) for f, names in FORMATTED_METRICS.items() for n in names])
def test_an_undefined_metric_is_drawn_as_not_available(seed1_runs, figures, tmp_path, figure, name, value):
    path = getattr(plots, figure)(_without_metric(seed1_runs, name, value), tmp_path / f"{figure}.png")
    assert path.stat().st_size > 10_000
    fig = figures[0]
    texts = _texts(fig) + [ax.get_title() for ax in fig.axes]
    assert any(plots.MISSING_METRIC in t for t in texts), texts


@pytest.mark.parametrize("value", UNDEFINED[:3] + [True], ids=repr)
def test_metric_text_of_an_undefined_metric(value):
    assert plots.metric_text({"m": value}, "m", ".3f", "m") == plots.MISSING_METRIC
    assert plots.metric_text({}, "m", ".3f") == plots.MISSING_METRIC
    assert plots.metric_text({"m": 0.12345}, "m", ".3f", "m") == "0.123 m"


@pytest.fixture(scope="module")
def diverged_run(tmp_path_factory):
    """A finished run that diverged on its first step: its max_abs_vz and others are null in result.json."""
    out = tmp_path_factory.mktemp("diverged") / "run"
    assert main(["run", "--duration", "0.1", "--gain", "1e308", "--out", str(out)]) == 0
    assert json.loads((out / "result.json").read_text())["metrics"]["max_abs_vz"] is None
    return out


def _copy(run_dir, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    return copy


@pytest.mark.parametrize("where", ["in-place", "--out", "compare-dir", "compare-run-dir"])
def test_figures_of_a_diverged_run_are_drawn(diverged_run, tmp_path, capsys, where):
    run = _copy(diverged_run, tmp_path)
    out = tmp_path / "figures"
    if where == "in-place":
        argv, out = ["plot", str(run)], run
    elif where == "--out":
        argv = ["plot", str(run), "--out", str(out)]
    elif where == "compare-run-dir":
        argv = ["compare", "--methods", f"ibvs,{run}", "--duration", "0.1", "--out", str(out)]
    else:
        assert main(["compare", "--methods", f"ibvs,{run}", "--duration", "0.1", "--out", str(tmp_path / "c")]) == 0
        argv = ["plot", str(tmp_path / "c"), "--out", str(out)]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 0, err[-1500:]
    assert {p.name for p in out.glob("*.png")} >= {f"{f}.png" for f in ("image_trajectories", "velocity_screw",
                                                                        "retreat", "errors", "weights")}


@pytest.mark.parametrize("failing", ["velocity_screw", "weights_over_time"])
@pytest.mark.parametrize("in_place", [True, False])
def test_a_failed_plot_leaves_no_figure_behind(diverged_run, tmp_path, capsys, monkeypatch, failing, in_place):
    run = _copy(diverged_run, tmp_path)

    def broken(*args, **kwargs):
        raise RuntimeError("a figure that fails")

    monkeypatch.setattr(plots, failing, broken)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code = main(["plot", str(run)] + ([] if in_place else ["--out", str(tmp_path / "figures")]))
    assert code == 1, capsys.readouterr().err[-1500:]
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
