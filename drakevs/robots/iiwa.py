"""KUKA LBR iiwa 14 with an eye-in-hand camera: model loading, the joint loop and camera IK.

The model is the bundled ``models/iiwa14.urdf`` (Drake's own iiwa lives in the remote
``drake_models`` package, which needs the internet). The robot base ``iiwa_link_0`` is welded at
the plant's world origin, so "robot world" R and the plant world are the same frame.

Camera frame C (the ``camera`` body): 0.05 m along the flange z axis, axes parallel to the flange
frame: z = optical axis = flange z, x = flange x, y = flange y. At q = 0 the camera sits 1.356 m
above the base and looks straight up, with C's x, y parallel to the world's.

Joint loop (see ``add_iiwa_station``)::

    joint_velocity_command --+--> Integrator --> q_d --+
                             |                         Multiplexer -> [q_d; v_d]
                             +-------------------------+      |
                                                    InverseDynamicsController -> plant actuation
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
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
from pydrake.systems.primitives import Integrator, MatrixGain, Multiplexer, PassThrough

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
# DEFAULT_OMEGA. A step of dv in the commanded velocity (a new control period) gives a peak
# lag of dv / (e * omega): 200 rad/s keeps a 0.5 rad/s step below 1e-3 rad.
DEFAULT_OMEGA = 200.0

# Plant time step used when add_iiwa_station gets time_step=None (what drakevs.loop builds): 0 is
# the continuous plant (error-controlled RK3, the fastest closed loop); 1e-3 the 1 ms discrete
# plant. Set it (e.g. ``drakevs.robots.iiwa.DEFAULT_TIME_STEP = 1e-3``, or the closed-loop
# benchmark's ``--time-step``) to run every iiwa loop on the other plant.
DEFAULT_TIME_STEP = 0.0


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
    """Picks the camera body's pose out of the plant's ``body_poses`` output."""

    def __init__(self, plant: MultibodyPlant, camera_frame: Frame):
        super().__init__()
        self._index = int(camera_frame.body().index())
        self._X_BC = camera_frame.GetFixedPoseInBodyFrame()
        self._X_BC_is_identity = self._X_BC.IsExactlyIdentity()
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        self.DeclareAbstractOutputPort(
            "X_RC", lambda: AbstractValue.Make(RigidTransform()), self._calc
        )

    def _calc(self, context: Context, output: AbstractValue) -> None:
        X_RB = self._poses.Eval(context)[self._index]
        output.set_value(X_RB if self._X_BC_is_identity else X_RB @ self._X_BC)


class ComputedTorqueController(Diagram):
    """tau = ID(q, v, a_d) with a_d = kp (q_d - q) + kd (v_d - v): InverseDynamicsController without
    the integral term, built from stateless C++ blocks.

    InverseDynamicsController keeps a PID integral state even for ki = 0: seven continuous states
    the error-controlled integrator has to carry and check. Same ports as its accessors use.
    """

    def __init__(self, control_plant: MultibodyPlant, kp: np.ndarray, kd: np.ndarray):
        super().__init__()
        n = control_plant.num_velocities()
        builder = DiagramBuilder()
        stack = builder.AddNamedSystem("states", Multiplexer([2 * n, 2 * n]))
        # a_d = [kp, kd, -kp, -kd] [q_d; v_d; q; v]
        K = np.hstack([np.diag(kp), np.diag(kd), -np.diag(kp), -np.diag(kd)])
        gains = builder.AddNamedSystem("pd_acceleration", MatrixGain(K))
        inverse_dynamics = builder.AddNamedSystem(
            "inverse_dynamics",
            InverseDynamics(control_plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics),
        )
        builder.Connect(stack.get_output_port(), gains.get_input_port())
        builder.Connect(gains.get_output_port(), inverse_dynamics.get_input_port_desired_acceleration())
        builder.ExportInput(inverse_dynamics.get_input_port_estimated_state(), "estimated_state")
        builder.ConnectInput("estimated_state", stack.get_input_port(1))
        builder.ExportInput(stack.get_input_port(0), "desired_state")
        builder.ExportOutput(inverse_dynamics.get_output_port_generalized_force(), "actuation")
        builder.BuildInto(self)
        self._estimated = self.GetInputPort("estimated_state")
        self._desired = self.GetInputPort("desired_state")

    def get_input_port_estimated_state(self) -> InputPort:
        return self._estimated

    def get_input_port_desired_state(self) -> InputPort:
        return self._desired

    def get_output_port_control(self) -> OutputPort:
        return self.get_output_port(0)


@dataclass
class IiwaStation:
    """Handles to the iiwa and its joint loop inside a caller's DiagramBuilder.

    Ports (connect them with ``builder.Connect`` / ``builder.ExportInput``):
      joint_velocity_command  input,  7: commanded joint velocities (rad/s)
      joint_state             output, 14: measured [q; v]
      X_RC                    output, AbstractValue[RigidTransform]: camera pose in the robot world
      q_desired               output, 7: integral of the commanded joint velocity
    """

    plant: MultibodyPlant
    scene_graph: object
    model_instance: ModelInstanceIndex
    camera_frame: Frame
    control_plant: MultibodyPlant
    integrator: Integrator
    controller: Diagram  # ComputedTorqueController, or InverseDynamicsController if ki != 0
    joint_velocity_command: InputPort
    joint_state: OutputPort
    X_RC: OutputPort
    q_desired: OutputPort


def add_iiwa_station(
    builder: DiagramBuilder,
    time_step: Optional[float] = None,
    *,
    scene: Optional[Callable[[MultibodyPlant], None]] = None,
    omega: float = DEFAULT_OMEGA,
    kp: Optional[np.ndarray] = None,
    kd: Optional[np.ndarray] = None,
    ki: Optional[np.ndarray] = None,
) -> IiwaStation:
    """Adds plant + SceneGraph, the iiwa and its velocity-command joint loop to ``builder``.

    ``time_step`` 0 gives a continuous plant (the fastest, see the benchmarks), > 0 a discrete
    one stepped at that period; None takes ``DEFAULT_TIME_STEP``. Configure the simulator with
    ``configure_simulator`` either way. A discrete plant's output ports report the current state
    (not sampled at the last step): cheaper, and the camera pose matches the joint state.
    ``scene(plant)`` is called before Finalize to add the rest of the world (targets, etc.);
    it must not add degrees of freedom, because the joint loop controls the iiwa's only.
    Gains default to kp = omega^2, kd = 2 omega, ki = 0 (computed torque, exact model).
    """
    time_step = DEFAULT_TIME_STEP if time_step is None else float(time_step)
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    if time_step > 0.0:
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

    # The controller gets its own robot-only plant: the scene's plant may hold more bodies.
    control_plant = make_iiwa_plant()
    kp = np.full(NUM_JOINTS, omega**2) if kp is None else np.asarray(kp, float)
    kd = np.full(NUM_JOINTS, 2.0 * omega) if kd is None else np.asarray(kd, float)
    ki = np.zeros(NUM_JOINTS) if ki is None else np.asarray(ki, float)
    if np.any(ki != 0.0):
        controller = InverseDynamicsController(
            control_plant, kp, ki, kd, has_reference_acceleration=False
        )
    else:  # the same law without the (then unused) integral states
        controller = ComputedTorqueController(control_plant, kp, kd)
    controller = builder.AddNamedSystem("iiwa_controller", controller)
    # One input feeding both the integrator (q_d) and the desired velocity (v_d).
    command = builder.AddNamedSystem("iiwa_joint_velocity_command", PassThrough(NUM_JOINTS))
    integrator = builder.AddNamedSystem("iiwa_q_desired", Integrator(NUM_JOINTS))
    integrator.set_default_integral_value(Q_HOME)
    mux = builder.AddNamedSystem("iiwa_desired_state", Multiplexer([NUM_JOINTS, NUM_JOINTS]))
    builder.Connect(command.get_output_port(), integrator.get_input_port())
    builder.Connect(integrator.get_output_port(), mux.get_input_port(0))
    builder.Connect(command.get_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(
        plant.get_state_output_port(model), controller.get_input_port_estimated_state()
    )
    builder.Connect(
        controller.get_output_port_control(), plant.get_actuation_input_port(model)
    )

    selector = builder.AddNamedSystem("iiwa_camera_pose", CameraPoseSelector(plant, camera_frame))
    builder.Connect(plant.get_body_poses_output_port(), selector.get_input_port())

    return IiwaStation(
        plant=plant,
        scene_graph=scene_graph,
        model_instance=model,
        camera_frame=camera_frame,
        control_plant=control_plant,
        integrator=integrator,
        controller=controller,
        joint_velocity_command=command.get_input_port(),
        joint_state=plant.get_state_output_port(model),
        X_RC=selector.get_output_port(),
        q_desired=integrator.get_output_port(),
    )


def set_initial_state(station: IiwaStation, root_context: Context, q0) -> None:
    """Puts the arm at rest at ``q0``: plant positions, zero velocities and q_d = q0.

    ``root_context`` is the Diagram's (e.g. ``simulator.get_mutable_context()``). Call it before
    ``simulator.Initialize()`` so that systems sampling the state at initialization see q0.
    """
    q0 = np.asarray(q0, dtype=float).reshape(NUM_JOINTS)
    plant_context = station.plant.GetMyMutableContextFromRoot(root_context)
    station.plant.SetPositions(plant_context, station.model_instance, q0)
    station.plant.SetVelocities(plant_context, station.model_instance, np.zeros(NUM_JOINTS))
    integrator_context = station.integrator.GetMyMutableContextFromRoot(root_context)
    station.integrator.set_integral_value(integrator_context, q0)


def configure_simulator(
    simulator, accuracy: float = 3e-3, max_step: float = 0.01, discrete: Optional[bool] = None
) -> None:
    """Integrator settings for a diagram holding an iiwa station.

    Continuous plant: error-controlled RK3, max step 10 ms. On the seed2 closed loop (pbvs) the
    peak |q - q_d| is 1.46e-3 rad at accuracy 1e-7, 1e-3 and 3e-3 alike (the first period's
    command step from rest, set by omega), the image trajectory is within 0.008 px (1e-3) and
    0.023 px (3e-3) of the 1e-7 one, and 3e-3 takes ~15 % fewer steps (2900 against 3400 for
    20 s; 1e-7: 39 000). Fixed-step RK3 at 10 ms is unstable (the joint loop's poles at -omega).
    Discrete plant (``discrete`` None: any MultibodyPlant in the diagram with a time step): the
    only continuous state left is q_d, the integral of a command held between events, which
    explicit Euler integrates exactly in one derivative evaluation per plant step.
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
