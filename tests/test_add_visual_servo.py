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


# --- every argument checked before the builder is touched (BadInput naming it; the builder left as it was)

LIMITS = (-np.ones(7), np.ones(7))
BAD_JOINT_LIMITS = {
    "ragged": (np.zeros(3), np.ones(2)), "lower-above-upper": (np.ones(7), -np.ones(7)),
    "lower-equals-upper": (np.zeros(7), np.zeros(7)), "nan": (np.full(7, np.nan), np.ones(7)),
    "inf": (-np.ones(7), np.full(7, np.inf)), "minus-inf": (np.full(7, -np.inf), np.ones(7)),
    "one-array": np.zeros(7), "empty": (np.zeros(0), np.zeros(0)), "three-arrays": (LIMITS[0], LIMITS[1], LIMITS[1]),
    "strings": (np.full(7, "-1"), np.full(7, "1")), "string-lists": (["-1"] * 7, ["1"] * 7),
    "booleans": (np.zeros(7, bool), np.ones(7, bool)), "none-inside": ([None] * 7, np.ones(7)),
    "ragged-inside": ([[-1.0, -1.0], [-1.0]], np.ones(3)), "scalar": 1.0, "string": "limits", "dict": {"lo": 0},
}
BAD_VELOCITY_LIMITS = {
    "nan": np.full(7, np.nan), "inf": np.full(7, np.inf), "zero": np.zeros(7), "negative": -np.ones(7),
    "too-few": np.ones(6), "too-many": np.ones(8), "two-d": np.ones((1, 7)), "scalar": 1.0, "empty": np.ones(0),
    "strings": np.full(7, "1.0"), "booleans": np.ones(7, bool), "ragged": [1.0] * 6 + [[1.0]],
    "none-inside": [None] * 7, "string": "fast",
}


def _refused(builder, *args, words=(), **kwargs):
    """add_visual_servo(builder, ...) raises BadInput in one line holding `words`, and adds nothing to builder."""
    before = len(builder.GetSystems())
    with pytest.raises(drakevs.errors.BadInput) as err:
        drakevs.add_visual_servo(builder, *args, **kwargs)
    message = str(err.value)
    assert "\n" not in message and len(message) <= 300, message
    for word in words:
        assert word in message, (word, message)
    assert len(builder.GetSystems()) == before
    return message


@pytest.mark.parametrize("method", ["hybrid-ibvs", "qp"])
@pytest.mark.parametrize("kind", list(BAD_JOINT_LIMITS))
def test_bad_joint_limits_are_refused_naming_them(kind, method):
    """Ragged lengths were raw numpy errors, lower > upper and NaN/inf limits were accepted."""
    _refused(DiagramBuilder(), "seed2", method=method, joint_limits=BAD_JOINT_LIMITS[kind], words=("joint_limits",))


@pytest.mark.parametrize("kind", list(BAD_VELOCITY_LIMITS))
def test_bad_joint_velocity_limits_are_refused_naming_them(kind):
    _refused(DiagramBuilder(), "seed2", method="qp", joint_limits=LIMITS,
             joint_velocity_limits=BAD_VELOCITY_LIMITS[kind], words=("joint_velocity_limits",))


def test_joint_velocity_limits_without_joint_limits_are_refused():
    _refused(DiagramBuilder(), "seed2", method="qp", joint_velocity_limits=np.ones(7),
             words=("joint_velocity_limits", "joint_limits"))


def test_joint_limits_of_another_number_of_joints_than_the_stations_arm_are_refused():
    from drakevs.robots.iiwa import add_arm_station
    builder = DiagramBuilder()
    station = add_arm_station(builder)
    for limits in [(-np.ones(6), np.ones(6)), (-np.ones(8), np.ones(8))]:
        _refused(builder, "seed2", joint_limits=limits, station=station,
                 words=("joint_limits", f"{limits[0].size} joints", "has 7"))


@pytest.mark.parametrize("builder, word", [(None, "NoneType"), ("builder", "str"), (object(), "object")],
                         ids=["none", "string", "object"])
def test_a_builder_that_is_not_a_diagram_builder_is_refused(builder, word):
    with pytest.raises(drakevs.errors.BadInput, match=f"builder must be a pydrake DiagramBuilder, got {word}"):
        drakevs.add_visual_servo(builder, "seed2")


def test_a_builder_already_built_is_refused():
    from pydrake.systems.primitives import ConstantVectorSource
    builder = DiagramBuilder()
    builder.AddSystem(ConstantVectorSource([0.0]))
    builder.Build()
    with pytest.raises(drakevs.errors.BadInput, match="builder is already built"):
        drakevs.add_visual_servo(builder, "seed2")


@pytest.mark.parametrize("task", [["seed2"], 3, None, {"name": "seed2"}, b"seed2", ""], ids=repr)
def test_a_task_that_is_neither_a_task_nor_a_task_name_is_refused(task):
    _refused(DiagramBuilder(), task, words=("unknown task",))


def test_a_station_without_a_plant_and_camera_frame_is_refused():
    from types import SimpleNamespace
    _refused(DiagramBuilder(), "seed2", station=object(), words=("station", "MultibodyPlant"))
    _refused(DiagramBuilder(), "seed2", station=SimpleNamespace(plant=None, camera_frame=None), words=("station",))


def test_rendered_vision_on_a_station_without_a_scene_graph_is_refused():
    from types import SimpleNamespace
    from pydrake.multibody.plant import MultibodyPlant
    plant = MultibodyPlant(0.0)
    plant.Finalize()
    station = SimpleNamespace(plant=plant, camera_frame=plant.world_frame(), scene_graph=None)
    _refused(DiagramBuilder(), "seed2", vision="rendered", station=station, words=("station", "scene_graph"))


@pytest.mark.parametrize("name, config", [
    ("depth_model", RunConfig(estimation=drakevs.config.Estimation(depth="desired"))),
    ("latency", RunConfig(faults=drakevs.config.Faults(latency_steps=2))),
    ("hand_eye_error", RunConfig(faults=drakevs.config.Faults(hand_eye=(0.01, 0, 0, 0, 0, 0)))),
    ("fault_injector", RunConfig()),
    ("scene_graph", RunConfig(vision="rendered")), ("camera_pose", RunConfig(vision="rendered")),
], ids=lambda v: v if isinstance(v, str) else None)
def test_a_builder_holding_a_name_the_chain_adds_is_refused_before_build_aborts(name, config):
    """Build() aborts the process on a duplicate system name; the names a call adds besides VISION_CHAIN are
    checked too (only those it adds: a user's `scene_graph` is fine with ideal vision)."""
    from pydrake.systems.primitives import ConstantVectorSource
    builder = DiagramBuilder()
    builder.AddNamedSystem(name, ConstantVectorSource([0.0]))
    _refused(builder, "seed2", config, words=(repr(name),))
    if name == "scene_graph":
        drakevs.add_visual_servo(builder, "seed2")  # ideal vision adds no scene_graph


def test_good_joint_limits_in_any_array_form_give_the_joint_ports():
    limits = [list(LIMITS[0]), list(LIMITS[1])]
    servo = drakevs.add_visual_servo(DiagramBuilder(), "seed2", method="qp", joint_limits=limits,
                                     joint_velocity_limits=[1.5] * 7)
    assert servo.joint_positions.size() == 7 and servo.joint_velocity_map.size() == 42
    servo = drakevs.add_visual_servo(DiagramBuilder(), "seed2", method="hybrid-ibvs", joint_limits=np.stack(LIMITS))
    assert servo.joint_positions.size() == 7 and servo.joint_velocity_map is None


_ESTIMATION, _FAULTS = drakevs.config.Estimation, drakevs.config.Faults


@pytest.mark.parametrize("method", ["hybrid", "qp", "hybrid-ibvs"])
@pytest.mark.parametrize("estimation", [_ESTIMATION(), _ESTIMATION(depth="desired"),
                                        _ESTIMATION(depth="fixed", fixed_depth_m=0.5), _ESTIMATION(depth="pnp")],
                         ids=["true", "desired", "fixed", "pnp"])
@pytest.mark.parametrize("faults", [_FAULTS(), _FAULTS(latency_steps=2), _FAULTS(hand_eye=(0.01, 0, 0, 0, 0, 0))],
                         ids=["none", "latency", "hand-eye"])
@pytest.mark.parametrize("with_joints", [False, True])
def test_the_names_checked_before_adding_are_the_names_added(method, estimation, faults, with_joints):
    """The duplicate-name check reads a list of the systems a call adds (builders._names_added, kept by hand):
    every system the call adds is in it, or in VISION_CHAIN, and nothing else is."""
    from drakevs.builders import VISION_CHAIN, _names_added
    config = RunConfig(method=method, estimation=estimation, faults=faults)
    joint_limits = np.stack(LIMITS) if with_joints else None
    builder = DiagramBuilder()
    drakevs.add_visual_servo(builder, "seed2", config, joint_limits=joint_limits)
    added = {system.get_name() for system in builder.GetSystems()}
    assert added == set(VISION_CHAIN) | set(_names_added(config, None, joint_limits))
