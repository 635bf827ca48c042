"""KUKA LBR iiwa 14 with an eye-in-hand camera: model loading, the joint loop and camera IK.

The model is the bundled ``models/iiwa14.urdf`` (Drake's own iiwa lives in the remote
``drake_models`` package, which needs the internet). The robot base ``iiwa_link_0`` is welded at
the plant's world origin, so "robot world" R and the plant world are the same frame.

Camera frame C (the ``camera`` body): 0.05 m along the flange z axis, axes parallel to the flange
frame: z = optical axis = flange z, x = flange x, y = flange y. At q = 0 the camera sits 1.356 m
above the base and looks straight up, with C's x, y parallel to the world's.

Joint loop (see ``add_iiwa_station``)::

    joint_velocity_command --> Multiplexer --> iiwa_q_desired (LinearSystem) --> Demultiplexer
    plant [q; v] ----------->                  the reference: v_d = the          a_cmd --> InverseDynamics
                                               command ramped in, q_d its        q_d, q_d's free end,    |
                                               exact integral, a_ff; a_cmd =     q - q_d, q              v
                                               a_ff + kp (q_d - q) + kd (v_d - v)              plant actuation

On the 1 ms discrete plant (TAMSI) the reference is discrete too: the diagram has no continuous
state, and between two control instants only these C++ systems run.
"""

from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    DiscreteContactApproximation,
    MultibodyPlant,
)
from pydrake.multibody.tree import Frame, JacobianWrtVariable, ModelInstanceIndex
from pydrake.solvers import Solve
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
from scipy.linalg import expm

IIWA_URDF = Path(__file__).resolve().parent / "models" / "iiwa14.urdf"

NUM_JOINTS = 7
JOINT_NAMES = tuple(f"iiwa_joint_{i}" for i in range(1, NUM_JOINTS + 1))
BASE_FRAME_NAME = "iiwa_link_0"
FLANGE_FRAME_NAME = "iiwa_flange"
CAMERA_FRAME_NAME = "camera"
# Pose of the camera frame in the flange frame (must match the URDF's camera_joint).
CAMERA_OFFSET_M = 0.05
X_FLANGE_CAMERA = RigidTransform([0.0, 0.0, CAMERA_OFFSET_M])
FLANGE_HEIGHT_AT_ZERO_M = 1.306

# Datasheet limits of the LBR iiwa 14 R820 (the URDF holds the same numbers).
Q_UPPER = np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0])
Q_LOWER = -Q_UPPER
V_LIMIT = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])
EFFORT_LIMIT = np.array([320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0])

# Elbow and wrist bent, camera 0.70 m in front of the base at 0.43 m height looking along
# world +x: the station's default state (at rest, q_d = q) and the first IK seed.
Q_HOME = np.array([0.0, 0.6, 0.0, -1.75, 0.0, -0.8, 0.0])

# Computed-torque gains: error dynamics e'' + kd e' + kp e = 0 with natural frequency
# DEFAULT_OMEGA. The joint reference's acceleration is fed forward (see joint_reference), so the
# error stays ~0 while the torques stay within EFFORT_LIMIT; the gains only reject what the
# feedforward misses (effort clipping, the discrete plant's implicit joint damping).
DEFAULT_OMEGA = 200.0

# The joint reference ramps each new velocity command in over this time (s), with the matching
# acceleration fed forward, instead of stepping to it: a step needs an impulse of torque, and the
# plant clips torques to EFFORT_LIMIT (seed2's first command, 0.6 rad/s on joint 1 from rest, then
# lags 1.5e-3 rad whatever the gains: 4.2e-3 rad at omega = 400). Over 6 ms the largest first
# steps of the seed tasks need <= ~230 N m on joint 1 (limit 320). 0: no ramp (a step).
DEFAULT_RAMP_TIME = 6e-3

# Plant time step used when add_iiwa_station gets time_step=None (what drakevs.loop builds): 0 is
# the continuous plant (error-controlled RK3), 1e-3 the 1 ms discrete plant. Set it (e.g.
# ``drakevs.robots.iiwa.DEFAULT_TIME_STEP = 0.0``, or the closed-loop benchmark's
# ``--time-step``) to run every iiwa loop on the other plant.
DEFAULT_TIME_STEP = 1e-3


@contextlib.contextmanager
def default_time_step(time_step: float):
    """Within the block, iiwa loops are built on a plant with this time step (DEFAULT_TIME_STEP restored after)."""
    global DEFAULT_TIME_STEP
    saved, DEFAULT_TIME_STEP = DEFAULT_TIME_STEP, float(time_step)
    try:
        yield
    finally:
        DEFAULT_TIME_STEP = saved


def load_iiwa(plant: MultibodyPlant, model_name: str = "iiwa") -> ModelInstanceIndex:
    """Adds the iiwa14 to an unfinalized ``plant``, base welded at the world origin."""
    parser = Parser(plant)
    parser.SetAutoRenaming(True)
    (model,) = parser.AddModels(str(IIWA_URDF))
    if model_name and plant.GetModelInstanceName(model) != model_name:
        plant.RenameModelInstance(model, model_name)
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName(BASE_FRAME_NAME, model), RigidTransform()
    )
    return model


def make_iiwa_plant(time_step: float = 0.0) -> MultibodyPlant:
    """A finalized plant holding only the iiwa (no SceneGraph): for control and kinematics."""
    plant = MultibodyPlant(time_step)
    load_iiwa(plant)
    plant.Finalize()
    return plant


class CameraPoseSelector(LeafSystem):
    """Picks the camera body's pose out of the plant's ``body_poses`` output: ``X_RC``, and with
    ``X_WR`` (the robot world R's pose in a scene frame W) also ``X_WC = X_WR X_RC`` and
    ``X_WC_vector``, the 12-vector [p; R row-major] of X_WC (drakevs.systems.pose_vector's layout,
    for vector log sinks)."""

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


@dataclass(frozen=True)
class JointReference:
    """The joint loop's reference generator as matrices of one LinearSystem (see ``joint_reference``).

    State s, input u (the commanded joint velocity, n). Per joint (identical for all joints):
    q_d = Cq s, v_d = Cv s + Dv u, a_ff = Ca s + Da u, s' = A s + B u (discrete: s[k+1]; continuous:
    ds/dt). ``free_C``/``free_D``: q_d one control period ahead if the command from now on were
    zero, ``free_C s + free_D u`` (the discrete reference still takes the command it holds in the
    current step); ``command_gain`` (s): what a constant command v over that period adds to it,
    q_d(t + period) = free end + command_gain * v.
    """

    time_step: float  # 0: continuous
    A: np.ndarray
    B: np.ndarray
    Cq: np.ndarray
    Cv: np.ndarray
    Dv: np.ndarray
    Ca: np.ndarray
    Da: np.ndarray
    free_C: np.ndarray
    free_D: np.ndarray
    command_gain: float

    @property
    def num_states(self) -> int:
        return self.A.shape[0]

    def rest_state(self, q) -> np.ndarray:
        """Per joint state at rest at q (1 joint); the velocity memories are zero."""
        s = np.zeros(self.num_states)
        s[0] = q
        return s


def joint_reference(time_step: float, control_period: float, ramp_time: float = DEFAULT_RAMP_TIME) -> JointReference:
    """The reference the joint loop tracks, for one joint: q_d is exactly the integral of v_d, and
    v_d is the commanded velocity ramped in over ``ramp_time``.

    Discrete (time_step h > 0, the plant's step): v_d[k] is the mean of the last M = ramp_time / h
    commands (a linear ramp of M steps after each change; M >= 1, M = 1 holds the previous step's
    command), a_ff[k] = (v_d[k+1] - v_d[k]) / h and q_d[k+1] = q_d[k] + h v_d[k+1]: the same
    update as the plant's (semi-implicit Euler), so a plant that applies a_ff exactly tracks q_d
    exactly. State [q_d, u[k-1], ..., u[k-M]].
    Continuous: v_d = lam / (s + lam) applied to the command, lam = 1 / ramp_time (the same peak
    acceleration, dv / ramp_time, as the discrete ramp for a step dv), a_ff = dv_d/dt =
    lam (u - v_d), q_d = integral of v_d. State [q_d, v_d]. A single pole at -lam (-167 rad/s at
    6 ms) keeps the error-controlled integrator's steps long (seed2, 20 s: ~2500 steps, against
    ~2900 for a step command and ~13600 with a critically damped second-order filter at the same
    peak acceleration). ramp_time 0: q_d = integral of the command, v_d = the command, a_ff = 0
    (a step). The prediction over ``control_period`` is exact when
    it is a multiple of the discrete plant's step (see the comment below otherwise).
    """
    h, T = float(time_step), float(ramp_time)
    if h > 0.0:
        # The prediction (free_C, free_D, command_gain) counts whole plant steps per control
        # period. A period that is not a multiple of the step (e.g. a 30 Hz camera on the 1 ms
        # plant) gets the nearest count: then the reference ends a period up to one plant step's
        # motion away from the prediction, which the next period's sample takes out.
        N = max(2, int(round(control_period / h)))
        M = max(1, int(round(T / h)))
        if M >= N:
            raise ValueError(f"ramp of {M} plant steps must be shorter than the control period ({N} steps)")
        n = M + 1
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        A[0, 0] = 1.0
        A[0, 1:M] = h / M  # q_d += h v_d[k+1], v_d[k+1] = (u[k] + u[k-1] + ... + u[k-M+1]) / M
        B[0, 0] = h / M
        B[1, 0] = 1.0  # newest memory: u[k]
        for j in range(2, n):
            A[j, j - 1] = 1.0  # shift
        Cq = np.zeros((1, n)); Cq[0, 0] = 1.0
        Cv = np.zeros((1, n)); Cv[0, 1:] = 1.0 / M
        Dv = np.zeros((1, 1))
        Ca = np.zeros((1, n)); Ca[0, M] = -1.0 / (M * h)
        Da = np.full((1, 1), 1.0 / (M * h))
        # The command changes after the events at t_k, so the reference takes the held one (u)
        # in the step at t_k and the new one in the N - 1 steps after it.
        AN1 = np.linalg.matrix_power(A, N - 1)
        free_C = Cq @ AN1 @ A
        free_D = Cq @ AN1 @ B
        gain = float(sum((Cq @ np.linalg.matrix_power(A, j) @ B)[0, 0] for j in range(N - 1)))
        return JointReference(h, A, B, Cq, Cv, Dv, Ca, Da, free_C, free_D, gain)
    if T <= 0.0:
        one, zero = np.ones((1, 1)), np.zeros((1, 1))
        return JointReference(0.0, zero, one, one, zero, one, zero, zero, one, zero, float(control_period))
    lam = 1.0 / T
    A = np.array([[0.0, 1.0], [0.0, -lam]])
    B = np.array([[0.0], [lam]])
    Cq = np.array([[1.0, 0.0]])
    Cv = np.array([[0.0, 1.0]])
    Ca = np.array([[0.0, -lam]])
    Da = np.full((1, 1), lam)
    zero = np.zeros((1, 1))
    m = A.shape[0]
    # [[A, B], [0, 0]] exponentiated over the period: e^{Ah} and the integral of e^{At} B.
    aug = np.zeros((m + 1, m + 1))
    aug[:m, :m], aug[:m, m:] = A, B
    E = expm(aug * control_period)
    free_C = Cq @ E[:m, :m]
    gain = float((Cq @ E[:m, m:])[0, 0])
    return JointReference(0.0, A, B, Cq, Cv, zero, Ca, Da, free_C, zero, gain)


@dataclass
class IiwaStation:
    """Handles to the iiwa and its joint loop inside a caller's DiagramBuilder.

    Ports (connect them with ``builder.Connect`` / ``builder.ExportInput``):
      joint_velocity_command  input,  7: commanded joint velocities (rad/s)
      joint_state             output, 14: measured [q; v]
      X_RC                    output, AbstractValue[RigidTransform]: camera pose in the robot world
      X_WC                    output (with add_iiwa_station's X_WR, else None): camera pose in the
                              scene frame W
      X_WC_vector             output (with X_WR, else None), 12: X_WC as [p; R row-major]
      joint_positions         output, 7: measured q
      q_desired               output, 7: q_d, the position reference the joint loop tracks
      q_desired_free          output, 7: q_d one control period ahead if the command from now on
                              were zero; a command v held over the period adds command_gain * v
      tracking_error          output, 7: q - q_d
    """

    plant: MultibodyPlant
    scene_graph: object  # None when add_iiwa_station(scene_graph=False)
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

    @property
    def command_gain(self) -> float:
        return self.joint_reference.command_gain


def add_iiwa_station(
    builder: DiagramBuilder,
    time_step: Optional[float] = None,
    *,
    scene: Optional[Callable[[MultibodyPlant], None]] = None,
    omega: float = DEFAULT_OMEGA,
    kp: Optional[np.ndarray] = None,
    kd: Optional[np.ndarray] = None,
    ki: Optional[np.ndarray] = None,
    control_period: float = 0.02,
    ramp_time: float = DEFAULT_RAMP_TIME,
    X_WR: Optional[RigidTransform] = None,
    scene_graph: bool = True,
) -> IiwaStation:
    """Adds plant + SceneGraph, the iiwa and its velocity-command joint loop to ``builder``.

    ``time_step`` 0 gives a continuous plant, > 0 a discrete one stepped at that period (TAMSI:
    the scene has no contact, and with SAP, Drake 1.51's default, the station's 1 ms step took
    ~1.6x the instructions, most of them setting up an empty constraint problem); None takes
    ``DEFAULT_TIME_STEP``. Configure the simulator with ``configure_simulator`` either way. A
    discrete plant's output ports report the current state (not sampled at the last step):
    cheaper, and the camera pose matches the joint state.
    ``scene(plant)`` is called before Finalize to add the rest of the world (targets, etc.);
    it must not add degrees of freedom, because the joint loop controls the iiwa's only.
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
    time_step = DEFAULT_TIME_STEP if time_step is None else float(time_step)
    if scene_graph:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    else:
        plant, scene_graph = builder.AddNamedSystem("plant", MultibodyPlant(time_step)), None
    if time_step > 0.0:
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kTamsi)
        plant.SetUseSampledOutputPorts(False)
    model = load_iiwa(plant)
    if scene is not None:
        scene(plant)
    plant.Finalize()
    if plant.num_velocities() != NUM_JOINTS:
        raise ValueError(
            f"the plant has {plant.num_velocities()} velocities; the joint loop needs the "
            f"iiwa's {NUM_JOINTS} to be the only ones (weld scene objects)"
        )
    camera_frame = plant.GetFrameByName(CAMERA_FRAME_NAME, model)
    plant.SetDefaultPositions(model, Q_HOME)

    n = NUM_JOINTS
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
    reference = builder.AddNamedSystem("iiwa_q_desired", LinearSystem(A, B, C, D, ref.time_step))
    rest = np.kron(ref.rest_state(1.0)[:, None], Q_HOME[:, None]).ravel()
    reference.configure_default_state(rest)
    inputs = builder.AddNamedSystem("iiwa_reference_inputs", Multiplexer([n, 2 * n]))
    split = builder.AddNamedSystem("iiwa_reference", Demultiplexer(sizes))
    builder.Connect(inputs.get_output_port(), reference.get_input_port())
    builder.Connect(reference.get_output_port(), split.get_input_port())
    builder.Connect(plant.get_state_output_port(model), inputs.get_input_port(1))

    # The controller gets a robot-only plant (the scene's plant may hold more bodies): the module's
    # shared one, which outlives every controller that points at it (InverseDynamics does not own it).
    control_plant = _ik_plant()
    if pid:
        controller = builder.AddNamedSystem("iiwa_controller", InverseDynamicsController(
            control_plant, kp, ki, kd, has_reference_acceleration=True))
        builder.Connect(split.get_output_port(0), controller.get_input_port_desired_state())
        builder.Connect(split.get_output_port(1), controller.get_input_port_desired_acceleration())
        builder.Connect(plant.get_state_output_port(model), controller.get_input_port_estimated_state())
        builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port(model))
        q_desired, q_free, error, q_measured = (split.get_output_port(i) for i in (2, 3, 4, 5))
    else:
        controller = builder.AddNamedSystem("iiwa_controller", InverseDynamics(
            control_plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics))
        builder.Connect(split.get_output_port(0), controller.get_input_port_desired_acceleration())
        builder.Connect(plant.get_state_output_port(model), controller.get_input_port_estimated_state())
        builder.Connect(controller.get_output_port_generalized_force(), plant.get_actuation_input_port(model))
        q_desired, q_free, error, q_measured = (split.get_output_port(i) for i in (1, 2, 3, 4))

    selector = builder.AddNamedSystem("iiwa_camera_pose", CameraPoseSelector(plant, camera_frame, X_WR))
    builder.Connect(plant.get_body_poses_output_port(), selector.get_input_port())

    return IiwaStation(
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
    )


def set_initial_state(station: IiwaStation, root_context: Context, q0) -> None:
    """Puts the arm at rest at ``q0``: plant positions, zero velocities, q_d = q0, v_d = 0.

    ``root_context`` is the Diagram's (e.g. ``simulator.get_mutable_context()``). Call it before
    ``simulator.Initialize()`` so that systems sampling the state at initialization see q0.
    """
    q0 = np.asarray(q0, dtype=float).reshape(NUM_JOINTS)
    plant_context = station.plant.GetMyMutableContextFromRoot(root_context)
    station.plant.SetPositions(plant_context, station.model_instance, q0)
    station.plant.SetVelocities(plant_context, station.model_instance, np.zeros(NUM_JOINTS))
    rest = np.kron(station.joint_reference.rest_state(1.0)[:, None], q0[:, None]).ravel()
    reference_context = station.reference.GetMyMutableContextFromRoot(root_context)
    if station.joint_reference.time_step > 0.0:
        reference_context.SetDiscreteState(rest)
    else:
        reference_context.SetContinuousState(rest)


def configure_simulator(
    simulator, accuracy: float = 3e-3, max_step: float = 0.01, discrete: Optional[bool] = None
) -> None:
    """Integrator settings for a diagram holding an iiwa station.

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


@functools.lru_cache(maxsize=1)
def _ik_plant() -> MultibodyPlant:
    return make_iiwa_plant()


def camera_pose(q, plant: Optional[MultibodyPlant] = None) -> RigidTransform:
    """Forward kinematics: X_RC of the camera frame at joint positions q."""
    plant = plant or _ik_plant()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(q, float))
    return plant.GetFrameByName(CAMERA_FRAME_NAME).CalcPoseInWorld(context)


def solve_camera_ik(
    X_RC_target: RigidTransform,
    q_guess=None,
    *,
    position_tolerance: float = 1e-9,
    angle_tolerance: float = 1e-9,
    num_random_seeds: int = 8,
    seed: int = 0,
) -> np.ndarray:
    """Joint positions putting the camera frame at ``X_RC_target`` (robot world), within limits.

    Drake's ``InverseKinematics`` (position + orientation constraints on the camera frame,
    joint limits, cost |q - q_guess|^2) solved with ``Solve`` (SNOPT in the pip wheels), then
    polished by Gauss-Newton steps: SNOPT's feasibility tolerance only gets the orientation
    within ~1e-4 rad, since the orientation constraint is quadratic in the angle. Seeds tried in
    order: q_guess, Q_HOME, q = 0, then random configurations within the limits. The result
    meets ``position_tolerance`` (m) and ``angle_tolerance`` (rad); ValueError if no seed does.
    """
    plant = _ik_plant()
    frame = plant.GetFrameByName(CAMERA_FRAME_NAME)
    world = plant.world_frame()
    q_ref = Q_HOME if q_guess is None else np.clip(np.asarray(q_guess, float), Q_LOWER, Q_UPPER)

    ik = InverseKinematics(plant, with_joint_limits=True)
    p = X_RC_target.translation()
    box = np.full(3, 1e-6)
    ik.AddPositionConstraint(frame, np.zeros(3), world, p - box, p + box)
    ik.AddOrientationConstraint(frame, RotationMatrix(), world, X_RC_target.rotation(), 1e-6)
    q = ik.q()
    prog = ik.get_mutable_prog()
    # Null-space preference: stay near the guess (7 joints, 6 constraints).
    prog.AddQuadraticErrorCost(np.eye(NUM_JOINTS), q_ref, q)

    rng = np.random.default_rng(seed)
    seeds = [q_ref, Q_HOME, np.zeros(NUM_JOINTS)]
    seeds += [rng.uniform(0.8 * Q_LOWER, 0.8 * Q_UPPER) for _ in range(num_random_seeds)]
    context = plant.CreateDefaultContext()
    for q0 in seeds:
        result = Solve(prog, q0)
        if not result.is_success():
            continue
        q_sol = _polish_ik(plant, context, frame, X_RC_target, result.GetSolution(q))
        if q_sol is None:
            continue
        plant.SetPositions(context, q_sol)
        X_err = X_RC_target.InvertAndCompose(frame.CalcPoseInWorld(context))
        if (
            np.linalg.norm(X_err.translation()) <= position_tolerance
            and X_err.rotation().ToAngleAxis().angle() <= angle_tolerance
        ):
            return q_sol
    raise ValueError(
        "solve_camera_ik: camera pose unreachable within joint limits "
        f"(p = {np.round(p, 4).tolist()}, tried {len(seeds)} seeds)"
    )


def _polish_ik(plant, context, frame, X_WT, q, iterations: int = 6):
    """Gauss-Newton on the 6D pose error from a near solution; None if it leaves the limits."""
    world = plant.world_frame()
    err = np.empty(6)
    for _ in range(iterations):
        plant.SetPositions(context, q)
        X_WC = frame.CalcPoseInWorld(context)
        aa = (X_WT.rotation() @ X_WC.rotation().inverse()).ToAngleAxis()
        err[:3] = aa.angle() * aa.axis()
        err[3:] = X_WT.translation() - X_WC.translation()
        if np.max(np.abs(err)) < 1e-13:
            break
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, frame, np.zeros(3), world, world
        )
        q = q + np.linalg.lstsq(J, err, rcond=None)[0]
    if np.any(q < Q_LOWER) or np.any(q > Q_UPPER):
        return None
    return q
