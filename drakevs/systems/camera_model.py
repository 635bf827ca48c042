"""camera_model: the true camera pose and the object (points, pose) → true pixels, depths, visibility and X_CO."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

from drakevs.core.camera import Intrinsics, in_image_one, view_into
from drakevs.core.jit import njit
from drakevs.core.se3 import transform_points
from drakevs.systems.ports import (as_pose_matrix, check_intrinsics, check_points, pose_value, to_matrix,
                                   to_rigid_transform)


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
      points_O: (N, 3) object points in O (m), N >= 1, finite.
      intrinsics: the true intrinsics (drakevs.core.camera.Intrinsics).
      X_WO: the object's pose in W when the X_WO input is not connected (RigidTransform or 4x4 rigid transform;
        default the identity, so points given in W can be passed as points_O).
    BadInput (a ValueError) names the argument that is not of its type, shape or range.
    """

    def __init__(self, points_O: np.ndarray, intrinsics: Intrinsics, X_WO=None):
        points_O = check_points("points_O", points_O)
        intrinsics = check_intrinsics("intrinsics", intrinsics)
        X_WO_fixed = np.eye(4) if X_WO is None else as_pose_matrix(X_WO, "X_WO")
        super().__init__()
        self._points_O = points_O
        self._X_WO_fixed = X_WO_fixed
        self._X_WO_fixed_rt = to_rigid_transform(self._X_WO_fixed)
        # Unconnected X_WO: the points in W once (the object's fixed pose), as the projection reads them.
        self._points_W = np.ascontiguousarray(transform_points(self._X_WO_fixed, self._points_O)
                                              if X_WO is not None else self._points_O)
        self._intrinsics = intrinsics
        self._camera = np.array([intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, intrinsics.width,
                                 intrinsics.height], dtype=float)
        n = self._n = self._points_O.shape[0]
        self._X_WC = self.DeclareAbstractInputPort("X_WC", pose_value())
        self._X_WO = self.DeclareAbstractInputPort("X_WO", pose_value())
        # One projection per pose, shared by the outputs: [[pixels (2N) | depths (N) | visible (N)], X_CO].
        self._view = self.DeclareCacheEntry(
            "view", ValueProducer(allocate=AbstractValue.Make([np.zeros(4 * n), RigidTransform()]).Clone,
                                  calc=self._calc_view),
            {self._X_WC.ticket(), self._X_WO.ticket()})
        self.DeclareVectorOutputPort("pixels", 2 * n, self._calc_pixels, {self._view.ticket()})
        self.DeclareVectorOutputPort("depths", n, self._calc_depths, {self._view.ticket()})
        self.DeclareVectorOutputPort("visible", n, self._calc_visible, {self._view.ticket()})
        self.DeclareAbstractOutputPort("X_CO", pose_value, self._calc_X_CO, {self._view.ticket()})

    def object_pose(self, context) -> np.ndarray:
        """X_WO (4x4) in this context: the input's value when connected, else the constructor's."""
        if self._X_WO.HasValue(context):
            return to_matrix(self._X_WO.Eval(context))
        return self._X_WO_fixed

    def _calc_view(self, context, value):
        view = value.get_mutable_value()
        X_WC = self._X_WC.EvalAbstract(context).get_value()
        points_W, X_WO = self._points_W, self._X_WO_fixed_rt
        if self._X_WO.HasValue(context):
            X_WO = self._X_WO.Eval(context)
            points_W = np.ascontiguousarray(transform_points(to_matrix(X_WO), self._points_O))
        _view_visible(X_WC.GetAsMatrix4(), points_W, self._camera, view[0])
        view[1] = X_WC.InvertAndCompose(X_WO)  # X_CW · X_WO

    def _calc_pixels(self, context, output):
        output.SetFromVector(self._view.EvalAbstract(context).get_value()[0][:2 * self._n])

    def _calc_depths(self, context, output):
        output.SetFromVector(self._view.EvalAbstract(context).get_value()[0][2 * self._n:3 * self._n])

    def _calc_visible(self, context, output):
        output.SetFromVector(self._view.EvalAbstract(context).get_value()[0][3 * self._n:])

    def _calc_X_CO(self, context, value):
        value.set_value(self._view.EvalAbstract(context).get_value()[1])


@njit
def _view_visible(X_WC, points_W, camera, out):
    """out = [pixels (2N) | depths (N) | visible (N): in_image_one as 0 or 1] of the camera X_WC (view_into);
    camera = [fx, fy, cx, cy, width, height]."""
    n = points_W.shape[0]
    pixels, depths = out[:2 * n].reshape((n, 2)), out[2 * n:3 * n]
    view_into(X_WC, points_W, camera[0], camera[1], camera[2], camera[3], pixels, depths)
    for i in range(n):
        out[3 * n + i] = 1.0 if in_image_one(pixels[i, 0], pixels[i, 1], depths[i], camera[4], camera[5]) else 0.0
