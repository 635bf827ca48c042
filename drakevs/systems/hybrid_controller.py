"""hybrid_controller: the weighted law V_C = −μ (ΛJ)⁺ Λe, in a periodic discrete update (state output V_C)."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drakevs.core.features import feature_stack
from drakevs.core.law import weighted_law
from drakevs.systems.ports import pose_value, to_matrix


class HybridController(LeafSystem):
    """Every method of SPEC §3 is this one block with other row weights.

    Discrete state: `V_C` (the twist computed at the last control instant, held until the next: zero-order hold)
    and `error_norm` (‖e‖ of the rows in use, weights not applied). The desired features are parameters.
    """

    def __init__(self, features_desired: np.ndarray, depths_desired: np.ndarray, gain: float, period: float,
                 interaction: str = "current", length_scale: float = 1.0):
        super().__init__()
        self._xy_des = np.asarray(features_desired, dtype=float).reshape(-1, 2)
        self._Z_des = np.asarray(depths_desired, dtype=float)
        self._gain = float(gain)
        self._interaction = interaction
        self._length_scale = float(length_scale)
        n = self._xy_des.shape[0]
        self._features = self.DeclareVectorInputPort("features", 2 * n)
        self._depths = self.DeclareVectorInputPort("depth_estimates", n)
        self._X_CdesC = self.DeclareAbstractInputPort("X_CdesC", pose_value())
        self._weights = self.DeclareVectorInputPort("row_weights", 3 * n + 6)
        self._V = self.DeclareDiscreteState(6)
        self._error = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("V_C", self._V)
        self.DeclareStateOutputPort("error_norm", self._error)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        xy = self._features.Eval(context).reshape(-1, 2)
        w = self._weights.Eval(context)
        e, J = feature_stack(xy, self._depths.Eval(context), self._xy_des, self._Z_des,
                             to_matrix(self._X_CdesC.Eval(context)), self._interaction, self._length_scale)
        V = weighted_law(e, J, w, self._gain)
        discrete_state.set_value(self._V, V)
        used = w != 0
        discrete_state.set_value(self._error, [np.sqrt(np.dot(e[used], e[used]))])
