"""A small dense QP solver for the constrained laws: min ½‖A V + b‖² subject to G V ≤ h, for a handful of
variables (6: a camera twist), compiled by numba so that it runs inside the compiled control step.

Method (docs/qp.md has the derivation):

1. Householder QR of A (m x n, rank n): A = Q R. With y = R V the objective is ½‖y − y₀‖² + const,
   y₀ = −(Qᵀb)[:n], and the constraints are C y ≤ h with C = G R⁻¹: a least-distance problem. Without
   constraints V = R⁻¹y₀ is the least-squares solution itself (no normal equations).
2. The least-distance problem by the dual active-set method of Goldfarb & Idnani (1983) with H = I: start from
   the unconstrained minimum (or from the active set of the last solve, the warm start), add the most violated
   constraint, step in the primal and the dual, drop an active constraint whose multiplier reaches 0, until no
   constraint is violated. Each iterate is the optimum of the problem restricted to its active set, so the
   method stops at the exact optimum after finitely many steps, or proves the constraints infeasible.
3. Infeasibility: the rows the caller marks soft (`soft[j] > 0`) may be relaxed by one slack t ≥ 0 shared by
   all of them, G_j V ≤ h_j + soft_j · t, at the cost ½ρ t² added to the objective (ρ = `penalty`). This second
   problem is solved only when the first is infeasible, so a feasible problem is solved exactly; it is always
   feasible when the hard rows (soft_j = 0) admit V = 0 (twist and joint-velocity bounds do). The status says
   which of the two was solved, and the returned relaxation is t in the soft rows' units.

If A has rank < n (a weight of 0 on too many rows), a ridge ε‖V‖², ε = 1e-9 · max|R_ii|², makes it positive
definite; the status says so (QP_RIDGE bit).

The functions work on preallocated arrays (no allocation per call beyond a few small work arrays) and return
integer status codes so that compiled callers can use them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drakevs.core.jit import compiled_array, njit

QP_OPTIMAL = 0  # every constraint holds: the exact optimum
QP_RELAXED = 1  # infeasible: the soft rows were relaxed by the slack (see `relaxation`)
QP_FAILED = 2  # not finite input, hard rows infeasible, or the iteration cap: V is NaN
QP_RIDGE = 4  # bit: A had rank < n and the ridge was added

DEFAULT_PENALTY = 1e6
_MAX_N = 8
_DEPENDENT = 1e-11  # |z| below this times |c|: the new normal lies in the span of the active ones
FEASIBILITY_TOLERANCE = 1e-10  # relative violation counted as satisfied
_RIDGE = 1e-9
LEAST_DISTANCE_SCRATCH = 2 * _MAX_N * _MAX_N + 5 * _MAX_N


def qp_scratch_size(m: int, n: int, k: int) -> int:
    """Floats of scratch `solve_least_squares_qp` needs for A (m, n) and G (k, n) (m = 0: `solve_factored_qp`)."""
    return (m + n) * (n + 1) * (m > 0) + n * n + k * (n + 2) + 2 * (n + 1) + LEAST_DISTANCE_SCRATCH


@njit
def _qr_r(A, b, R, c):
    """Householder QR of A (m, n), m ≥ n, without forming Q: R (n, n) upper triangular and c = (Qᵀb)[:n].
    A and b are overwritten."""
    m, n = A.shape
    for k in range(n):
        norm = 0.0
        for i in range(k, m):
            norm += A[i, k] * A[i, k]
        norm = math.sqrt(norm)
        if norm == 0.0:
            continue
        alpha = -norm if A[k, k] >= 0 else norm
        # v = a_k − α e_k stored in A[k:, k]; H = I − 2vvᵀ/vᵀv
        A[k, k] -= alpha
        vv = 0.0
        for i in range(k, m):
            vv += A[i, k] * A[i, k]
        if vv == 0.0:
            A[k, k] = alpha
            continue
        for j in range(k + 1, n):
            s = 0.0
            for i in range(k, m):
                s += A[i, k] * A[i, j]
            s *= 2.0 / vv
            for i in range(k, m):
                A[i, j] -= s * A[i, k]
        s = 0.0
        for i in range(k, m):
            s += A[i, k] * b[i]
        s *= 2.0 / vv
        for i in range(k, m):
            b[i] -= s * A[i, k]
        A[k, k] = alpha
    for i in range(n):
        c[i] = b[i]
        for j in range(n):
            R[i, j] = A[i, j] if j >= i else 0.0


@njit
def _orthonormalise(C, active, q, n, Q, Rr):
    """Q (n, q) orthonormal and Rr (q, q) upper triangular with [c_a1ᵀ … c_aqᵀ] = Q Rr (Gram–Schmidt, twice).
    Returns False if a column is dependent."""
    for k in range(q):
        j = int(active[k])
        for i in range(n):
            Q[i, k] = C[j, i]
        for c in range(k):
            Rr[c, k] = 0.0
        for _ in range(2):
            for c in range(k):
                s = 0.0
                for i in range(n):
                    s += Q[i, c] * Q[i, k]
                Rr[c, k] += s
                for i in range(n):
                    Q[i, k] -= s * Q[i, c]
        norm = 0.0
        cn = 0.0
        for i in range(n):
            norm += Q[i, k] * Q[i, k]
            cn += C[j, i] * C[j, i]
        norm = math.sqrt(norm)
        if not norm > _DEPENDENT * math.sqrt(cn):
            return False
        Rr[k, k] = norm
        for i in range(n):
            Q[i, k] /= norm
    return True


@njit
def _project(C, p, Q, Rr, q, n, z, r, s):
    """z = (I − Q Qᵀ) c_pᵀ and r = Rr⁻¹ Qᵀ c_pᵀ (the coefficients of c_p on the active normals); returns ‖z‖².
    s (q,) is scratch."""
    for i in range(n):
        z[i] = C[p, i]
    for k in range(q):
        s[k] = 0.0
    for _ in range(2):
        for k in range(q):
            acc = 0.0
            for i in range(n):
                acc += Q[i, k] * z[i]
            s[k] += acc
            for i in range(n):
                z[i] -= acc * Q[i, k]
    for k in range(q - 1, -1, -1):
        acc = s[k]
        for c in range(k + 1, q):
            acc -= Rr[k, c] * r[c]
        r[k] = acc / Rr[k, k]
    zz = 0.0
    for i in range(n):
        zz += z[i] * z[i]
    return zz


@njit
def _violation(C, d, j, y, n):
    """c_j y − d_j, and whether it exceeds the feasibility tolerance relative to 1 + |d_j| + Σ|c_ji y_i| (that sum
    is formed only for a positive c_j y − d_j: most rows hold with room to spare)."""
    v = -d[j]
    for i in range(n):
        v += C[j, i] * y[i]
    if not v > 0.0:
        return v, False
    scale = 1.0 + abs(d[j])
    for i in range(n):
        scale += abs(C[j, i] * y[i])
    return v, v > FEASIBILITY_TOLERANCE * scale


@njit
def least_distance(y0, C, d, n, warm, y, lam, max_iter, scratch):
    """min ½‖y − y₀‖² s.t. C[:, :n] y ≤ d, by the dual active-set method (Goldfarb & Idnani with H = I).

    warm (m,) int: 1 where a row was active at the last solve (the warm start), overwritten with this solve's
    active set. y (n,) receives the solution, lam (m,) the multipliers (0 off the active set). scratch
    (LEAST_DISTANCE_SCRATCH,) floats. A row with d = inf is never violated (no row).
    Returns (status, iterations): status 0 optimal, 1 infeasible, 2 iteration cap.
    """
    m = C.shape[0]
    N2 = _MAX_N * _MAX_N
    Q = scratch[0:N2].reshape((_MAX_N, _MAX_N))
    Rr = scratch[N2:2 * N2].reshape((_MAX_N, _MAX_N))
    z = scratch[2 * N2:2 * N2 + _MAX_N]
    r = scratch[2 * N2 + _MAX_N:2 * N2 + 2 * _MAX_N]
    active = scratch[2 * N2 + 2 * _MAX_N:2 * N2 + 3 * _MAX_N]  # row indices, as floats
    lam_a = scratch[2 * N2 + 3 * _MAX_N:2 * N2 + 4 * _MAX_N]
    s = scratch[2 * N2 + 4 * _MAX_N:2 * N2 + 5 * _MAX_N]
    for i in range(2 * N2, 2 * N2 + 5 * _MAX_N):  # (Q and Rr: each entry is written before it is read)
        scratch[i] = 0.0
    for i in range(n):
        y[i] = y0[i]
    for j in range(m):
        lam[j] = 0.0
    # Warm start: the last active set's independent rows, as equalities; drop the most negative multiplier
    # until all are ≥ 0. Then y is the optimum of the problem restricted to them (a dual-feasible start).
    q = 0
    for j in range(m):
        if warm[j] and q < n:
            active[q] = j
            if _orthonormalise(C, active, q + 1, n, Q, Rr):
                q += 1
        warm[j] = 0
    while q > 0:
        _orthonormalise(C, active, q, n, Q, Rr)
        # λ = (C_A C_Aᵀ)⁻¹ (C_A y₀ − d_A) = Rr⁻¹ Rr⁻ᵀ (…)
        for k in range(q):
            a = int(active[k])
            acc = -d[a]
            for i in range(n):
                acc += C[a, i] * y0[i]
            for c in range(k):
                acc -= Rr[c, k] * z[c]
            z[k] = acc / Rr[k, k]
        for k in range(q - 1, -1, -1):
            acc = z[k]
            for c in range(k + 1, q):
                acc -= Rr[k, c] * lam_a[c]
            lam_a[k] = acc / Rr[k, k]
        worst, k_worst = 0.0, -1
        for k in range(q):
            if lam_a[k] < worst:
                worst, k_worst = lam_a[k], k
        if k_worst < 0:
            break
        for k in range(k_worst, q - 1):
            active[k] = active[k + 1]
        q -= 1
    if q > 0:
        for i in range(n):
            acc = y0[i]
            for k in range(q):
                acc -= C[int(active[k]), i] * lam_a[k]
            y[i] = acc

    iterations = 0
    status = 0
    while True:
        # The most violated constraint, by its distance.
        p, worst = -1, 0.0
        for j in range(m):
            if d[j] == math.inf:  # no row
                continue
            v, violated = _violation(C, d, j, y, n)
            if violated:
                is_active = False
                for k in range(q):
                    if active[k] == j:
                        is_active = True
                if is_active:
                    continue
                cn = 0.0
                for i in range(n):
                    cn += C[j, i] * C[j, i]
                dist = v / math.sqrt(cn) if cn > 0 else math.inf
                if dist > worst:
                    p, worst = j, dist
        if p < 0:
            break
        lam_p = 0.0
        added = False
        while not added:
            iterations += 1
            if iterations > max_iter:
                status = 2
                break
            zz = _project(C, p, Q, Rr, q, n, z, r, s)
            t1, k_block = math.inf, -1
            for k in range(q):
                if r[k] > 0:
                    ratio = lam_a[k] / r[k]
                    if ratio < t1:
                        t1, k_block = ratio, k
            cn = 0.0
            for i in range(n):
                cn += C[p, i] * C[p, i]
            if not zz > (_DEPENDENT * _DEPENDENT) * cn:  # c_p in the span of the active normals
                if k_block < 0:
                    status = 1
                    break
                t = t1
            else:
                v, _ = _violation(C, d, p, y, n)
                t2 = v / zz
                t = min(t1, t2)
                for i in range(n):
                    y[i] -= t * z[i]
                if t2 <= t1:
                    for k in range(q):
                        lam_a[k] -= t * r[k]
                    active[q] = p
                    lam_a[q] = lam_p + t
                    q += 1
                    _orthonormalise(C, active, q, n, Q, Rr)
                    added = True
                    continue
            # Partial step: the blocking constraint's multiplier reaches 0 and it leaves the active set.
            for k in range(q):
                lam_a[k] -= t * r[k]
            lam_p += t
            for k in range(k_block, q - 1):
                active[k] = active[k + 1]
                lam_a[k] = lam_a[k + 1]
            q -= 1
            _orthonormalise(C, active, q, n, Q, Rr)
        if status != 0:
            break
    for k in range(q):
        warm[int(active[k])] = 1
        lam[int(active[k])] = lam_a[k]
    return status, iterations


@njit
def solve_least_squares_qp(A, b, G, h, soft, penalty, warm, V, lam, scratch):
    """min ½‖A V + b‖² s.t. G V ≤ h, relaxing the soft rows by one slack if that is infeasible (module doc).

    A (m, n) with n ≤ 7, b (m,), G (k, n), h (k,), soft (k,) ≥ 0: row j may be relaxed by soft[j]·t.
    warm (k,) int: the last active set in, this one out. V (n,) and lam (k,) (multipliers of ½‖AV+b‖²) out.
    scratch (qp_scratch_size(m, n, k),) floats: it allocates nothing.
    Returns (status, relaxation t, iterations). Rows with a non-finite h (e.g. inf: no bound) are skipped.
    """
    m, n = A.shape
    finite = True
    for i in range(m):
        finite = finite and math.isfinite(b[i])
        for c in range(n):
            finite = finite and math.isfinite(A[i, c])
    if not finite or n > _MAX_N - 1 or m < 1:
        return _failed(V, lam, warm, QP_FAILED, 0.0, 0)
    Aw = scratch[0:(m + n) * n].reshape((m + n, n))
    bw = scratch[(m + n) * n:(m + n) * (n + 1)]
    rest = scratch[(m + n) * (n + 1):]
    R, y0 = rest[0:n * n].reshape((n, n)), rest[n * n:n * n + n + 1]
    # QR of A (with a ridge row block if A has rank < n); y0 = −(Qᵀb)[:n].
    for i in range(m):
        bw[i] = b[i]
        for c in range(n):
            Aw[i, c] = A[i, c]
    for i in range(m, m + n):
        bw[i] = 0.0
        for c in range(n):
            Aw[i, c] = 0.0
    _qr_r(Aw[:m], bw[:m], R, y0)
    status = QP_OPTIMAL
    lo, hi = math.inf, 0.0
    for i in range(n):
        lo, hi = min(lo, abs(R[i, i])), max(hi, abs(R[i, i]))
    if not lo > 1e-7 * hi or m < n:
        status |= QP_RIDGE
        eps = math.sqrt(_RIDGE) * (hi if hi > 0 else 1.0)
        for i in range(m):
            bw[i] = b[i]
            for c in range(n):
                Aw[i, c] = A[i, c]
        for i in range(n):
            Aw[m + i, i] = eps
        _qr_r(Aw, bw, R, y0)
    for i in range(n):
        y0[i] = -y0[i]
    return _solve_least_distance(n, G, h, soft, penalty, warm, V, lam, rest, status)


@njit
def solve_factored_qp(F, G, h, soft, penalty, warm, V, lam, scratch):
    """The QP of `solve_least_squares_qp` for n = 6 from what the unconstrained law has computed: F, the
    L D Lᵀ factor of AᵀA (core.linalg.cholesky_factor, full rank), and V (6,), the unconstrained minimiser
    −(AᵀA)⁻¹Aᵀb, overwritten with the answer. With R = D^½ Lᵀ (RᵀR = AᵀA) and y₀ = R V the objective is
    ½‖R V − y₀‖² + const, the least-distance problem of step 1 without the QR. scratch (qp_scratch_size(0, 6, k),).
    Returns (status, relaxation t, iterations)."""
    n = 6
    R, y0 = scratch[0:n * n].reshape((n, n)), scratch[n * n:n * n + n + 1]
    for i in range(n):
        root = math.sqrt(1.0 / F[i, i])  # √D_i
        R[i, i] = root
        acc = V[i]
        for j in range(i + 1, n):
            R[i, j] = root * F[j, i]  # √D_i · L[j, i]
            acc += F[j, i] * V[j]
        for j in range(i):
            R[i, j] = 0.0
        y0[i] = root * acc
    return _solve_least_distance(n, G, h, soft, penalty, warm, V, lam, scratch, QP_OPTIMAL)


@njit
def _failed(V, lam, warm, status, relaxation, iterations):
    for c in range(V.shape[0]):
        V[c] = math.nan
    for j in range(lam.shape[0]):
        lam[j] = 0.0
        warm[j] = 0
    return status, relaxation, iterations


@njit
def _solve_least_distance(n, G, h, soft, penalty, warm, V, lam, scratch, status):
    """Steps 1 (from R) to 3 of the module docstring: scratch = [R (n, n) upper triangular with RᵀR = AᵀA |
    y₀ (n + 1) | the rest], y₀ = R V_u (V_u the unconstrained minimiser); V = R⁻¹ y at the optimum."""
    k = G.shape[0]
    finite = True
    for j in range(k):
        for c in range(n):
            finite = finite and math.isfinite(G[j, c])
        finite = finite and not math.isnan(h[j])
    if not finite:
        return _failed(V, lam, warm, QP_FAILED, 0.0, 0)
    o = n * n
    R, y0 = scratch[0:o].reshape((n, n)), scratch[o:o + n + 1]
    o += n + 1
    y = scratch[o:o + n + 1]
    o += n + 1
    C = scratch[o:o + k * (n + 1)].reshape((k, n + 1))
    o += k * (n + 1)
    d = scratch[o:o + k]
    ld_scratch = scratch[o + k:o + k + LEAST_DISTANCE_SCRATCH]
    # C = G R⁻¹ (rows c_j with c_j R = g_j) and d = h for the rows with a finite bound; the others get d = inf
    # (never violated) and leave the warm start.
    for c in range(n):
        y[c] = 1.0 / R[c, c]  # (y is free until the solve)
    kk = 0
    for j in range(k):
        C[j, n] = 0.0
        if not math.isfinite(h[j]):
            d[j] = math.inf
            warm[j] = 0
            for c in range(n):
                C[j, c] = 0.0
            continue
        kk += 1
        d[j] = h[j]
        for c in range(n):
            acc = G[j, c]
            for i in range(c):
                acc -= C[j, i] * R[i, c]
            C[j, c] = acc * y[c]
    y0[n] = 0.0
    max_iter = 10 * (kk + n) + 20
    st, iterations = least_distance(y0, C, d, n, warm, y, lam, max_iter, ld_scratch)
    relaxation = 0.0
    if st == 1:
        # The soft rows relaxed by the slack τ/√ρ: variables (y, τ), rows c_j y − (soft_j/√ρ) τ ≤ d_j.
        inv_sqrt_rho = 1.0 / math.sqrt(penalty)
        for j in range(k):
            C[j, n] = -soft[j] * inv_sqrt_rho
            warm[j] = 0
        st, more = least_distance(y0, C, d, n + 1, warm, y, lam, max_iter, ld_scratch)
        iterations += more
        relaxation = max(y[n] * inv_sqrt_rho, 0.0)
        status |= QP_RELAXED
        if st == 0 and relaxation == 0.0:  # infeasible only within the tolerances
            status &= ~QP_RELAXED
    if st != 0:
        return _failed(V, lam, warm, (status & QP_RIDGE) | QP_FAILED, relaxation, iterations)
    for c in range(n - 1, -1, -1):  # V = R⁻¹ y
        acc = y[c]
        for i in range(c + 1, n):
            acc -= R[c, i] * V[i]
        V[c] = acc / R[c, c]
    return status, relaxation, iterations


@dataclass
class QPResult:
    """The answer of `solve_qp`: V (n,), multipliers of ½‖AV+b‖² (k,), the status bits, the slack t (0 unless
    relaxed), the active rows (k,) bool, and the active-set iterations."""

    V: np.ndarray
    multipliers: np.ndarray
    status: int
    relaxation: float
    active: np.ndarray
    iterations: int

    @property
    def relaxed(self) -> bool:
        return bool(self.status & QP_RELAXED)

    @property
    def failed(self) -> bool:
        return bool(self.status & QP_FAILED)


def solve_qp(A, b, G=None, h=None, soft=None, penalty: float = DEFAULT_PENALTY, warm=None) -> QPResult:
    """min ½‖A V + b‖² s.t. G V ≤ h (numpy front end of `solve_least_squares_qp`).

    soft: per-row slack weights (default: every row soft, weight 1); warm: the `active` of an earlier result.
    """
    A = compiled_array(A)
    n = A.shape[1]
    G = np.zeros((0, n)) if G is None else compiled_array(G).reshape(-1, n)
    h = np.zeros(0) if h is None else compiled_array(h).ravel()
    k = G.shape[0]
    soft = np.ones(k) if soft is None else compiled_array(soft)
    w = np.zeros(k, dtype=np.int64) if warm is None else np.asarray(warm, dtype=np.int64).copy()
    V = np.empty(n)
    lam = np.empty(k)
    scratch = np.empty(qp_scratch_size(A.shape[0], n, k))
    status, relaxation, iterations = solve_least_squares_qp(A, compiled_array(b), G, h, soft,
                                                            float(penalty), w, V, lam, scratch)
    return QPResult(V=V, multipliers=lam, status=int(status), relaxation=float(relaxation),
                    active=w.astype(bool), iterations=int(iterations))
