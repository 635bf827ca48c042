"""The robot plant's time step is a run parameter: RunConfig field, task-file field, what the station builds."""
import pytest

from drakevs.config import DEFAULT_PLANT_TIME_STEP, RunConfig
from drakevs.loop import build_closed_loop
from drakevs.scenarios import seed_task
from drakevs.scenarios.files import load_run_file
from drakevs.scenarios.placement import place_for_iiwa

MINIMAL = """\
initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]
desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]
"""


def test_default_is_the_1ms_plant():
    assert RunConfig().plant_time_step == DEFAULT_PLANT_TIME_STEP == 1e-3


@pytest.mark.parametrize("step", [-1e-3, float("nan"), float("inf"), 0.011])
def test_bad_time_step_is_refused_naming_the_field(step):
    with pytest.raises(ValueError, match="plant_time_step"):
        RunConfig(plant_time_step=step)  # 0.011 > period / 2 = 0.01


def test_task_file_sets_the_time_step(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text(MINIMAL + "run: {plant_time_step: 0.002}\n")
    _, overrides = load_run_file(path)
    assert RunConfig().replace(**overrides).plant_time_step == 0.002


@pytest.mark.parametrize("step", [0.0, 2e-3])
def test_the_loop_builds_the_plant_the_config_asks_for(step):
    loop = build_closed_loop(place_for_iiwa(seed_task("seed1")), RunConfig(robot="iiwa", plant_time_step=step),
                             tracking_log_period=None)
    assert loop.station.plant.time_step() == step
    assert loop.station.joint_reference.time_step == step


@pytest.mark.parametrize("args, word", [(["--plant-time-step", "-0.001"], "plant_time_step"),
                                        (["--plant-time-step", "0.05"], "plant_time_step"),
                                        (["--renderer", "povray"], "renderer")])
def test_cli_refuses_a_bad_plant_step_or_renderer_in_one_line(capsys, args, word):
    from drakevs.cli import main
    assert main(["run", "--robot", "iiwa", "--task", "seed1", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0]


def test_cli_option_reaches_the_config():
    from drakevs.cli import build_parser, config_from_args
    args = build_parser().parse_args(["run", "--robot", "iiwa", "--plant-time-step", "0.002", "--renderer", "vtk"])
    config = config_from_args(args)
    assert (config.plant_time_step, config.renderer) == (0.002, "vtk")


def test_the_2ms_plant_keeps_the_image_trajectory_and_the_tracking():
    # The 2 ms plant is the faster explicit option: its reference ends each control period on the same exact-step
    # target, so the image trajectory is the 1 ms plant's (measured over 20 s: <= 9e-7 px on seed1 ibvs, pbvs,
    # 2.5d) and it tracks q_d to rounding error (1.3e-15 rad; 1e-3 rad asked).
    from dataclasses import replace
    import numpy as np
    from drakevs.runner import run
    from drakevs.scenarios import seed_task
    config = RunConfig(method="pbvs", robot="iiwa", duration=3.0)
    one = run(seed_task("seed1"), config)
    two = run(seed_task("seed1"), replace(config, plant_time_step=2e-3))
    assert one.status == two.status and one.log.n_steps == two.log.n_steps
    assert np.all(one.log.extra["twist_scale"] > 1 - 1e-6)  # no limit binds: the runs must agree
    assert np.max(np.abs(one.log.pixels - two.log.pixels)) < 1e-4
    assert two.metrics["max_tracking_error_rad"] < 1e-12
