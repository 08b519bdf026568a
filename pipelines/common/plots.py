"""Figures people would rather look at than read: top-down trajectories and error along the path."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: files only, never a window
import matplotlib.pyplot as plt
import numpy as np

from pairvo.core.atomic import atomic_file
from pairvo.core.geometry import path_lengths
from pairvo.core.metrics import Alignment, align, ate_errors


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
    try:
        with atomic_file(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)
    return path


def plot_trajectory_errors(
    gt: np.ndarray, est: np.ndarray, alignment: Alignment | str, out: str | os.PathLike, title: str = ""
) -> Path:
    """Top-down view of ``gt`` and the aligned ``est`` (N, 4, 4), beside position error vs distance."""
    return plot_methods_top_down(gt, {"estimate": est}, alignment, out, title)


def plot_methods_top_down(
    gt: np.ndarray,
    estimates: dict[str, np.ndarray],
    alignment: Alignment | str,
    out: str | os.PathLike,
    title: str = "",
) -> Path:
    """Top-down view of the ground truth and every method's (aligned) estimate, beside each
    method's position error against distance travelled. ``gt`` and estimates: (N, 4, 4)."""
    a, b = top_down_axes(gt[:, :3, 3])
    names = "xyz"
    dist = path_lengths(gt)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax0.plot(gt[:, a, 3], gt[:, b, 3], "k-", lw=2.0, label="ground truth")
    for name, est in estimates.items():
        aligned, _ = align(gt, est, alignment)
        ax0.plot(aligned[:, a, 3], aligned[:, b, 3], "-", lw=1.1, label=name)
        ax1.plot(dist, ate_errors(gt, aligned), lw=1.1, label=name)
    ax0.plot(gt[0, a, 3], gt[0, b, 3], "ko", ms=4)
    ax0.set_xlabel(f"{names[a]} [m]")
    ax0.set_ylabel(f"{names[b]} [m]")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.legend(loc="best", fontsize=7)
    ax0.set_title(f"top-down ({Alignment(alignment).value} aligned)")
    ax1.set_xlabel("distance travelled [m]")
    ax1.set_ylabel("position error [m]")
    ax1.set_title("error along the path")
    ax1.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return save_figure(fig, out)


def plot_heatmap(
    values: np.ndarray,
    rows: list[str],
    cols: list[str],
    out: str | os.PathLike,
    title: str = "",
    fmt: str = "{:.2f}",
    label: str = "",
) -> Path:
    """A matrix (rows × cols; NaN = not measured) as an annotated heat map."""
    values = np.asarray(values, dtype=float)
    fig, ax = plt.subplots(figsize=(1.3 * len(cols) + 2.5, 0.55 * len(rows) + 1.6))
    masked = np.ma.masked_invalid(values)
    im = ax.imshow(masked, cmap="viridis_r", aspect="auto")
    ax.set_xticks(range(len(cols)), cols, rotation=25, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if np.isfinite(values[i, j]):
                ax.text(
                    j,
                    i,
                    fmt.format(values[i, j]),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if masked[i, j] > np.nanmedian(values) else "black",
                )
    fig.colorbar(im, ax=ax, label=label)
    if title:
        ax.set_title(title, fontsize=10)
    return save_figure(fig, out)
