"""Every example script's main() runs end to end (short durations) and writes what its docstring promises."""
import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_api_in_ten_lines_runs_and_writes_log_result_and_replay(tmp_path):
    result = load("api_in_ten_lines").main(["--out", str(tmp_path), "--duration", "1"])
    assert result.log.n_steps == 51
    for name in ("log.csv", "result.json", "replay.html"):
        assert (tmp_path / name).stat().st_size > 0, name


@pytest.mark.slow
@pytest.mark.parametrize("name, figures", [
    ("reproduce_fig5", ("image_trajectories.png", "velocity_screw.png")),
    ("reproduce_fig6", ("image_trajectories.png", "camera_path.png")),
    ("compare_my_task", ("image_trajectories.png", "metrics.md")),
])
def test_figure_examples_write_their_figures(tmp_path, name, figures):
    results = load(name).main(["--out", str(tmp_path), "--duration", "2"])
    assert results and all(r.log.n_steps == 101 for r in results)
    for figure in figures:
        assert (tmp_path / figure).stat().st_size > 0, figure


@pytest.mark.slow
def test_compare_my_task_takes_a_user_task_file_and_a_method_subset(tmp_path):
    task_file = tmp_path / "mine.yaml"
    task_file.write_text((EXAMPLES / "seed2.yaml").read_text().replace("gain: 0.5", "gain: 0.8"))
    results = load("compare_my_task").main(["--task", str(task_file), "--out", str(tmp_path / "out"),
                                            "--duration", "1", "--methods", "ibvs,pbvs"])
    assert [r.method for r in results] == ["ibvs", "pbvs"]
    assert all(r.task == "seed2" for r in results)


@pytest.mark.slow
def test_stability_report_example_writes_the_report(tmp_path):
    pytest.importorskip("drakevs.report")
    load("stability_report").main(["--out", str(tmp_path), "--duration", "2", "--depth-scale", "1.3"])
    assert (tmp_path / "report.md").stat().st_size > 0


def test_law_in_a_loop_converges_and_is_the_readme_loop():
    assert load("law_in_a_loop").main() < 0.05  # px: the hybrid on seed2 ends at ~0.006 px after 20 s
    readme = (EXAMPLES.parent / "README.md").read_text()
    body = (EXAMPLES / "law_in_a_loop.py").read_text()
    loop = body[body.index("    task = get_task"):body.index("    error = np.abs")]
    for line in loop.splitlines():
        assert line[4:] in readme, line


def test_moving_target_example_reports_the_tracking_error():
    (result,) = load("moving_target").main(["--methods", "pbvs", "--duration", "6"])
    assert result.metrics["tracking_error_px"] > 0 and result.metrics["tracking_error_m"] > 0


def test_arm_table_runs_a_method_on_the_ur5e():
    (result,) = load("arm_table").main(["--methods", "pbvs", "--tasks", "seed1", "--duration", "0.5"])
    assert result.robot == "ur5e" and result.metrics["min_joint_margin_rad"] > 0
