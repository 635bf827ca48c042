"""The bundled iiwa14 model: forward kinematics, limits, camera frame, offline parsing."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from drakevs.robots import iiwa
from drakevs.robots.iiwa import (
    CAMERA_FRAME_NAME,
    CAMERA_OFFSET_M,
    FLANGE_FRAME_NAME,
    IIWA_URDF,
    Q_HOME,
    Q_LOWER,
    Q_UPPER,
    V_LIMIT,
    add_iiwa_station,
    make_iiwa_plant,
    set_initial_state,
)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plant():
    return make_iiwa_plant()


def frame_pose(plant, name, q):
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(q, float))
    return plant.GetFrameByName(name).CalcPoseInWorld(context)


def q_with(**joints):
    q = np.zeros(7)
    for key, value in joints.items():
        q[int(key[1:]) - 1] = value
    return q


# Hand-computed flange positions. Joint heights at q = 0: j2 0.36, j4 0.78, j6 1.18, flange
# 1.306 m; axes z, y, z, -y, z, y, z. A rotation by a about +y maps z to (sin a, 0, cos a).
S = np.sqrt(0.5)
FK_CASES = [
    # Straight up.
    (q_with(), [0.0, 0.0, 1.306]),
    # q2 = pi/2: everything above joint 2 (0.946 m) folds forward to +x.
    (q_with(q2=np.pi / 2), [0.946, 0.0, 0.36]),
    # ... and q1 = pi/2 turns that towards +y.
    (q_with(q1=np.pi / 2, q2=np.pi / 2), [0.0, 0.946, 0.36]),
    # q4 = pi/2 about -y: the 0.526 m above joint 4 folds back to -x.
    (q_with(q4=np.pi / 2), [-0.526, 0.0, 0.78]),
    # q2 = pi/4 tilts the 0.42 m upper arm forward; q4 = pi/2 then tilts the forearm by
    # -pi/2 relative to it, i.e. -pi/4 from vertical.
    (q_with(q2=np.pi / 4, q4=np.pi / 2), [0.42 * S - 0.526 * S, 0.0, 0.36 + 0.42 * S + 0.526 * S]),
    # q6 = -pi/2: the 0.126 m flange stub points to -x.
    (q_with(q6=-np.pi / 2), [-0.126, 0.0, 1.18]),
    # q3, q5, q7 spin about the vertical: no change at q = 0.
    (q_with(q3=1.0, q5=-0.7, q7=2.0), [0.0, 0.0, 1.306]),
]


@pytest.mark.parametrize("q, p_expected", FK_CASES)
def test_flange_forward_kinematics(plant, q, p_expected):
    X = frame_pose(plant, FLANGE_FRAME_NAME, q)
    np.testing.assert_allclose(X.translation(), p_expected, atol=1e-12)


def test_flange_height_and_orientation_at_zero(plant):
    X = frame_pose(plant, FLANGE_FRAME_NAME, np.zeros(7))
    assert X.translation()[2] == pytest.approx(iiwa.FLANGE_HEIGHT_AT_ZERO_M, abs=1e-12)
    np.testing.assert_allclose(X.rotation().matrix(), np.eye(3), atol=1e-12)


def test_joint_axes(plant):
    axes = [plant.GetJointByName(name).revolute_axis() for name in iiwa.JOINT_NAMES]
    expected = [[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]]
    np.testing.assert_allclose(axes, expected, atol=0)


def test_limits_read_back_from_parsed_plant(plant):
    deg = np.deg2rad
    np.testing.assert_allclose(
        plant.GetPositionUpperLimits(), deg([170, 120, 170, 120, 170, 120, 175]), rtol=1e-10
    )
    np.testing.assert_allclose(plant.GetPositionLowerLimits(), -plant.GetPositionUpperLimits())
    np.testing.assert_allclose(
        plant.GetVelocityUpperLimits(), deg([85, 85, 100, 75, 130, 135, 135]), rtol=1e-10
    )
    np.testing.assert_allclose(plant.GetEffortUpperLimits(), [320, 320, 176, 176, 110, 40, 40])
    np.testing.assert_allclose(Q_UPPER, plant.GetPositionUpperLimits(), rtol=1e-10)
    np.testing.assert_allclose(Q_LOWER, plant.GetPositionLowerLimits(), rtol=1e-10)
    np.testing.assert_allclose(V_LIMIT, plant.GetVelocityUpperLimits(), rtol=1e-10)
    assert plant.num_actuators() == 7


def test_masses_are_plausible(plant):
    context = plant.CreateDefaultContext()
    total = plant.CalcTotalMass(context)
    # The LBR iiwa 14 R820 weighs ~30 kg.
    assert 25.0 < total < 40.0


def test_camera_frame_on_flange(plant):
    rng = np.random.default_rng(1)
    for q in [np.zeros(7), Q_HOME, *rng.uniform(Q_LOWER, Q_UPPER, size=(3, 7))]:
        X_WF = frame_pose(plant, FLANGE_FRAME_NAME, q)
        X_WC = frame_pose(plant, CAMERA_FRAME_NAME, q)
        X_FC = X_WF.InvertAndCompose(X_WC)
        np.testing.assert_allclose(X_FC.translation(), [0, 0, CAMERA_OFFSET_M], atol=1e-12)
        np.testing.assert_allclose(X_FC.rotation().matrix(), np.eye(3), atol=1e-12)
    # At q = 0 the optical axis points straight up, camera x, y along world x, y.
    X_WC = frame_pose(plant, CAMERA_FRAME_NAME, np.zeros(7))
    np.testing.assert_allclose(X_WC.translation(), [0, 0, 1.356], atol=1e-12)
    # q2 = pi/2 folds the arm forward: the camera looks along world +x, its y stays world y.
    R = frame_pose(plant, CAMERA_FRAME_NAME, q_with(q2=np.pi / 2)).rotation().matrix()
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(R[:, 1], [0, 1, 0], atol=1e-12)


def test_model_is_self_contained():
    text = IIWA_URDF.read_text()
    assert "package://" not in text and "http" not in text and "<mesh" not in text


BLOCK_NETWORK = """
import socket
def _blocked(*args, **kwargs):
    raise OSError("network disabled by test")
socket.socket.connect = _blocked
socket.create_connection = _blocked
socket.getaddrinfo = _blocked
"""


def test_parses_with_network_blocked(tmp_path):
    # A sitecustomize blocks sockets in the child and in any Python helper it spawns (Drake's
    # remote-package downloader is one). DRAKE_ALLOW_NETWORK=none cannot be used: in Drake 1.51
    # it makes every Parser() throw, because the default PackageMap registers drake_models.
    (tmp_path / "sitecustomize.py").write_text(BLOCK_NETWORK)
    code = (
        "import socket\n"
        "try:\n    socket.create_connection(('pypi.org', 443))\n"
        "except OSError:\n    pass\n"
        "else:\n    raise SystemExit('network not blocked')\n"
        "from drakevs.robots.iiwa import make_iiwa_plant\n"
        "print(make_iiwa_plant().num_positions())\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(REPO)]))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "7"


def _eval(port, root_context):
    return port.Eval(port.get_system().GetMyContextFromRoot(root_context))


def test_station_ports_and_initial_state():
    builder = DiagramBuilder()
    station = add_iiwa_station(builder, time_step=0.0)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    set_initial_state(station, context, Q_HOME)
    port = station.joint_velocity_command
    port.FixValue(port.get_system().GetMyMutableContextFromRoot(context), np.zeros(7))

    np.testing.assert_allclose(_eval(station.joint_state, context), np.r_[Q_HOME, np.zeros(7)])
    np.testing.assert_allclose(_eval(station.q_desired, context), Q_HOME)
    X_RC = _eval(station.X_RC, context)
    assert isinstance(X_RC, RigidTransform)
    X_expected = iiwa.camera_pose(Q_HOME)
    np.testing.assert_allclose(X_RC.GetAsMatrix34(), X_expected.GetAsMatrix34(), atol=1e-12)
    # Q_HOME looks forward along world +x.
    np.testing.assert_allclose(X_RC.rotation().col(2), [1, 0, 0], atol=0.05)
    # Gravity is compensated: at rest with zero command the arm does not accelerate.
    plant_context = station.plant.GetMyContextFromRoot(context)
    xdot = station.plant.EvalTimeDerivatives(plant_context).CopyToVector()
    np.testing.assert_allclose(xdot, 0.0, atol=1e-9)
