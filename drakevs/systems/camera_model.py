"""camera_model: the true camera pose and the object points → true pixels, depths and visibility."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from drakevs.core.camera import Intrinsics, in_image, view
from drakevs.systems.ports import pose_value, to_matrix


class CameraModel(LeafSystem):
    """Analytic pinhole camera (SPEC §1). `visible` is 1 where a point is in front and inside the image."""

    def __init__(self, points_W: np.ndarray, intrinsics: Intrinsics):
        super().__init__()
        self._points_W = np.asarray(points_W, dtype=float)
        self._intrinsics = intrinsics
        n = self._points_W.shape[0]
        self._X_WC = self.DeclareAbstractInputPort("X_WC", pose_value())
        # One projection per pose, shared by the three outputs.
        self._view = self.DeclareCacheEntry(
            "view", ValueProducer(allocate=AbstractValue.Make((np.zeros((n, 2)), np.zeros(n))).Clone,
                                  calc=self._calc_view),
            {self._X_WC.ticket()})
        self.DeclareVectorOutputPort("pixels", 2 * n, self._calc_pixels, {self._view.ticket()})
        self.DeclareVectorOutputPort("depths", n, self._calc_depths, {self._view.ticket()})
        self.DeclareVectorOutputPort("visible", n, self._calc_visible, {self._view.ticket()})

    def _calc_view(self, context, value):
        X_WC = to_matrix(self._X_WC.Eval(context))
        value.set_value(view(X_WC, self._points_W, self._intrinsics))

    def _calc_pixels(self, context, output):
        output.SetFromVector(self._view.Eval(context)[0].ravel())

    def _calc_depths(self, context, output):
        output.SetFromVector(self._view.Eval(context)[1])

    def _calc_visible(self, context, output):
        pixels, depths = self._view.Eval(context)
        output.SetFromVector(in_image(pixels, depths, self._intrinsics).astype(float))
