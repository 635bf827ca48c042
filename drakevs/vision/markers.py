"""Coloured-marker detection: RGB image -> marker centroids in pixels.

Pixel convention (docs/conventions.md): u = fx·X/Z + cx, v = fy·Y/Z + cy, with the centre of pixel
(row 0, column 0) at (u, v) = (0, 0). A blob's pixel-index centroid is therefore directly (u, v).
No pydrake here: this runs on any RGB array (rendered or from a real camera).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drakevs.core.jit import njit

# RenderEngineVtk's default background (Drake 1.51).
DRAKE_BACKGROUND_RGB = (204, 229, 255)


@dataclass(frozen=True)
class MarkerColor:
    """One marker colour: the RGB it is painted with and the OpenCV hue (0..180) it is found at."""

    name: str
    rgb: tuple[float, float, float]  # diffuse colour in [0, 1]
    hue: float  # OpenCV 8-bit hue, degrees / 2

    @property
    def rgba(self) -> tuple[float, float, float, float]:
        return (*self.rgb, 1.0)


# Pure hues 60 degrees apart: every channel is 0 or 1, so brightening by the light (and clipping at 255)
# never changes the hue, and neighbours are 30 OpenCV hue units apart.
MARKER_COLORS: tuple[MarkerColor, ...] = (
    MarkerColor("red", (1.0, 0.0, 0.0), 0.0),
    MarkerColor("green", (0.0, 1.0, 0.0), 60.0),
    MarkerColor("blue", (0.0, 0.0, 1.0), 120.0),
    MarkerColor("yellow", (1.0, 1.0, 0.0), 30.0),
    MarkerColor("cyan", (0.0, 1.0, 1.0), 90.0),
    MarkerColor("magenta", (1.0, 0.0, 1.0), 150.0),
)


def marker_color_from_rgb(name: str, rgb) -> MarkerColor:
    """Extend the table: a MarkerColor for any saturated RGB (hue computed as OpenCV does)."""
    rgb = tuple(float(c) for c in rgb)
    px = np.uint8(np.round(np.array(rgb) * 255.0)).reshape(1, 1, 3)
    hue = float(cv2.cvtColor(px, cv2.COLOR_RGB2HSV)[0, 0, 0])
    return MarkerColor(name, rgb, hue)


def default_colors(n: int) -> tuple[MarkerColor, ...]:
    """The first n colours of the table (n <= 6; beyond that pass your own, further apart in hue or shape)."""
    if n > len(MARKER_COLORS):
        raise ValueError(f"only {len(MARKER_COLORS)} default marker colours, {n} requested")
    return MARKER_COLORS[:n]


def detect_markers(
    rgb_image,
    colors,
    *,
    hue_tolerance: float = 10.0,
    min_saturation: int = 120,
    min_value: int = 40,
    min_area: int = 6,
    fit_partial: bool = True,
    contact_radius: int = 3,
    background_rgb=DRAKE_BACKGROUND_RGB,
) -> tuple[np.ndarray, np.ndarray]:
    """Find one blob per colour and return its centre.

    rgb_image: (H, W, 3) or (H, W, 4) uint8 RGB(A) (Drake's ImageRgba8U `.data` works directly).
    colors: sequence of MarkerColor (or anything with a `.hue` in OpenCV units, 0..180).
    Returns pixels (N, 2) float64 [u, v] and found (N,) bool. For each colour the largest connected
    component of its mask is taken if it has at least `min_area` pixels, else the marker is not found and
    its pixel is NaN (never a stale value).

    The centre is the blob's brightness-weighted centroid (see `_soft_centroid`: smooth in the camera pose);
    with `background_rgb=None`, the plain area centroid of the thresholded blob. A blob cut by the image border or touching another marker
    (partial occlusion: P3 behind P5 in the seed task-1 views) has a biased centroid (up to its radius);
    with fit_partial, such a blob's centre is instead a least-squares circle fitted to its free outline
    (outline pixels not on the border and not within `contact_radius` px of another saturated blob).
    If that free outline is too short (less than half a circle), the marker is reported not found.
    """
    pixels, found, _ = track_markers(rgb_image, colors, None, hue_tolerance=hue_tolerance,
                                     min_saturation=min_saturation, min_value=min_value, min_area=min_area,
                                     fit_partial=fit_partial, contact_radius=contact_radius,
                                     background_rgb=background_rgb)
    return pixels, found


def track_markers(
    rgb_image,
    colors,
    previous_boxes=None,
    *,
    margin: int = 8,
    hue_tolerance: float = 10.0,
    min_saturation: int = 120,
    min_value: int = 40,
    min_area: int = 6,
    fit_partial: bool = True,
    contact_radius: int = 3,
    background_rgb=DRAKE_BACKGROUND_RGB,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`detect_markers`, searching first around where each marker was: (pixels (N, 2), found (N,), boxes (N, 4)).

    previous_boxes: (N, 4) int [x0, y0, x1, y1] (inclusive pixel bounds) of each marker's blob in the previous
    image, a row of -1 where it was not found (None: no previous image). A marker with a previous box is
    measured in that box grown by `margin` px (its motion between two images) plus the measurement's own
    window; the result is kept only if the blob found there stays that window inside the region (or meets the
    image border), so it is the blob and the centre the whole-image search gives. Otherwise, and for every
    marker without a box, the whole-image search runs (a coarse pass on every second pixel, then the same
    measurement). Returns the blobs' boxes for the next image (-1 where not found).
    """
    img = np.asarray(rgb_image)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3|4) uint8 RGB image, got {img.dtype} {img.shape}")
    height, width = img.shape[:2]
    n = len(colors)
    pixels = np.full((n, 2), np.nan)
    found = np.zeros(n, dtype=bool)
    boxes = np.full((n, 4), -1, dtype=np.int64)
    hues = [int(round(float(c.hue))) for c in colors]
    sat_lo = (0, int(min_saturation), int(min_value))
    sat_hi = (180, 255, 255)
    pad = 4 + contact_radius + 2  # coarse sampling slack + the partial-fit window
    keep = contact_radius + 2  # the partial fit looks this far around a blob: a region must hold it
    options = (sat_lo, sat_hi, hue_tolerance, min_area, fit_partial, contact_radius, background_rgb)

    def measure(i, ox, oy, ex, ey, check):
        m = _measure_marker(img, i, hues[i], colors[i], ox, oy, ex, ey, width, height, options)
        if m is None:
            return False
        centre, (bx0, by0, bx1, by1) = m
        if check and ((ox > 0 and bx0 - ox < keep) or (oy > 0 and by0 - oy < keep)
                      or (ex < width and ex - 1 - bx1 < keep) or (ey < height and ey - 1 - by1 < keep)):
            return False  # the blob may continue outside the region: search the whole image
        pixels[i] = centre
        found[i] = True
        boxes[i] = (bx0, by0, bx1, by1)
        return True

    todo = []
    for i in range(n):
        box = None if previous_boxes is None else np.asarray(previous_boxes[i])
        if box is None or box[0] < 0:
            todo.append(i)
            continue
        grow = margin + pad
        ox, oy = max(int(box[0]) - grow, 0), max(int(box[1]) - grow, 0)
        ex, ey = min(int(box[2]) + grow + 1, width), min(int(box[3]) + grow + 1, height)
        if ox >= ex or oy >= ey or not measure(i, ox, oy, ex, ey, check=True):
            todo.append(i)
    if not todo:
        return pixels, found, boxes
    # Coarse pass on every second pixel (a quarter of the HSV work): where is each colour? The exact pass
    # then runs in small crops only. Blobs under ~4 px area can fall between the samples (below min_area anyway).
    small = cv2.resize(img, (width // 2, height // 2), interpolation=cv2.INTER_NEAREST)  # even pixels, fast
    if small.shape[2] == 4:
        small = cv2.cvtColor(small, cv2.COLOR_RGBA2RGB)
    coarse = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
    nz = cv2.findNonZero(cv2.inRange(coarse, sat_lo, sat_hi))
    if nz is None:
        return pixels, found, boxes
    cpts = nz.reshape(-1, 2)
    chue = coarse[cpts[:, 1], cpts[:, 0], 0].astype(np.int16)
    for i in todo:
        cp = cpts[_hue_distance(chue, hues[i]) <= hue_tolerance]
        if len(cp) == 0:
            continue
        (cx0, cy0), (cx1, cy1) = cp.min(axis=0), cp.max(axis=0)
        ox, oy = max(2 * int(cx0) - pad, 0), max(2 * int(cy0) - pad, 0)
        ex, ey = min(2 * int(cx1) + pad + 1, width), min(2 * int(cy1) + pad + 1, height)
        measure(i, ox, oy, ex, ey, check=False)
    return pixels, found, boxes


def _measure_marker(img, i, hue_i, color, ox, oy, ex, ey, width, height, options):
    """The centre (u, v) and blob box (x0, y0, x1, y1, image pixels) of colour `hue_i` in img[oy:ey, ox:ex]; None if
    no blob of at least min_area is there (or a cut blob's free outline is too short)."""
    sat_lo, sat_hi, hue_tolerance, min_area, fit_partial, contact_radius, background_rgb = options
    if background_rgb is not None:  # a whole blob, measured by the compiled kernel (the same numbers)
        out = np.empty(6)
        col = 255.0 * np.asarray(color.rgb, dtype=float)
        code = _whole_blob(img, ox, oy, ex, ey, hue_i, float(hue_tolerance), sat_lo[1], sat_lo[2], min_area, col,
                           _disc(contact_radius), fit_partial, _SDIV, _HDIV180, out)
        if code == 0:
            return None
        if code == 1:
            return (float(out[0]), float(out[1])), tuple(int(b) for b in out[2:])
    crop_hsv = cv2.cvtColor(np.ascontiguousarray(img[oy:ey, ox:ex, :3]), cv2.COLOR_RGB2HSV)
    sat = cv2.inRange(crop_hsv, sat_lo, sat_hi)
    nzc = cv2.findNonZero(sat)
    if nzc is None:
        return None
    pts = nzc.reshape(-1, 2)
    p = pts[_hue_distance(crop_hsv[pts[:, 1], pts[:, 0], 0].astype(np.int16), hue_i) <= hue_tolerance]
    if len(p) < min_area:
        return None
    x0, y0 = p.min(axis=0)
    x1, y1 = p.max(axis=0)
    sub = np.zeros((y1 - y0 + 1, x1 - x0 + 1), np.uint8)
    sub[p[:, 1] - y0, p[:, 0] - x0] = 1
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(sub, connectivity=8)
    if count < 2:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[k, cv2.CC_STAT_AREA] < min_area:
        return None
    centre = (centroids[k, 0] + x0, centroids[k, 1] + y0)
    coverage = None
    if background_rgb is not None:
        centre, coverage = _soft_centroid(img[oy:ey, ox:ex, :3], labels == k, int(x0), int(y0),
                                          background_rgb, color)
    if fit_partial:
        borders = (ox == 0, oy == 0, ex == width, ey == height)
        blob = (labels == k).astype(np.uint8)
        centre = _partial_blob_centre(blob, int(x0), int(y0), sat, borders, contact_radius, centre, coverage)
        if centre is None:
            return None
    bx, by, bw, bh = (int(stats[k, c]) for c in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                  cv2.CC_STAT_HEIGHT))
    box = (ox + int(x0) + bx, oy + int(y0) + by, ox + int(x0) + bx + bw - 1, oy + int(y0) + by + bh - 1)
    return (centre[0] + ox, centre[1] + oy), box


def _soft_centroid(crop_rgb, blob, x0, y0, background_rgb, color):
    """Brightness-weighted centroid of a blob, in crop coordinates, and the blob's mask for the chord fit.

    VTK renders without anti-aliasing, so the outline moves in whole-pixel flips. With the light at the camera
    the rim is the darkest part of a marker: weighting each pixel by its brightness along the marker colour, to
    the 4th power, makes the flipping rim pixels count little and the centre follow the pose smoothly (seed
    views: jitter 0.01–0.02 px between poses 0.1 mm apart, against 0.03–0.05 px for the area centroid).
    `background_rgb` is kept for the API (the rim is judged against the marker, not the background).
    """
    del background_rgb
    h, w = blob.shape
    rgb = crop_rgb[y0:y0 + h, x0:x0 + w].astype(float)
    col = 255.0 * np.asarray(color.rgb, dtype=float)
    brightness = np.clip((rgb @ col) / (col @ col), 0.0, 1.0)
    weight = brightness ** 4 * blob
    columns, rows = weight.sum(axis=0), weight.sum(axis=1)
    total = columns.sum()
    u = float(columns @ np.arange(x0, x0 + w, dtype=float) / total)
    v = float(rows @ np.arange(y0, y0 + h, dtype=float) / total)
    return (u, v), (blob.astype(float), x0, y0)


def _border_cut_centre(coverage, across_rows: bool):
    """Centre of a disc cut by one image border, from its mask (`coverage`: mask, x0, y0).

    Along the border the mask's centroid is unbiased (the cut is symmetric about the centre's line). Across
    it, the chords c(s) = 2·sqrt(r² − (s − s_c)²) of the coverage rows (across_rows: a top or bottom border) or
    columns satisfy c²/4 + s² = 2·s_c·s + (r² − s_c²): linear least squares in (s_c, r² − s_c²).
    """
    weight, ax0, ay0 = coverage
    chords = weight.sum(axis=1 if across_rows else 0)
    s = np.arange(chords.size, dtype=float) + (ay0 if across_rows else ax0)
    use = chords > 0.3 * chords.max()  # the tips are all rim: the least reliable chords
    if np.count_nonzero(use) < 3:
        return None
    A = np.column_stack((s[use], np.ones(np.count_nonzero(use))))
    sol, *_ = np.linalg.lstsq(A, chords[use] ** 2 / 4.0 + s[use] ** 2, rcond=None)
    s_c = float(sol[0] / 2.0)
    along = np.arange(weight.shape[1 if across_rows else 0], dtype=float) + (ax0 if across_rows else ay0)
    profile = weight.sum(axis=0 if across_rows else 1)
    a_c = float(profile @ along / profile.sum())
    return (a_c, s_c) if across_rows else (s_c, a_c)


def _hue_distance(hue, h0):
    """Circular distance in OpenCV hue units (period 180)."""
    return np.abs((hue - h0 + 90) % 180 - 90)


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def _partial_blob_centre(comp, x0, y0, sat, borders, r, centroid, coverage=None):
    """Centroid if the blob is whole; circle fit on its free outline if cut/touching; None if too little is free.

    comp: 0/1 blob mask whose pixel (0, 0) is at (x0, y0) in `sat`, the crop's saturated mask;
    borders: whether the crop's left, top, right, bottom edges are image borders.
    """
    height, width = sat.shape
    h, w = comp.shape
    # Padded window around the blob, clipped to the crop.
    ax0, ay0 = max(x0 - r - 1, 0), max(y0 - r - 1, 0)
    ax1, ay1 = min(x0 + w + r + 1, width), min(y0 + h + r + 1, height)
    blob = np.zeros((ay1 - ay0, ax1 - ax0), np.uint8)
    blob[y0 - ay0 : y0 - ay0 + h, x0 - ax0 : x0 - ax0 + w] = comp
    edge = blob & ~cv2.erode(blob, _CROSS)  # 4-connected inner outline (0/1)
    # Outline pixels on the image border: the blob continues outside the image.
    on_border = np.zeros_like(edge)
    if borders[0] and x0 == 0:
        on_border[:, 0] = 1
    if borders[1] and y0 == 0:
        on_border[0, :] = 1
    if borders[2] and x0 + w == width:
        on_border[:, -1] = 1
    if borders[3] and y0 + h == height:
        on_border[-1, :] = 1
    other = (sat[ay0:ay1, ax0:ax1] > 0).astype(np.uint8) & (1 - blob)
    near_other = cv2.dilate(other, _disc(r))
    bad = edge & (on_border | near_other)
    if not bad.any():
        return centroid
    cut = [bool((edge & on_border)[:, 0].any()), bool((edge & on_border)[0, :].any()),
           bool((edge & on_border)[:, -1].any()), bool((edge & on_border)[-1, :].any())]  # left, top, right, bottom
    if coverage is not None and sum(cut) == 1 and not (edge & near_other).any():
        # Cut by one border and touching nothing: the chord profile gives the centre without the jitter of an
        # outline fit on whole pixels.
        centre = _border_cut_centre(coverage, across_rows=cut[1] or cut[3])
        if centre is not None:
            return centre
    ys, xs = np.nonzero(edge & (1 - bad))
    if len(xs) < 10:
        return None
    xs = xs.astype(float) + ax0
    ys = ys.astype(float) + ay0
    # Kasa circle fit: x² + y² = 2a·x + 2b·y + c, linear least squares (centred for conditioning).
    mx, my = xs.mean(), ys.mean()
    dx, dy = xs - mx, ys - my
    A = np.column_stack((2.0 * dx, 2.0 * dy, np.ones_like(dx)))
    sol, *_ = np.linalg.lstsq(A, dx * dx + dy * dy, rcond=None)
    cu, cv = sol[0] + mx, sol[1] + my
    # The free outline must cover more than half the circle, else the centre is poorly determined.
    ang = np.sort(np.arctan2(ys - cv, xs - cu))
    gaps = np.diff(np.concatenate((ang, ang[:1] + 2.0 * np.pi)))
    if gaps.max() > np.pi:
        return None
    return (cu, cv)


_DISCS: dict[int, np.ndarray] = {}


def _disc(r):
    if r not in _DISCS:
        _DISCS[r] = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return _DISCS[r]


# --- The compiled measurement of one marker in one region (the common case: a whole blob) -----------------------

_HSV_SHIFT = 12


def _hsv_tables():
    """OpenCV's 8-bit RGB -> HSV division tables (imgproc color_hsv: saturate_cast rounds half to even)."""
    i = np.arange(1, 256, dtype=float)
    sdiv = np.zeros(256, np.int64)
    hdiv = np.zeros(256, np.int64)
    sdiv[1:] = np.rint((255 << _HSV_SHIFT) / i)
    hdiv[1:] = np.rint((180 << _HSV_SHIFT) / (6.0 * i))
    return sdiv, hdiv


_SDIV, _HDIV180 = _hsv_tables()


@njit
def _rgb_to_hsv(r, g, b, sdiv, hdiv):
    """(h 0..180, s, v) of one 8-bit RGB pixel, the integers of cv2.cvtColor(COLOR_RGB2HSV)."""
    v = max(r, g, b)
    vmin = min(r, g, b)
    diff = v - vmin
    s = (diff * sdiv[v] + (1 << (12 - 1))) >> 12
    if v == r:
        h = g - b
    elif v == g:
        h = b - r + 2 * diff
    else:
        h = r - g + 4 * diff
    h = (h * hdiv[diff] + (1 << (12 - 1))) >> 12
    if h < 0:
        h += 180
    return h, s, v


@njit
def rgb_to_hsv_image(img, sdiv, hdiv):
    """(H, W, 3) uint8 HSV of an (H, W, 3|4) RGB(A) image (for the tests: equal to OpenCV's)."""
    height, width = img.shape[0], img.shape[1]
    out = np.empty((height, width, 3), np.uint8)
    for y in range(height):
        for x in range(width):
            h, s, v = _rgb_to_hsv(np.int64(img[y, x, 0]), np.int64(img[y, x, 1]), np.int64(img[y, x, 2]), sdiv, hdiv)
            out[y, x, 0], out[y, x, 1], out[y, x, 2] = h, s, v
    return out


@njit
def _whole_blob(img, ox, oy, ex, ey, hue, hue_tolerance, min_saturation, min_value, min_area, col, disc,
                check_partial, sdiv, hdiv, out):
    """The marker of hue `hue` in img[oy:ey, ox:ex] (image coordinates throughout), as `_measure_marker` measures a
    blob that is whole.

    0: no blob of min_area pixels there. 1: found, out = (u, v, x0, y0, x1, y1): the brightness-weighted centroid
    (`_soft_centroid`) of the largest 8-connected blob of the colour and its box. 2: the blob touches an image border
    or lies within the contact radius (the `disc`) of another saturated pixel (with check_partial): the caller
    measures it with the partial-blob fit.
    """
    height, width = img.shape[0], img.shape[1]
    h, w = ey - oy, ex - ox
    mask = np.zeros((h, w), np.int32)  # 0 background, -1 saturated other colour, -2 this colour, then labels > 0
    n_colour = 0
    for y in range(h):
        for x in range(w):
            hh, s, v = _rgb_to_hsv(np.int64(img[oy + y, ox + x, 0]), np.int64(img[oy + y, ox + x, 1]),
                                   np.int64(img[oy + y, ox + x, 2]), sdiv, hdiv)
            if s >= min_saturation and v >= min_value:
                d = abs((hh - hue + 90) % 180 - 90)
                if d <= hue_tolerance:
                    mask[y, x] = -2
                    n_colour += 1
                else:
                    mask[y, x] = -1
    if n_colour < min_area:
        return 0
    # 8-connected components of the colour, labelled in raster order of their first pixel; the first largest wins.
    stack = np.empty((n_colour, 2), np.int64)
    best, best_area, label = 0, 0, 0
    for y0 in range(h):
        for x0 in range(w):
            if mask[y0, x0] != -2:
                continue
            label += 1
            mask[y0, x0] = label
            stack[0, 0], stack[0, 1] = y0, x0
            top, area = 1, 0
            while top > 0:
                top -= 1
                cy, cx = stack[top, 0], stack[top, 1]
                area += 1
                for dy in range(-1, 2):
                    for dx in range(-1, 2):
                        ny, nx = cy + dy, cx + dx
                        if 0 <= ny < h and 0 <= nx < w and mask[ny, nx] == -2:
                            mask[ny, nx] = label
                            stack[top, 0], stack[top, 1] = ny, nx
                            top += 1
            if area > best_area:
                best, best_area = label, area
    if best_area < min_area:
        return 0
    c0, c1, c2 = col[0], col[1], col[2]
    cc = c0 * c0 + c1 * c1 + c2 * c2
    total, su, sv = 0.0, 0.0, 0.0
    bx0, by0, bx1, by1 = w, h, -1, -1
    bad = False
    r = disc.shape[0] // 2
    for y in range(h):
        for x in range(w):
            if mask[y, x] != best:
                continue
            bx0, by0, bx1, by1 = min(bx0, x), min(by0, y), max(bx1, x), max(by1, y)
            b = (img[oy + y, ox + x, 0] * c0 + img[oy + y, ox + x, 1] * c1 + img[oy + y, ox + x, 2] * c2) / cc
            b = min(max(b, 0.0), 1.0)
            wt = b * b * b * b
            total += wt
            su += wt * (ox + x)
            sv += wt * (oy + y)
            if not check_partial or bad:
                continue
            # An outline pixel: a 4-neighbour inside the region that is not the blob.
            edge = ((x > 0 and mask[y, x - 1] != best) or (x + 1 < w and mask[y, x + 1] != best)
                    or (y > 0 and mask[y - 1, x] != best) or (y + 1 < h and mask[y + 1, x] != best))
            if not edge:
                continue
            if ((x == 0 and ox == 0) or (y == 0 and oy == 0) or (x == w - 1 and ex == width)
                    or (y == h - 1 and ey == height)):
                bad = True
                continue
            for dy in range(-r, r + 1):
                for dx in range(-r, r + 1):
                    ny, nx = y + dy, x + dx
                    if (disc[dy + r, dx + r] and 0 <= ny < h and 0 <= nx < w and mask[ny, nx] != 0
                            and mask[ny, nx] != best):
                        bad = True
    if bad:
        return 2
    out[0], out[1] = su / total, sv / total
    out[2], out[3], out[4], out[5] = ox + bx0, oy + by0, ox + bx1, oy + by1
    return 1
