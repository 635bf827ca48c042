"""The free-flying camera of ViSP's vpSimulatorCamera: it moves with exactly the commanded
twist (docs/conventions.md)."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from drakevs.core.se3 import compose_into, exp_twist_into
from drakevs.systems.ports import as_pose_matrix, pose_value, to_rigid_transform


class FreeFlyingCamera(LeafSystem):
    """X_WC(t) = X_WC(t_k) · exp((t − t_k) · V_C) on [t_k, t_k+1), V_C held over each control period.

    .. pydrake_system::

        name: free_camera
        input_ports:
        - V_C
        output_ports:
        - X_WC

    Inputs:  V_C (6: the camera twist [v; ω] in the camera frame C, m/s and rad/s).
    Outputs: X_WC (AbstractValue[RigidTransform]: the camera C in the scene frame W, m, at the context's time).
    Args: X_WC_initial (RigidTransform or 4x4), period (s: the control period, when the pose is stored).

    The state is the pose at the last control instant t_k; the output is the exact pose at any time, so at
    t_k+1 the controller (and the log) see X_WC(t_k+1) = X_WC(t_k)·exp(h·V_C), like a continuous plant.
    """

    def __init__(self, X_WC_initial: np.ndarray, period: float):
        super().__init__()
        self._V = self.DeclareVectorInputPort("V_C", 6)
        self._pose = self.DeclareDiscreteState(as_pose_matrix(X_WC_initial, "X_WC_initial").ravel())
        self._t_last = self.DeclareDiscreteState(1)
        self._X_WC = self.DeclareAbstractOutputPort("X_WC", pose_value, self._calc_X_WC,
                                                    {self.xd_ticket(), self.time_ticket(), self._V.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._advance)

    def _pose_now(self, context) -> np.ndarray:
        X = context.get_discrete_state(self._pose).value().reshape(4, 4)
        dt = context.get_time() - context.get_discrete_state(self._t_last).value()[0]
        if dt == 0.0:
            return X
        E, X_now = np.empty((4, 4)), np.empty((4, 4))
        exp_twist_into(self._V.Eval(context), E, dt)
        compose_into(X, E, X_now)  # the batch engine's X·exp(hV), to the bit
        return X_now

    def _advance(self, context, discrete_state):
        # The output is cached: the controller already evaluated the pose at this instant.
        discrete_state.set_value(self._pose, self._X_WC.Eval(context).GetAsMatrix4().ravel())
        discrete_state.set_value(self._t_last, [context.get_time()])

    def _calc_X_WC(self, context, value):
        value.set_value(to_rigid_transform(self._pose_now(context)))
