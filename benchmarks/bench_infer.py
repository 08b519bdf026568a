"""Streaming inference benchmark (vo-infer) at the model's resolution → benchmarks/results/infer.json.

On one core (each configuration in a child process pinned with ``taskset -c 0`` where available,
OpenCV / torch / onnxruntime at one thread), on the real KITTI 06 clip (51 frames, 1226×370) read
as it is and resized by vo-infer's own rule (:meth:`pairvo.models.session.VOModel.frame_scale`) to the
model's training resolution (the renderer's 620×188 class: an exact ½, 613×185):

1. end-to-end frames/s of ``pairvo.pipelines.infer.infer`` (onnx backend, threads=1: read frame →
   resize → detect → match → PSC-RANSAC → model step → pose appended to a TUM file) for the ORB
   and SIFT presets, median of repeats, with the per-stage median ms;
2. beside it, in the same child and on the same resized frames, the bare OpenCV pipeline: read +
   resize, ``detectAndCompute`` (the preset's detector), brute-force 2-NN with the preset's ratio
   test, ``findEssentialMat`` (RANSAC, 0.999, 1 px) and ``recoverPose``; median of repeats;
3. peak memory of each child (VmHWM) and whether torch was imported there;
4. the LSTM step alone (``MotionNet.step`` vs the ONNX graph), median µs, 128 tokens per pair.

The model is the shipped ``all`` (models/pretrained/all) for the preset it was trained on when it
is there, else an untrained MotionNet whose metadata names the preset and the renderer's camera
(speed does not depend on the weights). Goals (issue 15): ORB ≥ 50 frames/s, SIFT ≥ 20 frames/s
end to end; still from issue 7: LSTM step ≤ 0.5 ms, onnx RSS ≤ 400 MB.
``--profile N``: also print each child's cProfile top N (cumulative) of one extra run.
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
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CLIP = ROOT.parent / "shared" / "data" / "kitti" / "06-clip"
TOKENS = 128
#: the renderer's camera (configs/synth/*.yaml: 1241×376 rendered, downscale 2): what the models train on
RENDER_CAMERA = {"fx": 359.428, "fy": 359.428, "cx": 303.3464, "cy": 92.35785, "width": 620, "height": 188}
GOALS = {"orb_fps": 50.0, "sift_fps": 20.0, "lstm_step_ms": 0.5, "onnx_rss_mb": 400.0}
#: the bare pipeline's RANSAC (OpenCV's defaults for findEssentialMat, at 1 px)
RANSAC_PROB, RANSAC_PX = 0.999, 1.0


def make_models(work: Path) -> dict[str, dict]:
    """Per preset: {"torch": run folder, "onnx": .onnx, "source": shipped | untrained}."""
    import torch

    from pairvo.features.pair import FeatureConfig
    from pairvo.features.preset import load_feature_preset
    from pairvo.models.export import export_onnx
    from pairvo.models.feature_spec import PAIR_FEATURES, TOKEN_FEATURES, feature_spec
    from pairvo.models.net import MotionNet, MotionNetConfig
    from pairvo.models.pretrained import shipped_dir, shipped_names
    from pairvo.models.train import load_model, save_model

    out: dict[str, dict] = {}
    if "all" in shipped_names():
        folder = shipped_dir("all")
        meta = load_model(folder)[1]
        name = FeatureConfig.from_dict(meta["feature_config"]).name
        out[name] = {"torch": folder, "onnx": folder / "model.onnx", "source": "shipped all"}
    for preset in ("orb", "sift"):
        if preset in out:
            continue
        conf, chunk = load_feature_preset(preset)
        torch.manual_seed(0)
        net = MotionNet(MotionNetConfig(token_dim=len(TOKEN_FEATURES), pair_dim=len(PAIR_FEATURES))).eval()
        run = work / f"run-{preset}"
        run.mkdir()
        save_model(
            run / "model.pt",
            net,
            {
                "feature_spec": feature_spec(TOKENS, RENDER_CAMERA),
                "feature_config": conf.to_dict(),
                "features_fingerprint": conf.fingerprint(chunk_frames=chunk),
            },
        )
        out[preset] = {"torch": run, "onnx": export_onnx(run, work / f"{preset}.onnx"), "source": "untrained"}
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


def bare_opencv(reader, conf) -> tuple[float, dict[str, float], int]:
    """One pass of the bare OpenCV pipeline over ``reader`` (the resized frames) with ``conf``'s
    detector and ratio → (frames/s, median ms per stage, pairs with a pose)."""
    import cv2
    import numpy as np

    from pairvo.features.detect import make_detector

    detector = make_detector(conf.detect)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING if conf.detect.detector.binary else cv2.NORM_L2)
    K = reader.intrinsics.K
    stages: dict[str, list[float]] = {"read": [], "detect": [], "match": [], "essential": []}
    prev, posed = None, 0
    t_start = time.perf_counter()
    for i in range(len(reader)):
        t0 = time.perf_counter()
        img = reader.read_image(i)
        t1 = time.perf_counter()
        kps, desc = detector.detectAndCompute(img, None)
        t2 = time.perf_counter()
        stages["read"].append(t1 - t0)
        stages["detect"].append(t2 - t1)
        if prev is not None and desc is not None and prev[1] is not None:
            knn = matcher.knnMatch(prev[1], desc, k=2)
            good = [m[0] for m in knn if len(m) == 2 and m[0].distance < conf.match.ratio * m[1].distance]
            p0 = np.array([prev[0][m.queryIdx].pt for m in good], np.float64).reshape(-1, 2)
            p1 = np.array([kps[m.trainIdx].pt for m in good], np.float64).reshape(-1, 2)
            t3 = time.perf_counter()
            if len(good) >= 5:
                E, inl = cv2.findEssentialMat(p0, p1, K, cv2.RANSAC, RANSAC_PROB, RANSAC_PX)
                if E is not None and E.shape == (3, 3):
                    cv2.recoverPose(E, p0, p1, K, mask=inl)
                    posed += 1
            t4 = time.perf_counter()
            stages["match"].append(t3 - t2)
            stages["essential"].append(t4 - t3)
        prev = (kps, desc)
    fps = len(reader) / (time.perf_counter() - t_start)
    return fps, {k: 1e3 * statistics.median(v) for k, v in stages.items() if v}, posed


def child(args: argparse.Namespace) -> None:
    """One preset: repeated end-to-end vo-infer runs (onnx) and the bare OpenCV pipeline, interleaved."""
    import cv2

    from pairvo.pipelines.common.streaming import open_stream
    from pairvo.pipelines.infer import infer
    from pairvo.pipelines.readers import open_input

    cv2.setNumThreads(1)
    source = f"kitti:{CLIP}"
    # warm-up (imports, first-call allocations) on a few frames, not counted
    infer(args.model, open_input(source), Path(args.out), "tum", "onnx", threads=1, progress=False, max_frames=5)
    inner = open_input(source)
    stream = open_stream(args.model, inner, "onnx")  # the frames vo-infer's own rule gives the model
    vo, resized = stream.vo, stream.reader
    bare_opencv(resized, vo.conf)
    runs, bare = [], []
    for _ in range(args.repeats):  # interleaved, so a change in the machine's load hits both alike
        runs.append(infer(args.model, open_input(source), Path(args.out), "tum", "onnx", threads=1, progress=False))
        bare.append(bare_opencv(resized, vo.conf))
    if args.profile:
        import cProfile
        import io
        import pstats

        prof = cProfile.Profile()
        prof.enable()
        infer(args.model, open_input(source), Path(args.out), "tum", "onnx", threads=1, progress=False)
        prof.disable()
        text = io.StringIO()
        pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(args.profile)
        print(text.getvalue(), file=sys.stderr)
    i_mid = sorted(range(len(bare)), key=lambda k: bare[k][0])[len(bare) // 2]
    print(
        json.dumps(
            {
                "frames": runs[0].n_poses,
                "input_size": [inner.intrinsics.width, inner.intrinsics.height],
                "frame_size": list(runs[0].frame_size),
                "scale": runs[0].scale,
                "fps": statistics.median(r.fps for r in runs),
                "fps_runs": [r.fps for r in runs],
                "stage_median_ms": {
                    s: statistics.median(r.stage_ms()[s]["median"] for r in runs) for s in runs[0].stage_ms()
                },
                "status": runs[0].status,
                "bare_opencv_fps": statistics.median(b[0] for b in bare),
                "bare_opencv_fps_runs": [b[0] for b in bare],
                "bare_opencv_stage_median_ms": bare[i_mid][1],
                "bare_opencv_pairs_posed": bare[i_mid][2],
                "peak_rss_mb": peak_rss_mb(),
                "torch_imported": "torch" in sys.modules,
                "lightning_imported": "lightning" in sys.modules,
            }
        )
    )


def lstm_step(models: dict, steps: int = 2000) -> dict:
    """Median µs of one LSTM step (a full pair: token encoder + LSTM + head) per backend, one thread."""
    import numpy as np
    import torch

    from pairvo.models.export import example_inputs
    from pairvo.models.onnx_runtime import OnnxMotionModel
    from pairvo.models.train import load_model

    torch.set_num_threads(1)
    net, _ = load_model(models["torch"])
    onnx_model = OnnxMotionModel(models["onnx"], threads=1)
    x = example_inputs(net, TOKENS, 1, 1, seed=0)
    tokens, mask, pairs = (x[k][0, 0] for k in ("tokens", "mask", "pairs"))
    t_tokens, t_mask, t_pairs = (torch.from_numpy(a) for a in (tokens, mask, pairs))

    def time_steps(fn) -> float:
        for _ in range(100):
            fn()
        samples = []
        for _ in range(steps):
            t0 = time.perf_counter()
            fn()
            samples.append(time.perf_counter() - t0)
        return 1e6 * statistics.median(samples)

    state: dict[str, Any] = {"t": None, "o": None}

    def torch_step():
        _, state["t"] = net.step(t_tokens, t_mask, t_pairs, state["t"])

    def onnx_step():
        _, state["o"] = onnx_model.step(tokens, mask, pairs, state["o"])

    t_us, o_us = time_steps(torch_step), time_steps(onnx_step)
    diff = float(np.abs(onnx_model.step(tokens, mask, pairs)[0] - net.step(t_tokens, t_mask, t_pairs)[0].numpy()).max())
    return {"tokens_per_pair": TOKENS, "torch_us": t_us, "onnx_us": o_us, "max_abs_diff": diff}


def run_baseline(rev: str, repeats: int) -> dict:
    """``rev``'s own bench_infer, run from ``git archive`` of it (its code, its shipped models, the
    same real clip through a ``shared`` link beside it) → its ``end_to_end`` section."""
    with tempfile.TemporaryDirectory(prefix="bench-infer-baseline-") as tmp:
        tree = Path(tmp) / "pairvo"
        tree.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive.stdout, check=True)
        (Path(tmp) / "shared").symlink_to(ROOT.parent / "shared")
        # the rev's code under the one import name too (pairvo.core -> its core/ …), as a regular package
        # found on PYTHONPATH before this checkout's editable install could stand in for it; a rev from
        # before the rename imports its top-level names from the tree itself
        links = Path(tmp) / "import" / "pairvo"
        links.mkdir(parents=True)
        (links / "__init__.py").write_text("")
        for package in ("core", "configs", "features", "models", "pipelines"):
            (links / package).symlink_to(tree / package)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree), str(links.parent)])}
        cmd = [sys.executable, str(tree / "benchmarks" / "bench_infer.py"), "--repeats", str(repeats)]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tree)
        if proc.returncode:
            raise RuntimeError(f"the baseline {rev}'s bench_infer failed:\n{proc.stderr[-3000:]}")
        print(f"baseline {rev}:", proc.stdout.strip().splitlines()[:2], flush=True)
        return json.loads((tree / "benchmarks" / "results" / "infer.json").read_text())["end_to_end"]


def baseline_summary(rev: str, runs: list[dict], e2e: dict) -> dict:
    """Per preset: the baseline's frames/s (median over its runs' repeats, before and after
    today's), today's, and today's over the baseline."""
    out: dict[str, Any] = {"revision": rev}
    for key, today in e2e.items():
        fps = [f for run in runs for f in run[key]["fps_runs"]]
        names = runs[0][key]["stage_median_ms"]
        stages = {s: statistics.median(run[key]["stage_median_ms"][s] for run in runs) for s in names}
        bare = [f for run in runs for f in run[key]["bare_opencv_fps_runs"]]
        out[key] = {
            "baseline_fps": statistics.median(fps),
            "baseline_fps_runs": fps,
            "baseline_stage_median_ms": stages,
            "fps": today["fps"],
            "fps_ratio": today["fps"] / statistics.median(fps),
            # the same bare OpenCV pipeline runs beside each: over it, the machine's load cancels out
            "baseline_bare_opencv_fps": statistics.median(bare),
            "fps_over_bare_ratio": (today["fps"] / today["bare_opencv_fps"])
            / (statistics.median(fps) / statistics.median(bare)),
        }
        print(f"{key}: {today['fps']:.1f} frames/s against {rev}'s {statistics.median(fps):.1f}", flush=True)
    return out


def load_average() -> list[float] | None:
    """The machine's 1/5/15-minute load average (the benchmark shares its cores), where known."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--profile", type=int, default=0, metavar="N", help="print cProfile's top N of one run")
    p.add_argument(
        "--baseline",
        metavar="REV",
        help="also run this git revision's own bench_infer (its code and shipped models, exported to a "
        "temporary folder) before and after today's, and give today's frames/s over it",
    )
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    for k in ("model", "out"):
        p.add_argument(f"--{k}", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        return child(args)

    from benchmarks.common import write_results

    if not CLIP.is_dir():
        raise SystemExit(f"{CLIP} is absent: the benchmark needs the real KITTI clip")
    pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    load_before = load_average()
    baseline_runs = [run_baseline(args.baseline, args.repeats)] if args.baseline else []
    with tempfile.TemporaryDirectory(prefix="bench-infer-") as tmp:
        work = Path(tmp)
        models = make_models(work)
        e2e = {}
        for preset in ("orb", "sift"):
            cmd = [*pin, sys.executable, str(Path(__file__).resolve()), "--child", "--repeats", str(args.repeats)]
            cmd += ["--model", str(models[preset]["onnx"]), "--out", str(work / f"{preset}.txt")]
            cmd += ["--profile", str(args.profile)]
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
            if proc.returncode:
                raise RuntimeError(f"{preset} child failed:\n{proc.stderr[-3000:]}")
            if args.profile:
                print(proc.stderr, file=sys.stderr)
            e2e[f"{preset}/onnx"] = res = json.loads(proc.stdout.strip().splitlines()[-1])
            res["model"] = models[preset]["source"]
            print(
                f"{preset:>4} onnx at {res['frame_size'][0]}x{res['frame_size'][1]}: {res['fps']:6.1f} frames/s "
                f"end to end, bare OpenCV {res['bare_opencv_fps']:6.1f}; peak RSS {res['peak_rss_mb']:.0f} MB; "
                f"stages {json.dumps({k: round(v, 2) for k, v in res['stage_median_ms'].items()})}; bare "
                f"{json.dumps({k: round(v, 2) for k, v in res['bare_opencv_stage_median_ms'].items()})}",
                flush=True,
            )
        step = lstm_step(models["orb"])
        print(f"LSTM step: torch {step['torch_us']:.0f} µs, onnx {step['onnx_us']:.0f} µs", flush=True)
    if args.baseline:  # before and after today's, so a drift of the machine's load hits both alike
        baseline_runs.append(run_baseline(args.baseline, args.repeats))
    onnx_rss = max(r["peak_rss_mb"] for r in e2e.values())
    checks = {
        "orb_fps": {"goal": GOALS["orb_fps"], "onnx": e2e["orb/onnx"]["fps"]},
        "sift_fps": {"goal": GOALS["sift_fps"], "onnx": e2e["sift/onnx"]["fps"]},
        "lstm_step_ms": {"goal": GOALS["lstm_step_ms"], "torch": step["torch_us"] / 1e3, "onnx": step["onnx_us"] / 1e3},
        "onnx_rss_mb": {"goal": GOALS["onnx_rss_mb"], "onnx": onnx_rss},
    }
    met = {
        "orb_fps": checks["orb_fps"]["onnx"] >= GOALS["orb_fps"],
        "sift_fps": checks["sift_fps"]["onnx"] >= GOALS["sift_fps"],
        "lstm_step_ms": min(step["torch_us"], step["onnx_us"]) / 1e3 <= GOALS["lstm_step_ms"],
        "onnx_rss_mb": onnx_rss <= GOALS["onnx_rss_mb"],
    }
    for name, ok in met.items():
        checks[name]["status"] = "met" if ok else "missed"
    write_results(
        "infer",
        {
            "setup": {
                "clip": "KITTI 06 (real), 51 frames, 1226x370, resized by vo-infer's rule to the model's "
                f"training width {RENDER_CAMERA['width']} px (exact 1/2: 613x185)",
                "cores": "one (taskset -c 0)" if pin else "threads limited to 1 (no taskset)",
                "threads": {"opencv": 1, "onnxruntime_intra_op": 1, "OMP_NUM_THREADS": 1},
                "backend": "onnx",
                "repeats": args.repeats,
                "statistic": "median of repeats (after a 5-frame warm-up); vo-infer and bare OpenCV interleaved",
                "models": {p: m["source"] for p, m in models.items()},
                "baseline": "bare_opencv: read + resize, detectAndCompute (the preset's detector), brute-force "
                "2-NN + the preset's ratio test, findEssentialMat (RANSAC 0.999, 1 px) + recoverPose, same child",
                "load_average": {"before": load_before, "after": load_average()},
            },
            "end_to_end": e2e,
            **({"baseline": baseline_summary(args.baseline, baseline_runs, e2e)} if args.baseline else {}),
            "lstm_step": step,
            "goals": checks,
            "goals_met": met,
        },
    )


if __name__ == "__main__":
    main()
