"""hybrid_controller: the weighted law V_C = −μ (ΛJ)⁺ Λe, in a periodic discrete update (state output V_C)."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from drakevs.core.law import Method
from drakevs.core.step import StepLaw
from drakevs.systems.ports import pose_value, to_matrix


class HybridController(LeafSystem):
    """Every method of SPEC §3 is this one block with other row weights.

    Discrete state: `V_C` (the twist computed at the last control instant, held until the next: zero-order hold)
    and `error_norm` (‖e‖ of the rows in use, weights not applied). The desired features are parameters; the
    method says which rows it can use (core.step.StepLaw).
    """

    def __init__(self, method: Method, features_desired: np.ndarray, depths_desired: np.ndarray, gain: float,
                 period: float, interaction: str = "current", length_scale: float = 1.0, reference_point: int = 0):
        super().__init__()
        self._law = StepLaw(method, features_desired, depths_desired, gain, interaction, length_scale,
                            reference_point)
        n = self._law.xy_des.shape[0]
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
        V, error_norm = self._law(self._features.Eval(context).reshape(-1, 2), self._depths.Eval(context),
                                  to_matrix(self._X_CdesC.Eval(context)), self._weights.Eval(context))
        discrete_state.set_value(self._V, V)
        discrete_state.set_value(self._error, [error_norm])
