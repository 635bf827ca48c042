"""The free-flying camera of ViSP's vpSimulatorCamera: it moves with exactly the commanded
twist (docs/conventions.md)."""
from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from drakevs.core.jit import njit
from drakevs.core.se3 import compose_into, exp_twist_into
from drakevs.systems.ports import as_pose_matrix, pose_value

# Indices into a 3x4 [R | p] raveled column-major: p, then R row by row (drakevs.systems.pose_vector's layout).
_ORDER = np.array([9, 10, 11, 0, 3, 6, 1, 4, 7, 2, 5, 8])


class FreeFlyingCamera(LeafSystem):
    """X_WC(t) = X_WC(t_k) · exp((t − t_k) · V_C) on [t_k, t_k+1), V_C held over each control period.

    .. pydrake_system::

        name: free_camera
        input_ports:
        - V_C
        output_ports:
        - X_WC
        - X_WC_held

    Inputs:  V_C (6: the camera twist [v; ω] in the camera frame C, m/s and rad/s).
    Outputs:
      X_WC       AbstractValue[RigidTransform]: the camera C in the scene frame W (m), at the context's time.
      X_WC_held  12: X_WC(t_k) at the last control instant t_k as [p (m); R row-major] (the pose state, held
                 until the update at t_k+1; a sink publishing at t_k+1 before that update records X_WC(t_k)).
    Args: X_WC_initial (RigidTransform or 4x4), period (s: the control period, when the pose is stored).

    The state is the pose at the last control instant t_k (12, X_WC_held's layout) and t_k (1); the X_WC output
    is the exact pose at any time, so at t_k+1 the controller (and the log) see X_WC(t_k+1) = X_WC(t_k)·exp(h·V_C),
    like a continuous plant.
    """

    def __init__(self, X_WC_initial: np.ndarray, period: float):
        super().__init__()
        self._V = self.DeclareVectorInputPort("V_C", 6)
        X = as_pose_matrix(X_WC_initial, "X_WC_initial")
        # Plain ints for the groups: pydrake converts them faster than DiscreteStateIndex objects.
        pose = self.DeclareDiscreteState(X[:3].ravel("F")[_ORDER])
        self._pose, self._t = int(pose), int(self.DeclareDiscreteState(1))
        self._X_WC = self.DeclareAbstractOutputPort("X_WC", pose_value, self._calc_X_WC,
                                                    {self.xd_ticket(), self.time_ticket(), self._V.ticket()})
        self.DeclareStateOutputPort("X_WC_held", pose)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._advance)
        self._X = np.empty((3, 4))  # scratch of one evaluation (copied into the output at once)

    def _calc_X_WC(self, context, value):
        state = context.get_discrete_state()
        X = self._X
        _pose_after(state.value(self._pose), self._V.Eval(context), context.get_time() - state.value(self._t)[0],
                    X)
        value.set_value(RigidTransform.MakeUnchecked(X))  # exact rigid motion: no orthonormality check

    def _advance(self, context, discrete_state):
        # The output is cached: the controller already evaluated the pose at this instant.
        discrete_state.set_value(self._pose,
                                 self._X_WC.EvalAbstract(context).get_value().GetAsMatrix34().ravel("F")[_ORDER])
        discrete_state.get_mutable_value(self._t)[0] = context.get_time()


@njit
def _pose_after(pose, V, dt, X):
    """X (3x4) = X_k · exp(dt V) from X_k as [p; R row-major] (12), X_k itself at dt = 0: the batch engine's
    X·exp(hV), to the bit."""
    X_k = np.empty((4, 4))
    for i in range(3):
        X_k[i, 3] = pose[i]
        for j in range(3):
            X_k[i, j] = pose[3 + 3 * i + j]
    X_k[3, 0] = X_k[3, 1] = X_k[3, 2] = 0.0
    X_k[3, 3] = 1.0
    out = X_k
    if dt != 0.0:
        E = np.empty((4, 4))
        exp_twist_into(V, E, dt)
        out = np.empty((4, 4))
        compose_into(X_k, E, out)
    for i in range(3):  # element by element: numba's array-to-slice assignment costs ~10 s of compilation
        for j in range(4):
            X[i, j] = out[i, j]
