"""drakevs as a library: its vision chain added to a user's own diagram (their plant, logger, visualiser)."""
import numpy as np
import pytest
from pydrake.geometry import (Box, FramePoseVector, GeometryFrame, GeometryInstance, IllustrationProperties,
                              Meshcat, MeshcatVisualizer, SceneGraph)
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

import drakevs
from drakevs.config import RunConfig
from drakevs.runner import run
from drakevs.scenarios import get_task

PERIOD = 0.02


class UserKinematicCamera(LeafSystem):
    """A user's kinematic camera plant, written against Drake alone: a body that moves with the twist it is
    given, X_WC(t) = X_WC(t_k) · exp((t − t_k) V), V held over each period; drawn as a box in a SceneGraph."""

    def __init__(self, X_WC_initial: RigidTransform, scene_graph: SceneGraph):
        super().__init__()
        self.source_id = scene_graph.RegisterSource("user_camera")
        self.frame_id = scene_graph.RegisterFrame(self.source_id, GeometryFrame("camera"))
        body = GeometryInstance(RigidTransform(), Box(0.1, 0.1, 0.05), "camera_body")
        body.set_illustration_properties(IllustrationProperties())
        scene_graph.RegisterGeometry(self.source_id, self.frame_id, body)
        self.V = self.DeclareVectorInputPort("V_C", 6)
        self.pose = self.DeclareDiscreteState(X_WC_initial.GetAsMatrix4().ravel())
        self.t_last = self.DeclareDiscreteState(1)
        self.X_WC = self.DeclareAbstractOutputPort("X_WC", lambda: abstract(RigidTransform()), self.calc_pose)
        self.DeclareAbstractOutputPort("geometry_pose", lambda: abstract(FramePoseVector()), self.calc_frames)
        self.DeclarePeriodicDiscreteUpdateEvent(PERIOD, 0.0, self.advance)

    def now(self, context) -> np.ndarray:
        X = context.get_discrete_state(self.pose).value().reshape(4, 4)
        h = context.get_time() - context.get_discrete_state(self.t_last).value()[0]
        return X @ se3_exp(self.V.Eval(context) * h)

    def advance(self, context, state):
        state.set_value(self.pose, self.now(context).ravel())
        state.set_value(self.t_last, [context.get_time()])

    def calc_pose(self, context, value):
        value.set_value(RigidTransform(self.now(context)))

    def calc_frames(self, context, value):
        poses = FramePoseVector()
        poses.set_value(self.frame_id, RigidTransform(self.now(context)))
        value.set_value(poses)


def se3_exp(V) -> np.ndarray:
    """The textbook exponential of a twist [v; ω] (Murray, Li & Sastry, Prop. 2.9), as a 4x4 pose."""
    v, w = V[:3], V[3:]
    theta = np.linalg.norm(w)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if theta < 1e-9:
        a, b, c = 1.0, 0.5, 1.0 / 6.0
    else:
        a, b, c = np.sin(theta) / theta, (1 - np.cos(theta)) / theta ** 2, (theta - np.sin(theta)) / theta ** 3
    X = np.eye(4)
    X[:3, :3] = np.eye(3) + a * K + b * K @ K
    X[:3, 3] = (np.eye(3) + b * K + c * K @ K) @ v
    return X


def abstract(value):
    from pydrake.common.value import AbstractValue
    return AbstractValue.Make(value)


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def users_diagram_pixels(task, method, meshcat) -> np.ndarray:
    """The user's diagram: their plant, SceneGraph + Meshcat, a logger, and drakevs's chain between them; the
    logged pixels (steps, N, 2) of a 20 s simulation."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    camera = builder.AddSystem(UserKinematicCamera(RigidTransform(task.X_WC_initial), scene_graph))
    builder.Connect(camera.get_output_port(1), scene_graph.get_source_pose_port(camera.source_id))
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    servo = drakevs.add_visual_servo(builder, task, method=method)
    builder.Connect(camera.X_WC, servo.X_WC)
    builder.Connect(servo.V_C, camera.V)
    logger = builder.AddSystem(VectorLogSink(servo.pixels.size(), PERIOD))
    builder.Connect(servo.pixels, logger.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(RunConfig().duration)
    return logger.FindLog(simulator.get_context()).data().T.reshape(-1, task.n_points, 2)


@pytest.mark.parametrize("method", ["hybrid", "kc2011", "pbvs"])
def test_a_users_own_diagram_with_add_visual_servo_equals_run_on_seed2(method, meshcat):
    task = get_task("seed2")
    reference = run(task, RunConfig(method=method))
    pixels = users_diagram_pixels(task, method, meshcat)
    steps = reference.log.n_steps
    assert reference.status == "converged"
    assert pixels.shape[0] >= steps
    np.testing.assert_allclose(pixels[:steps], reference.log.pixels, atol=1e-9, rtol=0.0)


def test_the_blocks_take_method_names_and_rigid_transforms():
    from drakevs.systems import GroundTruthPoseEstimator, HybridController, WeightComputer
    from drakevs.core.weights import WeightParams
    task = get_task("seed2")
    with pytest.raises(ValueError, match="unknown method 'hybird'"):
        HybridController("hybird", np.zeros((6, 2)), np.ones(6), 0.5, PERIOD)
    WeightComputer("hybrid", 6, task.intrinsics, WeightParams(), RigidTransform(task.X_CdesC_initial))
    estimator = GroundTruthPoseEstimator(6, RigidTransform(task.X_WO), RigidTransform(task.X_WC_desired))
    context = estimator.CreateDefaultContext()
    X_CO = RigidTransform(np.linalg.inv(task.X_WC_desired) @ task.X_WO)
    estimator.GetInputPort("X_CO_true").FixValue(context, X_CO)
    # At the desired pose the camera sits at the origin of the desired camera frame.
    X_CdesC = estimator.GetOutputPort("X_CdesC").Eval(context).GetAsMatrix4()
    np.testing.assert_allclose(X_CdesC, np.eye(4), atol=1e-12)


def test_the_closed_loop_diagram_exports_its_ports():
    from drakevs.loop import build_closed_loop
    loop = build_closed_loop(get_task("seed2"), RunConfig(method="hybrid"))
    inputs = {loop.diagram.get_input_port(i).get_name() for i in range(loop.diagram.num_input_ports())}
    outputs = {loop.diagram.get_output_port(i).get_name() for i in range(loop.diagram.num_output_ports())}
    assert inputs == {"X_WO"}
    assert outputs == {"X_WC", "V_C", "pixels", "lambdas", "error_norm"}
    context = loop.diagram.CreateDefaultContext()
    pixels = loop.diagram.GetOutputPort("pixels").Eval(context).reshape(-1, 2)
    np.testing.assert_allclose(pixels, get_task("seed2").view(get_task("seed2").X_WC_initial)[0], atol=1e-9)


def test_a_second_vision_chain_on_one_builder_is_refused_before_build():
    """Build() would abort the process on the duplicate system names."""
    builder = DiagramBuilder()
    drakevs.add_visual_servo(builder, "seed2")
    with pytest.raises(drakevs.errors.BadInput, match="already holds a vision chain"):
        drakevs.add_visual_servo(builder, "seed2")


@pytest.mark.parametrize("config, named", [({"method": "ibvs"}, "RunConfig"), ("hybrid", "RunConfig"),
                                           (RunConfig(method="2.5d", reference_point=6), "reference_point")])
def test_add_visual_servo_and_run_check_the_run_as_the_command_line_does(config, named):
    with pytest.raises(drakevs.errors.BadInput, match=named):
        drakevs.add_visual_servo(DiagramBuilder(), "seed2", config)
    with pytest.raises(drakevs.errors.BadInput, match=named):
        run(get_task("seed2"), config)


def test_run_takes_a_task_name():
    assert run("seed1", RunConfig(duration=0.1)).task == "seed1"
