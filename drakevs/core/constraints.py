"""The constrained laws `qp` and `hybrid-qp` (docs/qp.md): the method's weighted objective ‖Λ(J V + μ e)‖² over
the camera twist V, under visibility, twist and joint constraints, solved by `core.qp` at every control instant.

Constraint rows, in this order (a fixed layout, so the active set of one instant warm-starts the next):

- visibility, 4 per point i (u ≥ u_lo, u ≤ u_hi, v ≥ v_lo, v ≤ v_hi): the pixel predicted one period ahead by
  the point's interaction row, u + h·fx·L_x V, stays on the safe side of the bound, relaxed toward it at the
  rate γ (`visibility_rate`): with d = u − u_lo, the row is −h·fx·L_x V ≤ γ·d. γ = 1 is the one-step
  prediction (u_next ≥ u_lo); γ < 1 is a discrete barrier (d_next ≥ (1 − γ) d: the point slows down as it
  nears the bound, and a point already inside the margin band is brought back at that rate instead of at once).
  Bounds: `margin_px` from each image border, or the goal's own distance to that border when smaller, so the
  goal always satisfies them (`visibility_bounds`). Points not seen get no row.
- twist bounds, 12: |v_c| ≤ max_linear_speed, |ω_c| ≤ max_angular_speed (infinite: no row).
- joints, 4 per joint j (robot runs), with q̇ = P V (P: the joint velocities that realise a camera twist):
  position q_j + h·P_j V within [q_lo + margin, q_hi − margin] at the rate `joint_rate` (as visibility),
  velocity |P_j V| ≤ q̇_max_j.

Visibility and joint-position rows are soft (core.qp relaxes them by a shared slack when the constraints cannot
all hold: 1 unit of slack is 1 px or `JOINT_SLACK_RAD` rad); twist and joint-velocity rows are hard (V = 0 meets
them). With no row active the twist is the unconstrained least-squares one, −μ(ΛJ)⁺Λe: the weighted law.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drakevs.core.camera import IMAGE_SIZE_RANGE_PX, Intrinsics
from drakevs.core.jit import COMPILE_OPTIONS, NoneType as _NoneType, njit, overload as _overload
from drakevs.core.linalg import cholesky_solve
from drakevs.core.qp import (FEASIBILITY_TOLERANCE, QP_FAILED, QP_OPTIMAL, QP_RELAXED, qp_scratch_size,
                             solve_factored_qp, solve_least_squares_qp)
from drakevs.errors import BadInput, check_real  # a ValueError: a parameter the user can fix

JOINT_SLACK_RAD = 0.01  # a joint-position row relaxed by 1 unit of slack moves its bound by this much
ROWS_PER_POINT = 4
TWIST_ROWS = 12
ROWS_PER_JOINT = 4
MAX_JOINT_MARGIN_RAD = 1e4  # ConstraintParams.joint_margin_rad (the largest angle a task file takes)


@dataclass(frozen=True)
class ConstraintParams:
    """Parameters of the constraints of `qp` and `hybrid-qp`, with the reason for each default.

    margin_px: px. Every point stays this far inside each image border (or as far as its goal is, if less);
        40 px: the safe area of the visibility weight (WeightParams.margin_u, margin_v).
    visibility_rate: γ in (0, 1] per control period (see the module docstring). 1: the one-step prediction;
        0.2 halves the median path excess of qp on 200 random tasks against 1 (examples/measurements/qp.md).
    max_linear_speed, max_angular_speed: m/s, rad/s bounds on each twist component; inf: none.
    joint_margin_rad: rad. Joint positions stay this far inside their limits (robot runs).
    joint_rate: γ of the joint-position rows.
    slack_penalty: ρ of the relaxation ½ρt² (core.qp), used only when the constraints are infeasible.
    """

    margin_px: float = 40.0
    visibility_rate: float = 0.2
    max_linear_speed: float = math.inf
    max_angular_speed: float = math.inf
    joint_margin_rad: float = 0.2
    joint_rate: float = 0.2
    slack_penalty: float = 1e6

    def __post_init__(self):
        """Each field a number in its range (stored as a float), or BadInput naming constraints: <field>: margin_px
        in [0, IMAGE_SIZE_RANGE_PX[1]] (the widest image), joint_margin_rad in [0, MAX_JOINT_MARGIN_RAD], the two
        rates in (0, 1], the twist bounds positive (inf: none) and slack_penalty positive and finite."""
        set_ = object.__setattr__
        ranges = {"margin_px": (0.0, float(IMAGE_SIZE_RANGE_PX[1])), "joint_margin_rad": (0.0, MAX_JOINT_MARGIN_RAD)}
        for name, (low, high) in ranges.items():
            set_(self, name, check_real(f"constraints: {name}", getattr(self, name), low, high))
        for name in ("visibility_rate", "joint_rate"):
            value = check_real(f"constraints: {name}", getattr(self, name))
            if not 0 < value <= 1:
                raise BadInput(f"constraints: {name} must be in (0, 1], got {value!r}")
            set_(self, name, value)
        for name in ("max_linear_speed", "max_angular_speed"):
            value = getattr(self, name)
            if not (isinstance(value, (float, np.floating)) and value == math.inf):  # inf: no bound
                value = check_real(f"constraints: {name}", value, 0.0, low_open=True)
            set_(self, name, float(value))
        set_(self, "slack_penalty", check_real("constraints: slack_penalty", self.slack_penalty, 0.0, low_open=True))

    def twist_limits(self) -> np.ndarray:
        return np.array([self.max_linear_speed] * 3 + [self.max_angular_speed] * 3, dtype=float)


def visibility_bounds(pixels_desired: np.ndarray, intrinsics: Intrinsics, margin_px: float) -> np.ndarray:
    """(..., N, 4) bounds [u_lo, u_hi, v_lo, v_hi] in px: `margin_px` inside each border, or the goal's own
    distance to that border where it is smaller (the goal then lies on its bound: every goal is feasible)."""
    u, v = pixels_desired[..., 0], pixels_desired[..., 1]
    W, H = float(intrinsics.width), float(intrinsics.height)
    out = np.empty(pixels_desired.shape[:-1] + (4,))
    out[..., 0] = np.minimum(margin_px, u)
    out[..., 1] = W - np.minimum(margin_px, W - u)
    out[..., 2] = np.minimum(margin_px, v)
    out[..., 3] = H - np.minimum(margin_px, H - v)
    return out


def n_constraint_rows(n_points: int, n_joints: int = 0) -> int:
    return ROWS_PER_POINT * n_points + TWIST_ROWS + ROWS_PER_JOINT * n_joints


@njit(inline=True)
def _has_rows(seen, x, y, z, u, v):
    """Whether a point gets visibility rows: seen, in front and finite."""
    return (seen > 0 and z > 0 and math.isfinite(x) and math.isfinite(y) and math.isfinite(u) and math.isfinite(v)
            and math.isfinite(z))


@njit(inline=True)
def _pixel_steps(x, y, z, fx, fy, period):
    """The rows h·du/dt = h·fx·[−1/Z, 0, x/Z, xy, −(1+x²), y] and h·dv/dt = h·fy·[0, −1/Z, y/Z, 1+y², −xy, −x]
    (per unit of V) of a point at normalised (x, y), depth z, for a period h."""
    iz = 1.0 / z
    su, sv = period * fx, period * fy
    Lu = (-iz * su, 0.0, x * iz * su, x * y * su, -(1.0 + x * x) * su, y * su)
    Lv = (0.0, -iz * sv, y * iz * sv, (1.0 + y * y) * sv, -(x * y) * sv, -x * sv)
    return Lu, Lv


@njit(inline=True)
def _visibility_bounds(u, v, bounds, rate):
    """h of a point's four visibility rows (u ≥ u_lo, u ≤ u_hi, v ≥ v_lo, v ≤ v_hi: their order in G) at pixel
    (u, v), from its bounds (4,) [u_lo, u_hi, v_lo, v_hi] and the rate γ."""
    return rate * (u - bounds[0]), rate * (bounds[1] - u), rate * (v - bounds[2]), rate * (bounds[3] - v)


@njit
def constraint_rows(pixels, seen, xy, Z, focal, bounds, period, rate, twist_max, P, q, q_lo, q_hi, qd_max,
                    joint_rate, G, h, soft):
    """Fills G (k, 6), h (k,), soft (k,) with the rows of the module docstring (h = inf: no row).

    pixels (N, 2) measured, seen (N,) > 0 where measured, xy (N, 2) and Z (N,) the estimates the law uses,
    focal (2,) = (fx, fy) of the estimated intrinsics, bounds (N, 4) from `visibility_bounds`; P (nq, 6) maps
    V to q̇; q_lo, q_hi the limits with the margin already applied; nq = 0 on the free camera.
    """
    n = pixels.shape[0]
    for r in range(G.shape[0]):
        for c in range(6):
            G[r, c] = 0.0
        h[r] = math.inf
        soft[r] = 0.0
    fx, fy = focal[0], focal[1]
    for i in range(n):
        r = ROWS_PER_POINT * i
        x, y, z = xy[i, 0], xy[i, 1], Z[i]
        u, v = pixels[i, 0], pixels[i, 1]
        if not _has_rows(seen[i], x, y, z, u, v):
            continue
        Lu, Lv = _pixel_steps(x, y, z, fx, fy, period)
        for c in range(6):
            G[r, c] = -Lu[c]
            G[r + 1, c] = Lu[c]
            G[r + 2, c] = -Lv[c]
            G[r + 3, c] = Lv[c]
        h[r], h[r + 1], h[r + 2], h[r + 3] = _visibility_bounds(u, v, bounds[i], rate)
        for k in range(4):
            soft[r + k] = 1.0
    r0 = ROWS_PER_POINT * n
    for c in range(6):
        if math.isfinite(twist_max[c]):
            G[r0 + 2 * c, c] = 1.0
            G[r0 + 2 * c + 1, c] = -1.0
            h[r0 + 2 * c] = twist_max[c]
            h[r0 + 2 * c + 1] = twist_max[c]
    r0 += TWIST_ROWS
    for j in range(q.shape[0]):
        r = r0 + ROWS_PER_JOINT * j
        for c in range(6):
            G[r, c] = period * P[j, c]
            G[r + 1, c] = -period * P[j, c]
            G[r + 2, c] = P[j, c]
            G[r + 3, c] = -P[j, c]
        h[r] = joint_rate * (q_hi[j] - q[j])
        h[r + 1] = joint_rate * (q[j] - q_lo[j])
        soft[r] = soft[r + 1] = 1.0 / JOINT_SLACK_RAD
        if math.isfinite(qd_max[j]):
            h[r + 2] = h[r + 3] = qd_max[j]


@njit
def objective_rows(e, J, w, gain, A, b):
    """A = ΛJ and b = μΛe over the rows with a non-zero weight (the others may hold NaN); returns their count.
    min ‖A V + b‖² is the weighted law's objective ‖Λ(J V + μ e)‖²."""
    m = 0
    for i in range(e.shape[0]):
        wi = w[i]
        if wi == 0:
            continue
        for c in range(6):
            A[m, c] = wi * J[i, c]
        b[m] = gain * wi * e[i]
        m += 1
    return m


@njit
def constrained_twist(e, J, w, gain, G, h, soft, penalty, warm, V, lam, A, b, scratch):
    """V = argmin ‖Λ(J V + μ e)‖² s.t. G V ≤ h (rows from `constraint_rows`); returns (status, relaxation,
    active rows). status: core.qp's bits; V is NaN when it failed. A (m, 6), b (m,) and scratch
    (core.qp.qp_scratch_size(m, 6, k),) are scratch."""
    m = objective_rows(e, J, w, gain, A, b)
    if m == 0:
        for c in range(6):
            V[c] = math.nan
        return QP_FAILED, 0.0, 0
    status, relaxation, _ = solve_least_squares_qp(A[:m], b[:m], G, h, soft, penalty, warm, V, lam, scratch)
    return status, relaxation, _active_rows(warm)


@njit(inline=True)
def _active_rows(warm):
    active = 0
    for j in range(warm.shape[0]):
        active += warm[j]
    return active


@njit(inline=True)
def _pair_fails(g, V, h_below, h_above, finite):
    """Whether −g·V ≤ h_below or g·V ≤ h_above fails: its excess is above core.qp's FEASIBILITY_TOLERANCE times
    1 + |h| + Σ|g_c V_c|, the solver's own test. g a 6-tuple; h = inf: no row, NaN: the row fails; a V that is not
    finite fails every row."""
    if math.isinf(h_below) and math.isinf(h_above):
        return False
    if not finite:
        return True
    p0, p1, p2, p3, p4, p5 = g[0] * V[0], g[1] * V[1], g[2] * V[2], g[3] * V[3], g[4] * V[4], g[5] * V[5]
    gv = p0 + p1 + p2 + p3 + p4 + p5
    below, above = -gv - h_below, gv - h_above
    if (math.isinf(h_below) or below <= 0.0) and (math.isinf(h_above) or above <= 0.0):
        return False  # both hold with room to spare (the usual case): no tolerance to form
    spread = 1.0 + abs(p0) + abs(p1) + abs(p2) + abs(p3) + abs(p4) + abs(p5)
    return _fails(below, h_below, spread) or _fails(above, h_above, spread)


@njit(inline=True)
def _fails(excess, bound, spread):
    """Whether a row g·V ≤ bound with g·V − bound = excess and Σ|g_c V_c| = spread − 1 fails (bound inf: no row)."""
    return not (math.isinf(bound) or excess <= 0.0 or excess <= FEASIBILITY_TOLERANCE * (spread + abs(bound)))


@njit(inline=True)
def meets_every_row(V, xy, Z, visibility, bounds, qp_shared, q, P, q_limits):
    """Whether V meets every row `constrained_solve` would write for this camera (`constraint_rows`), within
    core.qp's feasibility tolerance, computed row by row without writing them. Arguments as for
    `constrained_solve`. (Compiled into its callers: a call that passes these nine arrays costs about as much as
    the test itself.)"""
    finite = True
    for c in range(6):
        finite = finite and math.isfinite(V[c])
    fx, fy, cx, cy = qp_shared[_FX], qp_shared[_FY], qp_shared[_CX], qp_shared[_CY]
    period, rate = qp_shared[_PERIOD], qp_shared[_RATE]
    vx, vy, vz, wx, wy, wz = V[0], V[1], V[2], V[3], V[4], V[5]
    for i in range(xy.shape[0]):
        x, y, z = xy[i, 0], xy[i, 1], Z[i]
        u, v = fx * x + cx, fy * y + cy
        if not _has_rows(visibility[i], x, y, z, u, v):
            continue
        below_u, above_u, below_v, above_v = _visibility_bounds(u, v, bounds[i], rate)
        # The pixel steps L_x V factored (13 operations, not 26). Where the four rows hold plainly by these sums
        # they hold by the rows' own sums too (the two differ by rounding, ~1e-15 of Σ|g_c V_c|, far inside the
        # tolerance); only a pair that does not is tested on its rows.
        iz, turn = 1.0 / z, y * wx - x * wy
        du = period * fx * ((x * vz - vx) * iz + x * turn - wy + y * wz)
        dv = period * fy * ((y * vz - vy) * iz + y * turn + wx - x * wz)
        if -du - below_u <= 0.0 and du - above_u <= 0.0 and -dv - below_v <= 0.0 and dv - above_v <= 0.0:
            continue
        Lu, Lv = _pixel_steps(x, y, z, fx, fy, period)
        if _pair_fails(Lu, V, below_u, above_u, finite) or _pair_fails(Lv, V, below_v, above_v, finite):
            return False
    for c in range(6):  # the rows −V_c ≤ bound and V_c ≤ bound (inf: none)
        bound, spread = qp_shared[_TWIST + c], 1.0 + abs(V[c])
        if not math.isinf(bound) and (not finite or _fails(-V[c] - bound, bound, spread)
                                      or _fails(V[c] - bound, bound, spread)):
            return False
    joint_rate = qp_shared[_JOINT_RATE]
    for j in range(q.shape[0]):
        Pj = (P[j, 0], P[j, 1], P[j, 2], P[j, 3], P[j, 4], P[j, 5])
        hPj = (period * P[j, 0], period * P[j, 1], period * P[j, 2], period * P[j, 3], period * P[j, 4],
               period * P[j, 5])
        if (_pair_fails(hPj, V, joint_rate * (q[j] - q_limits[0, j]), joint_rate * (q_limits[1, j] - q[j]), finite)
                or _pair_fails(Pj, V, q_limits[2, j], q_limits[2, j], finite)):
            return False
    return True


@njit(inline=True)
def _visibility_row(j, xy, Z, visibility, bounds, qp_shared, g):
    """Row j of `constraint_rows` where it is a visibility row (g (6,) written, its bound returned); inf where it
    is not one, or its point has no rows."""
    i, side = j // ROWS_PER_POINT, j % ROWS_PER_POINT
    if i >= xy.shape[0]:
        return math.inf
    fx, fy = qp_shared[_FX], qp_shared[_FY]
    x, y, z = xy[i, 0], xy[i, 1], Z[i]
    u, v = fx * x + qp_shared[_CX], fy * y + qp_shared[_CY]
    if not _has_rows(visibility[i], x, y, z, u, v):
        return math.inf
    Lu, Lv = _pixel_steps(x, y, z, fx, fy, qp_shared[_PERIOD])
    sign = -1.0 if side % 2 == 0 else 1.0
    for c in range(6):
        g[c] = sign * (Lu[c] if side < 2 else Lv[c])
    return _visibility_bounds(u, v, bounds[i], qp_shared[_RATE])[side]


@njit(inline=True)
def _on_the_last_row(V, F, xy, Z, visibility, bounds, qp_shared, q, P, q_limits, warm, g, x, V_row):
    """Whether the QP's optimum has the single visibility row the last solve left active (warm) as its only active
    row, and then that optimum in V_row: V projected onto the row in the metric H = (ΛJ)ᵀΛJ of the factor F,
    V_row = V − H⁻¹gᵀ (g·V − bound) / (g H⁻¹ gᵀ), where V (the unconstrained optimum) violates the row (a positive
    multiplier) and V_row meets every row (`meets_every_row`): then the KKT conditions hold. That is the active-set
    method's first test from this warm start, without writing the rows (docs/qp.md). g, x (6,) are scratch."""
    a = -1
    for j in range(warm.shape[0]):
        if warm[j]:
            if a >= 0:
                return False
            a = j
    if a < 0:
        return False
    excess = -_visibility_row(a, xy, Z, visibility, bounds, qp_shared, g)
    for c in range(6):
        excess += g[c] * V[c]
    if not excess > 0.0:  # also a row that is gone (bound inf)
        return False
    cholesky_solve(F, g, x)
    curvature = 0.0
    for c in range(6):
        curvature += g[c] * x[c]
    if not curvature > 0.0:
        return False
    step = excess / curvature
    for c in range(6):
        V_row[c] = V[c] - step * x[c]
    return meets_every_row(V_row, xy, Z, visibility, bounds, qp_shared, q, P, q_limits)


# The constrained solve's shared parameters, one float array (index: meaning): the estimated focal lengths and
# principal point (px), the control period (s), the two rates, the slack penalty, then the 6 twist bounds.
_FX, _FY, _CX, _CY, _PERIOD, _RATE, _JOINT_RATE, _PENALTY, _TWIST = range(9)
QP_SHARED_SIZE = _TWIST + 6


def qp_shared_parameters(params: ConstraintParams, fx: float, fy: float, cx: float, cy: float,
                         period: float) -> np.ndarray:
    shared = np.zeros(QP_SHARED_SIZE)
    shared[_FX], shared[_FY], shared[_CX], shared[_CY] = fx, fy, cx, cy
    shared[_PERIOD], shared[_RATE], shared[_JOINT_RATE] = period, params.visibility_rate, params.joint_rate
    shared[_PENALTY] = params.slack_penalty
    shared[_TWIST:] = params.twist_limits()
    return shared


def qp_work_size(n_points: int, n_rows: int, n_constraints: int) -> int:
    """Floats of scratch `constrained_solve` needs."""
    return 9 * n_constraints + 8 * n_rows + 2 * n_points + qp_scratch_size(n_rows, 6, n_constraints)


def unconstrained_optimum_holds(V, xy, Z, visibility, bounds, qp_shared, q, P, q_limits, warm, report):
    """The constrained laws' first test, at every instant: whether the unconstrained optimum V (the weighted law's
    twist, ΛJ of full rank) meets every row (`meets_every_row`). Then it is the QP's optimum with no row active:
    the warm start warm is cleared, report = [0, 0, QP_OPTIMAL], and no row is written. Else `constrained_solve`
    answers.

    Compiled into the step where the step is compiled with the constrained solve (a call that passes these eleven
    arrays costs about as much as the test itself), and to `False` where qp_shared is None: chosen when numba
    types the step (`_compiled_unconstrained_optimum_holds`), so that the law without constraints does not
    compile it."""
    if not meets_every_row(V, xy, Z, visibility, bounds, qp_shared, q, P, q_limits):
        return False
    for j in range(warm.shape[0]):
        warm[j] = 0
    report[0], report[1], report[2] = 0.0, 0.0, QP_OPTIMAL
    return True


if _overload is not None:
    @_overload(unconstrained_optimum_holds, inline="always", jit_options=COMPILE_OPTIONS)
    def _compiled_unconstrained_optimum_holds(V, xy, Z, visibility, bounds, qp_shared, q, P, q_limits, warm,
                                              report):
        if isinstance(qp_shared, _NoneType):
            return lambda V, xy, Z, visibility, bounds, qp_shared, q, P, q_limits, warm, report: False
        return unconstrained_optimum_holds


@njit
def constrained_solve(e, J, w, rows, r, gain, xy, Z, visibility, bounds, qp_shared, q, P, q_limits, warm, qp_work,
                      unconstrained, F, V, report):
    """The constrained laws' solve for one camera where the unconstrained optimum does not answer
    (`unconstrained_optimum_holds` is False, or ΛJ is rank-deficient): V = argmin ‖Λ(J V + μ e)‖² under the rows
    of `constraint_rows`, from the first r rows of e, J (the method's rows; their weights are w[rows]).

    xy (N, 2), Z (N,): normalised points and depth estimates; visibility (N,) > 0 where seen; bounds (N, 4);
    q (nq,), P (nq, 6) and q_limits (3, nq) = [lower + margin, upper − margin, velocity limit] on a robot (nq = 0
    elsewhere); warm (k,) the last active set (updated). report (3,): active rows, relaxation, core.qp status bits.
    unconstrained: V holds the unconstrained optimum (ΛJ of full rank), which fails a row, and F the L D Lᵀ factor
    of (ΛJ)ᵀΛJ it was solved with (core.linalg); if the one row the last solve left active is the only active one
    at the optimum, that is the answer (`_on_the_last_row`); else the QP starts from that factor
    (core.qp.solve_factored_qp). Otherwise the QP factors ΛJ itself (core.qp.solve_least_squares_qp).
    Returns core.qp's status bits.
    """
    k = warm.shape[0]
    V_row = qp_work[12:18]  # (with the shortcut's g and x before it: no row is written yet)
    if unconstrained and _on_the_last_row(V, F, xy, Z, visibility, bounds, qp_shared, q, P, q_limits, warm,
                                          qp_work[0:6], qp_work[6:12], V_row):
        for c in range(6):
            V[c] = V_row[c]
        report[0], report[1], report[2] = 1.0, 0.0, QP_OPTIMAL
        return QP_OPTIMAL
    n = xy.shape[0]
    G = qp_work[0:6 * k].reshape((k, 6))
    h = qp_work[6 * k:7 * k]
    soft = qp_work[7 * k:8 * k]
    lam = qp_work[8 * k:9 * k]
    o = 9 * k
    A = qp_work[o:o + 6 * r].reshape((r, 6))
    b = qp_work[o + 6 * r:o + 7 * r]
    wr = qp_work[o + 7 * r:o + 8 * r]
    o += 8 * r
    # Per point: its pixel (the measured one: u = fx x + cx through the estimated model).
    pixels = qp_work[o:o + 2 * n].reshape((n, 2))
    scratch = qp_work[o + 2 * n:]
    for i in range(n):
        pixels[i, 0] = qp_shared[_FX] * xy[i, 0] + qp_shared[_CX]
        pixels[i, 1] = qp_shared[_FY] * xy[i, 1] + qp_shared[_CY]
    constraint_rows(pixels, visibility, xy, Z, qp_shared[_FX:_FY + 1], bounds, qp_shared[_PERIOD],
                    qp_shared[_RATE], qp_shared[_TWIST:_TWIST + 6], P, q, q_limits[0], q_limits[1], q_limits[2],
                    qp_shared[_JOINT_RATE], G, h, soft)
    if unconstrained:
        status, relaxation, _ = solve_factored_qp(F, G, h, soft, qp_shared[_PENALTY], warm, V, lam, scratch)
        active = _active_rows(warm)
    else:
        for i in range(r):
            wr[i] = w[rows[i]]
        status, relaxation, active = constrained_twist(e[:r], J[:r], wr, gain, G, h, soft, qp_shared[_PENALTY],
                                                       warm, V, lam, A, b, scratch)
    report[0], report[1], report[2] = active, relaxation, status
    return status


# The per-step report of a constrained law as the run log keeps it (log.csv columns).
REPORT_COLUMNS = ("constraint_active_rows", "constraint_relaxation", "constraint_relaxed")


def report_columns(report: np.ndarray) -> dict:
    """The log columns of REPORT_COLUMNS from ControlStep's report rows (T, 3) [active rows, relaxation, bits]."""
    report = np.asarray(report, dtype=float).reshape(-1, 3)
    bits = np.nan_to_num(report[:, 2]).astype(np.int64)
    return {REPORT_COLUMNS[0]: report[:, 0], REPORT_COLUMNS[1]: report[:, 1],
            REPORT_COLUMNS[2]: ((bits & QP_RELAXED) != 0).astype(float)}


def constraint_step_counts(columns: dict) -> dict:
    """constraint_active_steps (a constraint active, relaxed or not) and constraint_relaxed_steps from the log
    columns of REPORT_COLUMNS; both None when the run has none (an unconstrained method)."""
    if REPORT_COLUMNS[0] not in columns:
        return {"constraint_active_steps": None, "constraint_relaxed_steps": None}
    active = np.asarray(columns[REPORT_COLUMNS[0]]) > 0
    relaxed = np.asarray(columns[REPORT_COLUMNS[2]]) > 0
    return {"constraint_active_steps": int(np.count_nonzero(active | relaxed)),
            "constraint_relaxed_steps": int(np.count_nonzero(relaxed))}
