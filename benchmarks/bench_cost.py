"""Cost per method on one core → benchmarks/results/cost.json (issue 16: the seed's remark that
stacked networks are expensive on its platform).

Every method of the scenario report, as the demo's report trains it on `all` (reused by
fingerprint from ``outputs/demo``; run ``make demo`` first): parameters and multiply-accumulates
per pair (``pairvo.pipelines.report.methods.method_cost``: each method's ``cost()``), the training wall time its
fit recorded, and the CPU time per frame **on one core** (the process pinned to CPU 0, one torch
and one OpenCV thread): the method's own prediction on the real KITTI 06 clip's 50 pairs (median
of 3 passes), plus, for the methods that read matched pairs, the streaming feature stage
(``pairvo.features.pair.PairStream``, the dataset's preset, decoding excluded; median of 3 passes) —
pairvo's own total. Real data (the clip); the models learned from rendered data.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import median_seconds, parse_no_options, write_results

DEMO = ROOT / "outputs" / "demo"
REPEATS = 3


def _one_core() -> None:
    import cv2
    import torch

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    torch.set_num_threads(1)
    cv2.setNumThreads(1)


def _median_ms_per_frame(fn, frames: int) -> float:
    return 1e3 * median_seconds(fn, REPEATS, warmup=1) / max(frames, 1)


def main() -> dict:
    if not (DEMO / "features" / "_manifest.json").is_file():
        raise FileNotFoundError(f"{DEMO}: run `make demo` first")
    _one_core()
    from pairvo.features.pair import FeatureConfig
    from pairvo.features.pair_tables import read_manifest
    from pairvo.pipelines.baselines import load_baseline_sequences
    from pairvo.pipelines.readers import open_sequence
    from pairvo.pipelines.report.config import load_report_config
    from pairvo.pipelines.report.illumination import stream_results
    from pairvo.pipelines.report.methods import (
        LstmMethod,
        fit_baselines_for,
        method_cost,
        shipped_method_for,
        train_lstm_for,
    )

    conf = dataclasses.replace(load_report_config("report", base=ROOT), features=DEMO / "features", runs=DEMO / "runs")
    features, runs = DEMO / "features", DEMO / "runs"
    manifest = read_manifest(features)
    methods = fit_baselines_for(conf, "all", features, runs)
    methods["pairvo_lstm"] = LstmMethod(train_lstm_for(conf, "all", features, runs))
    if "pairvo_shipped" in conf.methods:  # loaded as the report loads it ({} when it does not fit the data)
        methods.update(shipped_method_for(conf, "all", []))
    real_set = conf.real.real_sets[0]  # the report's first real clip (KITTI 06), as the demo extracted it
    seq = load_baseline_sequences(features, [real_set], "test", 128, camera_height_m=1.65)[0]
    pairs = len(seq.tensors)

    reader = open_sequence(seq.source)
    images = [reader.try_read_image(i)[0] for i in range(len(reader))]
    fconf = FeatureConfig.from_dict(manifest["config"])
    stamps, K = np.asarray(reader.timestamps, np.float64), reader.intrinsics.K
    feature_ms = _median_ms_per_frame(
        lambda: stream_results(images, [None] * len(images), stamps, K, fconf), len(images)
    )
    out: dict = {
        "data": f"real KITTI 06 clip as the report reads it ({pairs} pairs, "
        f"{reader.intrinsics.width}x{reader.intrinsics.height})",
        "setup": "one core (CPU affinity 0), torch and OpenCV one thread each; median of "
        f"{REPEATS} passes; models: the demo report's `all` ones",
        "feature_stage_ms_per_frame": feature_ms,
        "feature_preset": fconf.name,
        "methods": {},
    }
    for name in (m for m in conf.methods if m in methods):
        method = methods[name]
        ms = _median_ms_per_frame(lambda method=method: method.predict(seq), pairs)
        c = method_cost(name, method)
        uses = bool(c.get("uses_feature_stage"))
        out["methods"][name] = {
            **c,
            "prediction_ms_per_frame": ms,
            "total_ms_per_frame": ms + (feature_ms if uses else 0.0),
        }
        print(
            f"{name:16s} params {c.get('parameters')} MACs/pair {c.get('macs_per_pair_spent', c.get('macs_per_pair'))} "
            f"predict {ms:.2f} ms/frame total {out['methods'][name]['total_ms_per_frame']:.2f}",
            flush=True,
        )
    write_results("cost", out)
    return out


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
