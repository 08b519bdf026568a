"""Figures people would rather look at than read: top-down trajectories and error along the path."""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: files only, never a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .geometry import path_lengths  # noqa: E402
from .metrics import Alignment, align, ate_errors  # noqa: E402


def top_down_axes(positions: np.ndarray) -> tuple[int, int]:
    """The two axes spanning the ground plane: the pair with the largest spread.

    KITTI camera trajectories lie in x–z (y points down); TUM/EuRoC worlds are z-up (x–y).
    """
    spread = np.ptp(positions, axis=0)
    a, b = sorted(np.argsort(spread)[-2:])
    return int(a), int(b)


def save_figure(fig, path: str | os.PathLike) -> Path:
    """Write atomically: a half-written PNG never appears under the final name."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, dpi=110, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    os.replace(tmp, path)
    return path


def plot_trajectory_errors(gt: np.ndarray, est: np.ndarray, alignment: Alignment | str,
                           out: str | os.PathLike, title: str = "") -> Path:
    """Top-down view of ``gt`` and the aligned ``est`` (N, 4, 4), beside position error vs distance."""
    aligned, _ = align(gt, est, alignment)
    a, b = top_down_axes(gt[:, :3, 3])
    names = "xyz"
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax0.plot(gt[:, a, 3], gt[:, b, 3], "k-", lw=1.5, label="ground truth")
    ax0.plot(aligned[:, a, 3], aligned[:, b, 3], "-", color="tab:red", lw=1.2,
             label=f"estimate ({Alignment(alignment).value} aligned)")
    ax0.plot(gt[0, a, 3], gt[0, b, 3], "ko", ms=4)
    ax0.set_xlabel(f"{names[a]} [m]")
    ax0.set_ylabel(f"{names[b]} [m]")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.legend(loc="best", fontsize=8)
    ax0.set_title("top-down trajectory")
    ax1.plot(path_lengths(gt), ate_errors(gt, aligned), color="tab:blue")
    ax1.set_xlabel("distance travelled [m]")
    ax1.set_ylabel("position error [m]")
    ax1.set_title("error along the path")
    ax1.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return save_figure(fig, out)
