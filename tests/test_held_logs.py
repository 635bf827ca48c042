"""The logged pose and X_C*C estimate come from held states (free camera, controller), the measured pixels and the
unscaled depths from their source ports: the log still holds, row k, what the blocks output at t_k."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drakevs.config import Estimation, Faults, RunConfig
from drakevs.loop import build_closed_loop
from drakevs.runner import collect_log
from drakevs.scenarios import seed_task
from drakevs.systems.pose_vector import PoseVector

STEPS = 12


def _as_vector(X):
    """[p; R row-major] of a RigidTransform (pose_vector's layout)."""
    M = X.GetAsMatrix4()
    return np.concatenate([M[:3, 3], M[:3, :3].ravel()])


def _stepped(config):
    """(log, {name: (STEPS + 1, ...) port values at t_0..t_STEPS}), the ports read after each instant's publish."""
    task = seed_task("seed2")
    loop = build_closed_loop(task, config)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    systems = {name: loop.diagram.GetSubsystemByName(name) for name in ("free_camera", "pose_estimator",
                                                                         "camera_model", "feature_extractor")}

    def read(system, port):
        return systems[system].GetOutputPort(port).Eval(systems[system].GetMyContextFromRoot(context))

    seen = {"pose": [], "X_CdesC": [], "pixels": [], "depths": [], "depth_estimates": []}
    for k in range(STEPS + 1):
        simulator.AdvanceTo(k * config.period)
        seen["pose"].append(_as_vector(read("free_camera", "X_WC")))
        seen["X_CdesC"].append(_as_vector(read("pose_estimator", "X_CdesC")))
        seen["pixels"].append(read("camera_model", "pixels"))
        seen["depths"].append(read("camera_model", "depths"))
        seen["depth_estimates"].append(read("feature_extractor", "depth_estimates"))
    return collect_log(loop, context), {name: np.array(v) for name, v in seen.items()}, loop


@pytest.mark.parametrize("config", [RunConfig(method="hybrid"), RunConfig(method="pbvs", pose="pnp"),
                                    RunConfig(method="hybrid", estimation=Estimation(depth_scale=1.2))],
                         ids=["hybrid", "pnp", "depth_scale"])
def test_logged_pose_and_estimate_are_the_ports_values_at_each_instant(config):
    log, seen, _ = _stepped(config)
    assert log.n_steps == STEPS
    np.testing.assert_array_equal(log.p_WC, seen["pose"][:STEPS, :3])
    np.testing.assert_array_equal(log.R_WC.reshape(STEPS, 9), seen["pose"][:STEPS, 3:])
    np.testing.assert_array_equal(log.X_CdesC_estimate, seen["X_CdesC"][:STEPS])
    np.testing.assert_array_equal(log.pixels.reshape(STEPS, -1), seen["pixels"][:STEPS])
    np.testing.assert_array_equal(log.depth_estimates, seen["depth_estimates"][:STEPS])
    if config.depth_model == "true":  # the camera's depths, scaled (or themselves: the source port is wired)
        np.testing.assert_array_equal(seen["depth_estimates"], config.estimation.depth_scale * seen["depths"])


def test_the_held_ports_hold_the_value_of_the_last_control_instant():
    config = RunConfig(method="hybrid")
    task = seed_task("seed2")
    loop = build_closed_loop(task, config)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    camera, estimator, controller = (loop.diagram.GetSubsystemByName(n)
                                     for n in ("free_camera", "pose_estimator", "hybrid_controller"))
    previous = None
    for k in range(1, 6):
        simulator.AdvanceTo(k * config.period)  # after the publish at t_k, before its updates
        if previous is not None:
            np.testing.assert_array_equal(camera.GetOutputPort("X_WC_held").Eval(camera.GetMyContextFromRoot(context)),
                                          previous[0])
            np.testing.assert_array_equal(
                controller.GetOutputPort("X_CdesC_held").Eval(controller.GetMyContextFromRoot(context)), previous[1])
        previous = (_as_vector(camera.GetOutputPort("X_WC").Eval(camera.GetMyContextFromRoot(context))),
                    _as_vector(estimator.GetOutputPort("X_CdesC").Eval(estimator.GetMyContextFromRoot(context))))


def _sources(loop, block, port):
    """{(source system name, source port name)} feeding `block`'s input `port`."""
    return {(src.get_name(), src.get_output_port(j).get_name()) for (dst, i), (src, j) in
            loop.diagram.connection_map().items() if dst.get_name() == block
            and dst.get_input_port(i).get_name() == port}


def test_the_measured_pixels_pass_the_fault_injector_only_when_a_fault_changes_them():
    plain = build_closed_loop(seed_task("seed2"), RunConfig(faults=Faults(occlusions=((1, 1.0, 2.0),))))
    noisy = build_closed_loop(seed_task("seed2"), RunConfig(faults=Faults(pixel_noise_px=0.5)))
    for block in ("weight_computer", "feature_extractor"):
        assert _sources(plain, block, "pixels") == {("camera_model", "pixels")}
        assert _sources(noisy, block, "pixels") == {("fault_injector", "pixels")}
        assert _sources(plain, block, "visible") == {("fault_injector", "visible")}
    assert _sources(plain, "hybrid_controller", "depth_estimates") == {("camera_model", "depths")}
    assert not any(isinstance(s, PoseVector) for s in plain.diagram.GetSystems())
