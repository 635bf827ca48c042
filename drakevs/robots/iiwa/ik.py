"""The camera's forward kinematics and inverse kinematics on an arm (default: the iiwa 14)."""

from __future__ import annotations

from typing import Optional

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve

from drakevs.errors import BadInput
from drakevs.robots.iiwa.model import IIWA14, ArmModel


def _ik_plant() -> MultibodyPlant:
    """The iiwa's shared robot-only plant (``IIWA14.shared_plant()``)."""
    return IIWA14.shared_plant()


def camera_pose(q, plant: Optional[MultibodyPlant] = None, *, arm: ArmModel = IIWA14) -> RigidTransform:
    """Forward kinematics: X_RC of the arm's camera frame at joint positions q (robot world R)."""
    plant = plant or arm.shared_plant()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(q, float))
    return plant.GetFrameByName(arm.camera_frame).CalcPoseInWorld(context)


def solve_camera_ik(
    X_RC_target: RigidTransform,
    q_guess=None,
    *,
    position_tolerance: float = 1e-9,
    angle_tolerance: float = 1e-9,
    num_random_seeds: int = 8,
    seed: int = 0,
    arm: ArmModel = IIWA14,
) -> np.ndarray:
    """Joint positions putting the camera frame at ``X_RC_target`` (robot world), within limits.

    Drake's ``InverseKinematics`` (position + orientation constraints on the camera frame,
    joint limits, cost |q - q_guess|^2) solved with ``Solve`` (SNOPT in the pip wheels), then
    polished by Gauss-Newton steps: SNOPT's feasibility tolerance only gets the orientation
    within ~1e-4 rad, since the orientation constraint is quadratic in the angle. Seeds tried in
    order: q_guess, the arm's q_home, q = 0, then random configurations within the limits. The result
    meets ``position_tolerance`` (m) and ``angle_tolerance`` (rad); ValueError if no seed does.
    """
    plant = arm.shared_plant()
    frame = plant.GetFrameByName(arm.camera_frame)
    world = plant.world_frame()
    n = arm.num_joints
    q_lower, q_upper = arm.q_lower, arm.q_upper
    q_ref = arm.q_home if q_guess is None else np.clip(np.asarray(q_guess, float), q_lower, q_upper)

    ik = InverseKinematics(plant, with_joint_limits=True)
    p = X_RC_target.translation()
    box = np.full(3, 1e-6)
    ik.AddPositionConstraint(frame, np.zeros(3), world, p - box, p + box)
    ik.AddOrientationConstraint(frame, RotationMatrix(), world, X_RC_target.rotation(), 1e-6)
    q = ik.q()
    prog = ik.get_mutable_prog()
    # Null-space preference: stay near the guess (7 joints, 6 constraints).
    prog.AddQuadraticErrorCost(np.eye(n), q_ref, q)

    rng = np.random.default_rng(seed)
    seeds = [q_ref, arm.q_home, np.zeros(n)]
    seeds += [rng.uniform(0.8 * q_lower, 0.8 * q_upper) for _ in range(num_random_seeds)]
    context = plant.CreateDefaultContext()
    for q0 in seeds:
        result = Solve(prog, q0)
        if not result.is_success():
            continue
        q_sol = _polish_ik(plant, context, frame, X_RC_target, result.GetSolution(q), q_lower, q_upper)
        if q_sol is None:
            continue
        plant.SetPositions(context, q_sol)
        X_err = X_RC_target.InvertAndCompose(frame.CalcPoseInWorld(context))
        if (
            np.linalg.norm(X_err.translation()) <= position_tolerance
            and X_err.rotation().ToAngleAxis().angle() <= angle_tolerance
        ):
            return q_sol
    raise BadInput(
        "solve_camera_ik: camera pose unreachable within joint limits "
        f"(p = {np.round(p, 4).tolist()}, tried {len(seeds)} seeds)"
    )


def _polish_ik(plant, context, frame, X_WT, q, q_lower, q_upper, iterations: int = 6):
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
    if np.any(q < q_lower) or np.any(q > q_upper):
        return None
    return q
