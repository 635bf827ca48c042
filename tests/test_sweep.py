"""Sweeps: the same rows whatever the executor, resumable runs.csv, and the success table."""
import dataclasses
import json
import re
import shutil

import numpy as np
import pytest

from drakevs.config import RunConfig, WeightParams
from drakevs.errors import BadInput
from drakevs.scenarios import get_task
from drakevs.scenarios.benchmarks import get_task_set
from drakevs.sweep import RUN_FIELDS, SETUP_FILE, format_summary, read_runs, run_sweep, summarise

SHORT = RunConfig(duration=1.0)  # a second of each run is enough to compare executors and files
VOLATILE = ("wall_time_s",)


def _rows_by_pair(path):
    return {(r["task"], r["method"]): {k: v for k, v in r.items() if k not in VOLATILE} for r in read_runs(path)}


def test_dask_cluster_gives_the_rows_of_the_local_executor(tmp_path):
    distributed = pytest.importorskip("distributed")
    tasks = get_task_set("seed2,rotz-90")
    methods = ["ibvs", "hybrid"]
    run_sweep(tasks, methods, out_dir=tmp_path / "local", workers=1, progress=False, config=SHORT)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        run_sweep(tasks, methods, out_dir=tmp_path / "dask", scheduler=cluster.scheduler_address,
                  progress=False, config=SHORT)
    local, dask = _rows_by_pair(tmp_path / "local" / "runs.csv"), _rows_by_pair(tmp_path / "dask" / "runs.csv")
    assert len(local) == 4
    assert dask == local  # same strings: every metric to the last digit


def test_process_pool_gives_the_rows_of_the_local_executor(tmp_path):
    tasks = get_task_set("seed1,rotz-30")
    run_sweep(tasks, ["pbvs"], out_dir=tmp_path / "one", workers=1, progress=False, config=SHORT)
    run_sweep(tasks, ["pbvs"], out_dir=tmp_path / "two", workers=2, progress=False, config=SHORT)
    assert _rows_by_pair(tmp_path / "two" / "runs.csv") == _rows_by_pair(tmp_path / "one" / "runs.csv")


def test_an_interrupted_sweep_is_completed_and_done_rows_are_skipped(tmp_path):
    tasks = get_task_set("seed,transz-away-0.5")
    methods = ["ibvs", "2.5d"]
    full = tmp_path / "full"
    run_sweep(tasks, methods, out_dir=full, progress=False, config=SHORT, engine="batch")
    lines = (full / "runs.csv").read_text().splitlines(keepends=True)
    assert len(lines) == 1 + 6
    # An interruption: two complete rows, one marked so that a rerun would show, and a half-written third.
    kept = lines[1].rstrip("\n").rsplit(",", 1)[0] + ",kept by the resume\n"
    part = tmp_path / "part"
    part.mkdir()
    (part / "runs.csv").write_text(lines[0] + kept + lines[2] + lines[3][:25])
    shutil.copy(full / SETUP_FILE, part / SETUP_FILE)  # written before the first row, as the interrupted one has it
    summary = run_sweep(tasks, methods, out_dir=part, progress=False, config=SHORT, engine="batch")
    rows = read_runs(part / "runs.csv")
    assert len(rows) == 6 and len({(r["task"], r["method"]) for r in rows}) == 6
    assert rows[0]["message"] == "kept by the resume"
    resumed, reference = _rows_by_pair(part / "runs.csv"), _rows_by_pair(full / "runs.csv")
    first = (rows[0]["task"], rows[0]["method"])
    resumed[first]["message"] = reference[first]["message"]
    assert resumed == reference
    assert [s["runs"] for s in summary] == [3, 3]
    assert (part / "summary.md").read_text().count("\n| ") == 3  # header + two methods
    # A rerun of a complete sweep runs nothing and leaves the file as it is.
    before = (part / "runs.csv").read_bytes()
    run_sweep(tasks, methods, out_dir=part, progress=False, config=SHORT, engine="batch")
    assert (part / "runs.csv").read_bytes() == before


def test_runs_csv_of_another_layout_is_refused(tmp_path):
    (tmp_path / "runs.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="other columns"):
        run_sweep("seed1", ["ibvs"], out_dir=tmp_path, progress=False, config=SHORT)


def test_success_table_counts_statuses_and_takes_medians_over_converged_runs():
    def row(method, status, left, t, ratio):
        r = {k: "" for k in RUN_FIELDS}
        r.update(method=method, status=status, features_left_image=str(left), convergence_time_s=t,
                 path_length_ratio=ratio)
        return r

    rows = [row("ibvs", "converged", False, "2.0", "1.5"), row("ibvs", "converged", True, "4.0", ""),
            row("ibvs", "features_lost", True, "", "3.0"), row("ibvs", "joint_limit", False, "", ""),
            row("pbvs", "timeout", False, "", "")]
    ibvs, pbvs = summarise(rows, ["ibvs", "pbvs"])
    assert ibvs["runs"] == 4
    assert ibvs["converged_pct"] == 50.0 and ibvs["features_left_image_pct"] == 50.0
    assert ibvs["converged_clean_pct"] == 25.0 and ibvs["converged_visibility_loss_pct"] == 25.0
    assert ibvs["features_lost_pct"] == 25.0 and ibvs["joint_limit_pct"] == 25.0
    assert ibvs["median_convergence_time_s"] == 3.0
    assert ibvs["median_path_length_ratio"] == 1.5  # the lost run's ratio does not count
    assert pbvs["timeout_pct"] == 100.0 and pbvs["median_convergence_time_s"] is None


def test_success_table_shows_clean_and_visibility_losing_convergence_apart():
    rows = [{**{k: "" for k in RUN_FIELDS}, "method": "pbvs", "status": status, "features_left_image": left}
            for status, left in (("converged", "False"), ("converged", "True"),
                                 ("converged_with_visibility_loss", "True"), ("timeout", "True"))]
    (pbvs,) = summarise(rows, ["pbvs"])
    assert pbvs["converged_pct"] == 75.0 and pbvs["converged_clean_pct"] == 25.0
    assert pbvs["converged_visibility_loss_pct"] == 50.0 and pbvs["features_left_image_pct"] == 75.0
    table = format_summary([pbvs]).splitlines()
    head = table.index(next(line for line in table if line.startswith("| method")))
    assert "converged, clean %" in table[head] and "a point left the image %" in table[head]
    assert table[head + 2].startswith("| pbvs | 4 | 25.0 | 50.0 |")


def test_batch_engine_rows_match_the_diagram_rows(tmp_path):
    run_sweep("seed2", ["hybrid"], out_dir=tmp_path / "d", progress=False, config=SHORT)
    run_sweep("seed2", ["hybrid"], out_dir=tmp_path / "b", progress=False, config=SHORT, engine="batch")
    (d,), (b,) = read_runs(tmp_path / "d" / "runs.csv"), read_runs(tmp_path / "b" / "runs.csv")
    assert b["status"] == d["status"]
    for k in ("final_position_error_m", "path_length_m", "max_path_deviation_m", "min_border_distance_px"):
        assert float(b[k]) == pytest.approx(float(d[k]), abs=1e-9), k


def test_unknown_methods_and_engines_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown method"):
        run_sweep("seed1", "ibvs,foo", out_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="unknown engine"):
        run_sweep("seed1", "ibvs", out_dir=tmp_path, progress=False, engine="gpu")
    with pytest.raises(ValueError, match="free camera"):
        run_sweep("seed1", "ibvs", out_dir=tmp_path, progress=False, engine="batch",
                  config=RunConfig(vision="rendered"))
    with pytest.raises(ValueError, match="ideal vision"):  # the iiwa batch engine: ideal vision too
        run_sweep("seed1", "ibvs", robot="iiwa", out_dir=tmp_path, progress=False, engine="batch",
                  config=RunConfig(vision="rendered"))


def _files(directory):
    return {p.name: p.read_bytes() for p in directory.iterdir()}


def _moved(task, dx):
    X = np.array(task.X_WC_initial)
    X[0, 3] += dx
    return dataclasses.replace(task, X_WC_initial=X)


# A resume that would reuse rows computed otherwise: (engine, config, tasks) -> what the refusal names.
OTHER_SETUPS = [
    pytest.param("batch", RunConfig(duration=2.0), None, "duration 1 → 2", id="duration"),
    pytest.param("batch", RunConfig(duration=1.0, gain=0.8), None, "gain 0.5 → 0.8", id="gain"),
    pytest.param("batch", RunConfig(duration=1.0, weights=WeightParams(sigma_d=0.2)), None, "weights.sigma_d",
                 id="a-nested-field"),
    pytest.param("diagram", SHORT, None, "engine batch → diagram", id="engine"),
    pytest.param("batch", SHORT, [_moved(get_task("seed1"), 0.01)], "task 'seed1' (its contents)",
                 id="task-contents"),
]


@pytest.mark.parametrize("engine, config, tasks, named", OTHER_SETUPS)
def test_a_resume_with_other_options_is_refused_before_any_work(tmp_path, engine, config, tasks, named):
    run_sweep([get_task("seed1")], ["ibvs"], out_dir=tmp_path, progress=False, config=SHORT, engine="batch")
    before = _files(tmp_path)
    with pytest.raises(BadInput, match="was written with other options: .*" + re.escape(named)) as err:
        run_sweep(tasks or [get_task("seed1")], ["ibvs", "pbvs"], out_dir=tmp_path, progress=False,
                  config=config, engine=engine)
    assert "use a new --out" in str(err.value) and "\n" not in str(err.value)
    assert _files(tmp_path) == before  # nothing run, nothing written


def test_a_resume_with_the_same_options_may_add_tasks_and_methods(tmp_path):
    run_sweep("seed1", ["ibvs"], out_dir=tmp_path, progress=False, config=SHORT, engine="batch")
    (first,) = read_runs(tmp_path / "runs.csv")
    summary = run_sweep("seed1,seed2", ["ibvs", "pbvs"], out_dir=tmp_path, progress=False, config=SHORT,
                        engine="batch")
    rows = read_runs(tmp_path / "runs.csv")
    assert rows[0] == first and len(rows) == 4 and [s["runs"] for s in summary] == [2, 2]
    assert set(json.loads((tmp_path / SETUP_FILE).read_text())["tasks"]) == {"seed1", "seed2"}
    # The tasks recorded stay recorded: a later resume of seed1 alone with another seed2 is checked against them.
    with pytest.raises(BadInput, match="task 'seed2' \\(its contents\\)"):
        run_sweep([_moved(get_task("seed2"), 0.01)], ["ibvs"], out_dir=tmp_path, progress=False, config=SHORT,
                  engine="batch")


@pytest.mark.parametrize("setup_text, named", [
    (None, "no sweep.json beside it"),
    ("not json", "is damaged"),
    ("{}", "is damaged"),
    ("[]", "is damaged"),
    ('{"engine": "batch", "config": 3, "tasks": {}}', "is damaged"),
])
def test_rows_whose_options_are_unknown_are_not_resumed(tmp_path, setup_text, named):
    run_sweep("seed1", ["ibvs"], out_dir=tmp_path, progress=False, config=SHORT, engine="batch")
    (tmp_path / SETUP_FILE).unlink()
    if setup_text is not None:  # None: a sweep of an older drakevs, which wrote no sweep.json
        (tmp_path / SETUP_FILE).write_text(setup_text)
    before = _files(tmp_path)
    with pytest.raises(BadInput, match=named):
        run_sweep("seed1", ["ibvs"], out_dir=tmp_path, progress=False, config=SHORT, engine="batch")
    assert _files(tmp_path) == before


def test_a_runs_csv_without_rows_takes_any_options(tmp_path):
    (tmp_path / "runs.csv").write_text(",".join(RUN_FIELDS) + "\n")  # as a sweep interrupted before its first row
    (tmp_path / SETUP_FILE).write_text("{}")
    run_sweep("seed1", ["ibvs"], out_dir=tmp_path, progress=False, config=SHORT, engine="batch")
    assert len(read_runs(tmp_path / "runs.csv")) == 1
    assert json.loads((tmp_path / SETUP_FILE).read_text())["engine"] == "batch"


def test_the_command_line_refuses_a_resume_with_other_options_in_one_line(tmp_path, capsys):
    from drakevs.cli import main
    out = str(tmp_path / "s")
    assert main(["sweep", "--tasks", "seed1", "--methods", "ibvs", "--duration", "1", "--out", out, "--quiet"]) == 0
    before = _files(tmp_path / "s")
    capsys.readouterr()
    assert main(["sweep", "--tasks", "seed1", "--methods", "ibvs", "--duration", "5", "--pixel-noise", "3",
                 "--engine", "batch", "--out", out]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.out == ""
    for named in ("runs.csv was written with other options", "engine diagram → batch", "duration 1 → 5",
                  "faults.pixel_noise_px 0 → 3", "use a new --out"):
        assert named in captured.err, captured.err
    assert _files(tmp_path / "s") == before
