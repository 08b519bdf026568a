"""The shipped models on the real dev clips made into footage of other kinds — derived from real data.

Writes benchmarks/results/derived_real.json. Each real KITTI clip (06 and 01, 51 frames) is
turned into what other cameras and recorders deliver, and streamed through vo-infer's path
(:func:`pairvo.pipelines.corpus.ship.stream_scored`: onnx, one thread, frames brought to the model's
resolution) with the shipped ``all`` model and ``open_road`` (the untrained model: the tracked road
rule), against the clip's own ground truth:

- ``recorded``: the clip as it is (the baseline, same run);
- ``crop_16x9``: the centre cut to 16:9 (658×370 / 668×376 px, a 50° field of view against the
  clip's 82°), the camera matrix moved with it: another lens and aspect than the models were
  trained on;
- ``jpeg_q25``: every frame through JPEG at quality 25 (a cheap camera's or a stream's blocks);
- ``dropped_30pct``: 30 % of the frames (not the first or last) dropped at random, the
  timestamps of the rest kept: a recorder that loses frames;
- ``standstill``: frame 20 held for 15 more frames (1.5 s) with fresh sensor noise (σ = 2 grey
  levels, on every frame of the clip), the ground truth held with it: a stop, then the same motion
  again. Also ``standing_m`` (how far the pose moved while the camera stood) and ``after_ratio``
  (the mean estimated / true step over the 10 pairs after the stand, against the same frames'
  ratio in ``recorded``);
- ``mp4_video``: the clip encoded as an MP4 (OpenCV's ``mp4v``, 10 frames/s) and read as a video
  with ``--calib``: the video path a dashcam file takes.

Drift: the final position error with the estimate anchored at the first true pose, no alignment,
in % of the distance travelled. Camera height 1.65 m (KITTI's).
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import SHARED_DATA, parse_no_options, write_results

CLIPS = {"06": SHARED_DATA / "kitti" / "06-clip", "01": SHARED_DATA / "kitti" / "01-clip"}
MODELS = ("all", "open_road")
HEIGHT = 1.65
STAND_AT, STAND_FRAMES, STAND_NOISE = 20, 15, 2.0  # frame held, extra frames (10 Hz), grey levels
AFTER_PAIRS = 10


def derive(clip: Path, kind: str, out: Path) -> Path:
    """The clip as footage of ``kind`` (see the docstring), written to ``out`` in KITTI's layout
    (:func:`pairvo.pipelines.report.derived.write_kitti_layout`)."""
    from pairvo.pipelines.readers import KittiReader
    from pairvo.pipelines.report.derived import write_kitti_layout

    reader = KittiReader(clip)
    frames = [reader.read_image(i) for i in range(len(reader))]
    poses, times, K = np.asarray(reader.poses), np.asarray(reader.timestamps), reader.intrinsics.K.copy()
    order = np.arange(len(frames))
    if kind == "crop_16x9":
        H, W = frames[0].shape
        w = int(round(H * 16 / 9))
        x0 = (W - w) // 2
        frames = [f[:, x0 : x0 + w] for f in frames]
        K[0, 2] -= x0
    elif kind == "jpeg_q25":
        q25 = [cv2.IMWRITE_JPEG_QUALITY, 25]
        frames = [cv2.imdecode(cv2.imencode(".jpg", f, q25)[1], cv2.IMREAD_GRAYSCALE) for f in frames]
    elif kind == "dropped_30pct":
        rng = np.random.default_rng(1)
        inner = np.arange(1, len(frames) - 1)
        order = np.r_[0, np.sort(rng.choice(inner, int(0.7 * len(inner)), replace=False)), len(frames) - 1]
    elif kind == "standstill":
        order = np.r_[np.arange(STAND_AT + 1), np.full(STAND_FRAMES, STAND_AT), np.arange(STAND_AT + 1, len(frames))]
        rng = np.random.default_rng(0)
        noisy = [
            np.clip(frames[i].astype(np.float32) + rng.normal(0, STAND_NOISE, frames[i].shape), 0, 255).astype(np.uint8)
            for i in order
        ]
        return write_kitti_layout(out, noisy, K, np.arange(len(order)) * 0.1, poses[order])
    elif kind != "recorded":
        raise ValueError(f"unknown kind {kind!r}")
    return write_kitti_layout(out, [frames[i] for i in order], K, times[order], poses[order])


def _video(folder: Path, out: Path) -> Path:
    """The frames of a KITTI-layout ``folder`` as an MP4 at 10 frames/s."""
    paths = sorted((folder / "image_0").glob("*.png"))
    first = cv2.imread(str(paths[0]))
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (first.shape[1], first.shape[0]))
    for p in paths:
        writer.write(cv2.imread(str(p)))
    writer.release()
    return out


def _gt(folder: Path) -> np.ndarray:
    """The true camera-to-world poses (N, 4, 4) of a KITTI-layout ``folder``."""
    from pairvo.pipelines.readers import KittiReader

    return np.asarray(KittiReader(folder).poses, np.float64)


def run_kind(clip: Path, kind: str, work: Path) -> dict:
    from pairvo.pipelines.corpus.ship import stream_scored
    from pairvo.pipelines.readers import open_input

    # the video is the recorded folder's frames: that folder (KINDS' first) is encoded, once
    source = "recorded" if kind == "mp4_video" else kind
    folder = work / f"{clip.name}-{source}"
    if not folder.is_dir():
        derive(clip, source, folder)
    gt = _gt(folder)
    video = _video(folder, work / f"{clip.name}.mp4") if kind == "mp4_video" else None
    out: dict = {}
    for name in MODELS:
        if video is not None:
            reader = open_input(str(video), calib=folder / "calib.txt", fps=10.0)
        else:
            reader = open_input(f"kitti:{folder}")
        figures, est = stream_scored(ROOT / "models" / "pretrained" / name, reader, gt, HEIGHT)
        steps = np.linalg.norm(np.diff(est[:, :3, 3], axis=0), axis=1)
        true = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
        figures["n_frames"] = len(gt)
        if kind == "standstill":
            standing = true < 1e-6
            after = slice(STAND_AT + STAND_FRAMES, STAND_AT + STAND_FRAMES + AFTER_PAIRS)
            figures["standing_pairs"] = int(standing.sum())
            figures["standing_m"] = float(steps[standing].sum())
            figures["after_ratio"] = float(np.mean(steps[after] / true[after]))
        figures["steps_m"] = [round(float(s), 4) for s in steps]
        out[name] = figures
    return out


KINDS = ("recorded", "crop_16x9", "jpeg_q25", "dropped_30pct", "standstill", "mp4_video")


def main() -> dict:
    t0 = time.perf_counter()
    results: dict = {"clips": {}, "models": list(MODELS), "kinds": list(KINDS)}
    work = Path(tempfile.mkdtemp(prefix="pairvo-derived-real-"))
    try:
        for key, clip in CLIPS.items():
            if not clip.is_dir():
                print(f"skipping {clip}: not there (../shared/data)")
                continue
            per = {kind: run_kind(clip, kind, work) for kind in KINDS}
            for name in MODELS:  # the same frames' ratio in the recorded run, for the standstill's
                rec = np.array(per["recorded"][name]["steps_m"])
                true = np.linalg.norm(np.diff(_gt(clip)[:, :3, 3], axis=0), axis=1)
                after = slice(STAND_AT, STAND_AT + AFTER_PAIRS)
                per["standstill"][name]["recorded_ratio"] = float(np.mean(rec[after] / true[after]))
            results["clips"][key] = per
    finally:
        shutil.rmtree(work, ignore_errors=True)
    results["seconds"] = time.perf_counter() - t0
    write_results("derived_real", results)
    for key, per in results["clips"].items():
        for kind in KINDS:
            row = " ".join(f"{n} {per[kind][n]['drift_pct']:.2f} %" for n in MODELS)
            extra = ""
            if kind == "standstill":
                s = per[kind]["all"]
                extra = (
                    f" (all: {s['standing_m']:.3f} m while standing; step ratio after "
                    f"{s['after_ratio']:.3f}, recorded {s['recorded_ratio']:.3f})"
                )
            print(f"{key} {kind:14s} {row}{extra}")
    print(json.dumps({"seconds": round(results["seconds"], 1)}))
    return results


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
