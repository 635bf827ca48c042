"""The free-flying camera of ViSP's vpSimulatorCamera: it moves with exactly the commanded twist (SPEC §7)."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from drakevs.core.se3 import exp_twist
from drakevs.systems.ports import pose_value, to_rigid_transform


class FreeFlyingCamera(LeafSystem):
    """X_WC(t + h) = X_WC(t) · exp(h · V_C), V_C held over each control period.

    The pose advances in a periodic *unrestricted* update: Drake handles unrestricted updates before discrete
    ones at the same instant, so the controller's discrete update at t_k sees the pose at t_k (no added delay).
    """

    def __init__(self, X_WC_initial: np.ndarray, period: float):
        super().__init__()
        self._period = float(period)
        self._V = self.DeclareVectorInputPort("V_C", 6)
        self._pose = self.DeclareDiscreteState(np.asarray(X_WC_initial, dtype=float).ravel())
        self.DeclareAbstractOutputPort("X_WC", pose_value, self._calc_X_WC, {self.xd_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._advance)

    def _advance(self, context, state):
        X = context.get_discrete_state(self._pose).value().reshape(4, 4)
        V = self._V.Eval(context)
        state.get_mutable_discrete_state(self._pose).set_value((X @ exp_twist(V, self._period)).ravel())

    def _calc_X_WC(self, context, value):
        value.set_value(to_rigid_transform(context.get_discrete_state(self._pose).value().reshape(4, 4)))
