"""compare refuses runs of different robots or scenes (probe 3, E1): exit status 2 and one line naming the runs
and what differs (the robot, or a field of the scene as run), before any run, with nothing written."""
import json
import shutil

import pytest

from drakevs.cli import EXIT_BAD_INPUT, main
from drakevs.config import RunConfig


@pytest.fixture(scope="module")
def seed2_pbvs(tmp_path_factory):
    """A finished pbvs run directory of seed2 on the free camera."""
    from drakevs.runner import run
    path = tmp_path_factory.mktemp("runs") / "seed2-pbvs"
    run("seed2", RunConfig(method="pbvs", duration=0.1)).write(path)
    return path


def _edited_copy(source, target, edit):
    shutil.copytree(source, target)
    setup = json.loads((target / "setup.json").read_text())
    edit(setup["task"])
    (target / "setup.json").write_text(json.dumps(setup))
    return target


SCENE_EDITS = {
    "scale": lambda task: task.update(scale=2.0),
    "points_O": lambda task: task["points_O"][1].__setitem__(2, task["points_O"][1][2] + 0.01),
    "X_WO": lambda task: task["X_WO"][0].__setitem__(3, task["X_WO"][0][3] + 0.01),
    "X_WC_desired": lambda task: task["X_WC_desired"][2].__setitem__(3, task["X_WC_desired"][2][3] + 0.01),
    "intrinsics": lambda task: task["intrinsics"].update(fx=task["intrinsics"]["fx"] + 1.0),
    "target_motion": lambda task: task.update(target_motion={"linear_velocity": [0.01, 0.0, 0.0],
                                                             "angular_velocity": [0.0, 0.0, 0.0], "until_s": None}),
}


@pytest.mark.parametrize("field", sorted(SCENE_EDITS))
def test_compare_refuses_run_directories_of_different_scenes_naming_the_field(seed2_pbvs, tmp_path, capsys, field):
    other = _edited_copy(seed2_pbvs, tmp_path / "other", SCENE_EDITS[field])
    out = tmp_path / "out"
    assert main(["compare", "--methods", f"{seed2_pbvs},{other}", "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different scenes" in err[0] and field in err[0], err
    assert str(other) in err[0] and str(seed2_pbvs) in err[0]
    assert not out.exists()


def test_compare_takes_a_copy_of_a_run_directory_and_a_run_of_the_same_scene(seed2_pbvs, tmp_path):
    from drakevs.compare import compare
    from drakevs.scenarios import get_task
    same = _edited_copy(seed2_pbvs, tmp_path / "same", lambda task: task.update(description="renamed"))
    results = compare(get_task("seed2"), [RunConfig(method="ibvs", duration=0.1)], tmp_path / "out",
                      run_dirs=[seed2_pbvs, same])
    assert [r.method for r in results] == ["ibvs", "pbvs", "pbvs"]


def test_compare_refuses_a_run_directory_of_another_robot_before_any_run(seed2_pbvs, tmp_path, capsys, monkeypatch):
    import drakevs.compare
    monkeypatch.setattr(drakevs.compare, "run", lambda *a: pytest.fail("a run started before the check"))
    out = tmp_path / "out"
    code = main(["compare", "--task", "seed2", "--methods", f"pbvs,{seed2_pbvs}", "--robot", "iiwa",
                 "--duration", "0.1", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(err) == 1, err
    assert "different robots" in err[0] and "iiwa" in err[0] and "free" in err[0], err
    assert not out.exists()


def test_compare_refuses_two_run_directories_of_different_robots(seed2_pbvs, tmp_path, capsys):
    from drakevs.runner import run
    arm = tmp_path / "seed2-pbvs-iiwa"
    run("seed2", RunConfig(method="pbvs", robot="iiwa", duration=0.1)).write(arm)
    out = tmp_path / "out"
    assert main(["compare", "--methods", f"{seed2_pbvs},{arm}", "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different robots" in err[0], err
    assert not out.exists()
