"""Faults injected into a run: pixel noise, occlusion, the border fade, and the hand-eye twist map.

Pure functions of their arguments, so the LeafSystems that apply them stay deterministic: noise is a function of
(seed, control step), never of a generator's hidden state.
"""
from __future__ import annotations

import numpy as np

from drakevs.core.camera import Intrinsics, border_distance_one
from drakevs.core.jit import njit
from drakevs.core.se3 import skew

# Width (px) of the band inside the image border over which a leaving point's visibility falls from 1 to 0. Two
# pixels: wide enough that an image-point weight goes to zero continuously (no step in the twist), narrow enough
# that no seed run comes near it (the closest, seed1, ends 3.4 px from the border).
FADE_BAND_PX = 2.0


@njit
def border_fade_one(u, v, width, height, band_px):
    """Visibility factor in [0, 1] of pixel (u, v): smoothstep of its border distance over band_px, so a weight
    and its slope fall continuously; 1 deeper than band_px inside the image, 0 on or past its border, 0 for NaN."""
    s = min(max(border_distance_one(u, v, width, height, 0.0, 0.0) / band_px, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def border_fade(pixels: np.ndarray, intrinsics: Intrinsics, band_px: float = FADE_BAND_PX) -> np.ndarray:
    """border_fade_one of each pixel (..., N, 2) -> (..., N)."""
    pixels = np.asarray(pixels, dtype=float)
    flat = np.ascontiguousarray(pixels.reshape(-1, 2))
    fade = np.empty(flat.shape[0])
    _border_fades(flat, float(intrinsics.width), float(intrinsics.height), float(band_px), fade)
    return fade.reshape(pixels.shape[:-1])


@njit
def _border_fades(pixels, width, height, band_px, fade):
    for i in range(pixels.shape[0]):
        fade[i] = border_fade_one(pixels[i, 0], pixels[i, 1], width, height, band_px)


def pixel_noise(seed: int, step: int, shape, sigma_px: float) -> np.ndarray:
    """Gaussian pixel noise of control step `step`: the same (seed, step) always gives the same draw."""
    if sigma_px == 0.0:
        return np.zeros(shape)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, int(step)])
    return rng.normal(0.0, sigma_px, size=shape)


def occlusion_mask(n_points: int, occlusions, t: float) -> np.ndarray:
    """(N,) bool, True where a point is hidden at time t; occlusions = ((point, t0, t1), ...), t0 <= t < t1."""
    hidden = np.zeros(n_points, dtype=bool)
    for point, t0, t1 in occlusions:
        if t0 <= t < t1:
            hidden[point] = True
    return hidden


def measured_view(pixels: np.ndarray, visibility: np.ndarray, intrinsics: Intrinsics, t: float, step: int,
                  seed, sigma_px: float, occlusions=(), nan_from_s: float | None = None):
    """What the vision front end reports: (pixels (..., N, 2), visibility (..., N) in [0, 1]).

    Noise is added to every point; visibility is the camera's times the border fade of the *measured* pixel,
    0 while a point is occluded. From nan_from_s on, point 1's pixel is NaN while still reported visible: a
    corrupted measurement, which the run must stop on (status `diverged`), not silently drop.
    A batch of cameras (leading axes) takes either one int seed (every camera gets the same draw) or an array of
    seeds of the batch's shape (camera j gets the draw of seed[j], as a single run with that seed would).
    """
    n = pixels.shape[-2]
    if np.ndim(seed) == 0:
        noise = pixel_noise(seed, step, (n, 2), sigma_px)
    elif sigma_px == 0.0:
        noise = np.zeros((n, 2))
    else:
        noise = np.stack([pixel_noise(s, step, (n, 2), sigma_px) for s in np.ravel(seed)]).reshape(pixels.shape)
    measured = pixels + noise
    vis = np.asarray(visibility, dtype=float) * border_fade(measured, intrinsics)
    if occlusions:
        vis = np.where(occlusion_mask(n, occlusions, t), 0.0, vis)
    if nan_from_s is not None and t >= nan_from_s:
        measured = measured.copy()
        measured[..., 0, :] = np.nan
        vis = vis.copy()
        vis[..., 0] = 1.0
    return measured, vis


def twist_adjoint(X_CM: np.ndarray) -> np.ndarray:
    """6x6 map of a twist [v; w] expressed in frame M to the same motion expressed in C (X_CM: M in C).

    Hand-eye error: the robot executes the commanded twist in its modelled camera frame M while the true camera C
    sits at X_MC = X_CM⁻¹ from it, so C moves with Ad(X_CM)·V.
    """
    R, p = X_CM[:3, :3], X_CM[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[:3, 3:] = skew(p) @ R
    Ad[3:, 3:] = R
    return Ad
