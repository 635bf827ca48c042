"""Bounds of run options, and options that would do nothing (probe 3, D1, G1, G2, G4): exit 2, one line naming
the option, before any work."""
import math

import pytest

from drakevs.cli import build_parser, check_rate, main
from drakevs.config import MIN_PLANT_TIME_STEP_S, Estimation, RunConfig
from drakevs.errors import BadInput

TASK = ("initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\n"
        "desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\n")


def _one_line_exit_2(capsys, argv, *words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error" not in err[0], err
    for word in words:
        assert word in err[0], err[0]


# --- D1: plant_time_step has a lower bound (the joint reference's dense ramp matrix), for every way in.

TOO_SHORT_STEPS = [1e-7, 1e-12, 1e-300, 5e-324, MIN_PLANT_TIME_STEP_S / 2]


@pytest.mark.parametrize("step", TOO_SHORT_STEPS)
def test_a_plant_step_below_the_minimum_is_refused_by_run_config(step):
    with pytest.raises(BadInput, match="plant_time_step"):
        RunConfig(robot="iiwa", plant_time_step=step)


@pytest.mark.parametrize("step", [0.0, MIN_PLANT_TIME_STEP_S, 1e-3, 0.01])
def test_zero_and_steps_in_range_are_taken(step):
    assert RunConfig(robot="iiwa", plant_time_step=step).plant_time_step == step


@pytest.mark.parametrize("step", TOO_SHORT_STEPS)
def test_a_task_file_with_a_too_short_plant_step_is_refused(tmp_path, step):
    from drakevs.scenarios.files import load_run_file
    path = tmp_path / "task.yaml"
    path.write_text(TASK + f"run: {{robot: iiwa, plant_time_step: {step:.3e}}}\n")
    with pytest.raises(BadInput, match=r"task file .*run: plant_time_step"):
        load_run_file(path)


@pytest.mark.parametrize("step", ["1e-7", "1e-12", "1e-300"])
def test_the_cli_refuses_a_too_short_plant_step(tmp_path, capsys, step):
    out = tmp_path / "out"
    _one_line_exit_2(capsys, ["run", "--task", "seed2", "--robot", "iiwa", "--duration", "0.02",
                              "--plant-time-step", step, "--out", str(out)], "plant_time_step", "1e-05")
    assert not out.exists()


# --- G1: --rate is 0 or at least MIN_RATE.

@pytest.mark.parametrize("rate", [1e-300, 1e-6, 5e-4, -1.0, -0.0001, math.nan, math.inf, -math.inf])
def test_a_rate_out_of_range_is_refused(rate):
    with pytest.raises(BadInput, match="--rate"):
        check_rate(rate)


@pytest.mark.parametrize("rate", [None, 0.0, 1e-3, 1.0, 1e6])
def test_rates_in_range_are_taken(rate):
    check_rate(rate)


@pytest.mark.parametrize("rate", ["1e-300", "1e-6", "nan"])
def test_the_cli_refuses_a_bad_rate_before_starting_meshcat(capsys, rate):
    _one_line_exit_2(capsys, ["run", "--task", "seed2", "--duration", "0.04", "--meshcat", "--rate", rate], "--rate")


# --- G2: fixed_depth_m has a physical range, like depth_scale.

@pytest.mark.parametrize("depth", [1e-300, 1e-4, 0.0, -1.0, 1e7, math.nan, math.inf, "1.0", True, None])
def test_a_fixed_depth_out_of_range_is_refused(depth):
    with pytest.raises(BadInput, match="fixed_depth_m"):
        Estimation(depth="fixed", fixed_depth_m=depth)


@pytest.mark.parametrize("depth", [1e-3, 1.5, 1e6])
def test_fixed_depths_in_range_are_taken(depth):
    assert Estimation(depth="fixed", fixed_depth_m=depth).fixed_depth_m == depth


def test_the_cli_refuses_a_tiny_fixed_depth(capsys):
    _one_line_exit_2(capsys, ["run", "--task", "seed2", "--duration", "0.2", "--depth", "fixed", "--fixed-depth",
                              "1e-300"], "fixed_depth_m")


# --- G4: an option given on the command line that none of the runs would use is refused.

UNUSED = [
    (["run", "--plant-time-step", "0.005"], "--plant-time-step"),
    (["run", "--robot", "iiwa", "--method", "ibvs", "--joint-margin", "0.5"], "--joint-margin"),
    (["run", "--method", "qp", "--joint-margin", "0.5"], "--joint-margin"),
    (["run", "--method", "ibvs", "--margin-px", "100"], "--margin-px"),
    (["run", "--method", "pbvs", "--visibility-rate", "0.5"], "--visibility-rate"),
    (["run", "--method", "hybrid", "--max-linear-speed", "0.1"], "--max-linear-speed"),
    (["run", "--method", "2.5d", "--max-angular-speed", "0.1"], "--max-angular-speed"),
    (["run", "--renderer", "vtk"], "--renderer"),
    (["compare", "--methods", "ibvs,pbvs", "--margin-px", "100"], "--margin-px"),
    (["compare", "--plant-time-step", "0.005"], "--plant-time-step"),
    (["report", "--method", "ibvs", "--margin-px", "100"], "--margin-px"),
    (["diagram", "--renderer", "vtk"], "--renderer"),
    (["sweep", "--tasks", "seed1", "--methods", "ibvs", "--margin-px", "100"], "--margin-px"),
    (["sweep", "--tasks", "seed1", "--methods", "ibvs", "--plant-time-step", "0.005"], "--plant-time-step"),
    (["sweep", "--tasks", "seed1", "--methods", "ibvs", "--renderer", "vtk"], "--renderer"),
]


@pytest.mark.parametrize("argv, option", UNUSED, ids=[" ".join(a) for a, _ in UNUSED])
def test_an_option_that_would_do_nothing_is_refused(tmp_path, capsys, argv, option):
    out = tmp_path / "out"
    command, rest = argv[0], argv[1:]
    needs_out = ["--out", str(out)] if command in ("compare", "report", "diagram", "sweep") else []
    _one_line_exit_2(capsys, [command, *rest, "--duration", "0.1", *needs_out] if command != "diagram"
                     else [command, *rest, *needs_out], option, "only used")
    assert not out.exists()


USED = [
    ["run", "--robot", "iiwa", "--plant-time-step", "0.005"],
    ["run", "--robot", "iiwa", "--method", "qp", "--joint-margin", "0.5"],
    ["run", "--method", "hybrid-qp", "--margin-px", "100", "--visibility-rate", "0.5", "--max-linear-speed", "1"],
    ["run", "--vision", "rendered", "--renderer", "vtk"],
    ["run", "--method", "ibvs", "--margin-px", "100", "--meshcat"],  # the page switches methods live
    ["run", "--method", "pbvs", "--interaction", "desired"],  # the pose rows' J* differs from J: it is used
    ["compare", "--methods", "ibvs,qp", "--margin-px", "100", "--out", "o"],
    ["sweep", "--tasks", "seed1", "--methods", "ibvs,hybrid-qp", "--margin-px", "100", "--out", "o"],
    ["run"], ["compare", "--out", "o"], ["report", "--out", "o"], ["diagram", "--out", "o"],
    ["sweep", "--out", "o"],  # the defaults
]


@pytest.mark.parametrize("argv", USED, ids=[" ".join(a) for a in USED])
def test_options_that_are_used_and_the_defaults_are_taken(argv):
    from drakevs.cli import _refuse_unused_options, config_from_args
    from drakevs.core.law import METHODS
    args = build_parser().parse_args(argv)
    methods = args.methods if hasattr(args, "methods") else [None]
    configs = [config_from_args(args, method=m) for m in methods if m is None or m in METHODS]
    _refuse_unused_options(args, [c.method for c in configs], [c.robot for c in configs], [c.vision for c in configs])
