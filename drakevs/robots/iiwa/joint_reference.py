"""The joint loop's reference generator: q_d the exact integral of v_d, v_d the command ramped in.

``joint_reference`` gives one joint's reference as the matrices of a LinearSystem; the station
(``drakevs.robots.iiwa.station``) stacks one per joint. The reference is the same for any arm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

# The joint reference ramps each new velocity command in over this time (s), with the matching
# acceleration fed forward, instead of stepping to it: a step needs an impulse of torque, and the
# plant clips torques to EFFORT_LIMIT (seed2's first command, 0.6 rad/s on joint 1 from rest, then
# lags 1.5e-3 rad whatever the gains: 4.2e-3 rad at omega = 400). Over 6 ms the largest first
# steps of the seed tasks need <= ~230 N m on joint 1 (limit 320). 0: no ramp (a step).
DEFAULT_RAMP_TIME = 6e-3



@dataclass(frozen=True)
class JointReference:
    """The joint loop's reference generator as matrices of one LinearSystem (see ``joint_reference``).

    State s, input u (the commanded joint velocity, n). Per joint (identical for all joints):
    q_d = Cq s, v_d = Cv s + Dv u, a_ff = Ca s + Da u, s' = A s + B u (discrete: s[k+1]; continuous:
    ds/dt). ``free_C``/``free_D``: q_d one control period ahead if the command from now on were
    zero, ``free_C s + free_D u`` (the discrete reference still takes the command it holds in the
    current step); ``command_gain`` (s): what a constant command v over that period adds to it,
    q_d(t + period) = free end + command_gain * v.
    """

    time_step: float  # 0: continuous
    A: np.ndarray
    B: np.ndarray
    Cq: np.ndarray
    Cv: np.ndarray
    Dv: np.ndarray
    Ca: np.ndarray
    Da: np.ndarray
    free_C: np.ndarray
    free_D: np.ndarray
    command_gain: float

    @property
    def num_states(self) -> int:
        return self.A.shape[0]

    def rest_state(self, q) -> np.ndarray:
        """Per joint state at rest at q (1 joint); the velocity memories are zero."""
        s = np.zeros(self.num_states)
        s[0] = q
        return s


def joint_reference(time_step: float, control_period: float, ramp_time: float = DEFAULT_RAMP_TIME) -> JointReference:
    """The reference the joint loop tracks, for one joint: q_d is exactly the integral of v_d, and
    v_d is the commanded velocity ramped in over ``ramp_time``.

    Discrete (time_step h > 0, the plant's step): v_d[k] is the mean of the last M = ramp_time / h
    commands (a linear ramp of M steps after each change; M >= 1, M = 1 holds the previous step's
    command), a_ff[k] = (v_d[k+1] - v_d[k]) / h and q_d[k+1] = q_d[k] + h v_d[k+1]: the same
    update as the plant's (semi-implicit Euler), so a plant that applies a_ff exactly tracks q_d
    exactly. State [q_d, u[k-1], ..., u[k-M]].
    Continuous: v_d = lam / (s + lam) applied to the command, lam = 1 / ramp_time (the same peak
    acceleration, dv / ramp_time, as the discrete ramp for a step dv), a_ff = dv_d/dt =
    lam (u - v_d), q_d = integral of v_d. State [q_d, v_d]. A single pole at -lam (-167 rad/s at
    6 ms) keeps the error-controlled integrator's steps long (seed2, 20 s: ~2500 steps, against
    ~2900 for a step command and ~13600 with a critically damped second-order filter at the same
    peak acceleration). ramp_time 0: q_d = integral of the command, v_d = the command, a_ff = 0
    (a step). The prediction over ``control_period`` is exact when
    it is a multiple of the discrete plant's step (see the comment below otherwise).
    """
    h, T = float(time_step), float(ramp_time)
    if h > 0.0:
        # The prediction (free_C, free_D, command_gain) counts whole plant steps per control
        # period. A period that is not a multiple of the step (e.g. a 30 Hz camera on the 1 ms
        # plant) gets the nearest count: then the reference ends a period up to one plant step's
        # motion away from the prediction, which the next period's sample takes out.
        N = max(2, int(round(control_period / h)))
        M = max(1, int(round(T / h)))
        if M >= N:
            raise ValueError(f"ramp of {M} plant steps must be shorter than the control period ({N} steps)")
        n = M + 1
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        A[0, 0] = 1.0
        A[0, 1:M] = h / M  # q_d += h v_d[k+1], v_d[k+1] = (u[k] + u[k-1] + ... + u[k-M+1]) / M
        B[0, 0] = h / M
        B[1, 0] = 1.0  # newest memory: u[k]
        for j in range(2, n):
            A[j, j - 1] = 1.0  # shift
        Cq = np.zeros((1, n)); Cq[0, 0] = 1.0
        Cv = np.zeros((1, n)); Cv[0, 1:] = 1.0 / M
        Dv = np.zeros((1, 1))
        Ca = np.zeros((1, n)); Ca[0, M] = -1.0 / (M * h)
        Da = np.full((1, 1), 1.0 / (M * h))
        # The command changes after the events at t_k, so the reference takes the held one (u)
        # in the step at t_k and the new one in the N - 1 steps after it.
        AN1 = np.linalg.matrix_power(A, N - 1)
        free_C = Cq @ AN1 @ A
        free_D = Cq @ AN1 @ B
        gain = float(sum((Cq @ np.linalg.matrix_power(A, j) @ B)[0, 0] for j in range(N - 1)))
        return JointReference(h, A, B, Cq, Cv, Dv, Ca, Da, free_C, free_D, gain)
    if T <= 0.0:
        one, zero = np.ones((1, 1)), np.zeros((1, 1))
        return JointReference(0.0, zero, one, one, zero, one, zero, zero, one, zero, float(control_period))
    lam = 1.0 / T
    A = np.array([[0.0, 1.0], [0.0, -lam]])
    B = np.array([[0.0], [lam]])
    Cq = np.array([[1.0, 0.0]])
    Cv = np.array([[0.0, 1.0]])
    Ca = np.array([[0.0, -lam]])
    Da = np.full((1, 1), lam)
    zero = np.zeros((1, 1))
    m = A.shape[0]
    # [[A, B], [0, 0]] exponentiated over the period: e^{Ah} and the integral of e^{At} B.
    aug = np.zeros((m + 1, m + 1))
    aug[:m, :m], aug[:m, m:] = A, B
    E = expm(aug * control_period)
    free_C = Cq @ E[:m, :m]
    gain = float((Cq @ E[:m, m:])[0, 0])
    return JointReference(0.0, A, B, Cq, Cv, zero, Ca, Da, free_C, zero, gain)


