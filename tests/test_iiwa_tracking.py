"""Issue 3: the iiwa's joint loop tracks its reference, |q - q_d| < 1e-3 rad at every plant step.

The reference (``iiwa.joint_reference``) ramps each velocity command in and feeds its acceleration
forward, q_d being the exact integral of v_d; the computed-torque loop then tracks it to rounding
error while the torques stay within the effort limits, where a velocity step needed more torque
than joint 1 has (seed2's first period lagged 1.46e-3 rad). TwistToJoints lands the reference on
the exact step's target through the reference's free end and command gain.

    python3 tests/test_iiwa_tracking.py   # prints the peak |q - q_d| per plant, method and task
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drakevs.config import RunConfig  # noqa: E402
from drakevs.core.law import METHODS  # noqa: E402
from drakevs.loop import build_closed_loop  # noqa: E402
from drakevs.robots import iiwa  # noqa: E402
from drakevs.runner import make_simulator  # noqa: E402
from drakevs.scenarios import seed_task  # noqa: E402
from drakevs.scenarios.placement import place_for_iiwa  # noqa: E402

TOLERANCE_RAD = 1e-3
PLANTS = (1e-3, 0.0)
TASKS = ("seed1", "seed2")


def peak_tracking_error(task: str, method: str, time_step: float, duration: float | None = None):
    """(largest |q - q_d| over every 1 ms sample of the run, the ClosedLoop), stepping as runner.run does."""
    config = RunConfig(method=method, robot="iiwa", plant_time_step=time_step)
    if duration is not None:
        config = replace(config, duration=duration)
    loop = build_closed_loop(place_for_iiwa(seed_task(task)), config, tracking_log_period=1e-3)
    simulator = make_simulator(loop)
    simulator.Initialize()
    for k in range(1, int(round(config.duration / config.period)) + 1):
        simulator.AdvanceTo(k * config.period)
    return loop.max_tracking_error(simulator.get_context()), loop


@pytest.mark.parametrize("time_step", PLANTS)
def test_reference_prediction_matches_the_reference(time_step):
    # free end + command_gain * v is where q_d is one control period after a command v.
    ref = iiwa.joint_reference(time_step, 0.02)
    rng = np.random.default_rng(4)
    s0 = rng.normal(size=ref.num_states)
    u_held, v = 0.3, -0.7
    predicted = (ref.free_C @ s0)[0] + ref.free_D[0, 0] * u_held + ref.command_gain * v
    if time_step > 0.0:
        s = ref.A @ s0 + ref.B[:, 0] * u_held  # the step at t_k still takes the held command
        for _ in range(int(round(0.02 / time_step)) - 1):
            s = ref.A @ s + ref.B[:, 0] * v
        reached = (ref.Cq @ s)[0]
    else:
        from scipy.integrate import solve_ivp
        sol = solve_ivp(lambda t, s: ref.A @ s + ref.B[:, 0] * v, (0.0, 0.02), s0, rtol=1e-12, atol=1e-12)
        reached = (ref.Cq @ sol.y[:, -1])[0]
    assert reached == pytest.approx(predicted, abs=1e-12)
    assert 0.0 < ref.command_gain < 0.02


def test_discrete_reference_steps_like_the_plant():
    # v_d[k+1] = v_d[k] + h a_ff[k] and q_d[k+1] = q_d[k] + h v_d[k+1]: semi-implicit Euler, as the
    # discrete plant steps, so a plant applying a_ff follows q_d exactly.
    h = 1e-3
    ref = iiwa.joint_reference(h, 0.02)
    rng = np.random.default_rng(5)
    s = rng.normal(size=ref.num_states)
    for u in rng.normal(size=40):
        q, v_d = (ref.Cq @ s)[0], (ref.Cv @ s)[0] + ref.Dv[0, 0] * u
        a = (ref.Ca @ s)[0] + ref.Da[0, 0] * u
        s = ref.A @ s + ref.B[:, 0] * u
        assert (ref.Cv @ s)[0] == pytest.approx(v_d + h * a, abs=1e-12)
        assert (ref.Cq @ s)[0] == pytest.approx(q + h * (ref.Cv @ s)[0], abs=1e-12)
    # A step of the command ramps v_d in over DEFAULT_RAMP_TIME: a bounded acceleration.
    s = ref.rest_state(0.0)
    accelerations = []
    for _ in range(20):
        accelerations.append((ref.Ca @ s)[0] + ref.Da[0, 0] * 1.0)
        s = ref.A @ s + ref.B[:, 0]
    assert max(accelerations) == pytest.approx(1.0 / iiwa.DEFAULT_RAMP_TIME, rel=1e-9)
    assert (ref.Cv @ s)[0] == pytest.approx(1.0)


def test_discrete_station_has_no_continuous_state():
    builder = DiagramBuilder()
    station = iiwa.add_iiwa_station(builder, time_step=1e-3)
    source = builder.AddSystem(ConstantVectorSource(np.full(7, 0.05)))
    builder.Connect(source.get_output_port(), station.joint_velocity_command)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    assert context.num_continuous_states() == 0
    from pydrake.multibody.plant import DiscreteContactApproximation
    assert station.plant.get_discrete_contact_approximation() == DiscreteContactApproximation.kTamsi
    # A constant command from rest: q_d ramps in, the plant follows it within rounding.
    simulator = Simulator(diagram, context)
    iiwa.configure_simulator(simulator)
    iiwa.set_initial_state(station, simulator.get_mutable_context(), iiwa.Q_HOME)
    simulator.AdvanceTo(0.1)
    root = simulator.get_context()
    q_d = station.q_desired.Eval(station.q_desired.get_system().GetMyContextFromRoot(root))
    h, ramp = 1e-3, iiwa.DEFAULT_RAMP_TIME
    # 100 steps of the command (the source holds it from t = 0), ramped in over M steps:
    # v_d = 0.05 i / M in the i-th step for i <= M.
    M = round(ramp / h)
    np.testing.assert_allclose(q_d - iiwa.Q_HOME, 0.05 * h * (100 - (M - 1) / 2), rtol=1e-9)
    error = station.tracking_error.Eval(station.tracking_error.get_system().GetMyContextFromRoot(root))
    assert np.abs(error).max() < 1e-9


@pytest.mark.parametrize("time_step", PLANTS)
def test_seed2_first_seconds_track_within_tolerance(time_step):
    # The largest first command of the seed tasks (pbvs on seed2: 0.6 rad/s on joint 1 from rest).
    worst, _ = peak_tracking_error("seed2", "pbvs", time_step, duration=1.0)
    assert worst < TOLERANCE_RAD, worst


@pytest.mark.slow
@pytest.mark.parametrize("time_step", PLANTS)
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_tracks_within_tolerance(task, method, time_step):
    worst, _ = peak_tracking_error(task, method, time_step)
    assert worst < TOLERANCE_RAD, f"{task} {method} time step {time_step}: {worst:.2e} rad"


if __name__ == "__main__":
    for time_step in PLANTS:
        for task in TASKS:
            for method in METHODS:
                worst, _ = peak_tracking_error(task, method, time_step)
                plant = "continuous" if time_step == 0 else f"discrete {time_step * 1e3:g} ms"
                print(f"{plant:14s} {task} {method:12s} max |q - q_d| {worst:.2e} rad", flush=True)
