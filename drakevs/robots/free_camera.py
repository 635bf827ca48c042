"""The free-flying camera of ViSP's vpSimulatorCamera: it moves with exactly the commanded
twist (docs/conventions.md)."""
from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from drakevs.core.jit import njit
from drakevs.core.se3 import compose_into, exp_twist_into
from drakevs.systems.ports import as_pose_matrix, pose_value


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

    The state (17) is the pose at the last control instant t_k (4x4 row-major) and t_k; the output is the exact
    pose at any time, so at t_k+1 the controller (and the log) see X_WC(t_k+1) = X_WC(t_k)·exp(h·V_C), like a
    continuous plant.
    """

    def __init__(self, X_WC_initial: np.ndarray, period: float):
        super().__init__()
        self._V = self.DeclareVectorInputPort("V_C", 6)
        initial = np.zeros(17)
        initial[:16] = as_pose_matrix(X_WC_initial, "X_WC_initial").ravel()
        self._state = self.DeclareDiscreteState(initial)
        self._X_WC = self.DeclareAbstractOutputPort("X_WC", pose_value, self._calc_X_WC,
                                                    {self.xd_ticket(), self.time_ticket(), self._V.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._advance)
        self._pose = np.empty((4, 4))  # scratch of one evaluation (copied into the output at once)
        self._next = np.empty(17)

    def _calc_X_WC(self, context, value):
        state = context.get_discrete_state(self._state).value()
        dt = context.get_time() - state[16]
        X = self._pose
        if dt == 0.0:
            X.ravel()[:] = state[:16]
        else:
            _pose_after(state, self._V.Eval(context), dt, X)
        value.set_value(RigidTransform.MakeUnchecked(X[:3]))  # exact rigid motion: no orthonormality check

    def _advance(self, context, discrete_state):
        # The output is cached: the controller already evaluated the pose at this instant.
        state = self._next
        state[:16] = self._X_WC.Eval(context).GetAsMatrix4().ravel()
        state[16] = context.get_time()
        discrete_state.set_value(self._state, state)


@njit
def _pose_after(state, V, dt, X):
    """X = X_k · exp(dt V) from the state [X_k row-major (16), t_k]: the batch engine's X·exp(hV), to the bit."""
    E = np.empty((4, 4))
    exp_twist_into(V, E, dt)
    compose_into(state[:16].reshape((4, 4)), E, X)
