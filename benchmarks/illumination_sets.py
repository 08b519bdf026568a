"""The data sets of ``bench_illumination``: rendered test sequences (with their match truth), the
KITTI 06 clip ×0.5 and its derived nights (``pairvo.pipelines.report.derived``), preloaded as a
:class:`Dataset`; and the ``ground_plane`` rule the real and derived sets' drift is read with."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from benchmarks.bench_real_scale import DEMO, rule_baseline
from benchmarks.common import SHARED_DATA
from benchmarks.rendered_truth import pair_flow
from pairvo.core.scenarios import SCENARIOS
from pairvo.pipelines.readers import open_sequence
from pairvo.pipelines.synth import load_object_ids

CLIP = SHARED_DATA / "kitti" / "06-clip"
SCALE = 0.5


@dataclasses.dataclass
class Dataset:
    """Preloaded frames of one or more sequences. ``truth``: per sequence, per pair, what
    :func:`benchmarks.rendered_truth.match_truth` needs (rendered only); ``reader`` for real/derived."""

    name: str
    kind: str  # synthetic / real / derived
    sequences: list[dict]  # {"images", "poses", "stamps", "K", "ids", "flows", "reader"}
    note: str = ""

    @property
    def frames(self) -> list[np.ndarray]:
        return [img for s in self.sequences for img in s["images"]]


def rendered(scenario: str, tmp: Path, n_seq: int, n_frames: int) -> Dataset:
    from pairvo.pipelines.synthesize import synthesize

    split_dir = synthesize(
        scenario, tmp, split="test", sequences=n_seq, frames=n_frames, seed=0, workers=1, progress=False
    )
    seqs = []
    for d in sorted(p for p in split_dir.iterdir() if p.is_dir()):
        reader = open_sequence(f"synthetic:{d}")
        n = len(reader)
        seqs.append(
            {
                "images": [reader.read_image(i) for i in range(n)],
                "poses": reader.poses,
                "stamps": reader.timestamps,
                "K": reader.intrinsics.K,
                "ids": [load_object_ids(d, i) for i in range(n)],
                "flows": [pair_flow(d, reader, i) for i in range(n - 1)],
                "reader": None,
            }
        )
    return Dataset(
        f"rendered_{scenario}",
        "synthetic",
        seqs,
        f"{n_seq} x {n_frames} frames, split test, seed 0, renderer preset {scenario}",
    )


def kitti(name: str, kind: str, reader, note: str) -> Dataset:
    seq = {
        "images": [reader.read_image(i) for i in range(len(reader))],
        "poses": reader.poses,
        "stamps": reader.timestamps,
        "K": reader.intrinsics.K,
        "ids": None,
        "flows": None,
        "reader": reader,
    }
    return Dataset(name, kind, [seq], note)


def night_variants() -> tuple[dict, str]:
    from pairvo.pipelines.report import derived

    variants = getattr(derived, "NIGHT_VARIANTS", None)
    if variants:
        return dict(variants), "pairvo.pipelines.report.derived.NIGHT_VARIANTS"
    return {"derived_night_dim": derived.NightEffect()}, (
        "pairvo.pipelines.report.derived.NIGHT_VARIANTS is not there yet: "
        "only the default NightEffect(), named derived_night_dim"
    )


def cue_rule() -> tuple[object | None, str]:
    """The ``ground_plane`` rule as ``bench_real_scale`` fits it (on the demo's training split).
    Where the demo's features are of an older schema, its one parameter — the training split's
    mean ground-truth speed, the fallback before the first road plane — is read from their
    ``speed`` column instead; where they are missing, None."""
    from pairvo.core.errors import InputError

    if not (DEMO / "features" / "_manifest.json").is_file():
        return None, f"{DEMO / 'features'} missing (run `make demo`): the ground_plane column is skipped"
    try:
        return rule_baseline(), "ground_plane fitted on the demo's training split (outputs/demo/features)"
    except InputError as exc:
        import pyarrow.dataset as pads

        from pairvo.pipelines.baselines import build_baseline

        table = pads.dataset(DEMO / "features" / "pairs", format="parquet", partitioning="hive").to_table(
            columns=["speed", "split", "scenario"]
        )
        d = table.to_pydict()
        speeds = np.array(
            [
                s
                for s, sp, sc in zip(d["speed"], d["split"], d["scenario"])
                if sp == "train" and sc in SCENARIOS and s is not None
            ],
            np.float64,
        )
        speeds = speeds[np.isfinite(speeds)]
        if not len(speeds):
            return None, f"{exc}; no training speeds to fall back on: the ground_plane column is skipped"
        rule = build_baseline("ground_plane")
        rule.mean_speed = float(speeds.mean())
        rule.fit_summary = {"train_pairs": int(len(speeds)), "mean_speed_mps": rule.mean_speed}
        return rule, (
            f"demo features unreadable by this schema ({exc}); the rule's only parameter (training "
            f"mean speed {rule.mean_speed:.2f} m/s over {len(speeds)} pairs, the fallback before the "
            "first road plane) read from their pairs table's speed column"
        )
