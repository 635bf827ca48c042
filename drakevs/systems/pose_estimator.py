"""pose_estimator: estimates of X_CO (object in camera) and X_CdesC (camera in the desired camera frame)."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from drakevs.core.se3 import inverse
from drakevs.systems.ports import pose_value, to_matrix, to_rigid_transform


class GroundTruthPoseEstimator(LeafSystem):
    """The ideal estimator: reads the true camera pose.

    It has the ports of an image-based estimator (`features`, `visible` in; `X_CO`, `X_CdesC` out) plus the
    ground-truth `X_WC` input, so a PnP estimator takes its place without rewiring the controller.
    """

    def __init__(self, n_points: int, X_WO: np.ndarray, X_WC_desired: np.ndarray):
        super().__init__()
        self._X_WO = np.asarray(X_WO, dtype=float)
        self._X_CdesW = inverse(np.asarray(X_WC_desired, dtype=float))
        self.DeclareVectorInputPort("features", 2 * n_points)
        self.DeclareVectorInputPort("visible", n_points)
        self._X_WC = self.DeclareAbstractInputPort("X_WC", pose_value())
        self.DeclareAbstractOutputPort("X_CO", pose_value, self._calc_X_CO, {self._X_WC.ticket()})
        self.DeclareAbstractOutputPort("X_CdesC", pose_value, self._calc_X_CdesC, {self._X_WC.ticket()})

    def _calc_X_CO(self, context, value):
        X_WC = to_matrix(self._X_WC.Eval(context))
        value.set_value(to_rigid_transform(inverse(X_WC) @ self._X_WO))

    def _calc_X_CdesC(self, context, value):
        X_WC = to_matrix(self._X_WC.Eval(context))
        value.set_value(to_rigid_transform(self._X_CdesW @ X_WC))
