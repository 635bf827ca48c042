"""Faults injected into a run: pixel noise, occlusion, the border fade, and the hand-eye twist map.

Pure functions of their arguments, so the LeafSystems that apply them stay deterministic: noise is a function of
(seed, control step), never of a generator's hidden state.
"""
from __future__ import annotations

import math

import numpy as np

from drakevs.core.camera import Intrinsics, border_distance_one
from drakevs.core.jit import compiled_array, njit
from drakevs.core.se3 import skew

# Width (px) of the band inside the image border over which a leaving point's visibility falls from 1 to 0. Two
# pixels: wide enough that an image-point weight goes to zero continuously (no step in the twist), narrow enough
# that no seed run comes near it (the closest, seed1, ends 3.4 px from the border).
FADE_BAND_PX = 2.0


@njit(inline=True)
def border_fade_one(u, v, width, height, band_px):
    """Visibility factor in [0, 1] of pixel (u, v): smoothstep of its border distance over band_px, so a weight
    and its slope fall continuously; 1 deeper than band_px inside the image, 0 on or past its border, 0 for NaN."""
    s = min(max(border_distance_one(u, v, width, height, 0.0, 0.0) / band_px, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def border_fade(pixels: np.ndarray, intrinsics: Intrinsics, band_px: float = FADE_BAND_PX) -> np.ndarray:
    """border_fade_one of each pixel (..., N, 2) -> (..., N)."""
    pixels = np.asarray(pixels, dtype=float)
    flat = compiled_array(pixels.reshape(-1, 2))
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
    """What the vision front end reports: (pixels (..., N, 2), visibility (..., N) in [0, 1]) (measured_view_into
    for each camera, with the noise of (seed, step) and the occlusions and NaN fault of time t).

    A batch of cameras (leading axes) takes either one int seed (every camera gets the same draw) or an array of
    seeds of the batch's shape (camera j gets the draw of seed[j], as a single run with that seed would).
    """
    pixels = np.asarray(pixels, dtype=float)
    n = pixels.shape[-2]
    flat = compiled_array(pixels.reshape(-1, n, 2))
    noise = fault_noise(seed, step, flat.shape[0], n, sigma_px)
    measured, vis = np.empty(flat.shape), np.empty(flat.shape[:2])
    _measured_views(flat, compiled_array(np.broadcast_to(visibility, pixels.shape[:-1])).reshape(
        -1, n), noise, occlusion_mask(n, occlusions, t), nan_from_s is not None and t >= nan_from_s,
        float(intrinsics.width), float(intrinsics.height), FADE_BAND_PX, measured, vis)
    return measured.reshape(pixels.shape), vis.reshape(pixels.shape[:-1])


def fault_noise(seed, step: int, batch: int, n: int, sigma_px: float) -> np.ndarray:
    """The pixel noise of one step: (1, N, 2) shared by every camera for one int seed (zeros without noise), or
    (B, N, 2), camera j's from seed[j]."""
    if np.ndim(seed) == 0 or sigma_px == 0.0:
        return pixel_noise(int(np.ravel(seed)[0]) if np.ndim(seed) else seed, step, (1, n, 2), sigma_px)
    return np.stack([pixel_noise(s, step, (n, 2), sigma_px) for s in np.ravel(seed)]).reshape(batch, n, 2)


@njit
def _measured_views(pixels, visibility, noise, hidden, nan_now, width, height, band_px, measured, vis):
    shared = noise.shape[0] == 1
    for b in range(pixels.shape[0]):
        measured_view_into(pixels[b], visibility[b], noise[0] if shared else noise[b], hidden, nan_now, width,
                           height, band_px, measured[b], vis[b])


@njit(inline=True)
def measured_view_into(pixels, visibility, noise, hidden, nan_now, width, height, band_px, measured, vis):
    """One camera's measurement: noise added to every pixel; visibility = the camera's (0 or 1) times the border
    fade of the *measured* pixel, 0 while a point is `hidden` (occluded). With `nan_now` point 1's pixel is NaN
    while still reported visible: a corrupted measurement, which the run must stop on (`diverged`), not drop."""
    for i in range(pixels.shape[0]):
        u, v = pixels[i, 0] + noise[i, 0], pixels[i, 1] + noise[i, 1]
        measured[i, 0], measured[i, 1] = u, v
        vis[i] = 0.0 if hidden[i] else visibility[i] * border_fade_one(u, v, width, height, band_px)
    if nan_now:
        measured[0, 0] = measured[0, 1] = math.nan
        vis[0] = 1.0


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
