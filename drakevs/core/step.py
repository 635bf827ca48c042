"""The control step, once: row weights, feature rows, the interaction mix and the weighted law for B tasks at a
time, compiled by numba (`core.jit`). The diagram's blocks call it with B = 1, the batch engine with B = N.

    step = ControlStep(method, xy_des, Z_des, intrinsics=..., params=WeightParams(), gain=0.5,
                       interaction="current", reference_point=0, segment_start=a, length_scale=s,
                       joint_limits=None)
    w, lambdas = step.weights(pixels, visibility, camera_position, joint_positions=None)
    V, error_norm, status = step.law(xy, Z, X_CdesC, w)
    step.weights_one(pixels_flat, visibility_1, p, None, out)      # B = 1, 1-D arrays: the diagram's blocks
    out_law = step.law_one(xy_flat, Z_1, X_CdesC_4x4, w_1)           # (methods without constraints)

Shapes (B tasks, N points; every per-task input has the leading axis B, also for B = 1):
    xy_des (B, N, 2), Z_des (B, N)   the goal: desired normalised points and depths, as the controller stores them
    segment_start (B, 3)             camera origin at the start in the desired camera frame (the straight segment
                                     ends at the desired origin); length_scale (B,) or a float: the task's scale s
    pixels (B, N, 2)                 measured pixels (NaN allowed where not seen); visibility (B, N) in [0, 1]
                                     (0: not seen; a fading point counts at its fraction)
    camera_position (B, 3)           p_C*C, for the path weight; joint_positions (B, nq) on a robot, else None
    xy (B, N, 2), Z (B, N)           measured normalised points and depth estimates
    X_CdesC (B, 4, 4)                estimated pose of the camera in the desired camera frame
    w (B, 3N+6)                      row weights in RowLayout order; lambdas (B, 2) [λ1, λ2] as the log records them
    V (B, 6)                         V_C = [v; w] = −μ (ΛJ)⁺ Λe, NaN when a row in use is not finite
    error_norm (B,)                  ‖e‖ over the rows with a non-zero weight (weights not applied)
    status (B,) int                  SOLVED (normal equations), PSEUDO_INVERSE (ΛJ rank < 6), NOT_FINITE

What the step computes (docs/law.md), per task:
  - weights: d_i = max(0, border distance of the safe area) (0 for a point not seen), ω2D = G(min d_i; σ_d),
    ω3D = G(r; σ_r·s) with r the distance to the straight segment, λ1 = softmax, λ2 = 1 − λ1; kc2011's h per
    coordinate; λ2 = G(min joint margin; σ_q) for hybrid-ibvs (0 without joints); point rows times the
    visibility. Which of these a method takes is its record (core.law.Method.record).
  - rows: the method's rows in the order point rows, log depth, translation t/s, θu (core.law.method_rows);
    e = (x − x*, y − y*), log(Z/Z*), t/s, θu; J at the current state, at the desired one (x*, Z*, X_C*C = I), or
    their mean: the interaction choice mixes the whole stack at once.
  - law: normal equations A = (ΛJ)ᵀΛJ over the rows with non-zero weight (the others may hold NaN), Cholesky
    (LDLᵀ, core.linalg); if a pivot fails or the smallest pivot D_j ≤ 1e-12 · the largest (rank < 6), the
    pseudo-inverse.

`stack(...)` gives every row of the stack (RowLayout, batched over any leading axes) with the same writers: the
stability analysis evaluates the truth and the estimates with it.

A new method that chooses weights differently is a new enum member in core.law and a branch in
`_weights_one`; one that solves differently a `Solve` member and a branch in `_law_one`, as the constrained laws
`qp` and `hybrid-qp` are (Solve.CONSTRAINED_QP: core.constraints.constrained_solve on the rows written, docs/qp.md;
ControlStep keeps their per-task bounds and warm-start active sets, `law` takes the visibility and, on a robot,
the joint positions and the joint velocity map).
"""
from __future__ import annotations

import math

import numpy as np

from drakevs.core.camera import Intrinsics, border_distance_one
from drakevs.core.constraints import (ConstraintParams, QP_SHARED_SIZE, constrained_solve, n_constraint_rows,
                                      qp_shared_parameters, qp_work_size, unconstrained_optimum_holds,
                                      visibility_bounds)
from drakevs.core.qp import QP_FAILED, QP_OPTIMAL, QP_RELAXED, QP_RIDGE
from drakevs.core.features import (INTERACTION_CHOICES, RowLayout, interaction_code, log_depth_row_into,
                                   point_rows_into, rotation_rows_into, translation_rows_into)
from drakevs.core.jit import compiled_array, njit, njit_uncounted
from drakevs.core.law import (FULL_STACK, METHOD_FIELDS, Method, Points, PointWeight, PoseWeight, Solve,
                              get_method, method_rows)
from drakevs.core.linalg import cholesky_factor, cholesky_solve, pseudo_inverse_solve, spd_rank_ok
from drakevs.core.se3 import theta_u_into
from drakevs.core.weights import WeightParams, kc2011_h, lambda1_softmax, segment_distance_squared
from drakevs.errors import BadInput, check_array, check_instance, check_integer, check_real, shown

# The law's statuses. The constrained laws (Solve.CONSTRAINED_QP) add CONSTRAINED (the QP's optimum with at least
# one constraint active: there V is not −μ (ΛJ)⁺ Λe) and RELAXED (infeasible: the soft rows were relaxed).
SOLVED, PSEUDO_INVERSE, NOT_FINITE, CONSTRAINED, RELAXED = 0, 1, 2, 3, 4
STATUS_NAMES = ("solved", "pseudo_inverse", "not_finite", "constrained", "relaxed")
# law_into's out columns: V (6), ‖e‖, status, then (constrained laws) active rows, relaxation, core.qp bits.
LAW_COLUMNS, LAW_COLUMNS_CONSTRAINED = 8, 11
RANK_TOLERANCE = 1e-12  # min D_j / max D_j of A = L D Lᵀ below which ΛJ counts as rank < 6

# Where each field of a method's record is, and the enum members as plain ints, for the compiled code (numba
# reads globals as constants).
(_POINTS, _POINT_WEIGHT, _LOG_DEPTH, _TRANSLATION, _ROTATION, _POSE_WEIGHT,
 _SOLVE) = (METHOD_FIELDS.index(name) for name in ("points", "point_weight", "log_depth", "translation", "rotation",
                                                   "pose_weight", "solve"))
_P_ALL, _P_REFERENCE = int(Points.ALL), int(Points.REFERENCE)
_W_LAMBDA1, _W_VISIBILITY, _W_KC2011 = int(PointWeight.LAMBDA1), int(PointWeight.VISIBILITY), int(PointWeight.KC2011)
_Q_ONE, _Q_LAMBDA2, _Q_JOINT_MARGIN = int(PoseWeight.ONE), int(PoseWeight.LAMBDA2), int(PoseWeight.JOINT_MARGIN)
_S_QP = int(Solve.CONSTRAINED_QP)
_CURRENT, _DESIRED = 0, 1
_ORIGIN = np.zeros(3)
_IDENTITY = np.eye(4)

# The shared parameters, one float array (index: meaning).
_M0, _N0, _WIDTH, _HEIGHT, _INV_2SD2, _INV_2SQ2, _RHO, _H_MAX, _GAIN, _INTERACTION, _REFERENCE = range(11)
# The per-task parameters, one float row per task: [s, 1/(2 (σ_r s)²), a (3), x*, y* (2N interleaved), Z* (N)],
# then for the desired and mean interactions the method's desired rows J* (R·6, row-major; ControlStep).
_SCALE, _INV_2SR2, _A, _GOAL = 0, 1, 2, 5
# A step's plan, one int vector: the method's record (core.law.METHOD_FIELDS), then its rows (method_rows).
_ROWS = len(METHOD_FIELDS)


def step_parameters(intrinsics: Intrinsics, params: WeightParams, gain: float, interaction: str,
                    reference_point: int) -> np.ndarray:
    """The float array of what every task of a step shares (the compiled step's `shared` argument)."""
    shared = np.zeros(11)
    shared[_M0], shared[_N0] = params.margin_u, params.margin_v
    shared[_WIDTH], shared[_HEIGHT] = float(intrinsics.width), float(intrinsics.height)
    shared[_INV_2SD2] = 1.0 / (2.0 * params.sigma_d ** 2)
    shared[_INV_2SQ2] = 1.0 / (2.0 * params.sigma_q ** 2)
    shared[_RHO], shared[_H_MAX] = params.rho, params.kc_h_max
    shared[_GAIN], shared[_INTERACTION], shared[_REFERENCE] = gain, interaction_code(interaction), reference_point
    return shared


def task_parameters(features_desired, depths_desired, segment_start, length_scale, params: WeightParams):
    """(B, 5 + 3N) per-task parameters: the scale s, the path weight's 1/(2 (σ_r s)²), the segment start a and the
    goal (x*, y*, Z*); features_desired (B, N, 2), depths_desired (B, N)."""
    batch, n = np.shape(depths_desired)
    task = np.zeros((batch, _GOAL + 3 * n))
    task[:, _GOAL:_GOAL + 2 * n] = np.reshape(features_desired, (batch, 2 * n))
    task[:, _GOAL + 2 * n:] = depths_desired
    scale = np.broadcast_to(np.asarray(length_scale, dtype=float), (batch,))
    task[:, _SCALE] = scale
    task[:, _INV_2SR2] = 1.0 / (2.0 * (params.sigma_r * scale) ** 2)
    if segment_start is not None:
        task[:, _A:_A + 3] = np.broadcast_to(np.asarray(segment_start, dtype=float), (batch, 3))
    return task


# ---------------------------------------------------------------- the compiled step of one task

@njit(inline=True)
def _weights_one(m, shared, task, pixels, visibility, p, q, q_limits, w):
    """Row weights w (3N+6,) of one task; returns (λ1, λ2) as the log records them."""
    n = visibility.shape[0]
    lam1 = lam2 = math.nan  # NaN: not set by the method; the mean of its row weights below
    width, height = shared[_WIDTH], shared[_HEIGHT]
    if m[_POINT_WEIGHT] == _W_LAMBDA1 or m[_POINT_WEIGHT] == _W_VISIBILITY or m[_POSE_WEIGHT] == _Q_LAMBDA2:
        d_min = math.inf  # d_i clamped at 0; a point not seen (or NaN) counts as on the border
        for i in range(n):
            d = 0.0
            if visibility[i] > 0:
                d = max(border_distance_one(pixels[i, 0], pixels[i, 1], width, height, shared[_M0],
                                            shared[_N0]), 0.0)
            d_min = min(d_min, d)
        log_w2d = -d_min * d_min * shared[_INV_2SD2]
        if m[_POINT_WEIGHT] == _W_VISIBILITY:
            lam1 = math.exp(log_w2d)
        else:
            r2 = segment_distance_squared(p, task[_A:_A + 3], _ORIGIN)
            lam1 = lambda1_softmax(log_w2d, -r2 * task[_INV_2SR2])
            lam2 = 1.0 - lam1
    if m[_POSE_WEIGHT] == _Q_JOINT_MARGIN:
        lam2 = 0.0  # no joints (free camera): docs/law.md
        if q.shape[0] > 0:
            margin = math.inf
            for j in range(q.shape[0]):
                margin = min(margin, min(q[j] - q_limits[0, j], q_limits[1, j] - q[j]))
            margin = max(margin, 0.0)
            lam2 = math.exp(-margin * margin * shared[_INV_2SQ2])

    k = int(shared[_REFERENCE])
    g = lam1 if (m[_POINT_WEIGHT] == _W_LAMBDA1 or m[_POINT_WEIGHT] == _W_VISIBILITY) else 1.0
    first, last = (0, n) if m[_POINTS] == _P_ALL else (k, k + 1) if m[_POINTS] == _P_REFERENCE else (0, 0)
    for i in range(n):  # every weight written once: 0 for the rows the method does not take
        wx = wy = wz = 0.0
        if first <= i < last:
            v = visibility[i]
            fade = max(v, 0.0) if v == v else 0.0
            hx = hy = 1.0
            if m[_POINT_WEIGHT] == _W_KC2011:
                hx = kc2011_h(pixels[i, 0], 0.0, width, shared[_RHO], shared[_H_MAX])
                hy = kc2011_h(pixels[i, 1], 0.0, height, shared[_RHO], shared[_H_MAX])
            wx, wy = hx * fade * g, hy * fade * g
            if m[_LOG_DEPTH]:
                wz = fade * g
        w[2 * i], w[2 * i + 1], w[2 * n + i] = wx, wy, wz
    g_pose = 1.0 if m[_POSE_WEIGHT] == _Q_ONE else lam2
    g_translation, g_rotation = (g_pose if m[_TRANSLATION] else 0.0), (g_pose if m[_ROTATION] else 0.0)
    w[3 * n] = w[3 * n + 1] = w[3 * n + 2] = g_translation
    w[3 * n + 3] = w[3 * n + 4] = w[3 * n + 5] = g_rotation
    if lam1 != lam1:
        lam1 = _mean_nonzero(w, 0, 2 * n) if m[_POINTS] != 0 else 0.0
    if lam2 != lam2:
        lam2 = _mean_nonzero(w, 3 * n, 3 * n + 6) if (m[_TRANSLATION] or m[_ROTATION]) else 0.0
    return lam1, lam2


@njit(inline=True)
def _mean_nonzero(w, start, stop):
    total, count = 0.0, 0
    for i in range(start, stop):
        if w[i] != 0:
            total += w[i]
            count += 1
    return total / count if count else 0.0


@njit(inline=True)
def _stack_into(m, k, xy, Z, X, goal, s, e, J):
    """The method's errors e and current interaction rows J at the state (xy, Z, X = X_C*C), in the order point
    rows, log depth, translation t/s, θu; returns the number of rows. goal (3N,): [x*0, y*0, x*1, .., Z*0, ..].
    Points behind the camera (Z ≤ 0, NaN) give NaN rows (their weight is 0)."""
    n = xy.shape[0]
    first, last = (0, n) if m[_POINTS] == _P_ALL else (k, k + 1) if m[_POINTS] == _P_REFERENCE else (0, 0)
    r = 0
    for i in range(first, last):
        e[r], e[r + 1] = xy[i, 0] - goal[2 * i], xy[i, 1] - goal[2 * i + 1]
        point_rows_into(xy[i, 0], xy[i, 1], Z[i], J, r)
        r += 2
    if m[_LOG_DEPTH]:
        for i in range(first, last):
            ratio = Z[i] / goal[2 * n + i]
            e[r] = math.log(ratio) if ratio > 0 else math.nan
            log_depth_row_into(xy[i, 0], xy[i, 1], Z[i], J, r)
            r += 1
    if m[_TRANSLATION]:
        for i in range(3):
            e[r + i] = X[i, 3] / s
        translation_rows_into(X, s, J, r)
        r += 3
    if m[_ROTATION]:
        tu = e[r:r + 3]
        rotation_rows_into(tu, theta_u_into(X, tu), J, r)
        r += 3
    return r


@njit
def _desired_stack_into(m, k, goal, s, xy, Z, e, J):
    """_stack_into at the goal itself (x*, Z*, X_C*C = I): the desired interaction rows (xy (N, 2), Z (N,)
    scratch); returns the number of rows."""
    n = xy.shape[0]
    for i in range(n):
        xy[i, 0], xy[i, 1], Z[i] = goal[2 * i], goal[2 * i + 1], goal[2 * n + i]
    return _stack_into(m, k, xy, Z, _IDENTITY, goal, s, e, J)


@njit(inline=True)
def _mix_into(interaction, r, J, J_des):
    """The interaction choice on the stack's r rows: J stays (current), becomes J_des (desired) or their mean;
    J_des (R·6,) row-major."""
    if interaction != _CURRENT:
        for i in range(r):
            for c in range(6):
                J[i, c] = J_des[6 * i + c] if interaction == _DESIRED else 0.5 * (J[i, c] + J_des[6 * i + c])


@njit(inline=True)
def _block_row(x0, x1, x2, w2, ei, sums):
    """One row [x0, x1, x2] (weight² w2, error ei) added to the sums of a 3x3 diagonal block of the normal
    equations, sums = (b_0, b_1, b_2, A_00, A_10, A_11, A_20, A_21, A_22) in the block's numbering."""
    k0, k1, k2 = w2 * x0, w2 * x1, w2 * x2
    return (sums[0] + k0 * ei, sums[1] + k1 * ei, sums[2] + k2 * ei, sums[3] + k0 * x0, sums[4] + k1 * x0,
            sums[5] + k1 * x1, sums[6] + k2 * x0, sums[7] + k2 * x1, sums[8] + k2 * x2)


@njit(inline=True)
def _normal_equations_into(J, e, w, rows, r, A, b):
    """A = (ΛJ)ᵀΛJ (lower triangle) and b = (ΛJ)ᵀΛe over the r rows with a non-zero weight w[rows[i]] (the
    others may hold NaN: a lost point); returns (‖e‖² over those rows, the sum of A's lower triangle and b:
    finite iff both are). The 27 sums are scalars, so that they stay in registers. Rows skip the products of their
    exact zeros, which every interaction choice keeps (core.features): x rows [−1/Z, 0, ..], y rows [0, −1/Z, ..],
    t/s rows [R/s, 0], θu rows [0, L_θu]; log depth rows add theirs (a product with an exact zero leaves a sum
    as it was)."""
    a00 = a10 = a11 = a20 = a21 = a22 = a30 = a31 = a32 = a33 = 0.0
    a40 = a41 = a42 = a43 = a44 = a50 = a51 = a52 = a53 = a54 = a55 = 0.0
    b0 = b1 = b2 = b3 = b4 = b5 = norm2 = 0.0
    points, translation, rotation = 2 * ((w.shape[0] - 6) // 3), w.shape[0] - 6, w.shape[0] - 3  # RowLayout order
    for i in range(r):
        row = rows[i]
        wi = w[row]
        if wi == 0:
            continue
        ei = e[i]
        norm2 += ei * ei
        w2 = wi * wi
        if row >= rotation:
            b3, b4, b5, a33, a43, a44, a53, a54, a55 = _block_row(J[i, 3], J[i, 4], J[i, 5], w2, ei, (
                b3, b4, b5, a33, a43, a44, a53, a54, a55))
            continue
        if row >= translation:
            b0, b1, b2, a00, a10, a11, a20, a21, a22 = _block_row(J[i, 0], J[i, 1], J[i, 2], w2, ei, (
                b0, b1, b2, a00, a10, a11, a20, a21, a22))
            continue
        j2, j3, j4, j5 = J[i, 2], J[i, 3], J[i, 4], J[i, 5]
        k2, k3, k4, k5 = w2 * j2, w2 * j3, w2 * j4, w2 * j5
        b2, b3, b4, b5 = b2 + k2 * ei, b3 + k3 * ei, b4 + k4 * ei, b5 + k5 * ei
        a22, a32, a33, a42, a43, a44 = a22 + k2 * j2, a32 + k3 * j2, a33 + k3 * j3, a42 + k4 * j2, a43 + k4 * j3, \
            a44 + k4 * j4
        a52, a53, a54, a55 = a52 + k5 * j2, a53 + k5 * j3, a54 + k5 * j4, a55 + k5 * j5
        if row < points and row % 2 == 1:  # a y row: [0, −1/Z, ..]
            j1 = J[i, 1]
            k1 = w2 * j1
            b1, a11, a21, a31, a41, a51 = b1 + k1 * ei, a11 + k1 * j1, a21 + k2 * j1, a31 + k3 * j1, \
                a41 + k4 * j1, a51 + k5 * j1
            continue
        j0 = J[i, 0]
        k0 = w2 * j0
        b0, a00, a20, a30, a40, a50 = b0 + k0 * ei, a00 + k0 * j0, a20 + k2 * j0, a30 + k3 * j0, a40 + k4 * j0, \
            a50 + k5 * j0
        if row < points:  # an x row: [−1/Z, 0, ..]
            continue
        j1 = J[i, 1]  # the others: a log depth row [0, 0, ..] (exact zeros are added as they are)
        k1 = w2 * j1
        b1, a10, a11, a21, a31, a41, a51 = b1 + k1 * ei, a10 + k1 * j0, a11 + k1 * j1, a21 + k2 * j1, \
            a31 + k3 * j1, a41 + k4 * j1, a51 + k5 * j1
    A[0, 0] = a00
    A[1, 0], A[1, 1] = a10, a11
    A[2, 0], A[2, 1], A[2, 2] = a20, a21, a22
    A[3, 0], A[3, 1], A[3, 2], A[3, 3] = a30, a31, a32, a33
    A[4, 0], A[4, 1], A[4, 2], A[4, 3], A[4, 4] = a40, a41, a42, a43, a44
    A[5, 0], A[5, 1], A[5, 2], A[5, 3], A[5, 4], A[5, 5] = a50, a51, a52, a53, a54, a55
    b[0], b[1], b[2], b[3], b[4], b[5] = b0, b1, b2, b3, b4, b5
    total = (a00 + a10 + a11 + a20 + a21 + a22 + a30 + a31 + a32 + a33 + a40 + a41 + a42 + a43 + a44 + a50 + a51
             + a52 + a53 + a54 + a55 + b0 + b1 + b2 + b3 + b4 + b5)
    return norm2, total


@njit(inline=True)
def _law_one(plan, shared, task, xy, Z, X, w, work, V, qp_shared, visibility, bounds, q, P, q_limits, warm, qp_work,
             report):
    """V = −μ (ΛJ)⁺ Λe of one task into V (6,), or for Solve.CONSTRAINED_QP the constrained twist
    (core.constraints.constrained_solve, from qp_shared .. report); returns (status, ‖e‖ over the rows in use).
    qp_shared None (the others then unused): the unconstrained law alone, compiled without the constrained solve."""
    m, rows = plan, plan[_ROWS:]
    n = xy.shape[0]
    R = rows.shape[0]
    J, A, L, b, e = work[0:R], work[R:R + 6], work[R + 6:R + 12], work[R + 12], work[R + 13:2 * R + 13, 0]
    r = _stack_into(m, int(shared[_REFERENCE]), xy, Z, X, task[_GOAL:_GOAL + 3 * n], task[_SCALE], e, J)
    _mix_into(int(shared[_INTERACTION]), r, J, task[_GOAL + 3 * n:])
    norm2, total = _normal_equations_into(J, e, w, rows, r, A, b)
    error_norm = math.sqrt(norm2)
    gain = shared[_GAIN]
    status = SOLVED
    # The weighted law's twist, where ΛJ has full rank (also the constrained laws' optimum where it meets every row).
    full_rank = math.isfinite(total) and cholesky_factor(A, L) and spd_rank_ok(L, RANK_TOLERANCE)
    if full_rank:
        cholesky_solve(L, b, b)
        for c in range(6):
            V[c] = -gain * b[c]
    if not math.isfinite(total):
        status = NOT_FINITE
    elif qp_shared is not None and m[_SOLVE] == _S_QP:  # qp_shared None: compiled without the constrained solve
        bits = QP_OPTIMAL
        if not (full_rank and unconstrained_optimum_holds(V, xy, Z, visibility, bounds, qp_shared, q, P, q_limits,
                                                          warm, report)):
            bits = constrained_solve(e, J, w, rows, r, gain, xy, Z, visibility, bounds, qp_shared, q, P, q_limits,
                                     warm, qp_work, full_rank, L, V, report)
        if bits & QP_FAILED:
            status = NOT_FINITE
        elif bits & QP_RELAXED:
            status = RELAXED
        elif report[0] > 0:
            status = CONSTRAINED
        elif bits & QP_RIDGE:
            status = PSEUDO_INVERSE
    elif not full_rank:  # rank < 6: the pseudo-inverse, as the law's definition says
        status = PSEUDO_INVERSE
        _pseudo_inverse_twist(e, J, w, rows, r, gain, A, b, V)
    if status != NOT_FINITE:
        for c in range(6):
            if not math.isfinite(V[c]):
                status = NOT_FINITE
    if status == NOT_FINITE:  # a non-finite row in use: the run stops as diverged
        for c in range(6):
            V[c] = math.nan
    return status, error_norm


@njit(inline=True)
def _pseudo_inverse_twist(e, J, w, rows, r, gain, scratch, x, V):
    """V = −μ (ΛJ)⁺ Λe over the rows of the r written that have a non-zero weight: ΛJ and Λe are written over
    J and e (compacted), scratch (6, 6) and x (6,) are the solver's."""
    m = 0
    for i in range(r):
        wi = w[rows[i]]
        if wi != 0:
            for c in range(6):
                J[m, c] = wi * J[i, c]
            e[m] = wi * e[i]
            m += 1
    pseudo_inverse_solve(J, m, e, x, scratch)
    for c in range(6):
        V[c] = -gain * x[c]


def work_shape(n_rows: int) -> tuple:
    """The shape of `_law_one`'s scratch for a method with n_rows rows R: rows J (R), A (6), L (6), b (1), then e
    as a column (R), all 2-D slices of one array."""
    return (2 * n_rows + 13, 6)


# ---------------------------------------------------------------- the batch entry points (B tasks)

@njit
def weights_batch(plan, shared, task, pixels, visibility, p, q, q_limits, out):
    """out (B, 3N+8): the row weights, then [λ1, λ2]."""
    size = out.shape[1] - 2
    for b in range(pixels.shape[0]):
        out[b, size], out[b, size + 1] = _weights_one(plan, shared, task[b], pixels[b], visibility[b], p[b], q[b],
                                                      q_limits, out[b, :size])


@njit
def law_batch(plan, shared, task, xy, Z, X, w, work, out, qp_shared, visibility, bounds, q, P, q_limits, warm,
              qp_work):
    """out (B, 8): V (6), ‖e‖, status; (B, 11) for the constrained laws: then active rows, relaxation, core.qp
    bits. The qp_* arguments are the constrained solve's (ControlStep keeps them; empty for the others)."""
    report = np.zeros(3)
    extra = out.shape[1] >= LAW_COLUMNS_CONSTRAINED
    for b in range(xy.shape[0]):
        report[:] = 0.0
        status, out[b, 6] = _law_one(plan, shared, task[b], xy[b], Z[b], X[b], w[b], work, out[b, :6], qp_shared,
                                     visibility[b], bounds[b], q[b], P[b], q_limits, warm[b], qp_work, report)
        out[b, 7] = status
        if extra:
            out[b, 8], out[b, 9], out[b, 10] = report[0], report[1], report[2]


# The B = 1 entry points (one camera: the diagram's weight_computer and hybrid_controller). A B = 1 call is mostly
# the call itself (numba's type dispatch and the unboxing of each array argument), so these take what a task keeps
# as two buffers ControlStep owns (`const`, `buf`), are called through their compiled entry points (`_entry`: no
# type dispatch) and are compiled without reference counting (core.jit.njit_uncounted).
# const = [shared (11) | nq, N, 3N+6 (the shapes a call must have) | joint limits (2 nq) | the task's row];
# buf = [V (6), ‖e‖, status | (N, 2) features | the law's scratch (work_shape, row-major)].
# Each returns 0, or 1 where an argument's length is not the step's (nothing written): the sizes are checked here,
# the numbers of dimensions by the caller (numba's unboxing trusts them).
_SHARED_SIZE = 11
_NQ, _N, _SIZE, _LIMITS = _SHARED_SIZE, _SHARED_SIZE + 1, _SHARED_SIZE + 2, _SHARED_SIZE + 3


@njit_uncounted
def weights_one(plan, const, buf, out, pixels, visibility, p, q):
    """One task's row weights and [λ1, λ2] into out (3N+8,); pixels (2N,) [u1, v1, ...], visibility (N,), p (3,)
    the camera position, q (nq,) the joint positions (empty: none); buf: law_one's (its features rows scratch)."""
    nq, n, size = int(const[_NQ]), int(const[_N]), int(const[_SIZE])
    if (pixels.shape[0] != 2 * n or visibility.shape[0] != n or p.shape[0] != 3 or out.shape[0] != size + 2
            or (q.shape[0] != 0 and q.shape[0] != nq)):
        return 1
    task = _LIMITS + 2 * nq
    uv = buf[LAW_COLUMNS:LAW_COLUMNS + 2 * n].reshape((n, 2))  # any strides in, the (N, 2) the step reads
    for i in range(n):
        uv[i, 0], uv[i, 1] = pixels[2 * i], pixels[2 * i + 1]
    out[size], out[size + 1] = _weights_one(plan, const[:_SHARED_SIZE], const[task:], uv, visibility, p, q,
                                            const[_LIMITS:task].reshape((2, nq)), out[:size])
    return 0


@njit_uncounted
def law_one(plan, const, buf, xy, Z, X, w):
    """One task's law without constraints into buf[:8] = [V (6), ‖e‖, status]; xy (2N,) [x1, y1, ...], Z (N,),
    X (4, 4) X_C*C, w (3N+6,). Compiled without the constrained solve (qp_shared None; the others unused)."""
    n = int(const[_N])
    if (xy.shape[0] != 2 * n or Z.shape[0] != n or X.shape[0] != 4 or X.shape[1] != 4
            or w.shape[0] != int(const[_SIZE])):
        return 1
    features = buf[LAW_COLUMNS:LAW_COLUMNS + 2 * n].reshape((n, 2))
    for i in range(n):
        features[i, 0], features[i, 1] = xy[2 * i], xy[2 * i + 1]
    work = buf[LAW_COLUMNS + 2 * n:].reshape(((buf.shape[0] - LAW_COLUMNS - 2 * n) // 6, 6))
    none, no_int = buf[:0], plan[:0]
    status, buf[6] = _law_one(plan, const[:_SHARED_SIZE], const[_LIMITS + 2 * int(const[_NQ]):],
                              features, Z, X, w, work, buf[:6], None, none, none.reshape((0, 4)), none,
                              none.reshape((0, 6)), none.reshape((3, 0)), no_int, none, none)
    buf[7] = status
    return 0


_ENTRIES = {}
try:
    from numba import types as _nb
    # ControlStep's own arrays (plan, const, buf) are contiguous; the others may have any strides.
    _C1, _A1, _A2 = _nb.Array(_nb.float64, 1, "C"), _nb.Array(_nb.float64, 1, "A"), _nb.Array(_nb.float64, 2, "A")
    _I1 = _nb.Array(_nb.int64, 1, "C")
    _ONE_SIGNATURES = {weights_one: (_I1, _C1, _C1, _A1, _A1, _A1, _A1, _A1),
                       law_one: (_I1, _C1, _C1, _A1, _A1, _A2, _A1)}
except ImportError:  # pragma: no cover - no numba: plain Python
    _ONE_SIGNATURES = None


def _entry(dispatcher):
    """The compiled entry point of a B = 1 function for its one signature (compiled, or loaded from numba's cache,
    on first use). It skips the type dispatch and checks no types: callers pass float64 arrays with the documented
    numbers of dimensions (ControlStep's B = 1 methods check them: numba's unboxing trusts them); the functions
    check the lengths themselves."""
    if dispatcher not in _ENTRIES:
        if _ONE_SIGNATURES is None:  # pragma: no cover
            _ENTRIES[dispatcher] = dispatcher
        else:
            signature = _ONE_SIGNATURES[dispatcher]
            dispatcher.compile(signature)
            _ENTRIES[dispatcher] = dispatcher.overloads[signature].entry_point
    return _ENTRIES[dispatcher]


def check_step_arguments(method, features_desired, depths_desired, intrinsics, params, gain, interaction,
                         reference_point, segment_start, length_scale, joint_limits, constraints, period,
                         joint_velocity_limits) -> tuple:
    """ControlStep's arguments checked and converted (in its order; intrinsics and params with their defaults
    filled in), or BadInput naming the first that is not of its type, shape or range: the goal (B, N, 2) and
    (B, N), finite, depths positive, B and N at least 1; gain and period positive and finite; interaction one of
    INTERACTION_CHOICES; reference_point a point (0..N-1); segment_start None or finite, (3,) or (B, 3);
    length_scale positive and finite, a number or (B,); joint_limits None or (lower, upper) (check_joint_limits);
    joint_velocity_limits None or positive finite, one per joint (check_joint_velocity_limits)."""
    if isinstance(method, str):
        method = get_method(method)
    elif not isinstance(method, Method):
        raise BadInput(f"method must be a method name or a drakevs.core.law.Method, got {type(method).__name__}")
    intrinsics = check_instance("intrinsics", Intrinsics() if intrinsics is None else intrinsics, Intrinsics)
    params = check_instance("params", WeightParams() if params is None else params, WeightParams)
    if constraints is not None:
        check_instance("constraints", constraints, ConstraintParams)
    xy_des = check_array("features_desired", features_desired)
    Z_des = check_array("depths_desired", depths_desired)
    if xy_des.ndim != 3 or xy_des.shape[2] != 2 or 0 in xy_des.shape or Z_des.shape != xy_des.shape[:2]:
        raise BadInput(f"features_desired (B, N, 2) and depths_desired (B, N) expected (B, N >= 1), got "
                       f"{xy_des.shape} and {Z_des.shape}")
    if not np.all(Z_des > 0):
        raise BadInput(f"depths_desired must be positive (the points in front of the desired camera), got "
                       f"{shown(Z_des.tolist())}")
    batch, n = xy_des.shape[:2]
    gain = check_real("gain", gain, 0.0, low_open=True)
    if not isinstance(interaction, str) or interaction not in INTERACTION_CHOICES:
        raise BadInput(f"unknown interaction {shown(interaction)}; expected one of {', '.join(INTERACTION_CHOICES)}")
    reference_point = check_integer("reference_point", reference_point, 0, n - 1)
    if segment_start is not None:
        segment_start = check_array("segment_start", segment_start)
        if segment_start.shape not in ((3,), (1, 3), (batch, 3)):
            raise BadInput(f"segment_start must have shape (3,) or ({batch}, 3), got {segment_start.shape}")
    length_scale = check_array("length_scale", length_scale)
    if length_scale.shape not in ((), (1,), (batch,)):
        raise BadInput(f"length_scale must be a number or one per task ({batch}), got shape {length_scale.shape}")
    if not np.all(length_scale > 0):
        raise BadInput(f"length_scale must be positive, got {shown(length_scale.tolist())}")
    period = check_real("period", period, 0.0, low_open=True)
    if joint_limits is not None:
        joint_limits = check_joint_limits("joint_limits", joint_limits)
    if joint_velocity_limits is not None:  # without joint_limits (a step of no joints) only its values
        joint_velocity_limits = check_joint_velocity_limits(
            "joint_velocity_limits", joint_velocity_limits, None if joint_limits is None else joint_limits.shape[1])
    return (method, xy_des, Z_des, intrinsics, params, gain, reference_point, segment_start, length_scale,
            joint_limits, constraints, period, joint_velocity_limits)


def check_joint_limits(where: str, joint_limits) -> np.ndarray:
    """(lower, upper) joint limits (rad) as a (2, nq) array, nq >= 1, finite, each lower below its upper; or
    BadInput naming `where` (also a (2, nq) array)."""
    try:
        lower, upper = joint_limits
    except (TypeError, ValueError):
        raise BadInput(f"{where} must be (lower, upper), two arrays of one entry per joint, got "
                       f"{shown(joint_limits)}") from None
    lower, upper = check_array(f"{where} lower", lower).ravel(), check_array(f"{where} upper", upper).ravel()
    if lower.size == 0 or upper.size != lower.size:
        raise BadInput(f"{where} must be (lower, upper) of one entry per joint, at least one, got {lower.size} and "
                       f"{upper.size} entries")
    if not np.all(lower < upper):
        raise BadInput(f"{where}: each lower limit must be below its upper limit, got {shown(lower.tolist())} and "
                       f"{shown(upper.tolist())}")
    return np.stack([lower, upper])


def check_joint_velocity_limits(where: str, value, n_joints: int | None) -> np.ndarray:
    """Joint velocity limits (rad/s) as an (nq,) array, positive and finite (no limit is None for the whole argument,
    not inf), n_joints entries when given; or BadInput naming `where`."""
    limits = check_array(where, value)
    if limits.ndim != 1 or limits.size == 0 or (n_joints is not None and limits.size != n_joints):
        expected = "one entry per joint" if n_joints is None else f"{n_joints} entries, one per joint"
        raise BadInput(f"{where} must have {expected}, got shape {limits.shape}")
    if not np.all(limits > 0):
        raise BadInput(f"{where} must be positive, got {shown(limits.tolist())}")
    return limits


def _check_override(where: str, value) -> None:
    """BadInput naming `where` unless value is None (no override) or a positive finite number (a call's gain,
    sigma_d or sigma_r)."""
    if value is not None:
        check_real(where, value, 0.0, low_open=True)


def _check_visibility(call: str, visibility) -> None:
    """BadInput naming `call`'s visibility unless every entry is in [0, 1] (NaN is not)."""
    visibility = np.asarray(visibility)
    if visibility.size and not (np.min(visibility) >= 0.0 and np.max(visibility) <= 1.0):
        bad = visibility[~((visibility >= 0.0) & (visibility <= 1.0))]
        raise BadInput(f"{call}: visibility must be in [0, 1], got {shown(bad.ravel().tolist())}")


class ControlStep:
    """The compiled control step of one method for B tasks sharing N, the intrinsics estimate, the weight
    parameters, gain, interaction and reference point (see the module docstring for shapes and meaning)."""

    def __init__(self, method: Method | str, features_desired: np.ndarray, depths_desired: np.ndarray, *,
                 intrinsics: Intrinsics | None = None, params: WeightParams | None = None, gain: float = 0.5,
                 interaction: str = "current", reference_point: int = 0, segment_start=None, length_scale=1.0,
                 joint_limits: tuple | None = None, constraints: ConstraintParams | None = None,
                 period: float = 0.02, joint_velocity_limits=None):
        """Every argument is checked before anything is computed: BadInput (a ValueError) names the one that is
        not of its type, shape or range (check_step_arguments)."""
        (self.method, xy_des, Z_des, intrinsics, self.params, gain, reference_point, segment_start, length_scale,
         joint_limits, constraints, period, joint_velocity_limits) = check_step_arguments(
            method, features_desired, depths_desired, intrinsics, params, gain, interaction, reference_point,
            segment_start, length_scale, joint_limits, constraints, period, joint_velocity_limits)
        self.batch, self.n = xy_des.shape[:2]
        self.shared = step_parameters(intrinsics, self.params, gain, interaction, reference_point)
        self.rows = method_rows(self.method, self.n, reference_point)
        self.plan = np.concatenate([self.method.record, self.rows])
        self.task = task_parameters(xy_des, Z_des, segment_start, length_scale, self.params)
        if interaction != "current":  # the desired interaction rows, constant: once per task (_mix_into)
            J_des = np.zeros((self.batch, len(self.rows), 6))
            _desired_stacks(self.plan, reference_point, self.task, J_des)
            self.task = np.concatenate([self.task, J_des.reshape(self.batch, -1)], axis=1)
        self.work = np.zeros(work_shape(len(self.rows)))
        self.q_limits = np.zeros((2, 0)) if joint_limits is None else joint_limits
        self._no_q = np.zeros((self.batch, 0))
        self.size = RowLayout(self.n).size
        # Scratch copies for a call with other gain or weight parameters (overwritten by every such call).
        self._shared_tuned, self._task_tuned = self.shared.copy(), self.task.copy()
        self._setup_constraints(intrinsics, xy_des, constraints, period, joint_velocity_limits)
        self._setup_one()

    def _setup_one(self) -> None:
        """The B = 1 methods' buffers (weights_one, law_one: const and buf as their comment says, and a copy of
        const for a call with other parameters). Their compiled entry points are loaded on the first B = 1 call."""
        self._nq = self.q_limits.shape[1]
        self._no_q1 = np.zeros(0)
        self._weights_entry = self._law_entry = None
        self._shapes_weights = ((2 * self.n,), (self.n,), (3,), (self.size + 2,))
        self._shape_q = (self._nq,)
        self._shapes_law = ((2 * self.n,), (self.n,), (4, 4), (self.size,))
        if self.batch != 1:  # no B = 1 call
            self.const = self.buf = self.out_one = None
            return
        self.const = np.concatenate([self.shared, [self._nq, self.n, self.size], self.q_limits.ravel(), self.task[0]])
        self._const_tuned = self.const.copy()
        self._task_at = _LIMITS + 2 * self._nq  # where the task's row starts in const
        self.buf = np.zeros(LAW_COLUMNS + 2 * self.n + self.work.size)
        self.out_one = self.buf[:LAW_COLUMNS]

    def _setup_constraints(self, intrinsics: Intrinsics, xy_des, constraints, period, joint_velocity_limits):
        """The constrained laws' state (docs/qp.md): per-task bounds and warm-start active sets, the shared
        parameters, the scratch; empty arrays for the other methods."""
        B, n = self.batch, self.n
        self.constrained = self.method.constrained
        self.constraints = (constraints or ConstraintParams()) if self.constrained else constraints
        nq = self.q_limits.shape[1] if self.constrained else 0
        k = n_constraint_rows(n, nq) if self.constrained else 0
        self.qp_shared = np.zeros(QP_SHARED_SIZE)
        self.bounds = np.zeros((B, n, 4))
        self.warm = np.zeros((B, k), dtype=np.int64)
        self.qp_work = np.zeros(qp_work_size(n, len(self.rows), k) if self.constrained else 0)
        self.qp_q_limits = np.zeros((3, nq))
        self._all_seen = np.ones((B, n))
        self._no_P = np.zeros((B, nq if self.constrained else 0, 6))
        self._no_qp_q = np.zeros((B, 0))
        if not self.constrained:
            return
        c = self.constraints
        self.qp_shared[:] = qp_shared_parameters(c, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy,
                                                 period)
        # The goal's pixels through the controller's own camera model: their bounds (every goal is feasible).
        self.bounds[:] = visibility_bounds(xy_des * intrinsics.focal + intrinsics.center, intrinsics, c.margin_px)
        if nq:
            narrow = np.flatnonzero(~(2.0 * c.joint_margin_rad < self.q_limits[1] - self.q_limits[0]))
            if narrow.size:  # an empty box: no joint position meets it
                j = int(narrow[0])
                raise BadInput(f"constraints.joint_margin_rad = {c.joint_margin_rad:g} rad leaves joint {j + 1} no "
                               f"room: its limits are {self.q_limits[0, j]:g} and {self.q_limits[1, j]:g} rad")
            self.qp_q_limits[0] = self.q_limits[0] + c.joint_margin_rad
            self.qp_q_limits[1] = self.q_limits[1] - c.joint_margin_rad
            self.qp_q_limits[2] = np.inf if joint_velocity_limits is None else joint_velocity_limits

    def weights_into(self, pixels, visibility, camera_position, joint_positions, out, *, sigma_d=None,
                     sigma_r=None) -> None:
        """The weights into out (B, 3N+8): row weights, then [λ1, λ2] (joint_positions None off a robot).
        sigma_d (px) and sigma_r (m, times each task's scale), positive and finite, replace the step's `params` for
        this call. visibility is in [0, 1]. BadInput (a ValueError; nothing written) naming the argument whose shape
        is not the step's (B, N, nq) or whose value is out of range."""
        q = self._no_q if joint_positions is None or self.q_limits.shape[1] == 0 else joint_positions
        B, n = self.batch, self.n
        self._check_shapes("weights_into", (("pixels", pixels, (B, n, 2)), ("visibility", visibility, (B, n)),
                                            ("camera_position", camera_position, (B, 3)),
                                            ("joint_positions", q, (B, self.q_limits.shape[1])),
                                            ("out", out, (B, self.size + 2))))
        _check_visibility("weights_into", visibility)
        _check_override("sigma_d", sigma_d)
        _check_override("sigma_r", sigma_r)
        pixels, visibility, camera_position, q = (compiled_array(a) for a in (pixels, visibility, camera_position, q))
        shared, task = self.shared, self.task
        if sigma_d is not None:
            shared = self._shared_tuned
            shared[:] = self.shared
            shared[_INV_2SD2] = 1.0 / (2.0 * float(sigma_d) ** 2)
        if sigma_r is not None:
            task = self._task_tuned
            task[:] = self.task
            task[:, _INV_2SR2] = 1.0 / (2.0 * (float(sigma_r) * self.task[:, _SCALE]) ** 2)
        weights_batch(self.plan, shared, task, pixels, visibility, camera_position, q, self.q_limits, out)

    @staticmethod
    def _check_shapes(call: str, named) -> None:
        """BadInput (one line) naming `call` and each argument of `named` ((name, array, expected shape), ...) whose
        shape is not the expected one (the compiled step reads as many numbers as the step's shapes say)."""
        wrong = [f"{name} {np.shape(a)} (expected {shape})" for name, a, shape in named if np.shape(a) != shape]
        if wrong:
            raise BadInput(f"{call}: wrong shapes: " + ", ".join(wrong))

    def weights_one(self, pixels, visibility, camera_position, joint_positions, out, sigma_d=None,
                    sigma_r=None) -> None:
        """weights_into for one camera (B = 1, the diagram's weight_computer): 1-D float64 arrays pixels (2N,)
        [u1, v1, ...], visibility (N,), camera_position (3,), joint_positions (nq,) or None off a robot; out (3N+8,)
        receives the row weights, then [λ1, λ2]. sigma_d, sigma_r as in weights_into (checked when given). Only the
        shapes are checked (the compiled entry point reads the memory as float64); BadInput where one is wrong."""
        q = self._no_q1 if joint_positions is None or self._nq == 0 else joint_positions
        if self.batch != 1 or not pixels.ndim == visibility.ndim == camera_position.ndim == out.ndim == q.ndim == 1:
            self._bad_weights_shapes(pixels, visibility, camera_position, out, q)
        const = self.const
        if sigma_d is not None or sigma_r is not None:
            _check_override("sigma_d", sigma_d)
            _check_override("sigma_r", sigma_r)
            const = self._const_tuned
            const[:] = self.const
            if sigma_d is not None:
                const[_INV_2SD2] = 1.0 / (2.0 * float(sigma_d) ** 2)
            if sigma_r is not None:
                const[self._task_at + _INV_2SR2] = 1.0 / (2.0 * (float(sigma_r) * const[self._task_at + _SCALE]) ** 2)
        entry = self._weights_entry
        if entry is None:
            entry = self._weights_entry = _entry(weights_one)
        if entry(self.plan, const, self.buf, out, pixels, visibility, camera_position, q):
            self._bad_weights_shapes(pixels, visibility, camera_position, out, q)

    def _bad_weights_shapes(self, pixels, visibility, camera_position, out, q):
        shapes = (pixels.shape, visibility.shape, camera_position.shape, out.shape)
        raise BadInput(f"weights_one: shapes {self._shapes_weights} expected (pixels, visibility, "
                         f"camera_position, out) and joint_positions {self._shape_q}, got {shapes} and {q.shape}"
                         + ("" if self.batch == 1 else f" (B = 1 only; this step has B = {self.batch})"))

    def law_one(self, features, depths, X_CdesC, w, gain=None) -> np.ndarray:
        """law_into for one camera (B = 1, the diagram's hybrid_controller) and a method without constraints:
        features (2N,) [x1, y1, ...], depths (N,), X_CdesC (4, 4), w (3N+6,) float64 arrays (any strides; only
        the shapes are checked). Returns `out_one`, the step's own (8,) [V (6), ‖e‖, status], overwritten by the
        next call. gain as in law_into (checked when given). BadInput where a shape is wrong."""
        if self.constrained:
            raise BadInput(f"law_one: {self.method.name} is a constrained law (use law_into)")
        if self.batch != 1 or not (features.ndim == depths.ndim == w.ndim == 1 and X_CdesC.ndim == 2):
            self._bad_law_shapes(features, depths, X_CdesC, w)
        const = self.const
        if gain is not None:
            _check_override("gain", gain)
            const = self._const_tuned
            const[:] = self.const
            const[_GAIN] = float(gain)
        entry = self._law_entry
        if entry is None:
            entry = self._law_entry = _entry(law_one)
        if entry(self.plan, const, self.buf, features, depths, X_CdesC, w):
            self._bad_law_shapes(features, depths, X_CdesC, w)
        return self.out_one

    def _bad_law_shapes(self, features, depths, X_CdesC, w):
        raise BadInput(f"law_one: shapes {self._shapes_law} expected (features, depths, X_CdesC, w), got "
                         f"{(features.shape, depths.shape, X_CdesC.shape, w.shape)}"
                         + ("" if self.batch == 1 else f" (B = 1 only; this step has B = {self.batch})"))

    def weights(self, pixels, visibility, camera_position, joint_positions=None):
        """(w (B, 3N+6), lambdas (B, 2)); joint_positions (B, nq) only on a robot with joint_limits; visibility
        (B, N) in [0, 1]. BadInput as weights_into's."""
        out = np.empty((self.batch, self.size + 2))
        self.weights_into(pixels, visibility, camera_position, joint_positions, out)
        return out[:, :self.size], out[:, self.size:]

    def law_into(self, features, depths, X_CdesC, w, out, visibility=None, joint_positions=None,
                 joint_velocity_map=None, *, gain=None) -> None:
        """The law into out (B, 8): V (6), ‖e‖, status; out (B, 11) also takes the constrained laws' report
        (active constraint rows, relaxation, core.qp status bits). `gain` (μ, 1/s, positive and finite) replaces
        the step's for this call.

        The constrained laws also read visibility (B, N) (> 0: seen; None: every point) and on a robot
        joint_positions (B, nq) with joint_velocity_map (B, nq, 6): P with q̇ = P V (systems.JointVelocityMap).
        BadInput (a ValueError; nothing written) naming the argument whose shape is not the step's (B, N, nq) or
        a gain that is not positive and finite.
        """
        _check_override("gain", gain)
        if self.constrained:
            visibility = self._all_seen if visibility is None else visibility
            if joint_positions is None or self.qp_q_limits.shape[1] == 0:
                q, P = np.zeros((self.batch, self.qp_q_limits.shape[1])), self._no_P
                if self.qp_q_limits.shape[1]:
                    raise BadInput("the constrained law on a robot needs joint_positions and joint_velocity_map")
            else:
                q, P = joint_positions, joint_velocity_map
        else:
            visibility, q, P = self._all_seen, self._no_qp_q, self._no_P
        B, n = self.batch, self.n
        # (B, 11) also for a law without constraints: its report columns are zeros
        columns = LAW_COLUMNS_CONSTRAINED if self.constrained or np.shape(out)[1:] == (LAW_COLUMNS_CONSTRAINED,) \
            else LAW_COLUMNS
        self._check_shapes("law_into", (("features", features, (B, n, 2)), ("depths", depths, (B, n)),
                                        ("X_CdesC", X_CdesC, (B, 4, 4)), ("w", w, (B, self.size)),
                                        ("out", out, (B, columns)), ("visibility", visibility, (B, n)),
                                        ("joint_positions", q, (B, self.qp_q_limits.shape[1])),
                                        ("joint_velocity_map", P, (B, self.qp_q_limits.shape[1], 6))))
        features, depths, X_CdesC, w, visibility, q, P = (compiled_array(a) for a in (
            features, depths, X_CdesC, w, visibility, q, P))
        shared = self.shared
        if gain is not None:
            shared = self._shared_tuned
            shared[:] = self.shared
            shared[_GAIN] = float(gain)
        law_batch(self.plan, shared, self.task, features, depths, X_CdesC, w, self.work, out, self.qp_shared,
                  visibility, self.bounds, q, P, self.qp_q_limits, self.warm, self.qp_work)

    def law(self, features, depths, X_CdesC, w, visibility=None, joint_positions=None, joint_velocity_map=None):
        """(V (B, 6), error_norm (B,), status (B,)) from the measured features, depth estimates and pose. The
        constrained laws' report (B, 3) [active rows, relaxation, core.qp bits] is left in `self.report`."""
        out = np.empty((self.batch, LAW_COLUMNS_CONSTRAINED if self.constrained else LAW_COLUMNS))
        self.law_into(features, depths, X_CdesC, w, out, visibility, joint_positions, joint_velocity_map)
        self.report = out[:, LAW_COLUMNS:]
        return out[:, :6], out[:, 6], out[:, 7].astype(np.int64)


# ---------------------------------------------------------------- the whole stack (stability analysis)

@njit
def _stacks(m, interaction, xy, Z, X, goal, s, e, J, xy_des, Z_des, e_des, J_des):
    n = xy.shape[1]
    for b in range(xy.shape[0]):
        r = _stack_into(m, 0, xy[b], Z[b], X[b], goal[b], s[b], e[b], J[b])
        if interaction != _CURRENT:
            _desired_stack_into(m, 0, goal[b], s[b], xy_des, Z_des, e_des, J_des)
            _mix_into(interaction, r, J[b], J_des.ravel())


@njit
def _desired_stacks(plan, k, task, J_des):
    """J_des[b] = the method's desired interaction rows of task b (task: task_parameters' rows)."""
    n = (task.shape[1] - _GOAL) // 3
    xy, Z, e = np.empty((n, 2)), np.empty(n), np.empty(J_des.shape[1])
    for b in range(task.shape[0]):
        _desired_stack_into(plan, k, task[b, _GOAL:_GOAL + 3 * n], task[b, _SCALE], xy, Z, e, J_des[b])


def stack(xy: np.ndarray, Z: np.ndarray, xy_des: np.ndarray, Z_des: np.ndarray, X_CdesC: np.ndarray,
          interaction: str = "current", length_scale=1.0):
    """Error e (..., 3N+6) and interaction matrix J (..., 3N+6, 6) of every row of the stack (RowLayout), with
    the step's writers. xy (..., N, 2), Z (..., N) current normalised points and depths; xy_des, Z_des the
    desired ones (broadcast); X_CdesC (..., 4, 4); length_scale: the task's scale s (translation rows are t/s).
    Rows of points behind the camera (Z ≤ 0 or NaN) come out NaN."""
    code = interaction_code(interaction)
    xy = np.asarray(xy, dtype=float)
    batch, n = xy.shape[:-2], xy.shape[-2]
    size = RowLayout(n).size
    flat = lambda a, tail: compiled_array(np.broadcast_to(a, batch + tail).reshape((-1,) + tail))
    xy_b, Z_b = flat(xy, (n, 2)), flat(Z, (n,))
    B = xy_b.shape[0]
    e, J = np.empty((B, size)), np.empty((B, size, 6))
    goal = np.concatenate([flat(xy_des, (n, 2)).reshape(B, 2 * n), flat(Z_des, (n,))], axis=1)
    _stacks(FULL_STACK.record, code, xy_b, Z_b, flat(X_CdesC, (4, 4)), goal,
            flat(np.asarray(length_scale, dtype=float), ()), e, J, np.empty((n, 2)), np.empty(n), np.empty(size),
            np.empty((size, 6)))
    return e.reshape(batch + (size,)), J.reshape(batch + (size, 6))
