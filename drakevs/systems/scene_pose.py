"""camera_pose_in_scene: the camera pose in the robot's world, re-expressed in the task's scene frame."""
from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from drakevs.systems.ports import pose_value


class ScenePose(LeafSystem):
    """X_WC = X_WR · X_RC, with X_WR the fixed pose of the robot world R in the scene frame W."""

    def __init__(self, X_WR: np.ndarray):
        super().__init__()
        self._X_WR = RigidTransform(np.asarray(X_WR, dtype=float))
        self._X_RC = self.DeclareAbstractInputPort("X_RC", pose_value())
        self.DeclareAbstractOutputPort("X_WC", pose_value, self._calc, {self._X_RC.ticket()})

    def _calc(self, context, value):
        value.set_value(self._X_WR @ self._X_RC.Eval(context))
