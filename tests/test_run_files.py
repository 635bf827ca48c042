"""Results as data: a run directory reads back as the Result that wrote it, and its figures redraw from files."""
import json

import numpy as np
import pytest
from matplotlib.image import imread

from drakevs.compare import compare, plot_run_dirs
from drakevs.config import RunConfig
from drakevs.runner import Result, run
from drakevs.scenarios import get_task
from drakevs.scenarios.placement import place_for_iiwa


@pytest.mark.parametrize("task_name, config", [
    ("seed2", RunConfig(method="hybrid", duration=2.0)),
    ("seed1", RunConfig(method="pbvs", robot="iiwa", duration=1.0)),
])
def test_a_run_directory_reads_back_as_the_result_that_wrote_it(tmp_path, task_name, config):
    task = get_task(task_name)
    result = run(task, config)
    result.write(tmp_path)
    back = Result.read(tmp_path)
    assert (back.task, back.method, back.robot, back.status) == (result.task, result.method, result.robot,
                                                                 result.status)
    assert back.to_json() == json.loads(json.dumps(result.to_json()))
    assert back.config == config
    placed = place_for_iiwa(task) if config.robot == "iiwa" else task
    np.testing.assert_array_equal(back.scene.X_WC_desired, placed.X_WC_desired)
    np.testing.assert_array_equal(back.scene.X_RW, placed.X_RW)
    for name in ("t", "p_WC", "pixels", "V_C", "lambdas", "error_norm"):
        np.testing.assert_array_equal(getattr(back.log, name), getattr(result.log, name), err_msg=name)
    np.testing.assert_allclose(back.log.R_WC, result.log.R_WC, atol=1e-14)  # through θu
    if config.robot == "iiwa":
        np.testing.assert_array_equal(back.log.joint_positions, result.log.joint_positions)


def test_a_directory_without_the_files_is_refused_in_one_line(tmp_path):
    with pytest.raises(ValueError, match="is not a run directory: no result.json"):
        Result.read(tmp_path)
    with pytest.raises(ValueError, match="no finished run here"):
        plot_run_dirs(tmp_path)


def test_plot_redraws_compares_figures_from_the_run_files(tmp_path):
    task = get_task("seed2")
    configs = [RunConfig(method=m, duration=3.0) for m in ("pbvs", "hybrid", "kc2011")]
    compare(task, configs, tmp_path / "compare")
    written = plot_run_dirs(tmp_path / "compare", tmp_path / "plot")
    assert {p.name for p in written} >= {"image_trajectories.png", "camera_path.png", "velocity_screw.png",
                                         "weights.png", "errors.png", "retreat.png"}
    for path in written:
        original, redrawn = imread(tmp_path / "compare" / path.name), imread(path)
        assert original.shape == redrawn.shape, path.name
        assert np.mean(np.abs(original - redrawn)) < 1e-6, path.name  # measured: identical pixels


def test_compare_takes_finished_run_directories_beside_methods(tmp_path):
    task = get_task("seed1")
    earlier = run(task, RunConfig(method="ibvs", gain=0.8, duration=2.0))
    earlier.write(tmp_path / "ibvs-fast")
    results = compare(task, [RunConfig(method="ibvs", duration=2.0)], tmp_path / "out",
                      run_dirs=[tmp_path / "ibvs-fast"])
    assert [r.config.gain for r in results] == [0.5, 0.8]
    assert sorted(p.name for p in (tmp_path / "out" / "runs").iterdir()) == ["01-ibvs", "02-ibvs"]
    with pytest.raises(ValueError, match="different tasks"):
        compare(get_task("seed2"), [RunConfig(method="ibvs", duration=0.2)], tmp_path / "mixed",
                run_dirs=[tmp_path / "ibvs-fast"])


def test_the_command_line_plots_a_finished_compare_and_compares_run_directories(tmp_path, capsys):
    from drakevs.cli import main
    assert main(["compare", "--task", "seed1", "--methods", "ibvs,pbvs", "--duration", "1", "--out",
                 str(tmp_path / "c")]) == 0
    assert main(["plot", str(tmp_path / "c"), "--out", str(tmp_path / "p")]) == 0
    for name in ("image_trajectories.png", "camera_path.png"):
        np.testing.assert_array_equal(imread(tmp_path / "p" / name), imread(tmp_path / "c" / name))
    # A single run directory plots too, and run directories stand beside methods in compare.
    assert main(["run", "--task", "seed1", "--method", "2.5d", "--duration", "1", "--out", str(tmp_path / "r")]) == 0
    assert main(["plot", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "image_trajectories.png").stat().st_size > 0
    assert main(["compare", "--task", "seed1", "--methods", f"ibvs,{tmp_path / 'r'}", "--duration", "1",
                 "--out", str(tmp_path / "mixed")]) == 0
    assert sorted(p.name for p in (tmp_path / "mixed" / "runs").iterdir()) == ["01-ibvs", "02-2.5d"]


@pytest.mark.parametrize("argv, message", [
    (["plot", "/nonexistent/run"], "plot: /nonexistent/run: no such directory"),
    (["compare", "--methods", "ibvs,/nonexistent/run", "--out", "/tmp/x"],
     "'/nonexistent/run' is neither a method"),
])
def test_bad_plot_and_compare_arguments_are_one_line_exit_2(argv, message, capsys):
    from drakevs.cli import main
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def _compare_cli(methods, out, robot="free"):
    from drakevs.cli import main
    return main(["compare", "--task", "seed1", "--methods", methods, "--robot", robot, "--duration", "0.3",
                 "--out", str(out)])


# Fewer runs, more runs, the same count (slow: 11-13 s each on two cores; the default suite keeps one of them)
# and a robot's runs replaced by the free camera's.
@pytest.mark.parametrize("first, second, robots", [
    ("ibvs,pbvs,hybrid", "pbvs", ("free", "free")),
    pytest.param("ibvs", "pbvs", ("free", "free"), marks=pytest.mark.slow),
    pytest.param("pbvs", "hybrid,ibvs", ("free", "free"), marks=pytest.mark.slow),
    pytest.param("ibvs", "ibvs", ("iiwa", "free"), id="arm-then-free"),
])
def test_a_compare_into_an_earlier_compare_replaces_its_runs_and_plot_redraws_its_figures(
        tmp_path, first, second, robots):
    out = tmp_path / "c"
    assert _compare_cli(first, out, robots[0]) == 0
    (out / "runs.partial" / "01-stale").mkdir(parents=True)  # as a compare killed mid-write leaves it
    assert _compare_cli(second, out, robots[1]) == 0
    methods = second.split(",")
    labels = [f"{k + 1:02d}-{m}" for k, m in enumerate(methods)]
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["runs"]
    assert sorted(p.name for p in (out / "runs").iterdir()) == labels
    assert [Result.read(out / "runs" / label).robot for label in labels] == [robots[1]] * len(methods)
    rows = (out / "metrics.csv").read_text().splitlines()[1:]
    assert [row.split(",")[0] for row in rows] == methods
    assert not (out / "joints.png").exists()  # the arm's figure is not one of these free runs
    written = plot_run_dirs(out, tmp_path / "p")
    assert sorted(p.name for p in written) == sorted(p.name for p in out.glob("*.png"))
    for path in written:
        np.testing.assert_array_equal(imread(path), imread(out / path.name), err_msg=path.name)


def test_a_compare_may_read_runs_of_the_compare_it_replaces(tmp_path):
    out = tmp_path / "c"
    assert _compare_cli("ibvs,pbvs", out) == 0
    before = Result.read(out / "runs" / "02-pbvs").to_json()
    assert _compare_cli(f"hybrid,{out / 'runs' / '02-pbvs'}", out) == 0
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["01-hybrid", "02-pbvs"]
    assert Result.read(out / "runs" / "02-pbvs").to_json() == before
