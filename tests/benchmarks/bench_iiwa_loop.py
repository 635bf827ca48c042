"""Real-time factor and tracking of the iiwa joint loop driven by TwistToJoints.

    python3 tests/benchmarks/bench_iiwa_loop.py [--duration 10] [--twist sine|constant]

Diagram: twist source -> ZeroOrderHold(0.02) (a servo controller's 50 Hz output) -> TwistToJoints
-> add_iiwa_station joint loop (TwistToJoints reads the reference's free end and command gain). Each plant (continuous, 1 ms discrete) is run twice: once bare for
the real-time factor, once with a 1 ms logger of q - q_d for the tracking error (the logger's
publish events shorten the continuous integrator's steps, so it would distort the timing).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.primitives import (  # noqa: E402
    ConstantVectorSource,
    Sine,
    VectorLogSink,
    ZeroOrderHold,
)

from drakevs.robots.iiwa import Q_HOME, add_iiwa_station, configure_simulator, set_initial_state  # noqa: E402
from drakevs.robots.twist_to_joints import TwistToJoints  # noqa: E402

PERIOD = 0.02
# Camera twist [v; w] in C: ~0.1 m/s and ~0.3 rad/s, which drives joints at up to ~0.5 rad/s.
AMPLITUDE = np.array([0.08, 0.06, 0.10, 0.25, 0.20, 0.30])
# Forward along the optical axis while rolling about it: stays inside the limits for 10 s.
CONSTANT_TWIST = np.array([0.0, 0.0, 0.02, 0.0, 0.0, 0.1])
FREQUENCY = np.array([0.5, 0.7, 0.3, 0.4, 0.6, 0.35]) * 2 * np.pi


def build(time_step: float, twist: str, log_tracking: bool):
    builder = DiagramBuilder()
    station = add_iiwa_station(builder, time_step=time_step)
    if twist == "sine":
        source = builder.AddSystem(Sine(AMPLITUDE, FREQUENCY, np.zeros(6)))
        twist_port = source.get_output_port(0)
    else:
        source = builder.AddSystem(ConstantVectorSource(CONSTANT_TWIST))
        twist_port = source.get_output_port()
    hold = builder.AddSystem(ZeroOrderHold(PERIOD, 6))
    t2j = builder.AddSystem(TwistToJoints(station.plant, station.camera_frame, PERIOD,
                                          command_gain=station.command_gain))
    builder.Connect(twist_port, hold.get_input_port())
    builder.Connect(hold.get_output_port(), t2j.GetInputPort("V_C"))
    builder.Connect(station.joint_state, t2j.GetInputPort("joint_state"))
    builder.Connect(station.q_desired_free, t2j.GetInputPort("q_desired"))
    builder.Connect(t2j.GetOutputPort("joint_velocity_command"), station.joint_velocity_command)
    logs = {}
    if log_tracking:
        logs["error"] = builder.AddSystem(VectorLogSink(7, 1e-3))
        logs["v"] = builder.AddSystem(VectorLogSink(7, PERIOD))
        logs["scale"] = builder.AddSystem(VectorLogSink(1, PERIOD))
        builder.Connect(station.tracking_error, logs["error"].get_input_port())
        builder.Connect(t2j.GetOutputPort("joint_velocity_command"), logs["v"].get_input_port())
        builder.Connect(t2j.GetOutputPort("twist_scale"), logs["scale"].get_input_port())
    diagram = builder.Build()
    return diagram, station, t2j, logs


def run(time_step: float, twist: str, duration: float, log_tracking: bool):
    diagram, station, t2j, logs = build(time_step, twist, log_tracking)
    simulator = Simulator(diagram)
    configure_simulator(simulator)
    set_initial_state(station, simulator.get_mutable_context(), Q_HOME)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    stats = {"rtf": duration / wall, "steps": simulator.get_num_steps_taken()}
    if log_tracking:
        ctx = simulator.get_context()
        err = logs["error"].FindLog(ctx).data()
        v = logs["v"].FindLog(ctx).data()
        scale = logs["scale"].FindLog(ctx).data()
        stats.update(
            max_tracking_error=float(np.abs(err).max()),
            max_joint_speed=float(np.abs(v).max()),
            min_twist_scale=float(scale.min()),
        )
    return stats


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--twist", choices=["sine", "constant"], default="sine")
    args = parser.parse_args()
    print(f"{args.duration:g} s simulated, {args.twist} twist, control period {PERIOD} s")
    for label, time_step in [("continuous (RK3, acc 3e-3)", 0.0), ("discrete 1 ms (TAMSI)", 1e-3)]:
        timing = run(time_step, args.twist, args.duration, log_tracking=False)
        tracking = run(time_step, args.twist, args.duration, log_tracking=True)
        print(
            f"{label:28s} RTF {timing['rtf']:6.1f}  steps {timing['steps']:6d}  "
            f"max|q - q_d| {tracking['max_tracking_error']:.2e} rad  "
            f"max|v_cmd| {tracking['max_joint_speed']:.2f} rad/s  "
            f"min twist_scale {tracking['min_twist_scale']:.3f}"
        )


if __name__ == "__main__":
    main()
