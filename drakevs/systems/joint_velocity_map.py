"""joint_velocity_map: the joint velocities that realise a camera twist, q̇ = P(q) V_C, for the joint constraints of
the constrained laws (docs/qp.md)."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import LeafSystem, ValueProducer

from drakevs.systems.ports import check_instance

# This project's twists are [v; ω]; Drake's spatial-velocity Jacobians have rows [ω; v].
_VW = np.array([3, 4, 5, 0, 1, 2])


class JointVelocityMap(LeafSystem):
    """P(q) = J⁺ (nv x 6, row-major), J the 6 x nv Jacobian of the camera twist V_C = [v; ω] (in the camera frame
    C) with respect to the joint velocities: the minimum-norm q̇ that gives the camera V_C, as DiffIK gives when
    no limit binds.

    Input:  ``joint_positions`` (nv, rad).
    Output: ``joint_velocity_map`` (6 nv: P row-major, rad/s per (m/s, rad/s)), computed from the current q (no
    delay), so a controller updated at t_k sees P(q(t_k)).

    Args: plant (a MultibodyPlant), camera_frame (a Frame of that plant). BadInput (a ValueError) names the argument
    that is not of its type.
    """

    def __init__(self, plant: MultibodyPlant, camera_frame: Frame):
        check_instance("plant", plant, MultibodyPlant)
        check_instance("camera_frame", camera_frame, Frame)
        super().__init__()
        self._plant, self._frame, self._world = plant, camera_frame, plant.world_frame()
        nv = plant.num_velocities()
        self._q = self.DeclareVectorInputPort("joint_positions", nv)
        # A plant context of its own per system Context (in a cache value, as TwistToJoints keeps its own).
        self._map = self.DeclareCacheEntry(
            "joint_velocity_map", ValueProducer(
                allocate=lambda: AbstractValue.Make(_Scratch(plant.CreateDefaultContext(), nv)), calc=self._calc_map),
            {self.input_port_ticket(self._q.get_index())})
        self.DeclareVectorOutputPort("joint_velocity_map", 6 * nv,
                                     lambda context, output: output.SetFromVector(self._map.Eval(context).P),
                                     {self._map.ticket()})

    def _calc_map(self, context, value) -> None:
        scratch = value.get_mutable_value()
        self._plant.SetPositions(scratch.plant_context, self._q.Eval(context))
        J = self._plant.CalcJacobianSpatialVelocity(scratch.plant_context, JacobianWrtVariable.kV, self._frame,
                                                    np.zeros(3), self._world, self._frame)[_VW]
        scratch.P[:] = (J.T @ np.linalg.solve(J @ J.T, np.eye(6))).ravel()


class _Scratch:
    def __init__(self, plant_context, nv: int):
        self.plant_context = plant_context
        self.P = np.zeros(6 * nv)

    def __deepcopy__(self, memo):
        clone = _Scratch(self.plant_context.Clone(), self.P.size // 6)
        clone.P[:] = self.P
        return clone
