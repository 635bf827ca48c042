"""The built closed loops contain the SPEC blocks, wired in order from the camera to the plant."""
import pytest

from drakevs.config import RunConfig
from drakevs.loop import VISION_CHAIN, build_closed_loop
from drakevs.scenarios import seed_task
from drakevs.scenarios.placement import place_for_iiwa


def signal_graph(diagram):
    """{system name: set of system names it feeds}, over the diagram's connections."""
    edges = {}
    for (dst, _), (src, _) in diagram.connection_map().items():
        edges.setdefault(src.get_name(), set()).add(dst.get_name())
    return edges


def reaches(edges, start, goal, avoid=()):
    seen, todo = set(), [start]
    while todo:
        node = todo.pop()
        if node == goal:
            return True
        if node in seen or node in avoid:
            continue
        seen.add(node)
        todo.extend(edges.get(node, ()))
    return False


@pytest.fixture(scope="module")
def iiwa_loop():
    return build_closed_loop(place_for_iiwa(seed_task("seed2")), RunConfig(method="hybrid", robot="iiwa"))


def test_iiwa_loop_contains_every_vision_block_and_the_joint_loop(iiwa_loop):
    names = {s.get_name() for s in iiwa_loop.diagram.GetSystems()}
    for name in VISION_CHAIN + ("twist_to_joints", "iiwa_q_desired", "iiwa_controller", "plant"):
        assert name in names, name


def test_iiwa_loop_is_wired_camera_to_controller_to_plant_through_the_joint_loop(iiwa_loop):
    edges = signal_graph(iiwa_loop.diagram)
    chain = list(VISION_CHAIN)
    # Each block feeds the next one (directly or through a pass-through such as the fault injector) ...
    for a, b in zip(chain, chain[1:]):
        assert reaches(edges, a, b, avoid=set(chain) - {a, b}), f"{a} does not feed {b}"
    # ... the controller's twist reaches the plant only through DiffIK and the joint loop ...
    assert edges["hybrid_controller"] == {"twist_to_joints"} | {n for n in edges["hybrid_controller"]
                                                                 if n.startswith("log_")}
    assert reaches(edges, "twist_to_joints", "iiwa_q_desired")
    assert reaches(edges, "iiwa_q_desired", "iiwa_controller")
    assert "plant" in edges["iiwa_controller"]
    # ... and the plant closes the loop into the camera model.
    assert reaches(edges, "plant", "camera_model", avoid={"hybrid_controller"})


def test_free_loop_closes_through_the_free_camera():
    loop = build_closed_loop(seed_task("seed1"), RunConfig(method="ibvs"))
    edges = signal_graph(loop.diagram)
    assert "free_camera" in edges["hybrid_controller"]
    assert reaches(edges, "free_camera", "camera_model")
    for a, b in zip(VISION_CHAIN, VISION_CHAIN[1:]):
        assert reaches(edges, a, b, avoid=set(VISION_CHAIN) - {a, b}), f"{a} does not feed {b}"


@pytest.mark.parametrize("method", ["pbvs", "hybrid"])
def test_no_python_runs_between_control_instants_on_the_1ms_plant(method):
    # Issue 3: at the 1 ms plant steps between two control instants only C++ systems work (plant,
    # joint reference, inverse dynamics); every Python system acts at the control instants only.
    import sys

    from drakevs.runner import make_simulator

    loop = build_closed_loop(place_for_iiwa(seed_task("seed2")),
                             RunConfig(method=method, robot="iiwa", plant_time_step=1e-3))
    simulator = make_simulator(loop)
    simulator.Initialize()
    assert simulator.get_context().num_continuous_states() == 0
    simulator.AdvanceTo(0.025)  # past the events at 0.02
    calls = []

    def profile(frame, event, arg):
        if event == "call" and "drakevs" in frame.f_code.co_filename:
            calls.append(frame.f_code.co_name)

    steps = simulator.get_num_steps_taken()
    sys.setprofile(profile)
    try:
        simulator.AdvanceTo(0.039)  # plant steps only
    finally:
        sys.setprofile(None)
    assert simulator.get_num_steps_taken() - steps == 14
    assert calls == []
