"""Bring your own arm: robot descriptions, the bundled UR5e, and one-line errors for models that cannot work."""
import re
from pathlib import Path

import numpy as np
import pytest

from drakevs.config import RunConfig
from drakevs.core.law import METHODS
from drakevs.robots.arms import UR5E_DESCRIPTION, get_arm
from drakevs.robots.iiwa.ik import camera_pose
from drakevs.runner import run
from drakevs.scenarios import get_task, seed_task

UR5E_URDF = UR5E_DESCRIPTION.parent / "ur5e.urdf"


def test_the_ur5e_model_has_the_published_kinematics_and_limits():
    arm = get_arm("ur5e").model
    assert arm.num_joints == 6
    np.testing.assert_allclose(arm.q_upper, np.deg2rad([360, 360, 180, 360, 360, 360]))
    np.testing.assert_allclose(arm.v_limit, np.deg2rad(np.full(6, 180.0)))
    np.testing.assert_allclose(arm.effort_limit, [150, 150, 150, 28, 28, 28])
    # At q = 0 the flange is at (a2 + a3, −(d4 + d6), d1 − d5) of the DH table; the camera 5 cm further along
    # the flange's z axis, which then points along −y.
    X = camera_pose(np.zeros(6), arm=arm)
    np.testing.assert_allclose(X.translation(), [-0.425 - 0.3922, -(0.1333 + 0.0996) - 0.05, 0.1625 - 0.0997],
                               atol=1e-12)
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0, -1, 0], atol=1e-12)
    # A general configuration against the DH product T = Π Rz(q_i) Tz(d_i) Tx(a_i) Rx(α_i).
    q = np.array([0.3, -1.1, 1.4, -0.7, -1.2, 0.5])
    d, a, alpha = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996], [0, -0.425, -0.3922, 0, 0, 0], [np.pi / 2, 0, 0,
                                                                                          np.pi / 2, -np.pi / 2, 0]
    T = np.eye(4)
    for qi, di, ai, al in zip(q, d, a, alpha):
        c, s, ca, sa = np.cos(qi), np.sin(qi), np.cos(al), np.sin(al)
        T = T @ np.array([[c, -s * ca, s * sa, ai * c], [s, c * ca, -c * sa, ai * s], [0, sa, ca, di], [0, 0, 0, 1]])
    T[:3, 3] += 0.05 * T[:3, 2]
    np.testing.assert_allclose(camera_pose(q, arm=arm).GetAsMatrix4(), T, atol=1e-12)


def test_an_arm_from_a_task_files_robot_section_runs(tmp_path):
    (tmp_path / "arm.urdf").write_text(UR5E_URDF.read_text())
    (tmp_path / "task.yaml").write_text(
        (Path(__file__).resolve().parents[1] / "examples" / "seed1.yaml").read_text().split("\nrun:")[0]
        + "\nrobot:\n  model: arm.urdf\n  base_frame: base_link\n  camera_parent: tool0\n"
        "  camera_offset: [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]\n  home: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]\n"
        "  desired_camera: [0.45, -0.2, 0.4, -1.5708, 0.0, -1.1]\n")
    from drakevs.scenarios.files import load_run_file
    task, overrides = load_run_file(tmp_path / "task.yaml")
    result = run(task, RunConfig(duration=1.0).replace(**overrides))
    bundled = run(seed_task("seed1"), RunConfig(duration=1.0, robot="ur5e"))
    # The same arm, camera and placement as the bundled description: the same run.
    np.testing.assert_allclose(result.log.joint_positions, bundled.log.joint_positions, atol=1e-9)


def _urdf_with(tmp_path, old, new):
    text = UR5E_URDF.read_text()
    assert old in text
    path = tmp_path / "arm.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("make, message", [
    (lambda p: p / "missing.urdf", "no such file"),
    (lambda p: _urdf_with(p, 'lower="-3.141592653589793" upper="3.141592653589793"', 'lower="0" upper="0"'),
     "joint 'elbow_joint' has position limits [0.0, 0.0]; every joint needs a finite, non-zero range"),
    (lambda p: _urdf_with(p, '<limit lower="-6.283185307179586" upper="6.283185307179586" velocity=',
                          '<limit velocity='), "joint 'shoulder_pan_joint' has position limits"),
])
def test_a_model_that_cannot_work_is_one_line_naming_the_problem(tmp_path, make, message):
    path = make(tmp_path)
    description = tmp_path / "robot.yaml"
    description.write_text(f"model: {path}\nbase_frame: base_link\ncamera_parent: tool0\n")
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        RunConfig(robot=str(description))
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("field, value, message", [
    ("camera_parent", "tool9", "camera_parent 'tool9' is not a frame of the model"),
    ("base_frame", "floor", "base_frame 'floor' is not a frame of the model"),
    ("camera_offset", "[0, 0, 0.05]", "camera_offset must have 6 numbers"),
    ("wheels", "4", "unknown field 'wheels'"),
])
def test_a_bad_robot_description_field_is_named(tmp_path, field, value, message):
    lines = {"model": str(UR5E_URDF), "base_frame": "base_link", "camera_parent": "tool0", field: value}
    description = tmp_path / "robot.yaml"
    description.write_text("".join(f"{k}: {v}\n" for k, v in lines.items()))
    with pytest.raises(ValueError, match=re.escape(message)):
        RunConfig(robot=str(description))


@pytest.mark.slow
@pytest.mark.parametrize("task", ["seed1", "seed2"])
@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_converges_on_both_seed_tasks_on_the_ur5e(task, method):
    result = run(get_task(task), RunConfig(method=method, robot="ur5e"))
    assert result.status == "converged", result.message
    assert result.metrics["min_joint_margin_rad"] > 0.3


def test_the_command_line_takes_a_robot_file_and_refuses_a_bad_one_in_one_line(tmp_path, capsys):
    from drakevs.cli import main
    assert main(["run", "--task", "seed1", "--robot", str(UR5E_DESCRIPTION), "--duration", "0.2"]) == 0
    capsys.readouterr()
    bad = tmp_path / "robot.yaml"
    bad.write_text(f"model: {UR5E_URDF}\nbase_frame: base_link\ncamera_parent: flange_cam\n")
    out = tmp_path / "out"
    assert main(["run", "--task", "seed1", "--robot", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "camera_parent 'flange_cam' is not a frame of the model" in err and err.count("\n") == 1
    assert not out.exists()
    assert main(["run", "--robot", str(tmp_path / "nothing.urdf")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_a_drake_model_directive_is_an_arm_too(tmp_path):
    (tmp_path / "arm.dmd.yaml").write_text(
        f"directives:\n- add_model:\n    name: my_ur\n    file: file://{UR5E_URDF}\n"
        "- add_weld:\n    parent: world\n    child: my_ur::base_link\n")
    bundled = UR5E_DESCRIPTION.read_text()
    (tmp_path / "robot.yaml").write_text("".join(line + "\n" for line in bundled.splitlines()
                                                 if not line.startswith(("model:", "base_frame:")))
                                         + "model: arm.dmd.yaml\n")
    a = run(seed_task("seed1"), RunConfig(robot=str(tmp_path / "robot.yaml"), duration=0.5))
    b = run(seed_task("seed1"), RunConfig(robot="ur5e", duration=0.5))
    np.testing.assert_array_equal(a.log.joint_positions, b.log.joint_positions)


def test_a_run_on_a_task_files_arm_reads_back_in_a_fresh_registry(tmp_path):
    from drakevs.robots import arms
    from drakevs.scenarios.files import load_run_file
    task_file = tmp_path / "task.yaml"
    task_file.write_text("initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\n"
                         "desired_camera: [0.0, -1.7, 0.0, 0.0, 0.78, -1.57]\n"
                         f"robot:\n  model: {UR5E_URDF}\n  base_frame: base_link\n  camera_parent: tool0\n"
                         "  home: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]\n"
                         "  desired_camera: [0.45, -0.2, 0.4, -1.5708, 0.0, -1.1]\n")
    task, overrides = load_run_file(task_file)
    run(task, RunConfig(duration=0.2).replace(**overrides)).write(tmp_path / "run")
    arms._REGISTERED.clear()  # as in another process
    from drakevs.runner import Result
    back = Result.read(tmp_path / "run")
    assert get_arm(back.robot).model.num_joints == 6
