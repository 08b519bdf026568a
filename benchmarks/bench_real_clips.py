"""The shipped models and the two road rules on both real KITTI dev clips (06 and 01), both sizes.

Writes benchmarks/results/real_clips.json. Real data only.

For each clip (``../shared/data/kitti/06-clip`` and ``01-clip``, 51 frames each, one car and one
camera mount) fed as recorded (1226×370 / 1241×376) and halved:

- **shipped models** (``models/pretrained/{all,open_road,park,night}``): streamed through vo-infer's
  path (:func:`pairvo.pipelines.corpus.ship.stream_real_clip`: onnx, one thread, frames brought to the
  model's resolution by vo-infer's own rule, so both sizes see the same frames);
- **the rules** ``ground_plane`` (the road cue, 5-pair running median) and ``ground_plane_tracked``
  (the road cue fused with the scale carried through tracked points), and the E motion with the
  true step (the floor), on the clip streamed through the feature stage at the size given (no
  further resize: the recorded size shows what the native resolution does to the cue);
- **the cue ratios**: 1.65 m × the cue's step / the true step, median over pairs and median |ratio −
  1|, per pair (``step``) and fused (``fused``).

**Derived: the same clips with the camera's own car in view** (``BonnetOverlay``: a static bonnet
over the bottom 13.5 % of every frame, pasted on at the recorded size, ``derived``), measured
alike (at half size over the feature stage's seeds 0-3, means), and again with the body mask of the
road sweep off (``road.photo_body: false``, the shipped models' own feature config otherwise): what
``pairvo.features.body_mask`` changes, in the same run.

Drift: the final position error with the estimate anchored at the first true pose, no alignment,
in % of the distance travelled. The rules' one parameter, the mean speed (the step before the
first road plane), is set to 10 m/s: on these clips every first pair has a road plane, so it is
never used (``fallback_pairs`` says so).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.bench_real_scale import rule_on
from benchmarks.common import SHARED_DATA, kitti_clip, parse_no_options, stream_pairs, streamed_road_cue, write_results
from pairvo.pipelines.report.road_cue import step_ratio_stats

CLIPS = {"06": SHARED_DATA / "kitti" / "06-clip", "01": SHARED_DATA / "kitti" / "01-clip"}
SIZES = {"recorded": 1.0, "half": 0.5}
MODELS = ("all", "open_road", "park", "night")
HEIGHT = 1.65
FALLBACK_SPEED = 10.0  # m/s, see the docstring
BONNET_SEEDS = (0, 1, 2, 3)  # the feature stage's seeds of the half-size runs with a bonnet


def rules() -> tuple:
    from pairvo.pipelines.baselines import build_baseline

    plain, tracked = build_baseline("ground_plane"), build_baseline("ground_plane_tracked")
    for rule in (plain, tracked):
        rule.mean_speed = FALLBACK_SPEED
    return plain, tracked


def without_body_mask(conf):
    """``conf`` (a FeatureConfig) with the road sweep's body mask off."""
    return dataclasses.replace(conf, road=dataclasses.replace(conf.road, photo_body=False))


def measure_clip(
    clip: Path, scale: float, body_mask: bool = True, models: tuple[str, ...] = MODELS, seed: int = 0
) -> dict:
    from pairvo.features.preset import load_feature_preset
    from pairvo.models.session import VOModel
    from pairvo.pipelines.corpus.ship import stream_real_clip

    reader = kitti_clip(clip, scale)
    conf = dataclasses.replace(load_feature_preset("sift")[0], seed=seed)
    conf = conf if body_mask else without_body_mask(conf)
    streamed = stream_pairs(reader, conf)
    results, cols = streamed
    true = np.linalg.norm(np.c_[cols["gt_tx"], cols["gt_ty"], cols["gt_tz"]], axis=1)
    cue = streamed_road_cue(results, cols)
    plain, tracked = rules()
    out: dict = {
        "cue": {
            "step": step_ratio_stats(cue.step, true, HEIGHT),
            "fused": step_ratio_stats(cue.carried.fused, true, HEIGHT),
        },
        "rules": rule_on(reader, conf, plain, streamed, f"kitti/{clip.name}", {"ground_plane_tracked": tracked}),
        "fallback_pairs": int((~(cue.carried.fused > 0)).sum()),
        "models": {},
    }
    for name in models:
        model = VOModel.load(ROOT / "models" / "pretrained" / name / "model.onnx", "onnx", threads=1)
        model.conf = dataclasses.replace(model.conf, seed=seed)
        if not body_mask:
            model.conf = without_body_mask(model.conf)
        out["models"][name] = stream_real_clip(model, clip, scale, HEIGHT)
    return out


def brief(res: dict) -> dict:
    """The drifts of one :func:`measure_clip` result, rounded, by method."""
    out = {k: round(v["drift_pct"], 3) for k, v in res["models"].items()}
    out.update({k: round(v["drift_pct"], 3) for k, v in res["rules"].items() if isinstance(v, dict)})
    return out


def with_bonnet() -> dict:
    """Both clips with a static bonnet in view (derived), body mask on and off: at the recorded size
    with the preset's seed, at half size (the models' input) over the feature stage's seeds
    :data:`BONNET_SEEDS` (one run's drift is a draw: ``bench_seed_spread``)."""
    from pairvo.pipelines.report.derived import BonnetOverlay, write_kitti_variant

    bonnet = BonnetOverlay()
    out: dict = {"bonnet": dataclasses.asdict(bonnet), "seeds_half": list(BONNET_SEEDS), "runs": {}, "half_mean": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for clip, path in CLIPS.items():
            folder = write_kitti_variant(path, Path(tmp) / f"{clip}-bonnet", scale=1.0, bonnet=bonnet)
            for mask in (True, False):
                tag = "mask" if mask else "no_mask"
                for size, scale, seeds in (("recorded", 1.0, (0,)), ("half", 0.5, BONNET_SEEDS)):
                    for seed in seeds:
                        res = measure_clip(folder, scale, body_mask=mask, models=("all",), seed=seed)
                        out["runs"][f"{clip}/{size}/{tag}/seed_{seed}"] = res
                        print(
                            f"{clip} with a bonnet, {size}, body mask {tag}, seed {seed}:",
                            json.dumps(brief(res)),
                            flush=True,
                        )
                drifts = [brief(out["runs"][f"{clip}/half/{tag}/seed_{s}"]) for s in BONNET_SEEDS]
                out["half_mean"][f"{clip}/{tag}"] = {
                    k: {"mean": float(np.mean([d[k] for d in drifts])), "std": float(np.std([d[k] for d in drifts]))}
                    for k in drifts[0]
                }
    return out


def main() -> dict:
    missing = [str(p) for p in CLIPS.values() if not p.is_dir()]
    if missing:
        raise FileNotFoundError(f"{missing}: the real KITTI clips are needed")
    t0 = time.perf_counter()
    results: dict = {"camera_height_m": HEIGHT, "data": {}}
    for clip, path in CLIPS.items():
        for size, scale in SIZES.items():
            res = measure_clip(path, scale)
            results["data"][f"{clip}/{size}"] = res
            print(f"{clip} {size}:", json.dumps(brief(res)), json.dumps(res["cue"]), flush=True)
    results["derived_bonnet"] = with_bonnet()
    results["wall_time_s"] = time.perf_counter() - t0
    write_results("real_clips", results)
    return results


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
