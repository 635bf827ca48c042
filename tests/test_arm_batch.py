"""The iiwa batch engine (drakevs.arm_batch) against the Drake diagram, and its kinematics against Drake's."""
import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from drakevs.arm_batch import evaluate_arm_batch
from drakevs.config import RunConfig
from drakevs.core.kinematics import camera_kinematics
from drakevs.robots.iiwa import IIWA14, joint_reference
from drakevs.runner import run
from drakevs.scenarios import seed_task
from drakevs.scenarios.benchmarks import get_task_set

PIXEL_TOL = 1e-3  # px, where no limit binds
TRACKED_RAD = 1e-9  # max |q - q_d| of the diagram's joint loop below which it tracked (no effort limit bound)


def test_camera_pose_and_jacobian_match_drake():
    chain, plant = IIWA14.chain(), IIWA14.shared_plant()
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(IIWA14.camera_frame)
    q = np.random.default_rng(0).uniform(IIWA14.q_lower, IIWA14.q_upper, size=(20, 7))
    X, J = camera_kinematics(chain, q)
    for b in range(len(q)):
        plant.SetPositions(context, q[b])
        np.testing.assert_allclose(X[b], frame.CalcPoseInWorld(context).GetAsMatrix4(), rtol=0, atol=1e-14)
        J_wv = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame, np.zeros(3),
                                                 plant.world_frame(), frame)
        np.testing.assert_allclose(J[b], np.vstack([J_wv[3:], J_wv[:3]]), rtol=0, atol=1e-14)


def test_reference_period_map_equals_its_plant_steps():
    # One period = one plant step with the held command, then N - 1 with the new one (the diagram's order).
    from drakevs.arm_batch import _ArmBatchLoop
    ref = joint_reference(1e-3, 0.02)
    rng = np.random.default_rng(1)
    s0, u_held, u_new = rng.normal(size=ref.num_states), 0.4, -0.9
    s = ref.A @ s0 + ref.B[:, 0] * u_held
    for _ in range(19):
        s = ref.A @ s + ref.B[:, 0] * u_new
    loop = _ArmBatchLoop.__new__(_ArmBatchLoop)
    N = 20
    P = np.linalg.matrix_power(ref.A, N)
    Ph = np.linalg.matrix_power(ref.A, N - 1) @ ref.B[:, 0]
    Pn = sum(np.linalg.matrix_power(ref.A, j) @ ref.B[:, 0] for j in range(N - 1))
    np.testing.assert_allclose(P @ s0 + Ph * u_held + Pn * u_new, s, rtol=0, atol=1e-13)
    del loop


def _compare(task, method, duration):
    config = RunConfig(method=method, robot="iiwa", duration=duration)
    traces = []
    batch = evaluate_arm_batch([task], config, stability=False, traces=traces)[0]
    diagram = run(task, config)
    pixels_b = traces[0]["pixels"]
    pixels_d = diagram.log.pixels
    steps = min(len(pixels_b), len(pixels_d))
    return batch, diagram, pixels_b[:steps], pixels_d[:steps], traces[0]["q"][:steps], diagram.log


@pytest.mark.parametrize("task, method", [("seed2", "hybrid"), ("seed1", "pbvs")])
def test_seed_task_image_trajectory_matches_the_diagram(task, method):
    batch, diagram, pb, pd, qb, log = _compare(seed_task(task), method, 4.0)
    assert batch.status == diagram.status
    assert np.abs(pb - pd).max() <= PIXEL_TOL
    np.testing.assert_allclose(qb, log.joint_positions[:len(qb)], rtol=0, atol=1e-9)


METHODS = ("ibvs", "pbvs", "2.5d", "kc2011", "hybrid", "hybrid-ibvs", "hybrid-pbvs")


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_seed_and_random_tasks_match_the_diagram(method):
    # Image trajectories within PIXEL_TOL where no limit binds, the same status everywhere, on both seed tasks and
    # 20 random tasks, 20 s each. No limit binds: DiffIK never scaled the twist (twist_scale 1 all along) and the
    # joint loop tracked q_d (the kinematic arm is q = q_d; where an effort limit clips the torques the dynamic arm
    # lags, e.g. random-0-00011 under ibvs: 6.8e-4 rad, 0.098 px).
    tracked = 0
    tasks = [seed_task("seed1"), seed_task("seed2")] + list(get_task_set("random:20"))
    compared = 0
    for task in tasks:
        config = RunConfig(method=method, robot="iiwa", duration=20.0)
        if evaluate_arm_batch([task], config, stability=False)[0].status == "error":
            # A start or goal the arm cannot reach: the batch engine's error row, the diagram refuses the task.
            with pytest.raises(ValueError, match="unreachable"):
                run(task, config)
            continue
        compared += 1
        batch, diagram, pb, pd, _, log = _compare(task, method, 20.0)
        assert batch.status == diagram.status, (task.name, batch.status, diagram.status)
        scale = log.extra.get("twist_scale")
        unscaled = scale is None or np.all(np.abs(scale[:len(pb)] - 1.0) < 1e-9)
        if unscaled and diagram.metrics["max_tracking_error_rad"] < TRACKED_RAD:
            tracked += 1
            assert np.abs(pb - pd).max() <= PIXEL_TOL, task.name
    assert tracked >= 9, tracked  # the comparison is not vacuous (measured: ibvs and hybrid-ibvs 9, 2.5d 14, the others 15 of the 16)
    assert compared == 16  # of the 22: 6 of random:20 are out of the arm's reach (random-0-00002, 4, 6, 9, 10, 14)
