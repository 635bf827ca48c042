"""Figures of runs (the paper's Figs. 5 and 6 and what they leave implicit).

Every function takes `results`, a list of (Result, Task) pairs of one task (as `drakevs.compare.compare` makes
them), and writes one PNG:

- `image_trajectories`: one panel per run, every point's path in the image, its start and goal, the image border
  and the safe-area band of the visibility weight (margins m0, n0 in px);
- `velocity_screw`: the commanded camera twist V_C against time;
- `camera_paths`: the camera paths in 3D with the straight segment, framed on the paths;
- `retreat`: the camera position along its initial optical axis against time (the retreat of IBVS);
- `error_norms`: pixel, position and rotation errors against time on a log scale;
- `weights_over_time`: λ1 and λ2; `joint_positions`: joints against their limits (robot runs).

Runs whose trajectories coincide (`hybrid-ibvs` is `ibvs` on the free camera) are named as coinciding, and a
later one is drawn dashed over the first so both show.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from drakevs.core.metrics import PIXEL_TOL_PX, POSITION_TOL_M, ROTATION_TOL_RAD, pixel_errors  # noqa: E402
from drakevs.core.se3 import rotation_distance  # noqa: E402
from drakevs.core.weights import WeightParams  # noqa: E402

POINT_COLORS = ("tab:red", "tab:green", "tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink",
                "tab:gray", "tab:olive", "tab:cyan")
# One colour per method in every figure (the order of drakevs.core.law.METHODS).
METHOD_COLORS = {"ibvs": "tab:blue", "pbvs": "tab:orange", "2.5d": "tab:green", "kc2011": "tab:red",
                 "hybrid": "tab:purple", "hybrid-ibvs": "tab:cyan", "hybrid-pbvs": "tab:pink",
                 "qp": "tab:olive", "hybrid-qp": "tab:brown"}
SAFE_BAND_COLOR = "#f4a259"
# Two runs coincide when their camera poses and pixels agree to this (relative to the scene scale, px).
COINCIDE_TOL = 1e-9
MISSING_METRIC = "n/a"  # what a figure shows for a metric a run left undefined (None after a divergence)


def metric_text(metrics: dict, name: str, spec: str, unit: str = "") -> str:
    """metrics[name] formatted with `spec` and followed by its unit, or MISSING_METRIC when the run left the
    metric undefined (absent, None as read back from result.json, or not finite)."""
    value = metrics.get(name)
    if value is None or isinstance(value, bool) or not np.isfinite(value):
        return MISSING_METRIC
    return f"{value:{spec}}" + (f" {unit}" if unit else "")


def method_color(method: str, k: int = 0) -> str:
    return METHOD_COLORS.get(method, f"C{k % 10}")


def coinciding_with(results) -> dict[int, int]:
    """{k: j} for every run k whose trajectory equals that of an earlier run j (the first such j)."""
    same = {}
    for k, (rk, task) in enumerate(results):
        for j in range(k):
            if j in same:
                continue
            rj = results[j][0]
            if _same_trajectory(rj.log, rk.log, task.scale):
                same[k] = j
                break
    return same


def _same_trajectory(a, b, scale: float) -> bool:
    if a.p_WC.shape != b.p_WC.shape or a.pixels.shape != b.pixels.shape:
        return False
    return bool(np.allclose(a.p_WC, b.p_WC, rtol=0, atol=COINCIDE_TOL * scale)
                and np.allclose(a.R_WC, b.R_WC, rtol=0, atol=COINCIDE_TOL)
                and np.allclose(a.pixels, b.pixels, rtol=0, atol=1e-6, equal_nan=True))


def _run_label(results, k: int, same: dict, text: str = "") -> str:
    parts = ([f"= {results[same[k]][0].method}"] if k in same else []) + ([text] if text else [])
    return results[k][0].method + (f" ({'; '.join(parts)})" if parts else "")


def _line_style(k: int, same: dict) -> dict:
    """A run that repeats an earlier one: dashed and on top, so the first stays visible beneath it."""
    return {"ls": (0, (4, 3)), "lw": 2.0, "zorder": 3} if k in same else {"ls": "-", "lw": 1.6, "zorder": 2}


# ---------------------------------------------------------------- image plane

def image_trajectories(results, path: Path, title: str = "", margins: tuple | None = None) -> Path:
    """One panel per run: every point's image path, its start (o) and goal (+), the image border and the band
    outside the safe area (margins (m0, n0) px, default `WeightParams`'s), shared legends below."""
    if margins is None:
        margins = (WeightParams().margin_u, WeightParams().margin_v)
    m0, n0 = margins
    same = coinciding_with(results)
    rows, cols = _grid(len(results))
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.3 * rows + 0.9), squeeze=False,
                             layout="constrained")
    n_points = 0
    for k, (ax, (res, task)) in enumerate(zip(axes.flat, results)):
        intr = task.intrinsics
        W, H = intr.width, intr.height
        desired, _ = task.view(task.X_WC_desired)
        px = res.log.pixels
        n_points = max(n_points, px.shape[1])
        ax.set_facecolor("0.9")  # outside the image
        ax.add_patch(plt.Rectangle((0, 0), W, H, color="white", lw=0, zorder=0))
        _safe_band(ax, W, H, m0, n0)
        ax.add_patch(plt.Rectangle((0, 0), W, H, fill=False, lw=1.4, color="k", zorder=1))
        for i in range(px.shape[1]):
            c = POINT_COLORS[i % len(POINT_COLORS)]
            ax.plot(px[:, i, 0], px[:, i, 1], color=c, lw=1.3, zorder=2)
            ax.plot(px[0, i, 0], px[0, i, 1], "o", color=c, mfc="white", ms=6, mew=1.5, zorder=3)
            ax.plot(desired[i, 0], desired[i, 1], "+", color=c, ms=11, mew=2.0, zorder=4)
        finite = px[np.isfinite(px).all(axis=-1)]
        lo = np.minimum(finite.min(axis=0), 0.0) - 25 if finite.size else np.array([-25.0, -25.0])
        hi = np.maximum(finite.max(axis=0), [W, H]) + 25 if finite.size else np.array([W + 25.0, H + 25.0])
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(hi[1], lo[1])
        ax.set_aspect("equal")
        border = res.metrics.get("min_border_distance_px")
        name = res.method + (f" (= {results[same[k]][0].method})" if k in same else "")
        detail = f"min border {metric_text(res.metrics, 'min_border_distance_px', '.0f', 'px')}"
        ax.set_title(f"{name}: {_status_text(res)}\n{detail}", fontsize=9,
                     color="firebrick" if border is not None and border < 0 else "black")
        ax.set_xlabel("u (px)", fontsize=8)
        ax.set_ylabel("v (px)", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(results):]:
        ax.axis("off")
    handles = [Line2D([], [], color=POINT_COLORS[i % len(POINT_COLORS)], lw=2, label=f"P{i + 1}")
               for i in range(n_points)]
    handles += [Line2D([], [], ls="", marker="o", mfc="white", mec="k", mew=1.5, label="start"),
                Line2D([], [], ls="", marker="+", color="k", ms=10, mew=2, label="goal"),
                Patch(fc="0.9", ec="k", lw=1.4, label="image border (grey: outside)"),
                Patch(color=SAFE_BAND_COLOR, alpha=0.35, label=f"outside the safe area (m0 = {m0:g}, "
                                                               f"n0 = {n0:g} px)")]
    # One row under three panels or more; under one or two, two or five columns (one row was wider than them).
    ncol = len(handles) if cols >= 3 else 2 if cols == 1 else -(-len(handles) // 2)
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)
    return _save(fig, path, title or "Image trajectories")


def _safe_band(ax, W, H, m0, n0) -> None:
    """Shade the band between the image border and the safe area (four rectangles, no overlap)."""
    kw = dict(color=SAFE_BAND_COLOR, alpha=0.35, lw=0, zorder=0)
    ax.add_patch(plt.Rectangle((0, 0), W, n0, **kw))
    ax.add_patch(plt.Rectangle((0, H - n0), W, n0, **kw))
    ax.add_patch(plt.Rectangle((0, n0), m0, H - 2 * n0, **kw))
    ax.add_patch(plt.Rectangle((W - m0, n0), m0, H - 2 * n0, **kw))


def _status_text(res) -> str:
    status = res.status
    if status == "converged" and res.metrics.get("features_left_image"):
        return "converged, a point left the image"
    return status.replace("_", " ")


# ---------------------------------------------------------------- twists, paths, retreat, errors

def velocity_screw(results, path: Path, title: str = "") -> Path:
    same = coinciding_with(results)
    rows, cols = _grid(len(results))
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 2.9 * rows + 0.5), squeeze=False,
                             layout="constrained")
    labels = ("vx", "vy", "vz", "ωx", "ωy", "ωz")
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:blue", "tab:orange", "tab:green")
    for k, (ax, (res, _)) in enumerate(zip(axes.flat, results)):
        for j in range(6):
            ax.plot(res.log.t, res.log.V_C[:, j], color=colors[j], ls="-" if j < 3 else "--", lw=1.3)
        name = res.method + (f" (= {results[same[k]][0].method})" if k in same else "")
        ax.set_title(f"{name}: max |vz| {metric_text(res.metrics, 'max_abs_vz', '.3f', 'm/s')}", fontsize=9)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.set_ylabel("m/s (v), rad/s (ω)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(results):]:
        ax.axis("off")
    handles = [Line2D([], [], color=colors[j], ls="-" if j < 3 else "--", label=labels[j]) for j in range(6)]
    fig.legend(handles=handles, loc="outside lower center", ncol=6, fontsize=8, frameon=False)
    return _save(fig, path, title or "Camera velocity screw V_C (camera frame)")


def camera_paths(results, path: Path, title: str = "") -> Path:
    """All runs' camera paths in 3D with the straight segment, framed on the paths (the object points are drawn
    when they fit in that frame, else named with their distance)."""
    same = coinciding_with(results)
    fig = plt.figure(figsize=(8.6, 6.2), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    task = results[0][1]
    p0, p1 = task.X_WC_initial[:3, 3], task.X_WC_desired[:3, 3]
    paths = [res.log.p_WC[np.isfinite(res.log.p_WC).all(axis=1)] for res, _ in results]
    pts = np.vstack(paths + [p0[None], p1[None]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.02 * task.scale) * 1.15
    ax.plot(*np.stack([p0, p1]).T, color="k", ls=":", lw=1.5, label="straight segment")
    for k, ((res, _), p) in enumerate(zip(results, paths)):
        deviation = metric_text(res.metrics, "max_path_deviation_m", ".3f", "m")
        ax.plot(*p.T, color=method_color(res.method, k), **_line_style(k, same),
                label=_run_label(results, k, same, f"deviation {deviation}"))
    same_ends = np.linalg.norm(p1 - p0) < 1e-9 * task.scale
    ax.scatter(*p0, marker="o", s=70, facecolors="none", edgecolors="k", linewidths=1.5, zorder=5,
               label="start = goal" if same_ends else "start")
    if not same_ends:
        ax.scatter(*p1, marker="*", s=110, facecolors="none", edgecolors="k", linewidths=1.2, zorder=5,
                   label="goal")
    obj = task.points_W
    inside = np.all(np.abs(obj - centre) <= half * 2.5, axis=1)
    if inside.all():
        ax.scatter(*obj.T, c="0.35", s=10, label="object points")
        both = np.vstack([pts, obj])
        lo, hi = both.min(axis=0), both.max(axis=0)
        centre, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2 * 1.1
    else:
        dist = float(np.linalg.norm(obj.mean(axis=0) - p0))
        ax.plot([], [], ls="", label=f"(object points {dist:.2f} m away: off this view)")
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    fig.legend(*ax.get_legend_handles_labels(), fontsize=8, loc="outside right upper", frameon=False)
    return _save(fig, path, title or "Camera path in the scene frame")


def optical_axis_position(log) -> np.ndarray:
    """(p_WC(t) − p_WC(0)) · z_C(0): the camera's advance along its initial optical axis (m; < 0 is a retreat)."""
    return (log.p_WC - log.p_WC[0]) @ log.R_WC[0][:, 2]


def retreat(results, path: Path, title: str = "") -> Path:
    """The camera position along its initial optical axis against time, every run (the paper's Fig. 5 story:
    IBVS backs away on a rotation about the optical axis)."""
    same = coinciding_with(results)
    task = results[0][1]
    fig, ax = plt.subplots(figsize=(8.6, 4.4), layout="constrained")
    for k, (res, _) in enumerate(results):
        s = optical_axis_position(res.log)
        retreat_m = metric_text(res.metrics, "camera_retreat_m", ".3f", "m")
        ax.plot(res.log.t, s, color=method_color(res.method, k), **_line_style(k, same),
                label=_run_label(results, k, same, f"retreat {retreat_m}"))
    goal = float((task.X_WC_desired[:3, 3] - task.X_WC_initial[:3, 3]) @ task.X_WC_initial[:3, 2])
    ax.axhline(goal, color="k", ls=":", lw=1.2, label=f"goal ({goal:+.3f} m)")
    deepest = min(range(len(results)), key=lambda k: float(np.nanmin(optical_axis_position(results[k][0].log))))
    res = results[deepest][0]
    s = optical_axis_position(res.log)
    i = int(np.nanargmin(s))
    if s[i] < goal - 1e-3 * task.scale:
        ax.annotate(f"{res.method}: {-s[i]:.3f} m back at t = {res.log.t[i]:.1f} s", (res.log.t[i], s[i]),
                    xytext=(18, 0), textcoords="offset points", fontsize=8, va="center",
                    arrowprops=dict(arrowstyle="-", color="0.4", lw=0.8))
    ax.set_xlabel("t (s)")
    ax.set_ylabel("position along the initial optical axis (m)\n< 0: backwards, away from the object")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return _save(fig, path, title or "Camera retreat: position along its initial optical axis")


ERROR_FLOOR = 1e-12  # a zero error (PBVS's position on a pure rotation) is drawn on this floor of the log axis


def error_norms(results, path: Path, title: str = "") -> Path:
    """Mean pixel error, position error and rotation error to the goal against time, log scale, every run, with
    the convergence tolerances (the same errors for every method, unlike each law's own ‖e‖)."""
    same = coinciding_with(results)
    task = results[0][1]
    desired, _ = task.view(task.X_WC_desired)
    p_des, R_des = task.X_WC_desired[:3, 3], task.X_WC_desired[:3, :3]
    fig, axes = plt.subplots(1, 3, figsize=(13.0, 4.0), sharex=True, layout="constrained")
    panels = (("mean pixel error (px)", PIXEL_TOL_PX),
              (f"position error (m{', scene scale ' + format(task.scale, 'g') if task.scale != 1 else ''})",
               POSITION_TOL_M * task.scale),
              ("rotation error (rad)", ROTATION_TOL_RAD))
    floored = [False] * 3
    for k, (res, _) in enumerate(results):
        log = res.log
        errors = (pixel_errors(log.pixels, desired), np.linalg.norm(log.p_WC - p_des, axis=-1),
                  rotation_distance(log.R_WC, R_des))
        for n, (ax, e) in enumerate(zip(axes, errors)):
            floored[n] |= bool(np.any(e < ERROR_FLOOR))
            ax.plot(log.t, np.maximum(e, ERROR_FLOOR), color=method_color(res.method, k), **_line_style(k, same),
                    label=_run_label(results, k, same))
    for ax, (label, tol), low in zip(axes, panels, floored):
        ax.axhline(tol, color="k", ls=":", lw=1.0)
        if low:
            ax.text(0.98, 0.08, f"an error of 0 is drawn at {ERROR_FLOOR:g}", transform=ax.transAxes,
                    ha="right", va="bottom", fontsize=7.5, color="0.3")
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3, which="both")
        ax.set_ylim(bottom=max(ax.get_ylim()[0], ERROR_FLOOR / 3))
    axes[0].plot([], [], color="k", ls=":", lw=1.0, label="convergence tolerance")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8, frameon=False)
    return _save(fig, path, title or "Errors to the goal (log scale)")


# ---------------------------------------------------------------- weights, joints

def weights_over_time(results, path: Path, title: str = "") -> Path:
    """λ1 and λ2 against time; runs whose weight is one constant are named beside their common line."""
    same = coinciding_with(results)
    fig, ax = plt.subplots(2, 1, figsize=(8.6, 5.2), sharex=True, layout="constrained")
    for k, (res, _) in enumerate(results):
        style = dict(color=method_color(res.method, k), **_line_style(k, same))
        ax[0].plot(res.log.t, res.log.lambdas[:, 0], label=_run_label(results, k, same), **style)
        ax[1].plot(res.log.t, res.log.lambdas[:, 1], **style)
    for j, a in enumerate(ax):
        _name_constant_weights(a, results, j)
    ax[0].set_ylabel("λ1 (image rows)")
    ax[1].set_ylabel("λ2 (pose rows)")
    ax[1].set_xlabel("t (s)")
    top = max([4.0] + [2.0 * float(np.nanmax(res.log.lambdas)) for res, _ in results if res.log.lambdas.size])
    for a in ax:
        a.grid(alpha=0.3)
        a.set_yscale("symlog", linthresh=1e-3)
        a.set_ylim(-2e-4, top)
    ax[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return _save(fig, path, title or "Weights over time (mean per row group for per-row methods)")


def _name_constant_weights(ax, results, column: int) -> None:
    """Lines that sit on one constant hide each other: write the methods on each such line."""
    groups: dict[float, list[str]] = {}
    for res, _ in results:
        w = res.log.lambdas[:, column]
        if w.size and np.all(np.isfinite(w)) and np.ptp(w) < 1e-12:
            groups.setdefault(round(float(w[0]), 9), []).append(res.method)
    t_end = max(float(res.log.t[-1]) for res, _ in results)
    for value, methods in groups.items():
        if len(methods) > 1:
            ax.text(t_end, value, f"{', '.join(methods)}: {value:g}  ", ha="right", va="bottom",
                    fontsize=7.5, color="0.25")


def joint_positions(results, path: Path, lower: np.ndarray, upper: np.ndarray, title: str = "") -> Path:
    same = coinciding_with(results)
    rows, cols = _grid(len(results))
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 2.9 * rows + 0.5), squeeze=False,
                             layout="constrained")
    n_joints = 0
    for k, (ax, (res, _)) in enumerate(zip(axes.flat, results)):
        q = res.log.joint_positions
        n_joints = q.shape[1]
        for j in range(n_joints):
            c = f"C{j}"
            ax.plot(res.log.t, q[:, j], color=c, lw=1.3)
            ax.axhline(lower[j], color=c, ls=":", lw=0.8)
            ax.axhline(upper[j], color=c, ls=":", lw=0.8)
        name = res.method + (f" (= {results[same[k]][0].method})" if k in same else "")
        ax.set_title(f"{name}: min margin {metric_text(res.metrics, 'min_joint_margin_rad', '.2f', 'rad')}", fontsize=9)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.set_ylabel("rad", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(results):]:
        ax.axis("off")
    handles = [Line2D([], [], color=f"C{j}", label=f"q{j + 1}") for j in range(n_joints)]
    handles.append(Line2D([], [], color="k", ls=":", lw=0.8, label="limits"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False)
    return _save(fig, path, title or "Joint positions against their limits (dotted)")


def _grid(n: int):
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    return rows, cols


def _save(fig, path: Path, title: str) -> Path:
    fig.suptitle(title, fontsize=11)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
