"""YAML task files: the shipped seeds equal the built-in seeds, and every malformed file fails in one line."""
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from drakevs.cli import main
from drakevs.config import Estimation, RunConfig
from drakevs.core.weights import WeightParams
from drakevs.scenarios.files import EstimationFile, RunFile, WeightsFile, load_run_file, load_task_file
from drakevs.scenarios import get_task
from drakevs.scenarios.tasks import SEED_TASKS, seed_task

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

MINIMAL = """\
initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]
desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]
"""


def assert_same_task(a, b):
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y), f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("name", SEED_TASKS)
def test_shipped_seed_files_load_to_the_builtin_seed_tasks(name):
    assert_same_task(load_task_file(EXAMPLES / f"{name}.yaml"), seed_task(name))
    assert_same_task(get_task(str(EXAMPLES / f"{name}.yaml")), seed_task(name))


def test_run_section_maps_onto_run_config_one_to_one():
    # Adding a RunConfig / WeightParams / Estimation field without its file field would silently drop it.
    assert {f.name for f in fields(RunFile)} == {f.name for f in fields(RunConfig)}
    assert {f.name for f in fields(WeightsFile)} == {f.name for f in fields(WeightParams)}
    assert {f.name for f in fields(EstimationFile)} == {f.name for f in fields(Estimation)}


def test_run_section_gives_overrides_and_keeps_other_defaults(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text(MINIMAL + "run: {method: pbvs, gain: 1.5, weights: {sigma_d: 12.0},"
                              " estimation: {depth_scale: 1.2, principal_offset_px: [3.0, -2.0]}}\n")
    task, overrides = load_run_file(path)
    config = RunConfig().replace(**overrides)
    assert (config.method, config.gain, config.duration) == ("pbvs", 1.5, 20.0)
    assert config.weights == WeightParams(sigma_d=12.0)
    assert config.estimation == Estimation(depth_scale=1.2, principal_offset_px=(3.0, -2.0))
    assert task.name == "t"  # no name: the file's stem


def test_minimal_file_uses_the_seed_object_and_intrinsics(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(MINIMAL)
    task = load_task_file(path)
    assert np.array_equal(task.points_O, seed_task("seed1").points_O)
    assert task.intrinsics == seed_task("seed1").intrinsics


def test_scale_and_placement_scale_the_scene_and_place_it(tmp_path):
    path = tmp_path / "small.yaml"
    path.write_text(MINIMAL + "scale: 0.25\nplacement: [0.6, 0.0, 0.3, 0.0, 0.0, 0.0]\n")
    task = load_task_file(path)
    assert task.scale == 0.25
    assert np.allclose(task.X_RW[:3, 3], [0.6, 0.0, 0.3])
    assert np.allclose(task.X_WC_initial[:3, 3], [0.0, -1.7 * 0.25, 0.0])


BAD = {
    "missing field": ("desired_camera: [0, -1.5, 0, 0, 0, -1.57]\n", "missing field 'initial_camera'"),
    "extra field": (MINIMAL + "colour: red\n", "unknown field 'colour'"),
    "extra nested field": (MINIMAL + "run: {weights: {sigma_x: 1.0}}\n", "unknown field 'run.weights.sigma_x'"),
    "mistyped number": (MINIMAL + "scale: big\n", "scale must be a number"),
    "text exponent": (MINIMAL + "intrinsics: {fx: 1e3}\n", "intrinsics.fx must be a number"),
    "mistyped integer": (MINIMAL + "intrinsics: {width: 640.5}\n", "intrinsics.width must be an integer"),
    "mistyped string": (MINIMAL + "run: {method: 3}\n", "run.method must be a string"),
    "row not a list": (MINIMAL.replace("[0.0, -1.5, 0.0, 0.0, 0.0, -1.57]", "3"), "desired_camera must be a list"),
    "nan": (MINIMAL + "run: {gain: .nan}\n", "run.gain must be finite"),
    "inf in a row": (MINIMAL.replace("-1.7", ".inf"), "initial_camera[1] must be finite"),
    "short row": (MINIMAL.replace("0.0, -1.5, ", "-1.5, "), "desired_camera must have 6 numbers, got 5"),
    "short point": (MINIMAL + "object_points: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1]]\n",
                    "object_points[3] must have 3 numbers"),
    "three points": (MINIMAL + "object_points: [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]]\n", "at least 4"),
    "coincident points": (MINIMAL + "object_points: [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0, 0]]\n",
                          "object points 1 and 3 (0-based) coincide"),
    "point behind the camera": (MINIMAL + "object_points: [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, -2.0]]\n",
                                "behind the camera"),
    "zero focal length": (MINIMAL + "intrinsics: {fx: 0.0}\n", "intrinsics.fx must be at least 1"),
    "negative image size": (MINIMAL + "intrinsics: {height: -480}\n", "intrinsics.height must be at least 2"),
    "bad scale": (MINIMAL + "scale: -1.0\n", "scale must be at least 1e-06"),
    "unknown method": (MINIMAL + "run: {method: magic}\n", "unknown method 'magic'"),
    "bad weight": (MINIMAL + "run: {weights: {sigma_d: -1.0}}\n", "run.weights: sigma_d must be above"),
    "top level list": ("- 1\n- 2\n", "top level must be a mapping"),
    "empty file": ("", "top level must be a mapping"),
    "yaml syntax": ("initial_camera: [0, 1\n", "not valid YAML"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_file_fails_with_one_line_naming_the_field(tmp_path, case):
    text, expected = BAD[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        load_task_file(path)
    message = str(err.value)
    assert expected in message
    assert "\n" not in message and message.startswith(f"task file {path}")


def test_cli_reports_a_bad_task_file_in_one_line_with_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(MINIMAL + "scale: big\n")
    assert main(["run", "--task", str(path), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "scale must be a number" in err


def test_cli_runs_a_task_file_like_a_seed_name(capsys):
    assert main(["run", "--task", str(EXAMPLES / "seed1.yaml"), "--duration", "0.2", "--json"]) == 0
    assert '"task": "seed1"' in capsys.readouterr().out


def test_run_constraints_section_maps_onto_constraint_params(tmp_path):
    from drakevs.core.constraints import ConstraintParams
    from drakevs.scenarios.files import ConstraintsFile
    assert {f.name for f in fields(ConstraintsFile)} == {f.name for f in fields(ConstraintParams)}
    path = tmp_path / "qp.yaml"
    path.write_text(MINIMAL + "run: {method: hybrid-qp, constraints: {margin_px: 25.0, max_linear_speed: 0.3}}\n")
    _, overrides = load_run_file(path)
    config = RunConfig().replace(**overrides)
    assert config.method == "hybrid-qp"
    assert config.constraints == ConstraintParams(margin_px=25.0, max_linear_speed=0.3)
    path.write_text(MINIMAL + "run: {constraints: {visibility_rate: 1.5}}\n")
    with pytest.raises(ValueError, match="run.constraints: constraints: visibility_rate must be in"):
        load_run_file(path)
