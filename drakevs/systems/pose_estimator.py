"""pose_estimator: estimates of X_CO (object in camera) and X_CdesC (camera in the desired camera frame)."""
from __future__ import annotations

from pydrake.systems.framework import LeafSystem

from drakevs.core.se3 import inverse
from drakevs.systems.ports import as_pose_matrix, check_n_points, pose_value, to_rigid_transform


class GroundTruthPoseEstimator(LeafSystem):
    """The ideal estimator: the true object pose in the camera, X̂_CO = X_CO, and X̂_C*C = X_C*O · X_CO⁻¹.

    .. pydrake_system::

        name: pose_estimator
        input_ports:
        - features (unused)
        - visible (unused)
        - X_CO_true
        output_ports:
        - X_CO
        - X_CdesC

    Inputs:
      features   2N, unused: the port of an image-based estimator, so a PnP estimator takes this one's place.
      visible    N, unused (as above).
      X_CO_true  AbstractValue[RigidTransform]: the true pose of the object frame O in the camera frame C (m),
                 camera_model's `X_CO`. It follows the object when the object moves.
    Outputs:
      X_CO       AbstractValue[RigidTransform]: the estimate of O in C (m).
      X_CdesC    AbstractValue[RigidTransform]: the estimate of the camera C in the desired camera frame C* (m).
                 C* is fixed to the object (X_C*O constant): a moving object carries the goal with it.

    Args:
      n_points: N.
      X_WO, X_WC_desired: the object's pose and the desired camera pose in the scene frame W (RigidTransform or
        4x4 rigid transform); only X_C*O = X_WC_desired⁻¹ · X_WO is kept.
    BadInput (a ValueError) names the argument that is not of its type, shape or range.
    """

    def __init__(self, n_points: int, X_WO, X_WC_desired):
        n_points = check_n_points("n_points", n_points)
        X_CdesO = inverse(as_pose_matrix(X_WC_desired, "X_WC_desired")) @ as_pose_matrix(X_WO, "X_WO")
        super().__init__()
        self._X_CdesO = to_rigid_transform(X_CdesO)
        self.DeclareVectorInputPort("features", 2 * n_points)
        self.DeclareVectorInputPort("visible", n_points)
        self._X_CO = self.DeclareAbstractInputPort("X_CO_true", pose_value())
        self.DeclareAbstractOutputPort("X_CO", pose_value, self._calc_X_CO, {self._X_CO.ticket()})
        self.DeclareAbstractOutputPort("X_CdesC", pose_value, self._calc_X_CdesC, {self._X_CO.ticket()})

    def _calc_X_CO(self, context, value):
        value.set_value(self._X_CO.Eval(context))

    def _calc_X_CdesC(self, context, value):
        X_CO = self._X_CO.EvalAbstract(context).get_value()
        value.set_value(self._X_CdesO.multiply(X_CO.inverse()))  # X_C*O · X_CO⁻¹
