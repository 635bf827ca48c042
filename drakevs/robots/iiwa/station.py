"""An arm with an eye-in-hand camera and its velocity-command joint loop, inside a caller's DiagramBuilder.

Joint loop (see ``add_arm_station``; ``add_iiwa_station`` is the same function)::

    joint_velocity_command --> Multiplexer --> iiwa_q_desired (LinearSystem) --> Demultiplexer
    plant [q; v] ----------->                  the reference: v_d = the          a_cmd --> InverseDynamics
                                               command ramped in, q_d its        q_d, q_d's free end,    |
                                               exact integral, a_ff; a_cmd =     q - q_d, q              v
                                               a_ff + kp (q_d - q) + kd (v_d - v)              plant actuation

On the 1 ms discrete plant (TAMSI) the reference is discrete too: the diagram has no continuous
state, and between two control instants only these C++ systems run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    DiscreteContactApproximation,
    MultibodyPlant,
)
from pydrake.multibody.tree import Frame, ModelInstanceIndex
from pydrake.systems.analysis import ResetIntegratorFromFlags
from pydrake.systems.controllers import InverseDynamics, InverseDynamicsController
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    InputPort,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import Demultiplexer, LinearSystem, Multiplexer

from drakevs.config import DEFAULT_PLANT_TIME_STEP
from drakevs.robots.iiwa.joint_reference import DEFAULT_RAMP_TIME, JointReference, joint_reference
from drakevs.robots.iiwa.model import IIWA14, ArmModel

# Computed-torque gains: error dynamics e'' + kd e' + kp e = 0 with natural frequency
# DEFAULT_OMEGA. The joint reference's acceleration is fed forward (see joint_reference), so the
# error stays ~0 while the torques stay within the effort limits; the gains only reject what the
# feedforward misses (effort clipping, the discrete plant's implicit joint damping).
DEFAULT_OMEGA = 200.0


class CameraPoseSelector(LeafSystem):
    """Picks the camera body's pose out of the plant's ``body_poses`` output: ``X_RC``, and with
    ``X_WR`` (the robot world R's pose in a scene frame W) also ``X_WC = X_WR X_RC`` and
    ``X_WC_vector``, the 12-vector [p; R row-major] of X_WC (drakevs.systems.pose_vector's layout,
    for vector log sinks). Any frame of the plant works (an object on a moving body, too).

    .. pydrake_system::

        name: camera_pose
        input_ports:
        - body_poses
        output_ports:
        - X_RC
        - X_WC (with X_WR)
        - X_WC_vector (with X_WR)

    Inputs:  body_poses (the plant's std::vector<RigidTransform> of body poses in its world R).
    Outputs: X_RC (AbstractValue[RigidTransform], m), X_WC (the same in W), X_WC_vector (12: [p; R row-major]).
    """

    def __init__(self, plant: MultibodyPlant, camera_frame: Frame, X_WR: Optional[RigidTransform] = None):
        super().__init__()
        self._index = int(camera_frame.body().index())
        self._X_BC = camera_frame.GetFixedPoseInBodyFrame()
        self._X_BC_is_identity = self._X_BC.IsExactlyIdentity()
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        prerequisites = {self._poses.ticket()}
        self.DeclareAbstractOutputPort(
            "X_RC", lambda: AbstractValue.Make(RigidTransform()), self._calc, prerequisites
        )
        if X_WR is not None:
            self._X_WR = RigidTransform(X_WR)
            self.DeclareAbstractOutputPort(
                "X_WC", lambda: AbstractValue.Make(RigidTransform()), self._calc_scene, prerequisites
            )
            self.DeclareVectorOutputPort("X_WC_vector", 12, self._calc_scene_vector, prerequisites)

    def _X_RC(self, context: Context) -> RigidTransform:
        X_RB = self._poses.Eval(context)[self._index]
        return X_RB if self._X_BC_is_identity else X_RB @ self._X_BC

    def _calc(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._X_RC(context))

    def _calc_scene(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._X_WR @ self._X_RC(context))

    def _calc_scene_vector(self, context: Context, output) -> None:
        X = (self._X_WR @ self._X_RC(context)).GetAsMatrix34()
        value = output.get_mutable_value()
        value[:3] = X[:, 3]
        value[3:] = X[:, :3].ravel()


@dataclass
class ArmStation:
    """Handles to the arm and its joint loop inside a caller's DiagramBuilder.

    Ports (connect them with ``builder.Connect`` / ``builder.ExportInput``):
      joint_velocity_command  input,  7: commanded joint velocities (rad/s)
      joint_state             output, 14: measured [q; v]
      X_RC                    output, AbstractValue[RigidTransform]: camera pose in the robot world
      X_WC                    output (with add_arm_station's X_WR, else None): camera pose in the
                              scene frame W
      X_WC_vector             output (with X_WR, else None), 12: X_WC as [p; R row-major]
      joint_positions         output, 7: measured q
      q_desired               output, 7: q_d, the position reference the joint loop tracks
      q_desired_free          output, 7: q_d one control period ahead if the command from now on
                              were zero; a command v held over the period adds command_gain * v
      tracking_error          output, 7: q - q_d
    """

    plant: MultibodyPlant
    scene_graph: object  # None when add_arm_station(scene_graph=False)
    model_instance: ModelInstanceIndex
    camera_frame: Frame
    control_plant: MultibodyPlant
    reference: LinearSystem  # state: per-joint blocks of JointReference's state
    joint_reference: JointReference
    controller: LeafSystem  # InverseDynamics, or InverseDynamicsController if ki != 0
    joint_velocity_command: InputPort
    joint_state: OutputPort
    X_RC: OutputPort
    q_desired: OutputPort
    q_desired_free: OutputPort
    tracking_error: OutputPort
    joint_positions: OutputPort
    X_WC: Optional[OutputPort]
    X_WC_vector: Optional[OutputPort]
    control_period: float
    arm: ArmModel = IIWA14

    @property
    def command_gain(self) -> float:
        return self.joint_reference.command_gain


def add_arm_station(
    builder: DiagramBuilder,
    time_step: float = DEFAULT_PLANT_TIME_STEP,
    *,
    arm: ArmModel = IIWA14,
    scene: Optional[Callable[[MultibodyPlant], None]] = None,
    omega: float = DEFAULT_OMEGA,
    kp: Optional[np.ndarray] = None,
    kd: Optional[np.ndarray] = None,
    ki: Optional[np.ndarray] = None,
    control_period: float = 0.02,
    ramp_time: float = DEFAULT_RAMP_TIME,
    X_WR: Optional[RigidTransform] = None,
    scene_graph: bool = True,
) -> ArmStation:
    """Adds plant + SceneGraph, the arm (default: the iiwa 14) and its velocity-command joint loop to ``builder``.

    ``time_step`` 0 gives a continuous plant, > 0 a discrete one stepped at that period (TAMSI:
    the scene has no contact, and with SAP, Drake 1.51's default, the station's 1 ms step took
    ~1.6x the instructions, most of them setting up an empty constraint problem); the default is
    ``drakevs.config.DEFAULT_PLANT_TIME_STEP`` (``RunConfig.plant_time_step``). Configure the simulator with ``configure_simulator`` either way. A
    discrete plant's output ports report the current state (not sampled at the last step):
    cheaper, and the camera pose matches the joint state.
    ``scene(plant)`` is called before Finalize to add the rest of the world (targets, etc.);
    it must not add degrees of freedom, because the joint loop controls the arm's only.
    ``scene_graph=False`` leaves the SceneGraph out (no geometry: nothing to render or draw),
    one system less to step. ``X_WR``: also output the camera pose in that scene frame.

    The joint loop: a LinearSystem holds the reference (``joint_reference``: q_d the exact
    integral of v_d, v_d the command ramped in over ``ramp_time``, its acceleration a_ff; discrete
    on the discrete plant, so that the simulator has no continuous state to integrate) and outputs
    a_cmd = a_ff + kp (q_d - q) + kd (v_d - v); InverseDynamics on a robot-only plant turns it into
    torques (computed torque). ``control_period`` is the period of the velocity commands, for
    ``q_desired_free``. Gains default to kp = omega^2, kd = 2 omega, ki = 0; ki != 0 uses
    InverseDynamicsController (PID) on [q_d; v_d] with a_ff as its reference acceleration.
    """
    time_step = float(time_step)
    if scene_graph:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    else:
        plant, scene_graph = builder.AddNamedSystem("plant", MultibodyPlant(time_step)), None
    if time_step > 0.0:
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kTamsi)
        plant.SetUseSampledOutputPorts(False)
    model = arm.load(plant)
    if scene is not None:
        scene(plant)
    plant.Finalize()
    n = arm.num_joints
    if plant.num_velocities() != n:
        raise ValueError(
            f"the plant has {plant.num_velocities()} velocities; the joint loop needs the "
            f"{arm.name}'s {n} to be the only ones (weld scene objects)"
        )
    camera_frame = plant.GetFrameByName(arm.camera_frame, model)
    plant.SetDefaultPositions(model, arm.q_home)

    kp = np.full(n, omega**2) if kp is None else np.asarray(kp, float)
    kd = np.full(n, 2.0 * omega) if kd is None else np.asarray(kd, float)
    ki = np.zeros(n) if ki is None else np.asarray(ki, float)
    pid = bool(np.any(ki != 0.0))
    ref = joint_reference(time_step, control_period, ramp_time)

    # One LinearSystem: input [u; q; v], state per-joint reference blocks (kron with I_n),
    # output [a_cmd; q_d; q_d free end; q - q_d; q] (PD), or [q_d; v_d; a_ff; q_d; free end;
    # q - q_d; q] (PID): the plant's q too, so that no other system splits the plant state.
    I = np.eye(n)
    Z = np.zeros((n, n))
    A = np.kron(ref.A, I)
    B = np.hstack([np.kron(ref.B, I), np.zeros((A.shape[0], 2 * n))])
    Cq, Cv, Ca = np.kron(ref.Cq, I), np.kron(ref.Cv, I), np.kron(ref.Ca, I)
    Dv, Da = np.kron(ref.Dv, I), np.kron(ref.Da, I)
    free_C, free_D = np.kron(ref.free_C, I), np.kron(ref.free_D, I)
    zx = np.zeros((n, 2 * n))
    zs = np.zeros_like(Cq)
    select_q = np.hstack([Z, I, Z])  # q out of [u; q; v]
    if pid:
        C = np.vstack([Cq, Cv, Ca, Cq, free_C, -Cq, zs])
        D = np.vstack([np.hstack([Z, zx]), np.hstack([Dv, zx]), np.hstack([Da, zx]),
                       np.hstack([Z, zx]), np.hstack([free_D, zx]), select_q, select_q])
        sizes = [2 * n, n, n, n, n, n]
    else:
        K, Kd = np.diag(kp), np.diag(kd)
        C = np.vstack([Ca + K @ Cq + Kd @ Cv, Cq, free_C, -Cq, zs])
        D = np.vstack([np.hstack([Da + Kd @ Dv, -K, -Kd]), np.hstack([Z, zx]), np.hstack([free_D, zx]),
                       select_q, select_q])
        sizes = [n, n, n, n, n]
    reference = builder.AddNamedSystem(f"{arm.name}_q_desired", LinearSystem(A, B, C, D, ref.time_step))
    rest = np.kron(ref.rest_state(1.0)[:, None], arm.q_home[:, None]).ravel()
    reference.configure_default_state(rest)
    inputs = builder.AddNamedSystem(f"{arm.name}_reference_inputs", Multiplexer([n, 2 * n]))
    split = builder.AddNamedSystem(f"{arm.name}_reference", Demultiplexer(sizes))
    builder.Connect(inputs.get_output_port(), reference.get_input_port())
    builder.Connect(reference.get_output_port(), split.get_input_port())
    builder.Connect(plant.get_state_output_port(model), inputs.get_input_port(1))

    # The controller gets a robot-only plant (the scene's plant may hold more bodies): the arm's
    # shared one, which outlives every controller that points at it (InverseDynamics does not own it).
    control_plant = arm.shared_plant()
    if pid:
        controller = builder.AddNamedSystem(f"{arm.name}_controller", InverseDynamicsController(
            control_plant, kp, ki, kd, has_reference_acceleration=True))
        builder.Connect(split.get_output_port(0), controller.get_input_port_desired_state())
        builder.Connect(split.get_output_port(1), controller.get_input_port_desired_acceleration())
        builder.Connect(plant.get_state_output_port(model), controller.get_input_port_estimated_state())
        builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port(model))
        q_desired, q_free, error, q_measured = (split.get_output_port(i) for i in (2, 3, 4, 5))
    else:
        controller = builder.AddNamedSystem(f"{arm.name}_controller", InverseDynamics(
            control_plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics))
        builder.Connect(split.get_output_port(0), controller.get_input_port_desired_acceleration())
        builder.Connect(plant.get_state_output_port(model), controller.get_input_port_estimated_state())
        builder.Connect(controller.get_output_port_generalized_force(), plant.get_actuation_input_port(model))
        q_desired, q_free, error, q_measured = (split.get_output_port(i) for i in (1, 2, 3, 4))

    selector = builder.AddNamedSystem(f"{arm.name}_camera_pose", CameraPoseSelector(plant, camera_frame, X_WR))
    builder.Connect(plant.get_body_poses_output_port(), selector.get_input_port())

    return ArmStation(
        plant=plant,
        scene_graph=scene_graph,
        model_instance=model,
        camera_frame=camera_frame,
        control_plant=control_plant,
        reference=reference,
        joint_reference=ref,
        controller=controller,
        joint_velocity_command=inputs.get_input_port(0),
        joint_state=plant.get_state_output_port(model),
        X_RC=selector.GetOutputPort("X_RC"),
        X_WC=selector.GetOutputPort("X_WC") if X_WR is not None else None,
        X_WC_vector=selector.GetOutputPort("X_WC_vector") if X_WR is not None else None,
        joint_positions=q_measured,
        q_desired=q_desired,
        q_desired_free=q_free,
        tracking_error=error,
        control_period=float(control_period),
        arm=arm,
    )


# The iiwa names of the same things (the station is generic over ArmModel).
IiwaStation = ArmStation
add_iiwa_station = add_arm_station


def set_initial_state(station: ArmStation, root_context: Context, q0) -> None:
    """Puts the arm at rest at ``q0``: plant positions, zero velocities, q_d = q0, v_d = 0.

    ``root_context`` is the Diagram's (e.g. ``simulator.get_mutable_context()``). Call it before
    ``simulator.Initialize()`` so that systems sampling the state at initialization see q0.
    """
    n = station.arm.num_joints
    q0 = np.asarray(q0, dtype=float).reshape(n)
    plant_context = station.plant.GetMyMutableContextFromRoot(root_context)
    station.plant.SetPositions(plant_context, station.model_instance, q0)
    station.plant.SetVelocities(plant_context, station.model_instance, np.zeros(n))
    rest = np.kron(station.joint_reference.rest_state(1.0)[:, None], q0[:, None]).ravel()
    reference_context = station.reference.GetMyMutableContextFromRoot(root_context)
    if station.joint_reference.time_step > 0.0:
        reference_context.SetDiscreteState(rest)
    else:
        reference_context.SetContinuousState(rest)


def configure_simulator(
    simulator, accuracy: float = 3e-3, max_step: float = 0.01, discrete: Optional[bool] = None
) -> None:
    """Integrator settings for a diagram holding an arm station.

    Continuous plant: error-controlled RK3, max step 10 ms (fixed-step RK3 at 10 ms is unstable:
    the joint loop's poles sit at -omega). Discrete plant (``discrete`` None: any MultibodyPlant
    in the diagram with a time step): the station has no continuous state, so the simulator only
    jumps from one discrete step to the next (explicit Euler is set for any continuous state a
    caller adds).
    """
    if discrete is None:
        discrete = any(
            isinstance(system, MultibodyPlant) and system.time_step() > 0.0
            for system in _leaf_systems(simulator.get_system())
        )
    if discrete:
        ResetIntegratorFromFlags(simulator, "explicit_euler", max_step)
        return
    ResetIntegratorFromFlags(simulator, "runge_kutta3", max_step)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(accuracy)


def _leaf_systems(system):
    if isinstance(system, Diagram):
        for child in system.GetSystems():
            yield from _leaf_systems(child)
    else:
        yield system


