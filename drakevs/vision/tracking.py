"""The maths behind the rendered vision chain: image -> measured pixels, pixels -> tracked object pose.

Pure functions, so the LeafSystems that call them hold no logic of their own and stay deterministic.
"""
from __future__ import annotations

import numpy as np

from drakevs.core.camera import Intrinsics
from drakevs.core.faults import measured_view
from drakevs.core.se3 import inverse, transform_points
from drakevs.vision.markers import track_markers
from drakevs.vision.pnp import estimate_pose


def measure_image(rgb_image, colors, intrinsics: Intrinsics, t: float, step: int, faults=None):
    """What the image front end reports at control step `step` (time t): (pixels (N, 2), visibility (N,)).

    Marker detection, then the same fault model as the ideal path (drakevs.core.faults.measured_view: pixel noise,
    occlusion, border fade, NaN corruption). A marker not found has a NaN pixel and visibility 0, never a stale value.
    `intrinsics` are the true ones (only the image size matters: the border fade).
    """
    pixels, visible, _ = measure_image_tracked(rgb_image, colors, intrinsics, t, step, faults)
    return pixels, visible


def measure_image_tracked(rgb_image, colors, intrinsics: Intrinsics, t: float, step: int, faults=None,
                          previous_boxes=None):
    """`measure_image`, searching each marker first around its blob in the previous image (`previous_boxes`,
    drakevs.vision.markers.track_markers: the same measurement): (pixels, visibility, the blobs' boxes)."""
    pixels, found, boxes = track_markers(rgb_image, colors, previous_boxes)
    if faults is None:
        return measured_view(pixels, found.astype(float), intrinsics, t, step, 0, 0.0) + (boxes,)
    return measured_view(pixels, found.astype(float), intrinsics, t, step, faults.seed, faults.pixel_noise_px,
                         faults.occlusions, faults.nan_from_s) + (boxes,)


def track_pose(pixels, visibility, points_O, K, X_CO_previous):
    """(X_CO 4x4, ok): PnP on the visible points seeded with the previous estimate; on failure the previous one.

    visibility > 0 counts as seen (a fading point near the border is still measured). With no finite previous
    estimate, a failure gives a NaN pose (nothing to fall back on).
    """
    X, ok = estimate_pose(np.asarray(pixels).reshape(-1, 2), np.asarray(visibility) > 0.0, points_O, K,
                          X_CO_previous)
    if ok:
        return X, True
    return np.array(X_CO_previous, dtype=float).reshape(4, 4), False


def depths_under(X_CO: np.ndarray, points_O: np.ndarray) -> np.ndarray:
    """Depths Z (N,) of the model points under an object pose estimate."""
    return transform_points(X_CO, points_O)[:, 2]


def camera_in_desired(X_CdesO: np.ndarray, X_CO: np.ndarray) -> np.ndarray:
    """X_C*C = X_C*O · X_CO⁻¹: the current camera in the desired camera frame, from the two object poses."""
    return X_CdesO @ inverse(X_CO)
