"""Pinhole camera: intrinsics, projection, normalised coordinates and distances to the image border."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drakevs.core.jit import compiled_array, njit
from drakevs.core.se3 import transform_points_inverse
from drakevs.errors import BadInput, check_integer, check_real

# Ranges of the intrinsics (the API and task files alike; drakevs.scenarios.tasks re-exports them): beyond them
# the projections under- or overflow in double precision.
FOCAL_RANGE_PX = (1.0, 1e7)  # fx, fy
MAX_PRINCIPAL_PX = 1e7       # |cx|, |cy|
IMAGE_SIZE_RANGE_PX = (2, 100_000)  # width, height (whole numbers)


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
        """Each field in range (fx, fy in FOCAL_RANGE_PX, |cx|, |cy| <= MAX_PRINCIPAL_PX, width and height whole
        numbers in IMAGE_SIZE_RANGE_PX), stored as float or int; else BadInput naming intrinsics.<field>."""
        for name in ("fx", "fy"):
            object.__setattr__(self, name, check_real(f"intrinsics.{name}", getattr(self, name), *FOCAL_RANGE_PX))
        for name in ("cx", "cy"):
            object.__setattr__(self, name, check_real(f"intrinsics.{name}", getattr(self, name), -MAX_PRINCIPAL_PX,
                                                      MAX_PRINCIPAL_PX))
        for name in ("width", "height"):
            object.__setattr__(self, name, check_integer(f"intrinsics.{name}", getattr(self, name),
                                                         *IMAGE_SIZE_RANGE_PX))
        # Cached arrays: the hot path uses them at every control step.
        object.__setattr__(self, "focal", np.array([self.fx, self.fy], dtype=float))
        object.__setattr__(self, "center", np.array([self.cx, self.cy], dtype=float))
        object.__setattr__(self, "size", np.array([self.width, self.height], dtype=float))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def with_errors(self, focal_scale: float = 1.0, principal_offset_px=(0.0, 0.0)) -> "Intrinsics":
        """The intrinsics a miscalibrated camera model would report (BadInput if they leave the ranges)."""
        try:
            return Intrinsics(self.fx * focal_scale, self.fy * focal_scale, self.cx + principal_offset_px[0],
                              self.cy + principal_offset_px[1], self.width, self.height)
        except BadInput as err:
            raise BadInput(f"the estimated intrinsics (estimation.focal_scale {focal_scale!r}, principal_offset_px "
                           f"{tuple(principal_offset_px)!r}): {err}") from None


def points_in_camera(X_WC: np.ndarray, p_WP: np.ndarray) -> np.ndarray:
    """Points (..., N, 3) given in W, expressed in C."""
    return transform_points_inverse(X_WC, p_WP)


def project(p_CP: np.ndarray, intrinsics: Intrinsics):
    """Pixels (..., N, 2) and depths Z (..., N) of points in the camera frame (project_into for each)."""
    p = np.asarray(p_CP, dtype=float)
    flat = compiled_array(p.reshape(-1, 3))
    pixels, Z = np.empty((flat.shape[0], 2)), np.empty(flat.shape[0])
    _project_all(flat, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, pixels, Z)
    return pixels.reshape(p.shape[:-1] + (2,)), Z.reshape(p.shape[:-1])


@njit
def _project_all(p, fx, fy, cx, cy, pixels, Z):
    for i in range(p.shape[0]):
        Z[i] = p[i, 2]
        pixels[i, 0], pixels[i, 1] = project_into(p[i, 0], p[i, 1], p[i, 2], fx, fy, cx, cy)


@njit(inline=True)
def project_into(x, y, z, fx, fy, cx, cy):
    """The pinhole (u, v) = (fx·x/z + cx, fy·y/z + cy) of one point in C; NaN at or behind the camera plane
    (z ≤ 0): such a projection means nothing."""
    z_front = z if z > 0 else math.nan
    return x / z_front * fx + cx, y / z_front * fy + cy


def view(X_WC: np.ndarray, p_WP: np.ndarray, intrinsics: Intrinsics):
    """Pixels (..., N, 2) and depths (..., N) of points p_WP (N, 3) or (..., N, 3) given in W, seen from the
    camera pose(s) X_WC (4, 4) or (..., 4, 4) (view_into for each camera)."""
    X = np.asarray(X_WC, dtype=float)
    p = np.asarray(p_WP, dtype=float)
    batch = np.broadcast_shapes(X.shape[:-2], p.shape[:-2])
    Xb = compiled_array(np.broadcast_to(X, batch + (4, 4)).reshape(-1, 4, 4))
    pb = compiled_array(np.broadcast_to(p, batch + p.shape[-2:]).reshape((-1,) + p.shape[-2:]))
    n = p.shape[-2]
    pixels, Z = np.empty((Xb.shape[0], n, 2)), np.empty((Xb.shape[0], n))
    _views(Xb, pb, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, pixels, Z)
    return pixels.reshape(batch + (n, 2)), Z.reshape(batch + (n,))


@njit
def _views(X, p_W, fx, fy, cx, cy, pixels, Z):
    for b in range(X.shape[0]):
        view_into(X[b], p_W[b], fx, fy, cx, cy, pixels[b], Z[b])


@njit(inline=True)
def view_into(X, p_W, fx, fy, cx, cy, pixels, Z):
    """Pixels (N, 2) and depths (N,) of one camera X = X_WC (4x4) looking at p_W (N, 3): p_C = Rᵀ (p_W − t),
    then project_into."""
    for i in range(p_W.shape[0]):
        d0, d1, d2 = p_W[i, 0] - X[0, 3], p_W[i, 1] - X[1, 3], p_W[i, 2] - X[2, 3]
        x = d0 * X[0, 0] + d1 * X[1, 0] + d2 * X[2, 0]
        y = d0 * X[0, 1] + d1 * X[1, 1] + d2 * X[2, 1]
        z = d0 * X[0, 2] + d1 * X[1, 2] + d2 * X[2, 2]
        Z[i] = z
        pixels[i, 0], pixels[i, 1] = project_into(x, y, z, fx, fy, cx, cy)


def normalize(pixels: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Normalised image coordinates (x, y) = ((u − cx)/fx, (v − cy)/fy) of pixels (..., N, 2)."""
    return (pixels - intrinsics.center) / intrinsics.focal


@njit(inline=True)
def border_distance_one(u, v, width, height, margin_u, margin_v):
    """Signed distance (px) of pixel (u, v) to the border of the image shrunk by the margins: min(u − m_u,
    (W − m_u) − u, v − m_v, (H − m_v) − v); negative outside, −inf for a NaN pixel (behind the camera)."""
    if not (u == u and v == v):
        return -math.inf
    return min(min(u - margin_u, (width - margin_u) - u), min(v - margin_v, (height - margin_v) - v))


def border_distance(pixels: np.ndarray, intrinsics: Intrinsics, margin_u: float = 0.0,
                    margin_v: float = 0.0) -> np.ndarray:
    """border_distance_one of each pixel (..., N, 2) -> (..., N)."""
    pixels = np.asarray(pixels, dtype=float)
    flat = compiled_array(pixels.reshape(-1, 2))
    d = np.empty(flat.shape[0])
    _border_distances(flat, float(intrinsics.width), float(intrinsics.height), float(margin_u), float(margin_v), d)
    return d.reshape(pixels.shape[:-1])


@njit
def _border_distances(pixels, width, height, margin_u, margin_v, d):
    for i in range(pixels.shape[0]):
        d[i] = border_distance_one(pixels[i, 0], pixels[i, 1], width, height, margin_u, margin_v)


@njit(inline=True)
def in_image_one(u, v, z, width, height):
    """In front of the camera (z > 0) and inside the image rectangle [0, W] x [0, H] (NaN compares False)."""
    return z > 0 and 0.0 <= u <= width and 0.0 <= v <= height


def in_image(pixels: np.ndarray, depths: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """in_image_one of each point: pixels (..., N, 2), depths (..., N) -> bool (..., N)."""
    pixels, depths = np.asarray(pixels, dtype=float), np.asarray(depths, dtype=float)
    seen = np.empty(depths.size, dtype=np.bool_)
    _in_images(compiled_array(pixels.reshape(-1, 2)), compiled_array(depths.reshape(-1)),
               float(intrinsics.width), float(intrinsics.height), seen)
    return seen.reshape(depths.shape)


@njit
def _in_images(pixels, depths, width, height, seen):
    for i in range(depths.shape[0]):
        seen[i] = in_image_one(pixels[i, 0], pixels[i, 1], depths[i], width, height)
