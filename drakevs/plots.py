"""Figures of runs: image trajectories, velocity screw, 3D camera path, weights, joints (paper Figs. 5 and 6)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

POINT_COLORS = ("tab:red", "tab:green", "tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink",
                "tab:gray", "tab:olive", "tab:cyan")


def _grid(n: int):
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    return rows, cols


def image_trajectories(results, path: Path, title: str = "") -> Path:
    """One panel per run: every point's image path, start (o), desired (+) and the image border."""
    rows, cols = _grid(len(results))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    for ax, (res, task) in zip(axes.flat, results):
        intr = task.intrinsics
        desired, _ = task.view(task.X_WC_desired)
        px = res.log.pixels
        ax.add_patch(plt.Rectangle((0, 0), intr.width, intr.height, fill=False, lw=1.5, color="k"))
        for i in range(px.shape[1]):
            c = POINT_COLORS[i % len(POINT_COLORS)]
            ax.plot(px[:, i, 0], px[:, i, 1], color=c, lw=1.2)
            ax.plot(px[0, i, 0], px[0, i, 1], "o", color=c, mfc="none", ms=6)
            ax.plot(desired[i, 0], desired[i, 1], "+", color="k", ms=10, mew=1.5)
        ax.set_xlim(min(-20, np.nanmin(px[..., 0]) - 20), max(intr.width + 20, np.nanmax(px[..., 0]) + 20))
        ax.set_ylim(max(intr.height + 20, np.nanmax(px[..., 1]) + 20), min(-20, np.nanmin(px[..., 1]) - 20))
        ax.set_aspect("equal")
        ax.set_title(f"{res.method}: {res.status}", fontsize=10)
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px)")
    for ax in list(axes.flat)[len(results):]:
        ax.axis("off")
    return _save(fig, path, title or "Image trajectories (o start, + desired, box = image border)")


def velocity_screw(results, path: Path, title: str = "") -> Path:
    rows, cols = _grid(len(results))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    labels = ("vx", "vy", "vz", "wx", "wy", "wz")
    for ax, (res, _) in zip(axes.flat, results):
        for j in range(6):
            ax.plot(res.log.t, res.log.V_C[:, j], ls="-" if j < 3 else "--", label=labels[j])
        ax.set_title(f"{res.method}: max |vz| {res.metrics['max_abs_vz']:.3f} m/s", fontsize=10)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("m/s, rad/s")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7, ncol=2)
    for ax in list(axes.flat)[len(results):]:
        ax.axis("off")
    return _save(fig, path, title or "Camera velocity screw V_C")


def camera_paths(results, path: Path, title: str = "") -> Path:
    """All runs' camera paths in 3D with the straight segment from initial to desired position."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    task = results[0][1]
    p0, p1 = task.X_WC_initial[:3, 3], task.X_WC_desired[:3, 3]
    ax.plot(*np.stack([p0, p1]).T, "k--", lw=1.5, label="straight segment")
    for res, _ in results:
        ax.plot(*res.log.p_WC.T, lw=1.5, label=f"{res.method} (dev {res.metrics['max_path_deviation_m']:.3f} m)")
    ax.scatter(*task.points_W.T, c="k", s=12, label="object points")
    ax.scatter(*p0, marker="o", c="g", s=40)
    ax.scatter(*p1, marker="*", c="r", s=80)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path, title or "Camera path in the scene frame")


def weights_over_time(results, path: Path, title: str = "") -> Path:
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for res, _ in results:
        ax[0].plot(res.log.t, res.log.lambdas[:, 0], label=res.method)
        ax[1].plot(res.log.t, res.log.lambdas[:, 1], label=res.method)
    ax[0].set_ylabel("λ1 (image rows)")
    ax[1].set_ylabel("λ2 (pose rows)")
    ax[1].set_xlabel("t (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.set_yscale("symlog", linthresh=1e-3)
    ax[0].legend(fontsize=7, ncol=2)
    return _save(fig, path, title or "Weights over time (mean per row group for per-row methods)")


def joint_positions(results, path: Path, lower: np.ndarray, upper: np.ndarray, title: str = "") -> Path:
    rows, cols = _grid(len(results))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax, (res, _) in zip(axes.flat, results):
        q = res.log.joint_positions
        for j in range(q.shape[1]):
            line, = ax.plot(res.log.t, q[:, j], label=f"q{j + 1}")
            ax.axhline(lower[j], color=line.get_color(), ls=":", lw=0.8)
            ax.axhline(upper[j], color=line.get_color(), ls=":", lw=0.8)
        ax.set_title(f"{res.method}: min margin {res.metrics['min_joint_margin_rad']:.2f} rad", fontsize=10)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("rad")
    axes.flat[0].legend(fontsize=6, ncol=4)
    for ax in list(axes.flat)[len(results):]:
        ax.axis("off")
    return _save(fig, path, title or "Joint positions against their limits (dotted)")


def _save(fig, path: Path, title: str) -> Path:
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
