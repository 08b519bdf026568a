"""Streaming inference benchmark (vo-infer) → benchmarks/results/infer.json.

On one core (each run in a child process pinned with ``taskset -c 0`` where available, and
OpenCV / torch / onnxruntime at one thread), on the real KITTI 06 clip (51 frames, 1226×370)
resized to 1241×376 with the intrinsics scaled to match:

1. end-to-end frames/s of ``pipelines.infer.infer`` (decode → features → LSTM step → pose
   appended to a TUM file) for the ORB and SIFT presets and both backends, median of repeats,
   with the per-stage median ms; baseline in the same child: the feature stage alone
   (``PairStream`` over the same frames, no model, no output);
2. peak memory (RSS high-water mark, /proc/self/status VmHWM, in the child) of each backend's child, and whether
   torch was imported by the onnx one;
3. the LSTM step alone (``MotionNet.step`` vs the ONNX graph on onnxruntime), median µs over
   many steps, at the default token budget (128 tokens per pair).

The models are untrained MotionNets (speed does not depend on the weights).
Goals (issue 7): ORB ≥ 20 frames/s, SIFT ≥ 5 frames/s, LSTM step ≤ 0.5 ms, onnx RSS ≤ 400 MB.
Run under the shared lock: flock /tmp/pairvo-bench.lock .venv/bin/python benchmarks/bench_infer.py
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CLIP = ROOT.parent / "shared" / "data" / "kitti" / "06-clip"
SIZE = (1241, 376)
TOKENS = 128
GOALS = {"orb_fps": 20.0, "sift_fps": 5.0, "lstm_step_ms": 0.5, "onnx_rss_mb": 400.0}


def prepare(work: Path) -> tuple[Path, Path]:
    """The clip resized to SIZE (PNG folder) and its scaled intrinsics as 'fx fy cx cy'."""
    import cv2

    from pipelines.readers import open_sequence

    reader = open_sequence(f"kitti:{CLIP}")
    k = reader.intrinsics
    sx, sy = SIZE[0] / k.width, SIZE[1] / k.height
    folder = work / "frames"
    folder.mkdir()
    for i in range(len(reader)):
        cv2.imwrite(str(folder / f"{i:06d}.png"), cv2.resize(reader.read_image(i), SIZE, interpolation=cv2.INTER_AREA))
    calib = work / "calib.txt"
    # pixel-centre convention, as CameraIntrinsics.scaled
    calib.write_text(f"{k.fx * sx} {k.fy * sy} {(k.cx + 0.5) * sx - 0.5} {(k.cy + 0.5) * sy - 0.5}\n")
    return folder, calib


def make_models(work: Path) -> dict[str, dict[str, Path]]:
    """Per preset: an untrained run folder (metadata naming the preset) and its ONNX export."""
    import torch

    from features.preset import load_preset
    from models.export import export_onnx
    from models.feature_spec import PAIR_FEATURES, TOKEN_FEATURES, feature_spec
    from models.net import MotionNet, MotionNetConfig
    from models.train import save_model

    out = {}
    for preset in ("orb", "sift"):
        conf, chunk = load_preset(preset)
        torch.manual_seed(0)
        net = MotionNet(MotionNetConfig(token_dim=len(TOKEN_FEATURES), pair_dim=len(PAIR_FEATURES))).eval()
        run = work / f"run-{preset}"
        run.mkdir()
        save_model(
            run / "model.pt",
            net,
            {
                "feature_spec": feature_spec(TOKENS),
                "feature_config": conf.to_dict(),
                "features_fingerprint": conf.fingerprint(chunk_frames=chunk),
            },
        )
        out[preset] = {"torch": run, "onnx": export_onnx(run, work / f"{preset}.onnx")}
    return out


def peak_rss_mb() -> float:
    """This process's own peak RSS. VmHWM restarts at exec; ``ru_maxrss`` does not — a child forked
    from a parent holding torch would report the parent's high-water mark."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child(args: argparse.Namespace) -> None:
    """One (preset, backend) configuration: repeated end-to-end runs + the feature-stage baseline."""
    import cv2

    from features.pair import PairStream
    from pipelines.infer import infer
    from pipelines.readers import open_input

    cv2.setNumThreads(1)
    reader = open_input(args.frames, calib=args.calib)
    # warm-up (imports, first-call allocations) on a few frames, not counted
    infer(args.model, reader, Path(args.out), "tum", args.backend, threads=1, progress=False, max_frames=5)
    runs = [
        infer(args.model, reader, Path(args.out), "tum", args.backend, threads=1, progress=False)
        for _ in range(args.repeats)
    ]
    fps = statistics.median(r.fps for r in runs)
    stage = {s: statistics.median(r.stage_ms()[s]["median"] for r in runs) for s in runs[0].stage_ms()}

    from models.session import resolve_feature_config

    conf = resolve_feature_config(runs[0].meta)
    base = []
    for _ in range(args.repeats if args.backend == "torch" else 0):  # backend-independent: measured once
        stream = PairStream(reader.intrinsics.K, conf)
        t0 = time.perf_counter()
        for i in range(len(reader)):
            stream.push(reader.read_image(i), i, float(reader.timestamps[i]))
        base.append(len(reader) / (time.perf_counter() - t0))
    print(
        json.dumps(
            {
                "frames": runs[0].n_poses,
                "frame_size": list(runs[0].frame_size),
                "fps": fps,
                "fps_runs": [r.fps for r in runs],
                "stage_median_ms": stage,
                "status": runs[0].status,
                "features_only_fps": statistics.median(base) if base else None,
                "peak_rss_mb": peak_rss_mb(),
                "torch_imported": "torch" in sys.modules,
                "lightning_imported": "lightning" in sys.modules,
            }
        )
    )


def lstm_step(models: dict[str, Path], steps: int = 2000) -> dict:
    """Median µs of one LSTM step (a full pair: token encoder + LSTM + head) per backend, one thread."""
    import numpy as np
    import torch

    from models.export import example_inputs
    from models.onnx_runtime import OnnxMotionModel
    from models.train import load_model

    torch.set_num_threads(1)
    net, _ = load_model(models["torch"])
    onnx_model = OnnxMotionModel(models["onnx"], threads=1)
    x = example_inputs(net, TOKENS, 1, 1, seed=0)
    args = [x[k][0, 0] for k in ("tokens", "mask", "pairs")]
    targs = [torch.from_numpy(a) for a in args]

    def time_steps(fn) -> float:
        for _ in range(100):
            fn()
        samples = []
        for _ in range(steps):
            t0 = time.perf_counter()
            fn()
            samples.append(time.perf_counter() - t0)
        return 1e6 * statistics.median(samples)

    state = {"t": None, "o": None}

    def torch_step():
        _, state["t"] = net.step(*targs, state["t"])

    def onnx_step():
        _, state["o"] = onnx_model.step(*args, state["o"])

    t_us, o_us = time_steps(torch_step), time_steps(onnx_step)
    diff = float(np.abs(onnx_model.step(*args)[0] - net.step(*targs)[0].numpy()).max())
    return {
        "tokens_per_pair": TOKENS,
        "torch_us": t_us,
        "onnx_us": o_us,
        "onnx_over_torch": o_us / t_us,
        "max_abs_diff": diff,
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    for k in ("model", "frames", "calib", "out", "backend"):
        p.add_argument(f"--{k}", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        return child(args)

    from benchmarks.common import write_results

    if not CLIP.is_dir():
        raise SystemExit(f"{CLIP} is absent: the benchmark needs the real KITTI clip")
    pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory(prefix="bench-infer-") as tmp:
        work = Path(tmp)
        frames, calib = prepare(work)
        models = make_models(work)
        e2e = {}
        for preset in ("orb", "sift"):
            for backend in ("torch", "onnx"):
                cmd = pin + [
                    sys.executable,
                    str(Path(__file__).resolve()),
                    "--child",
                    "--repeats",
                    str(args.repeats),
                    "--model",
                    str(models[preset][backend]),
                    "--frames",
                    str(frames),
                    "--calib",
                    str(calib),
                    "--out",
                    str(work / f"{preset}-{backend}.txt"),
                    "--backend",
                    backend,
                ]
                proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
                if proc.returncode:
                    raise RuntimeError(f"{preset}/{backend} child failed:\n{proc.stderr[-3000:]}")
                e2e[f"{preset}/{backend}"] = res = json.loads(proc.stdout.strip().splitlines()[-1])
                print(
                    f"{preset:>4} {backend:>5}: {res['fps']:6.1f} frames/s end to end (features alone "
                    f"{res['features_only_fps']}), peak RSS {res['peak_rss_mb']:.0f} MB, "
                    f"stages {json.dumps({k: round(v, 2) for k, v in res['stage_median_ms'].items()})}",
                    flush=True,
                )
        step = lstm_step(models["orb"])
        print(f"LSTM step: torch {step['torch_us']:.0f} µs, onnx {step['onnx_us']:.0f} µs", flush=True)
    onnx_rss = max(e2e["orb/onnx"]["peak_rss_mb"], e2e["sift/onnx"]["peak_rss_mb"])
    best_step_ms = min(step["torch_us"], step["onnx_us"]) / 1e3
    checks = {
        "orb_fps": {"goal": GOALS["orb_fps"], "torch": e2e["orb/torch"]["fps"], "onnx": e2e["orb/onnx"]["fps"]},
        "sift_fps": {"goal": GOALS["sift_fps"], "torch": e2e["sift/torch"]["fps"], "onnx": e2e["sift/onnx"]["fps"]},
        "lstm_step_ms": {"goal": GOALS["lstm_step_ms"], "torch": step["torch_us"] / 1e3, "onnx": step["onnx_us"] / 1e3},
        "onnx_rss_mb": {"goal": GOALS["onnx_rss_mb"], "onnx": onnx_rss},
    }
    met = {
        "orb_fps": max(checks["orb_fps"]["torch"], checks["orb_fps"]["onnx"]) >= GOALS["orb_fps"],
        "sift_fps": max(checks["sift_fps"]["torch"], checks["sift_fps"]["onnx"]) >= GOALS["sift_fps"],
        "lstm_step_ms": best_step_ms <= GOALS["lstm_step_ms"],
        "onnx_rss_mb": onnx_rss <= GOALS["onnx_rss_mb"],
    }
    write_results(
        "infer",
        {
            "setup": {
                "clip": "KITTI 06 (real), 51 frames, resized 1226x370 -> 1241x376, intrinsics scaled",
                "cores": "one (taskset -c 0)" if pin else "threads limited to 1 (no taskset)",
                "threads": {"opencv": 1, "torch": 1, "onnxruntime_intra_op": 1, "OMP_NUM_THREADS": 1},
                "repeats": args.repeats,
                "statistic": "median of repeats (after a 5-frame warm-up)",
                "models": f"untrained MotionNet, default size, {TOKENS} tokens per pair",
                "baseline": (
                    "features_only_fps: PairStream alone over the same frames, in the torch child of each preset"
                ),
            },
            "end_to_end": e2e,
            "lstm_step": step,
            "goals": checks,
            "goals_met": met,
        },
    )


if __name__ == "__main__":
    main()
