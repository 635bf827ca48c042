"""Object pose from marker pixels (PnP): pixels + object points -> X_CO, the object pose in the camera frame.

Pixels follow docs/conventions.md (u = fx·X/Z + cx, pixel (0, 0) centred at u = 0), which is OpenCV's convention,
so K goes to cv2.solvePnP unchanged. All poses are 4x4 homogeneous numpy matrices.
"""

from __future__ import annotations

import cv2
import numpy as np

MIN_POINTS = 4


def _nan_pose() -> np.ndarray:
    return np.full((4, 4), np.nan)


def _to_matrix(rvec, tvec) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = cv2.Rodrigues(rvec)[0]
    X[:3, 3] = np.asarray(tvec, float).ravel()
    return X


def _check(X, obj, img, K, max_rms_px, min_depth, max_depth):
    """Reject non-finite poses, points behind (or absurdly far from) the camera and poor reprojections."""
    if not np.all(np.isfinite(X)):
        return False
    pc = obj @ X[:3, :3].T + X[:3, 3]
    z = pc[:, 2]
    if np.any(z < min_depth) or np.any(z > max_depth):
        return False
    uv = pc[:, :2] / z[:, None] * (K[0, 0], K[1, 1]) + (K[0, 2], K[1, 2])
    return float(np.sqrt(np.mean(np.sum((uv - img) ** 2, axis=1)))) <= max_rms_px


def estimate_pose(
    pixels,
    found,
    object_points_O,
    K,
    previous_X_CO=None,
    *,
    dist_coeffs=None,
    max_reprojection_rms_px: float = 3.0,
    min_depth: float = 0.01,
    max_depth: float = 100.0,
) -> tuple[np.ndarray, bool]:
    """Estimate X_CO from the found markers.

    pixels (N, 2) [u, v]; found (N,) bool; object_points_O (N, 3) in metres; K 3x3 intrinsics;
    previous_X_CO: the last estimate (4x4) or None.
    With a finite previous estimate: iterative LM (cv2.SOLVEPNP_ITERATIVE) from that guess (fast, and it
    keeps the right branch when the configuration is near-ambiguous). Without one, or if the guided solve
    fails the checks: SQPnP (global, no guess needed) refined by LM.
    Needs >= 4 found points with finite pixels. The result is rejected (ok False) if non-finite, if a point
    lies behind the camera (depth < min_depth) or beyond max_depth, or if the reprojection rms exceeds
    max_reprojection_rms_px. On failure X_CO is all NaN (never a stale pose).
    Returns (X_CO 4x4, ok).
    """
    img = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    obj = np.asarray(object_points_O, dtype=np.float64).reshape(-1, 3)
    use = np.asarray(found, dtype=bool).ravel() & np.all(np.isfinite(img), axis=1) & np.all(np.isfinite(obj), axis=1)
    if use.sum() < MIN_POINTS:
        return _nan_pose(), False
    img = np.ascontiguousarray(img[use])
    obj = np.ascontiguousarray(obj[use])
    K = np.asarray(K, dtype=np.float64)
    dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, dtype=np.float64)
    check_img = img if dist_coeffs is None else cv2.undistortPoints(img.reshape(-1, 1, 2), K, dist, P=K).reshape(-1, 2)

    def accept(ok, rvec, tvec):
        if not ok:
            return None
        X = _to_matrix(rvec, tvec)
        return X if _check(X, obj, check_img, K, max_reprojection_rms_px, min_depth, max_depth) else None

    if previous_X_CO is not None:
        prev = np.asarray(previous_X_CO, dtype=np.float64)
        if prev.shape == (4, 4) and np.all(np.isfinite(prev)):
            rvec0 = cv2.Rodrigues(np.ascontiguousarray(prev[:3, :3]))[0]
            tvec0 = prev[:3, 3].reshape(3, 1).copy()
            try:
                ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, rvec0, tvec0, True, cv2.SOLVEPNP_ITERATIVE)
            except cv2.error:
                ok = False
            X = accept(ok, rvec, tvec) if ok else None
            if X is not None:
                return X, True
    try:
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_SQPNP)
        if ok:
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    except cv2.error:
        ok = False
    X = accept(ok, rvec, tvec) if ok else None
    if X is None:
        return _nan_pose(), False
    return X, True
