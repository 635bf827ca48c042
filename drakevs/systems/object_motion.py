"""object_motion: the pose of a moving target as a function of time, for camera_model's X_WO input."""
from __future__ import annotations

from pydrake.systems.framework import LeafSystem

from drakevs.scenarios.target_motion import TargetMotion
from drakevs.systems.ports import as_pose_matrix, check_instance, pose_value, to_rigid_transform


class ObjectMotion(LeafSystem):
    """X_WO(t) of an object moving with a drakevs.scenarios.target_motion.TargetMotion.

    .. pydrake_system::

        name: object_motion
        output_ports:
        - X_WO

    Outputs:
      X_WO  AbstractValue[RigidTransform]: the object frame O in the scene frame W at the context's time (m).

    Args:
      X_WO_initial: the object's pose at t = 0 (RigidTransform or 4x4 rigid transform). motion: a TargetMotion.
    BadInput (a ValueError) names the argument that is not of its type or shape.
    """

    def __init__(self, X_WO_initial, motion):
        X_WO = as_pose_matrix(X_WO_initial, "X_WO_initial")
        check_instance("motion", motion, TargetMotion)
        super().__init__()
        self._X_WO = X_WO
        self._motion = motion
        self.DeclareAbstractOutputPort("X_WO", pose_value, self._calc, {self.time_ticket()})

    def _calc(self, context, value):
        value.set_value(to_rigid_transform(self._motion.object_pose(self._X_WO, context.get_time())))
