"""Pinhole camera: intrinsics, projection, normalised coordinates and distances to the image border."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drakevs.core.jit import njit
from drakevs.core.se3 import transform_points_inverse


@dataclass(frozen=True)
class Intrinsics:
    """u = fx·X/Z + cx, v = fy·Y/Z + cy; pixel (0, 0) is the centre of the top-left pixel (OpenCV)."""

    fx: float = 1000.0
    fy: float = 1000.0
    cx: float = 320.0
    cy: float = 240.0
    width: int = 640
    height: int = 480

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy", "width", "height"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise ValueError(f"intrinsics.{name} is not finite ({value})")
        for name in ("fx", "fy", "width", "height"):
            if getattr(self, name) <= 0:
                raise ValueError(f"intrinsics.{name} must be positive, got {getattr(self, name)}")
        # Cached arrays: the hot path uses them at every control step.
        object.__setattr__(self, "focal", np.array([self.fx, self.fy], dtype=float))
        object.__setattr__(self, "center", np.array([self.cx, self.cy], dtype=float))
        object.__setattr__(self, "size", np.array([self.width, self.height], dtype=float))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def with_errors(self, focal_scale: float = 1.0, principal_offset_px=(0.0, 0.0)) -> "Intrinsics":
        """The intrinsics a miscalibrated camera model would report."""
        return Intrinsics(self.fx * focal_scale, self.fy * focal_scale, self.cx + principal_offset_px[0],
                          self.cy + principal_offset_px[1], self.width, self.height)


def points_in_camera(X_WC: np.ndarray, p_WP: np.ndarray) -> np.ndarray:
    """Points (..., N, 3) given in W, expressed in C."""
    return transform_points_inverse(X_WC, p_WP)


def project(p_CP: np.ndarray, intrinsics: Intrinsics):
    """Pixels (..., N, 2) and depths Z (..., N) of points in the camera frame.

    Points at or behind the camera plane get NaN pixels (their projection is meaningless).
    """
    Z = p_CP[..., 2]
    Z_front = np.where(Z > 0, Z, np.nan)  # NaN propagates quietly, no warning
    return p_CP[..., :2] / Z_front[..., None] * intrinsics.focal + intrinsics.center, Z


def view(X_WC: np.ndarray, p_WP: np.ndarray, intrinsics: Intrinsics):
    """project(points_in_camera(X_WC, p_WP)): pixels (..., N, 2) and depths (..., N) of points given in W."""
    if X_WC.ndim == 2 and p_WP.ndim == 2:  # one camera, every control step
        pixels, Z = np.empty((len(p_WP), 2)), np.empty(len(p_WP))
        _view_into(X_WC, p_WP, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, pixels, Z)
        return pixels, Z
    return project(points_in_camera(X_WC, p_WP), intrinsics)


@njit
def _view_into(X, p_W, fx, fy, cx, cy, pixels, Z):
    # The same maths for one camera in scalar loops, compiled: p_C = Rᵀ (p_W − t), then the pinhole.
    for i in range(p_W.shape[0]):
        d0, d1, d2 = p_W[i, 0] - X[0, 3], p_W[i, 1] - X[1, 3], p_W[i, 2] - X[2, 3]
        x = d0 * X[0, 0] + d1 * X[1, 0] + d2 * X[2, 0]
        y = d0 * X[0, 1] + d1 * X[1, 1] + d2 * X[2, 1]
        z = d0 * X[0, 2] + d1 * X[1, 2] + d2 * X[2, 2]
        Z[i] = z
        z_front = z if z > 0 else math.nan
        pixels[i, 0] = x / z_front * fx + cx
        pixels[i, 1] = y / z_front * fy + cy


def normalize(pixels: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Normalised image coordinates (x, y) of pixels (..., N, 2)."""
    return (pixels - intrinsics.center) / intrinsics.focal


def border_distance(pixels: np.ndarray, intrinsics: Intrinsics, margin_u: float = 0.0,
                    margin_v: float = 0.0) -> np.ndarray:
    """Signed distance (px) of each point to the border of the image shrunk by the margins.

    Negative outside; NaN pixels (behind the camera) give -inf.
    """
    # One coordinate at a time against scalar bounds: broadcasting over, or a min-reduction of, the length-2 axis
    # is several times slower in numpy (same operations, same values).
    pixels = np.asarray(pixels, dtype=float)
    u, v = pixels[..., 0], pixels[..., 1]
    size = intrinsics.size
    margin_u, margin_v = float(margin_u), float(margin_v)
    d = np.minimum(np.minimum(u - margin_u, (float(size[0]) - margin_u) - u),
                   np.minimum(v - margin_v, (float(size[1]) - margin_v) - v))
    behind = np.isnan(d)
    return np.where(behind, -np.inf, d) if np.any(behind) else d


def in_image(pixels: np.ndarray, depths: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """True where a point is in front of the camera and inside the image rectangle."""
    if np.ndim(depths) == 1:  # one camera, every control step
        seen = np.empty(len(depths), dtype=bool)
        _in_image_into(pixels, depths, float(intrinsics.width), float(intrinsics.height), seen)
        return seen
    inside = (pixels >= 0.0) & (pixels <= intrinsics.size)  # NaN compares False
    return (depths > 0) & inside[..., 0] & inside[..., 1]


@njit
def _in_image_into(pixels, depths, width, height, seen):
    for i in range(depths.shape[0]):
        u, v = pixels[i, 0], pixels[i, 1]
        seen[i] = depths[i] > 0 and 0.0 <= u <= width and 0.0 <= v <= height  # NaN compares False
