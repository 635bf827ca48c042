"""pose_estimator (PnP): the object pose from the measured pixels, in place of the ground-truth estimator."""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from drakevs.core.camera import Intrinsics
from drakevs.systems.ports import (as_pose_matrix, check_intrinsics, check_n_points, check_period, check_points,
                                   pose_value, to_rigid_transform)
from drakevs.vision.tracking import camera_in_desired, depths_under, track_pose


class PnpPoseEstimator(LeafSystem):
    """X̂_CO = PnP(current pixels, seeded with the previous estimate); X̂_C*C = X̂_C*O · X̂_CO⁻¹.

    .. pydrake_system::

        name: pose_estimator
        input_ports:
        - pixels
        - visible
        output_ports:
        - X_CO
        - X_CdesC
        - depths
        - pose_fallbacks

    Inputs `pixels` (2N, measured) and `visible` (N). Outputs `X_CO`, `X_CdesC` (as GroundTruthPoseEstimator),
    `depths` (N: Z of the model points under X̂_CO, the depth source when the pose is estimated) and
    `pose_fallbacks` (1: how many control steps so far had a failed estimate and reused the previous one).
    PnP uses the controller's intrinsics (a miscalibrated camera biases the pose, as on a real robot).
    Discrete state: the last estimate (the next guess; NaN before the first) and the fallback count, both
    updated at the control period from the value the outputs show at that instant, and the pixels, visibility
    and success of that estimate: until the measurement changes, the outputs show that same estimate (one PnP
    solve a period, not a second one seeded with its own result).

    Args: n_points N (an integer, at least 1), points_O ((N, 3) model points in O, m), intrinsics_estimate (the
    controller's Intrinsics), X_CdesO (the object in the desired camera frame: a RigidTransform or a 4x4 rigid
    transform), period (the control period, s). BadInput (a ValueError) names the argument that is not of its type,
    shape or range.
    """

    def __init__(self, n_points: int, points_O: np.ndarray, intrinsics_estimate: Intrinsics, X_CdesO: np.ndarray,
                 period: float):
        n = check_n_points("n_points", n_points)
        points_O = check_points("points_O", points_O, n)
        intrinsics_estimate = check_intrinsics("intrinsics_estimate", intrinsics_estimate)
        X_CdesO = as_pose_matrix(X_CdesO, "X_CdesO")
        period = check_period("period", period)
        super().__init__()
        self._points_O = points_O
        self._K = intrinsics_estimate.K
        self._X_CdesO = X_CdesO
        self._pixels = self.DeclareVectorInputPort("pixels", 2 * n)
        self._visible = self.DeclareVectorInputPort("visible", n)
        self._guess = self.DeclareDiscreteState(np.full(16, np.nan))
        self._fallbacks = self.DeclareDiscreteState(1)
        # The measurement the guess was estimated from (NaN: none yet) and whether that estimate succeeded.
        self._solved = self.DeclareDiscreteState(np.full(3 * n + 1, np.nan))
        # One PnP per input change, shared by every output and the update.
        self._estimate = self.DeclareCacheEntry(
            "estimate", ValueProducer(allocate=AbstractValue.Make((np.eye(4), True)).Clone, calc=self._calc_estimate),
            {self._pixels.ticket(), self._visible.ticket(), self.discrete_state_ticket(self._guess),
             self.discrete_state_ticket(self._solved)})
        prerequisites = {self._estimate.ticket()}
        self.DeclareAbstractOutputPort("X_CO", pose_value, self._calc_X_CO, prerequisites)
        self.DeclareAbstractOutputPort("X_CdesC", pose_value, self._calc_X_CdesC, prerequisites)
        self.DeclareVectorOutputPort("depths", n, self._calc_depths, prerequisites)
        self.DeclareStateOutputPort("pose_fallbacks", self._fallbacks)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _calc_estimate(self, context, value):
        guess = context.get_discrete_state(self._guess).value().reshape(4, 4)
        pixels, visible = self._pixels.Eval(context), self._visible.Eval(context)
        solved = context.get_discrete_state(self._solved).value()
        n2 = pixels.size
        if np.array_equal(solved[:n2], pixels, equal_nan=True) and np.array_equal(solved[n2:-1], visible):
            value.set_value((guess.copy(), bool(solved[-1])))  # the guess is this measurement's estimate
            return
        value.set_value(track_pose(pixels, visible, self._points_O, self._K, guess))

    def _update(self, context, discrete_state):
        X, ok = self._estimate.Eval(context)
        discrete_state.set_value(self._guess, X.ravel())
        discrete_state.set_value(self._solved, np.concatenate(
            [self._pixels.Eval(context), self._visible.Eval(context), [1.0 if ok else 0.0]]))
        count = context.get_discrete_state(self._fallbacks).value()[0]
        discrete_state.set_value(self._fallbacks, [count + (0.0 if ok else 1.0)])

    def _calc_X_CO(self, context, value):
        value.set_value(_as_pose(self._estimate.Eval(context)[0]))

    def _calc_X_CdesC(self, context, value):
        value.set_value(_as_pose(camera_in_desired(self._X_CdesO, self._estimate.Eval(context)[0])))

    def _calc_depths(self, context, output):
        output.SetFromVector(depths_under(self._estimate.Eval(context)[0], self._points_O))


def _as_pose(X: np.ndarray):
    # RigidTransform refuses a NaN rotation; a NaN translation with identity rotation carries "no estimate"
    # downstream (the pose rows become NaN and the run stops as diverged if they are in use).
    if np.all(np.isfinite(X)):
        return to_rigid_transform(X)
    Y = np.eye(4)
    Y[:3, 3] = np.nan
    return to_rigid_transform(Y)
