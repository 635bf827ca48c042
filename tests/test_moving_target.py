"""A moving target: the object pose input of the vision chain, the task-file motion, and the tracking metrics."""
import re

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, PrismaticJoint, SpatialInertia, UnitInertia
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

import drakevs
from drakevs.config import RunConfig
from drakevs.robots.free_camera import FreeFlyingCamera
from drakevs.robots.iiwa.station import CameraPoseSelector
from drakevs.runner import run
from drakevs.scenarios import get_task
from drakevs.errors import BadInput
from drakevs.scenarios.target_motion import MAX_ANGULAR_SPEED_RAD_S, MAX_LINEAR_SPEED_M_S, TargetMotion, \
    desired_camera_at
from dataclasses import replace
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SPEED = 0.05  # m/s along the scene's x axis


def object_on_a_sliding_body(builder, X_WO):
    """A plant body on a frictionless prismatic rail along world x, the object frame fixed to it at X_WO (q = 0);
    returns the plant and the object frame's pose port."""
    plant = builder.AddSystem(MultibodyPlant(0.0))
    body = plant.AddRigidBody("cart", SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.1)))
    rail = plant.AddJoint(PrismaticJoint("rail", plant.world_frame(), body.body_frame(), [1.0, 0.0, 0.0]))
    frame_O = plant.AddFrame(FixedOffsetFrame("object", body.body_frame(), RigidTransform(X_WO)))
    plant.Finalize()
    selector = builder.AddSystem(CameraPoseSelector(plant, frame_O))
    builder.Connect(plant.get_body_poses_output_port(), selector.GetInputPort("body_poses"))
    return plant, rail, selector.GetOutputPort("X_RC")


def test_an_object_fixed_to_a_moving_plant_body_is_servoed_as_the_task_files_moving_target():
    task = get_task("seed1")
    config = RunConfig(method="hybrid", duration=8.0)
    builder = DiagramBuilder()
    plant, rail, X_WO = object_on_a_sliding_body(builder, task.X_WO)
    camera = builder.AddSystem(FreeFlyingCamera(task.X_WC_initial, config.period))
    servo = drakevs.add_visual_servo(builder, task, config)
    builder.Connect(camera.GetOutputPort("X_WC"), servo.X_WC)
    builder.Connect(X_WO, servo.X_WO)
    builder.Connect(servo.V_C, camera.GetInputPort("V_C"))
    logger = builder.AddSystem(VectorLogSink(servo.pixels.size(), config.period))
    builder.Connect(servo.pixels, logger.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    rail.set_translation_rate(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), SPEED)
    simulator.AdvanceTo(config.duration)
    pixels = logger.FindLog(simulator.get_context()).data().T.reshape(-1, task.n_points, 2)

    moving = replace(task, target_motion=TargetMotion(linear_velocity=(SPEED, 0.0, 0.0)))
    reference = run(moving, config)
    steps = reference.log.n_steps
    np.testing.assert_allclose(pixels[:steps], reference.log.pixels, atol=1e-9, rtol=0.0)
    # The camera went after the object (0.4 m in 8 s) and trails the moving goal by the lag of a proportional
    # law, v/μ = 0.1 m (measured 0.098 m: 8 s leave e^-4 of the start's transient).
    p_end = reference.log.p_WC[-1]
    goal_end = desired_camera_at(moving, reference.log.t[-1])[:3, 3]
    assert np.linalg.norm(p_end - goal_end) == pytest.approx(SPEED / config.gain, rel=0.05)


def test_pbvs_lags_a_constant_velocity_goal_by_its_speed_over_the_gain():
    # A proportional law on t = p_C*C against a goal moving at v settles on the lag |t| = |v| / μ.
    task = get_task(str(EXAMPLES / "moving_target.yaml"))
    result = run(task, RunConfig(method="pbvs", gain=0.5, duration=12.0))
    m = task.target_motion
    p_goal_in_O = (np.linalg.inv(task.X_WO) @ task.X_WC_desired)[:3, 3]
    v_goal = np.asarray(m.linear_velocity) + np.cross(m.angular_velocity, task.X_WO[:3, :3] @ p_goal_in_O)
    assert result.metrics["tracking_error_m"] == pytest.approx(np.linalg.norm(v_goal) / 0.5, rel=0.03)


def test_the_moving_target_example_converges_once_the_target_stops():
    task = get_task(str(EXAMPLES / "moving_target.yaml"))
    assert task.target_motion == TargetMotion((0.04, 0.0, 0.01), (0.0, 0.0, 0.03), 10.0)
    result = run(task, RunConfig(method="hybrid", duration=25.0))
    assert result.status == "converged"
    # The goal the final errors are measured against is the moved one.
    assert result.metrics["final_position_error_m"] < 1e-3
    assert 40.0 < result.metrics["tracking_error_px"] < 70.0  # measured 54.8 px (examples/measurements/library.md)


@pytest.mark.parametrize("method", ["ibvs", "hybrid"])
def test_the_stability_truth_of_a_moving_target_is_relative_to_the_object(method):
    """With every estimate true but for a 1e-9 depth scale, Ĵ_h equals the true J_h at every step, so the
    condition's eigenvalues are 1 (to ~1e-9): the truth must be taken relative to the moving object, not the
    object's initial pose (which put min_stability_eig at 0.19 for ibvs on this task, measured)."""
    task = get_task(str(EXAMPLES / "moving_target.yaml"))
    config = replace(RunConfig(method=method, duration=10.0), estimation=replace(RunConfig().estimation,
                                                                                 depth_scale=1.0 + 1e-9))
    result = run(task, config)
    assert result.metrics["stability_applicable"] is True
    assert result.metrics["min_stability_eig"] == pytest.approx(1.0, abs=1e-6)


def test_target_motion_rows_are_checked():
    with pytest.raises(ValueError, match=re.escape("target_motion.linear_velocity[1] must be finite")):
        TargetMotion(linear_velocity=(0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="target_motion.until_s"):
        TargetMotion(until_s=-1.0)


VELOCITY_BOUNDS = {"linear_velocity": MAX_LINEAR_SPEED_M_S, "angular_velocity": MAX_ANGULAR_SPEED_RAD_S}


@pytest.mark.parametrize("k", range(3))
@pytest.mark.parametrize("name", VELOCITY_BOUNDS)
@pytest.mark.parametrize("factor", [1.000001, 10.0, 1e290, -1.000001, -1e290])
def test_a_velocity_past_its_bound_is_refused_naming_the_component(name, k, factor):
    velocity = [0.0, 0.0, 0.0]
    velocity[k] = factor * VELOCITY_BOUNDS[name]
    with pytest.raises(BadInput, match=re.escape(f"target_motion.{name}[{k}] must be at most")
                       if factor > 0 else re.escape(f"target_motion.{name}[{k}] must be at least")):
        TargetMotion(**{name: tuple(velocity)})


@pytest.mark.parametrize("name", VELOCITY_BOUNDS)
def test_a_velocity_at_its_bound_is_accepted(name):
    bound = VELOCITY_BOUNDS[name]
    motion = TargetMotion(**{name: (bound, -bound, 0.0)})
    assert getattr(motion, name) == (bound, -bound, 0.0)


def test_a_moving_target_is_refused_with_rendered_vision():
    task = replace(get_task("seed1"), target_motion=TargetMotion(linear_velocity=(0.01, 0.0, 0.0)))
    with pytest.raises(ValueError, match="target_motion"):
        run(task, RunConfig(vision="rendered", duration=0.1))


@pytest.mark.parametrize("motion, message", [
    ("{linear_velocity: [0.1, 0.0]}", "target_motion.linear_velocity must have 3 numbers, got 2"),
    ("{angular_velocity: [0.1, 0.0, x]}", "target_motion.angular_velocity[2] must be a number"),
    ("{until_s: -2.0}", "target_motion.until_s must be a non-negative finite time"),
    ("{linear_velocity: [1.0e+300, 0.0, 0]}", "target_motion.linear_velocity[0] must be at most 1e+06"),
    ("{angular_velocity: [0.0, -1.0e+5, 0]}", "target_motion.angular_velocity[1] must be at least -10000"),
    ("{linear_velocity: [0.0, 0.0, .inf]}", "target_motion.linear_velocity[2] must be finite"),
    ("{speed: 1.0}", "unknown field 'target_motion.speed'"),
])
def test_a_bad_target_motion_in_a_task_file_is_one_line_naming_the_field(tmp_path, motion, message):
    path = tmp_path / "bad.yaml"
    path.write_text((EXAMPLES / "moving_target.yaml").read_text().split("target_motion:")[0]
                    + f"target_motion: {motion}\n")
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        get_task(str(path))
    assert "\n" not in str(err.value)
