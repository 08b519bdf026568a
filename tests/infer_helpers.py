"""What the vo-infer tests share: an untrained model saved as a run folder, and frames of a
camera moving past two textured planes (real parallax, so PSC-RANSAC finds the motion)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from pairvo.features.preset import load_feature_preset
from pairvo.models.feature_spec import PAIR_FEATURES, TOKEN_FEATURES, feature_spec
from pairvo.models.net import MotionNet, MotionNetConfig
from pairvo.models.train import save_model
from pairvo.models.windows import normalization_stats
from pairvo.pipelines.readers import open_input

FX, FY, CX, CY = 300.0, 300.0, 160.0, 120.0
#: the intrinsics options of vo-infer for the frames write_frames makes
INTRINSICS = ["--fx", str(FX), "--fy", str(FY), "--cx", str(CX), "--cy", str(CY)]


def save_untrained(
    run_dir: Path, preset: str = "orb", norm_from=None, fingerprint: str | None = None, camera: dict | None = None
) -> Path:
    """An untrained MotionNet as a run folder whose metadata names ``preset`` (what train-lstm writes)."""
    conf, chunk = load_feature_preset(preset)
    torch.manual_seed(0)
    net = MotionNet(MotionNetConfig(token_dim=len(TOKEN_FEATURES), pair_dim=len(PAIR_FEATURES))).eval()
    if norm_from is not None:  # as fit() does: statistics of the data the model sees
        net.set_normalization(**normalization_stats(norm_from))
    run_dir.mkdir(parents=True, exist_ok=True)
    save_model(
        run_dir / "model.pt",
        net,
        {
            "feature_spec": feature_spec(64, camera),
            "train_scenarios": ["kitti"],
            "feature_config": conf.to_dict(),
            "features_fingerprint": fingerprint or conf.fingerprint(chunk_frames=chunk),
        },
    )
    return run_dir


def write_frames(folder: Path, n: int = 10) -> Path:
    """``n`` 320×240 PNGs of a camera moving forward and right past two textured planes at 6 m
    and 14 m (real parallax, so PSC-RANSAC finds the motion), intrinsics FX FY CX CY."""
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur((rng.random((1200, 1200)) * 255).astype(np.float32), (0, 0), 2.0)
    texture = cv2.normalize(texture, None, 0, 255, cv2.NORM_MINMAX)
    v, u = np.mgrid[0:240, 0:320].astype(np.float32)
    near = u < 160 + 40 * np.sin(v / 40)
    depth = np.where(near, 6.0, 14.0)
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cz, cx = 0.25 * i, 0.04 * i  # camera centre after i frames (m)
        X = (u - CX) * (depth - cz) / FX + cx  # where each pixel's ray meets its plane
        Y = (v - CY) * (depth - cz) / FY
        mx = (X * 60 + 400 + np.where(near, 0, 300)).astype(np.float32)  # 60 texture px per metre
        my = (Y * 60 + 600).astype(np.float32)
        cv2.imwrite(str(folder / f"{i:06d}.png"), cv2.remap(texture, mx, my, cv2.INTER_LINEAR).astype(np.uint8))
    return folder


def folder_reader(path: Path):
    return open_input(path, fx=FX, fy=FY, cx=CX, cy=CY)


def write_video(path: Path, frames: Path) -> int:
    images = sorted(frames.glob("*.png"))
    first = cv2.imread(str(images[0]))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, first.shape[1::-1])
    assert writer.isOpened()
    for p in images:
        writer.write(cv2.imread(str(p)))
    writer.release()
    return len(images)
