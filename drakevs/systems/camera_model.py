"""camera_model: the true camera pose and the object (points, pose) → true pixels, depths, visibility and X_CO."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from drakevs.core.camera import Intrinsics, in_image, view
from drakevs.core.se3 import inverse, transform_points
from drakevs.systems.ports import as_pose_matrix, pose_value, to_matrix, to_rigid_transform


class CameraModel(LeafSystem):
    """Analytic pinhole camera (docs: u = fx·X/Z + cx, v = fy·Y/Z + cy, no distortion).

    .. pydrake_system::

        name: camera_model
        input_ports:
        - X_WC
        - X_WO (optional)
        output_ports:
        - pixels
        - depths
        - visible
        - X_CO

    Inputs:
      X_WC     AbstractValue[RigidTransform]: pose of the camera frame C in the scene frame W (m).
      X_WO     AbstractValue[RigidTransform], optional: pose of the object frame O in W (m). Unconnected, the
               object stands at the constructor's `X_WO`; connected, the object moves with it (a moving target,
               or an object fixed to a plant body).
    Outputs:
      pixels   2N: (u1, v1, ..., uN, vN) true projection of the object points (px); NaN behind the camera.
      depths   N: Z of each point in C (m), along the optical axis.
      visible  N: 1 where a point is in front of the camera and inside the image, else 0.
      X_CO     AbstractValue[RigidTransform]: the true pose of O in C (what a perfect pose estimator measures).

    Args:
      points_O: (N, 3) object points in O (m).
      intrinsics: the true intrinsics (drakevs.core.camera.Intrinsics).
      X_WO: the object's pose in W when the X_WO input is not connected (RigidTransform or 4x4; default the
        identity, so points given in W can be passed as points_O).
    """

    def __init__(self, points_O: np.ndarray, intrinsics: Intrinsics, X_WO=None):
        super().__init__()
        self._points_O = np.asarray(points_O, dtype=float).reshape(-1, 3)
        self._X_WO_fixed = np.eye(4) if X_WO is None else as_pose_matrix(X_WO, "X_WO")
        # Unconnected X_WO: the points in W once (the object's fixed pose), as the projection reads them.
        self._points_W = transform_points(self._X_WO_fixed, self._points_O) if X_WO is not None \
            else self._points_O
        self._intrinsics = intrinsics
        n = self._points_O.shape[0]
        self._X_WC = self.DeclareAbstractInputPort("X_WC", pose_value())
        self._X_WO = self.DeclareAbstractInputPort("X_WO", pose_value())
        # One projection per pose, shared by the outputs.
        self._view = self.DeclareCacheEntry(
            "view", ValueProducer(allocate=AbstractValue.Make((np.zeros((n, 2)), np.zeros(n))).Clone,
                                  calc=self._calc_view),
            {self._X_WC.ticket(), self._X_WO.ticket()})
        self.DeclareVectorOutputPort("pixels", 2 * n, self._calc_pixels, {self._view.ticket()})
        self.DeclareVectorOutputPort("depths", n, self._calc_depths, {self._view.ticket()})
        self.DeclareVectorOutputPort("visible", n, self._calc_visible, {self._view.ticket()})
        self.DeclareAbstractOutputPort("X_CO", pose_value, self._calc_X_CO,
                                       {self._X_WC.ticket(), self._X_WO.ticket()})

    def object_pose(self, context) -> np.ndarray:
        """X_WO (4x4) in this context: the input's value when connected, else the constructor's."""
        if self._X_WO.HasValue(context):
            return to_matrix(self._X_WO.Eval(context))
        return self._X_WO_fixed

    def _calc_view(self, context, value):
        X_WC = to_matrix(self._X_WC.Eval(context))
        points_W = self._points_W
        if self._X_WO.HasValue(context):
            points_W = transform_points(to_matrix(self._X_WO.Eval(context)), self._points_O)
        value.set_value(view(X_WC, points_W, self._intrinsics))

    def _calc_pixels(self, context, output):
        output.SetFromVector(self._view.Eval(context)[0].ravel())

    def _calc_depths(self, context, output):
        output.SetFromVector(self._view.Eval(context)[1])

    def _calc_visible(self, context, output):
        pixels, depths = self._view.Eval(context)
        output.SetFromVector(in_image(pixels, depths, self._intrinsics).astype(float))

    def _calc_X_CO(self, context, value):
        X_WC = to_matrix(self._X_WC.Eval(context))
        value.set_value(to_rigid_transform(inverse(X_WC) @ self.object_pose(context)))
