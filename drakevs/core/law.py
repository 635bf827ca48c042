"""The one weighted law V_C = −μ (ΛJ)⁺ Λe (SPEC §3) and the methods as weight selections over the row stack."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drakevs.core.camera import Intrinsics
from drakevs.core.features import RowLayout
from drakevs.core.weights import (WeightParams, distance_to_segment, hybrid_weights, joint_margin_weight,
                                  kc2011_weights, log_gaussian, log_visibility_weight, safe_area_distance)


@dataclass(frozen=True)
class Method:
    """Which rows a method uses and how each group is weighted (SPEC §3 table).

    points: "all" | "reference" | "none"; point_weight / pose_weight: "one" | "lambda1" | "lambda2" |
    "visibility" (ω2D) | "kc2011" (h per coordinate) | "joint_margin".
    """

    name: str
    summary: str
    points: str
    point_weight: str
    log_depth: bool
    translation: bool
    rotation: bool
    pose_weight: str


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("ibvs", "image-based: every image point, weight 1", "all", "one", False, False, False, "one"),
    Method("pbvs", "position-based: translation and θu, weight 1", "none", "one", False, True, True, "one"),
    Method("2.5d", "Malis 1999: (x, y, log Z) of the reference point and θu", "reference", "one", True, False,
           True, "one"),
    Method("kc2011", "Kermorgant & Chaumette 2011: pose rows at 1, each image coordinate weighted by its h",
           "all", "kc2011", False, True, True, "one"),
    Method("hybrid", "Abdul Hafez: points at λ1, pose at λ2, from visibility and straight-path weights", "all",
           "lambda1", False, True, True, "lambda2"),
    Method("hybrid-ibvs", "paper case 1: points at 1, pose rows rising near joint limits", "all", "one", False,
           True, True, "joint_margin"),
    Method("hybrid-pbvs", "paper case 2: pose at 1, points rising near the image border", "all", "visibility",
           False, True, True, "one"),
)}


def get_method(name: str) -> Method:
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; expected one of {', '.join(METHODS)}") from None


def method_rows(method: Method, n_points: int, reference_point: int = 0, pose: bool = True) -> list:
    """Indices of the 3N+6 rows (RowLayout) that `method` can give a non-zero weight; `pose=False` leaves out the
    translation and θu rows (hybrid-ibvs on the free camera, where λ2 = 0)."""
    layout = RowLayout(n_points)
    rows = []
    if method.points == "all":
        rows += list(range(layout.points.start, layout.points.stop))
    elif method.points == "reference":
        rows += [2 * reference_point, 2 * reference_point + 1]
    if method.log_depth:
        rows.append(layout.log_depth.start + reference_point)
    if method.translation and pose:
        rows += list(range(layout.translation.start, layout.translation.stop))
    if method.rotation and pose:
        rows += list(range(layout.rotation.start, layout.rotation.stop))
    return rows


@dataclass(frozen=True)
class WeightInputs:
    """What the weights depend on besides the method: measured pixels and the straight segment.

    camera_position / segment_start: camera origin now and at the start, in the desired camera frame (the
    segment ends at the origin); joint_* only for robot runs (None on the free camera).
    """

    pixels: np.ndarray
    visible: np.ndarray
    camera_position: np.ndarray
    segment_start: np.ndarray
    joint_positions: np.ndarray | None = None
    joint_lower: np.ndarray | None = None
    joint_upper: np.ndarray | None = None
    visibility: np.ndarray | None = None  # per-point factor in [0, 1] (the border fade); None: 1 where visible


def row_weights(method: Method, inputs: WeightInputs, intrinsics: Intrinsics, params: WeightParams,
                reference_point: int = 0, path_scale: float = 1.0):
    """Row weights (..., 3N+6) of `method`, and the two summary weights (λ1, λ2) that the log records.

    Rows of points that are not visible get weight 0. For per-row methods the summaries are the mean weight
    over the point rows and over the pose rows (SPEC §7). `path_scale` multiplies σ_r (the task's scale s).
    """
    visible = inputs.visible
    n = visible.shape[-1]
    layout = RowLayout(n)
    batch = visible.shape[:-1]
    w = np.zeros(batch + (layout.size,))
    ones = np.ones(batch)

    lam1 = lam2 = None
    if method.point_weight in ("lambda1", "visibility") or method.pose_weight == "lambda2":
        log_w2d = log_visibility_weight(safe_area_distance(inputs.pixels, visible, intrinsics, params), params)
        if method.point_weight == "visibility":
            lam1 = np.exp(log_w2d)
        else:
            r = distance_to_segment(inputs.camera_position, inputs.segment_start, np.zeros(3))
            lam1, lam2 = hybrid_weights(log_w2d, log_gaussian(r, params.sigma_r * path_scale))
    if method.pose_weight == "joint_margin":
        if inputs.joint_positions is None:
            lam2 = np.zeros(batch)  # no joint limits on a free camera (SPEC §3, hybrid-ibvs)
        else:
            lam2 = joint_margin_weight(inputs.joint_positions, inputs.joint_lower, inputs.joint_upper, params)

    # Point rows.
    fade = visible.astype(float) if inputs.visibility is None else np.where(visible, inputs.visibility, 0.0)
    # The point rows as (..., N, 2) with each point's fade broadcast over its x and y rows (no np.repeat).
    w_points = w[..., layout.points].reshape(batch + (n, 2))  # a view: the rows are contiguous in w
    if method.points == "all":
        if method.point_weight == "kc2011":
            np.multiply(kc2011_weights(inputs.pixels, intrinsics, params), fade[..., None], out=w_points)
        else:
            g = ones if method.point_weight == "one" else lam1
            np.multiply(np.asarray(g)[..., None, None], fade[..., None], out=w_points)
    elif method.points == "reference":
        k = reference_point
        w_points[..., k, :] = fade[..., k, None]
        if method.log_depth:
            w[..., layout.log_depth.start + k] = fade[..., k]

    # Pose rows.
    g_pose = ones if method.pose_weight == "one" else lam2
    if method.translation:
        w[..., layout.translation] = np.asarray(g_pose)[..., None]
    if method.rotation:
        w[..., layout.rotation] = np.asarray(g_pose)[..., None]

    summary1 = lam1 if lam1 is not None else _mean_nonzero(w[..., layout.points], method.points != "none")
    summary2 = lam2 if lam2 is not None else _mean_nonzero(w[..., layout.pose],
                                                           method.translation or method.rotation)
    return w, np.asarray(summary1, dtype=float), np.asarray(summary2, dtype=float)


def _mean_nonzero(block: np.ndarray, used: bool) -> np.ndarray:
    if not used:
        return np.zeros(block.shape[:-1])
    if block.ndim < 2:
        counts = np.count_nonzero(block, axis=-1)
        return np.where(counts > 0, block.sum(axis=-1) / np.maximum(counts, 1), 0.0)
    # Column by column over the batch: numpy's reductions over a short last axis are ~10x slower.
    total = block[..., 0].copy()
    counts = (block[..., 0] != 0).astype(float)
    for c in range(1, block.shape[-1]):
        total += block[..., c]
        counts += block[..., c] != 0
    return np.where(counts > 0, total / np.maximum(counts, 1.0), 0.0)


def weighted_law(e: np.ndarray, J: np.ndarray, w: np.ndarray, gain: float) -> np.ndarray:
    """V_C = −μ (ΛJ)⁺ Λe with Λ = diag(w), batched over leading dimensions.

    Rows with weight 0 drop out (their e and J may be NaN). Solved through the 6x6 normal equations when ΛJ has
    full column rank, which equals the pseudo-inverse; falls back to the pseudo-inverse otherwise.
    """
    # (ΛJ)ᵀ made contiguous by the product itself: the normal-equation matmuls run ~1.5x faster on it than on a
    # transposed view, and broadcasting w over J's length-6 rows is no cheaper.
    JwT = np.multiply(np.swapaxes(J, -1, -2), w[..., None, :])
    Jw = np.swapaxes(JwT, -1, -2)
    ew = e * w
    A = JwT @ Jw
    b = (JwT @ ew[..., None])[..., 0]
    # A non-finite row in use makes A or b non-finite: NaN twist (the run stops as diverged), not an SVD error.
    finite = np.isfinite(np.sum(A, axis=(-2, -1)) + np.sum(b, axis=-1))
    if not np.all(finite):
        # Zero-weight rows drop out, NaN or not (0·NaN is NaN): redo the products with them masked.
        bad = ~finite
        active = w[bad] != 0
        Jw[bad] = np.where(active[..., None], Jw[bad], 0.0)
        ew[bad] = np.where(active, ew[bad], 0.0)
        JwT = np.swapaxes(Jw, -1, -2)
        A[bad] = JwT[bad] @ Jw[bad]
        b[bad] = (JwT[bad] @ ew[bad][..., None])[..., 0]
        finite = np.isfinite(A).all(axis=(-2, -1)) & np.isfinite(b).all(axis=-1)
        A = np.where(finite[..., None, None], A, np.eye(6))
        b = np.where(finite[..., None], b, 0.0)
        Jw = np.where(finite[..., None, None], Jw, 0.0)
        ew = np.where(finite[..., None], ew, 0.0)
    full_rank = _surely_full_rank(w, A)
    if A.ndim == 3:
        V = _cholesky_solve(A, b)
        bad = full_rank & ~np.isfinite(np.sum(V, axis=-1))  # a non-positive pivot: leave it to LAPACK
        if np.any(bad):
            V_bad = _lu_solve(A[bad], b[bad])
            if V_bad is None:
                full_rank = full_rank & ~bad
            else:
                V[bad] = V_bad
    else:
        V = _lu_solve(A, b)
    if V is None:
        V = np.zeros(b.shape)
        full_rank = np.zeros(b.shape[:-1], dtype=bool)
    if not np.all(full_rank):  # pseudo-inverse of the rank-deficient ones only (an SVD each)
        low = ~full_rank
        V[low] = (np.linalg.pinv(Jw[low]) @ ew[low][..., None])[..., 0]
    return np.where(finite[..., None], -gain * V, np.nan)


def _lu_solve(A, b):
    try:
        return np.linalg.solve(A, b[..., None])[..., 0]
    except np.linalg.LinAlgError:  # exactly singular: the caller falls back to the pseudo-inverse
        return None


def _cholesky_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = A⁻¹b for symmetric positive definite A (B, n, n), b (B, n): Cholesky across the batch, one entry of
    every matrix at a time (the diagram's dposv does the same factorisation; numpy's solve is an LU per matrix,
    ~2x slower for 6x6). NaN where a pivot is not positive."""
    n = A.shape[-1]
    a = np.ascontiguousarray(np.moveaxis(A, 0, -1))  # (n, n, B): each entry a contiguous vector over the batch
    L = np.zeros(a.shape)
    y = np.empty((n, A.shape[0]))
    # Sums in a fixed order (not einsum, whose order depends on the batch size): a task's twist must not
    # depend on which tasks share its batch.
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(n):
            s = a[j:, j].copy()
            for k in range(j):
                s -= L[j:, k] * L[j, k]
            d = np.sqrt(s[0])
            L[j, j] = d
            L[j + 1:, j] = s[1:] / d
        for i in range(n):
            r = b[:, i].copy()
            for k in range(i):
                r -= L[i, k] * y[k]
            y[i] = r / L[i, i]
        x = np.empty_like(y)
        for i in range(n - 1, -1, -1):
            r = y[i]
            for k in range(i + 1, n):
                r = r - L[k, i] * x[k]
            x[i] = r / L[i, i]
    return x.T


def _surely_full_rank(w: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Whether ΛJ has rank 6. A stack whose whole pose block (t, θu) has weight has: [R 0; 0 L_θu] is invertible.
    Otherwise test A = (ΛJ)ᵀΛJ: its determinant against the product of its diagonal (scale-free)."""
    pose = w[..., -6:]
    # Elementwise over columns: numpy's reductions over a short last axis are ~10x slower.
    pose_min = pose[..., 0]
    for c in range(1, 6):
        pose_min = np.minimum(pose_min, pose[..., c])
    w_abs = np.abs(w)
    w_max = w_abs[..., 0]
    for c in range(1, w.shape[-1]):
        w_max = np.maximum(w_max, w_abs[..., c])
    pose_block = pose_min >= 1e-6 * w_max
    if np.all(pose_block):
        return pose_block
    diag = np.einsum("...ii->...i", A)
    if np.ndim(pose_block) == 0:
        scale = np.prod(np.where(diag > 0, diag, 1.0), axis=-1)
        positive = np.min(diag, axis=-1) > 0
        return pose_block | (positive & (np.linalg.det(A) > 1e-12 * scale))
    # Only the tasks whose pose block does not decide; their product and minimum of the diagonal by columns (the
    # same sequential product as np.prod over a short axis).
    undecided = ~pose_block
    d = diag[undecided]
    scale = np.where(d[:, 0] > 0, d[:, 0], 1.0)
    d_min = d[:, 0]
    for c in range(1, d.shape[-1]):
        scale *= np.where(d[:, c] > 0, d[:, c], 1.0)
        d_min = np.minimum(d_min, d[:, c])
    positive = np.zeros(pose_block.shape, dtype=bool)
    positive[undecided] = d_min > 0
    scale_all = np.ones(pose_block.shape)
    scale_all[undecided] = scale
    scale = scale_all
    test = undecided & positive  # the determinant only where it decides
    full = pose_block.copy()
    full[test] = np.linalg.det(A[test]) > 1e-12 * scale[test]
    return full
