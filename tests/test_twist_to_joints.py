"""TwistToJoints (camera twist -> joint velocities via DiffIK), the joint loop and camera IK."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Sine, VectorLogSink, ZeroOrderHold

from drakevs.robots.iiwa import (
    CAMERA_FRAME_NAME,
    Q_HOME,
    Q_LOWER,
    Q_UPPER,
    V_LIMIT,
    add_iiwa_station,
    camera_pose,
    configure_simulator,
    make_iiwa_plant,
    set_initial_state,
    solve_camera_ik,
)
from drakevs.core.se3 import exp_twist, theta_u
from drakevs.robots.twist_to_joints import TwistToJoints

Q_TEST = np.array([0.3, 0.5, -0.4, -1.4, 0.6, -0.9, 0.2])
V_SMALL = np.array([0.03, -0.02, 0.05, 0.1, -0.05, 0.15])  # [v; w] in C


@pytest.fixture(scope="module")
def plant():
    return make_iiwa_plant()


@pytest.fixture
def t2j(plant):
    return TwistToJoints(plant, plant.GetFrameByName(CAMERA_FRAME_NAME), period=0.02)


@pytest.fixture
def diffik_only(plant):
    return TwistToJoints(plant, plant.GetFrameByName(CAMERA_FRAME_NAME), 0.02, exact_step=False)


def solve(system, q, V, v=None, q_desired=None):
    context = system.CreateDefaultContext()
    system.GetInputPort("joint_state").FixValue(context, np.r_[q, np.zeros(7)])
    system.GetInputPort("V_C").FixValue(context, np.asarray(V, float))
    system.set_sampled_state(context, q, v, q_desired)
    qdot = system.GetOutputPort("joint_velocity_command").Eval(context).copy()
    scale = system.GetOutputPort("twist_scale").Eval(context)[0]
    return qdot, scale, context


def camera_jacobian_vw(plant, q):
    """Independent 6x7 Jacobian of [v; w] in C."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    C = plant.GetFrameByName(CAMERA_FRAME_NAME)
    J = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, C, np.zeros(3), plant.world_frame(), C
    )
    return np.vstack([J[3:], J[:3]])


def test_no_limit_binding_realises_the_twist(plant, diffik_only):
    qdot, scale, context = solve(diffik_only, Q_TEST, V_SMALL)
    J = camera_jacobian_vw(plant, Q_TEST)
    np.testing.assert_allclose(J @ qdot, V_SMALL, atol=1e-9)
    np.testing.assert_allclose(diffik_only.camera_jacobian(context), J, atol=1e-14)
    assert scale == pytest.approx(1.0, abs=1e-9)
    assert np.all(np.abs(qdot) < V_LIMIT)
    assert not diffik_only.exact_step_used(context)


def test_fast_path_equals_diffik(plant, diffik_only):
    # J+ V replaces DiffIK's QP when no limit is near: same answer, binding or not.
    from pydrake.multibody.inverse_kinematics import (
        DifferentialInverseKinematicsStatus,
        DoDifferentialInverseKinematics,
    )

    rng = np.random.default_rng(5)
    context = plant.CreateDefaultContext()
    C = plant.GetFrameByName(CAMERA_FRAME_NAME)
    fast = 0
    for _ in range(300):
        q = rng.uniform(0.95 * Q_LOWER, 0.95 * Q_UPPER)
        V = rng.normal(size=6) * rng.choice([0.01, 0.1, 0.5])
        qdot, scale, _ = solve(diffik_only, q, V)
        plant.SetPositions(context, q)
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, C, np.zeros(3), plant.world_frame(), C
        )
        result = DoDifferentialInverseKinematics(
            q, np.zeros(7), np.r_[V[3:], V[:3]], J, diffik_only._params
        )
        if result.status != DifferentialInverseKinematicsStatus.kSolutionFound:
            assert scale == 0.0 and not qdot.any()
            continue
        np.testing.assert_allclose(qdot, result.joint_velocities, rtol=0, atol=1e-9 * np.abs(qdot).max())
        fast += scale == 1.0
    assert fast > 100


def pose_error(X_a, X_b):
    """Largest |translation| (m) and rotation angle (rad) of X_a^-1 X_b, 4x4 arrays."""
    E = np.linalg.inv(X_a) @ X_b
    return np.abs(E[:3, 3]).max(), np.linalg.norm(theta_u(E[:3, :3]))


@pytest.mark.parametrize("lag", [0.0, 1e-4, 2e-3])
def test_exact_step_lands_on_the_free_camera_pose(plant, t2j, diffik_only, lag):
    # q_d ahead of the measured q (tracking lag): the target is based on the measured pose, and
    # q_d integrated over one period must end where the camera sits at X_C(q) exp(h V).
    V = 4.0 * V_SMALL
    q_desired = Q_TEST + lag * np.linspace(-1.0, 1.0, 7)
    h = t2j.period
    X_target = camera_pose(Q_TEST).GetAsMatrix4() @ exp_twist(V, h)
    qdot, scale, context = solve(t2j, Q_TEST, V, q_desired=q_desired)
    assert t2j.exact_step_used(context) and scale == pytest.approx(1.0, abs=1e-9)
    dp, dr = pose_error(camera_pose(q_desired + h * qdot).GetAsMatrix4(), X_target)
    assert dp < 2e-10 and dr < 2e-10  # TwistToJoints.CORRECTION_TOLERANCE
    # Holding DiffIK's first-order q_dot misses the target by O(h^2) (~1e-4 here).
    qdot_diffik, _, _ = solve(diffik_only, Q_TEST, V, q_desired=q_desired)
    dp, dr = pose_error(camera_pose(Q_TEST + h * qdot_diffik).GetAsMatrix4(), X_target)
    assert max(dp, dr) > 1e-5
    # The correction is second order: the exact command stays close to DiffIK's.
    np.testing.assert_allclose(qdot, qdot_diffik + (Q_TEST - q_desired) / h, atol=2e-2)


def test_exact_step_with_a_command_gain_lands_on_the_target(plant):
    # A joint reference that ramps commands in: q_d(t_k + h) = q_free + G q_dot with G < h, q_free
    # carrying the previous command's remainder. The command lands q_d on the target all the same.
    h, G = 0.02, 0.0165
    t2j = TwistToJoints(plant, plant.GetFrameByName(CAMERA_FRAME_NAME), h, command_gain=G)
    assert t2j.command_gain == G
    V = 4.0 * V_SMALL
    q_free = Q_TEST + 3e-3 * np.linspace(-1.0, 1.0, 7)
    X_target = camera_pose(Q_TEST).GetAsMatrix4() @ exp_twist(V, h)
    qdot, scale, context = solve(t2j, Q_TEST, V, q_desired=q_free)
    assert t2j.exact_step_used(context) and scale == pytest.approx(1.0, abs=1e-9)
    dp, dr = pose_error(camera_pose(q_free + G * qdot).GetAsMatrix4(), X_target)
    assert dp < 2e-10 and dr < 2e-10
    with pytest.raises(ValueError, match="command_gain"):
        TwistToJoints(plant, plant.GetFrameByName(CAMERA_FRAME_NAME), h, command_gain=0.03)


def test_limit_binding_keeps_diffiks_scaled_command(t2j, diffik_only):
    V = 25.0 * V_SMALL
    qdot, scale, context = solve(t2j, Q_TEST, V, q_desired=Q_TEST + 1e-4)
    qdot_diffik, scale_diffik, _ = solve(diffik_only, Q_TEST, V)
    assert scale < 1.0 and not t2j.exact_step_used(context)
    np.testing.assert_array_equal(qdot, qdot_diffik)
    assert scale == scale_diffik


def test_q_desired_is_sampled_and_falls_back_to_q(t2j):
    context = t2j.CreateDefaultContext()
    t2j.GetInputPort("joint_state").FixValue(context, np.r_[Q_TEST, np.zeros(7)])
    t2j.GetInputPort("V_C").FixValue(context, V_SMALL)
    # Unconnected: the sampled q stands for q_d.
    context.SetDiscreteState(t2j.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(context.get_discrete_state(1).value(), Q_TEST)
    t2j.GetInputPort("q_desired").FixValue(context, Q_HOME)
    context.SetDiscreteState(t2j.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(context.get_discrete_state(1).value(), Q_HOME)
    np.testing.assert_array_equal(context.get_discrete_state(0).value()[:7], Q_TEST)


def test_twist_convention_by_finite_differences(diffik_only):
    # X_WC(h) = X_WC(0) exp(h V_C): linear part first, both parts expressed in C.
    qdot, _, _ = solve(diffik_only, Q_TEST, V_SMALL)
    h = 1e-5
    X0 = camera_pose(Q_TEST)
    X_minus = camera_pose(Q_TEST - h * qdot)
    X_plus = camera_pose(Q_TEST + h * qdot)
    v_fd = X0.rotation().inverse().multiply(X_plus.translation() - X_minus.translation()) / (2 * h)
    angle_axis = (X_minus.rotation().inverse() @ X_plus.rotation()).ToAngleAxis()
    w_fd = angle_axis.angle() * angle_axis.axis() / (2 * h)
    np.testing.assert_allclose(np.r_[v_fd, w_fd], V_SMALL, atol=1e-7)


def test_velocity_limit_scales_the_twist(plant, t2j):
    V = 25.0 * V_SMALL
    qdot, scale, _ = solve(t2j, Q_TEST, V)
    J = camera_jacobian_vw(plant, Q_TEST)
    assert 0.0 < scale < 1.0
    # Same direction, shorter: J qdot = scale * V, and some joint sits at its limit.
    np.testing.assert_allclose(J @ qdot, scale * V, atol=1e-9)
    assert np.max(np.abs(qdot) / V_LIMIT) == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.abs(qdot) <= V_LIMIT + 1e-9)
    # Unconstrained, the same twist would need more than the limit.
    qdot_free = np.linalg.pinv(J) @ V
    assert np.max(np.abs(qdot_free) / V_LIMIT) == pytest.approx(1.0 / scale, rel=1e-6)


def test_position_limit_scales_the_twist(plant, t2j):
    # Joints 6 and 7 just below their upper limits (with one joint blocked the redundant arm
    # finds another way), twist rolling about the optical axis.
    q = Q_TEST.copy()
    q[5:] = Q_UPPER[5:] - 0.002
    J = camera_jacobian_vw(plant, q)
    V = np.array([0, 0, 0, 0, 0, 0.5])
    qdot, scale, _ = solve(t2j, q, V)
    assert 0.0 < scale < 1.0
    np.testing.assert_allclose(J @ qdot, scale * V, atol=1e-9)
    assert np.all(q + qdot * t2j.period <= Q_UPPER + 1e-9)
    # Away from the limits the same twist is realised in full.
    assert solve(t2j, Q_TEST, V)[1] == pytest.approx(1.0, abs=1e-9)


def test_infeasible_state_gives_zero_and_scale_zero(t2j):
    # Beyond a position limit by more than one period's worth of speed: DiffIK has no solution.
    q = Q_TEST.copy()
    q[0] = Q_UPPER[0] + 0.2
    qdot, scale, _ = solve(t2j, q, V_SMALL)
    np.testing.assert_array_equal(qdot, np.zeros(7))
    assert scale == 0.0


def test_zero_twist(t2j):
    qdot, scale, _ = solve(t2j, Q_TEST, np.zeros(6))
    np.testing.assert_allclose(qdot, 0.0, atol=1e-12)
    assert scale == 1.0


def test_output_uses_the_sample_not_the_live_state(t2j):
    qdot, _, context = solve(t2j, Q_TEST, V_SMALL)
    # The live joint state moves, but until the next periodic sample the command is unchanged.
    t2j.GetInputPort("joint_state").FixValue(context, np.r_[Q_HOME, np.zeros(7)])
    np.testing.assert_array_equal(
        t2j.GetOutputPort("joint_velocity_command").Eval(context), qdot
    )
    # The periodic event samples it.
    context.SetDiscreteState(t2j.EvalUniquePeriodicDiscreteUpdate(context))
    assert not np.allclose(t2j.GetOutputPort("joint_velocity_command").Eval(context), qdot)
    np.testing.assert_allclose(context.get_discrete_state(0).value()[:7], Q_HOME)


def test_initialization_samples_the_joint_state():
    builder = DiagramBuilder()
    station = add_iiwa_station(builder, time_step=1e-3)
    t2j = builder.AddSystem(TwistToJoints(station.plant, station.camera_frame))
    builder.Connect(station.joint_state, t2j.GetInputPort("joint_state"))
    builder.Connect(t2j.GetOutputPort("joint_velocity_command"), station.joint_velocity_command)
    builder.ExportInput(t2j.GetInputPort("V_C"), "V_C")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    diagram.get_input_port(0).FixValue(simulator.get_mutable_context(), V_SMALL)
    set_initial_state(station, simulator.get_mutable_context(), Q_TEST)
    simulator.Initialize()
    t2j_context = t2j.GetMyContextFromRoot(simulator.get_context())
    np.testing.assert_allclose(t2j_context.get_discrete_state(0).value()[:7], Q_TEST)
    simulator.AdvanceTo(0.1)
    X_RC = station.X_RC.Eval(station.X_RC.get_system().GetMyContextFromRoot(simulator.get_context()))
    # 0.1 s of a constant camera twist from rest: close to X0 exp(0.1 V).
    X0 = camera_pose(Q_TEST)
    p_expected = X0.translation() + X0.rotation().multiply(V_SMALL[:3]) * 0.1
    np.testing.assert_allclose(X_RC.translation(), p_expected, atol=2e-4)


def test_context_clone_is_independent(t2j):
    qdot, _, context = solve(t2j, Q_TEST, V_SMALL)
    clone = context.Clone()
    t2j.set_sampled_state(clone, Q_HOME)
    np.testing.assert_array_equal(t2j.GetOutputPort("joint_velocity_command").Eval(context), qdot)
    assert not np.allclose(t2j.GetOutputPort("joint_velocity_command").Eval(clone), qdot)


@pytest.mark.parametrize("time_step", [0.0, 1e-3])
def test_closed_loop_tracks_a_servo_like_command(time_step):
    builder = DiagramBuilder()
    station = add_iiwa_station(builder, time_step=time_step)
    amplitude = np.array([0.08, 0.06, 0.10, 0.25, 0.20, 0.30])
    sine = builder.AddSystem(Sine(amplitude, 2 * np.pi * np.full(6, 0.5), np.zeros(6)))
    hold = builder.AddSystem(ZeroOrderHold(0.02, 6))
    t2j = builder.AddSystem(TwistToJoints(station.plant, station.camera_frame, 0.02,
                                          command_gain=station.command_gain))
    builder.Connect(sine.get_output_port(0), hold.get_input_port())
    builder.Connect(hold.get_output_port(), t2j.GetInputPort("V_C"))
    builder.Connect(station.joint_state, t2j.GetInputPort("joint_state"))
    builder.Connect(station.q_desired_free, t2j.GetInputPort("q_desired"))
    builder.Connect(t2j.GetOutputPort("joint_velocity_command"), station.joint_velocity_command)
    q_log = builder.AddSystem(VectorLogSink(14, 0.005))
    qd_log = builder.AddSystem(VectorLogSink(7, 0.005))
    builder.Connect(station.joint_state, q_log.get_input_port())
    builder.Connect(station.q_desired, qd_log.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    configure_simulator(simulator)
    set_initial_state(station, simulator.get_mutable_context(), Q_HOME)
    simulator.Initialize()
    simulator.AdvanceTo(1.0)
    ctx = simulator.get_context()
    q = q_log.FindLog(ctx).data()[:7]
    q_d = qd_log.FindLog(ctx).data()
    assert np.abs(q - q_d).max() < 1e-3
    assert np.abs(q[:, -1] - Q_HOME).max() > 0.05  # it did move


def test_ik_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(0.6 * Q_LOWER, 0.6 * Q_UPPER)
        X = camera_pose(q)
        q_sol = solve_camera_ik(X, q + rng.normal(scale=0.2, size=7))
        X_sol = camera_pose(q_sol)
        np.testing.assert_allclose(X_sol.translation(), X.translation(), atol=1e-9)
        assert X.rotation().inverse().multiply(X_sol.rotation()).ToAngleAxis().angle() < 1e-9
        assert np.all(q_sol >= Q_LOWER) and np.all(q_sol <= Q_UPPER)


def test_ik_prefers_the_guess():
    X = camera_pose(Q_HOME)
    np.testing.assert_allclose(solve_camera_ik(X, Q_HOME), Q_HOME, atol=1e-6)


def test_ik_unreachable_raises():
    far = RigidTransform(RotationMatrix(), [2.0, 0.0, 0.5])  # reach is ~1.4 m
    with pytest.raises(ValueError, match="unreachable"):
        solve_camera_ik(far, num_random_seeds=2)
