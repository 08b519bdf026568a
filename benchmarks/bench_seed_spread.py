"""How much of a real clip's drift is the draw: the rules' drift over the feature stage's seeds.

Writes benchmarks/results/seed_spread.json. Every random choice of the feature stage (FLANN's
trees, the essential matrix's MAGSAC, the rotation model's and the two planes' RANSAC) draws from
the preset's ``seed`` (``pairvo.features.pair.pair_seed``). This streams the real KITTI 06 and 01
clips through the feature stage as ``vo-infer`` feeds the shipped SIFT models (half size: 613×185
and 620×188; ``--recorded``: the rules at the recorded size) once per seed, and scores on each run

- ``ground_plane`` (the plain road-plane rule: E rotation and direction, step = 1.65 m × the
  running median of the road step) and ``ground_plane_tracked`` (the step fused with the scale
  carried through tracked points), fitted on the other clip (their only parameter, the mean
  speed, is the fallback before the first road step);
- ``true_step``: the same E motion with the true step length, the floor of both;
- ``shipped_all``: the shipped ``all`` model (``models/pretrained/all``, torch) streaming the
  same frames through its own preset with the run's seed, as ``vo-infer`` does;
- ``cue_ratio_median``: the road step over the true step, median over pairs.
- ``all_over_fused_median`` / ``_iqr``: the shipped model's step over the tracked rule's (its fused
  step at 1.65 m), median and interquartile range over pairs: how far the learned step departs
  from the rule it is given.

``--draw`` varies one stage's draw only, the others kept at seed 0 (:class:`Draw`): which
random choice makes the spread. The stage's seed is shifted by wrapping the function that takes
it where the feature stage calls it (``unittest.mock.patch.object``), for the run only.

Drift: the final position error, the estimate anchored at the first true pose, no alignment, in %
of the distance travelled. The table gives each clip's mean ± standard deviation over the seeds:
a difference between two methods or two versions of the code smaller than that spread on one
seed is the draw, not the method. Everything here is real data.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import importlib
import sys
from enum import Enum
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.bench_real_scale import HEIGHT, baseline_sequence, rule_on
from benchmarks.common import SHARED_DATA, kitti_clip, stream_pairs, streamed_road_cue, write_results

CLIPS = {"06": SHARED_DATA / "kitti" / "06-clip", "01": SHARED_DATA / "kitti" / "01-clip"}
METHODS = ("ground_plane", "ground_plane_tracked", "true_step", "shipped_all")
DEFAULT_SEEDS = 6


class Draw(str, Enum):
    """Whose random choices a run varies: every stage's (the preset's seed) or one stage's."""

    ALL = "all"
    MATCHES = "matches"  # FLANN's randomized trees (OpenCV's RNG, seeded just before matching)
    ESSENTIAL = "essential"  # MAGSAC's essential matrix (RANSAC's, the prior-guided and the refit)
    ROTATION = "rotation"  # the rotation-only model's RANSAC
    SUPPORT_PLANE = "support_plane"  # PSC-RANSAC's ground-support plane
    ROAD_PLANE = "road_plane"  # the road cue's sparse plane


#: per one-stage draw: (module, function, index of its seed argument) where the feature stage calls it
_SEEDED = {
    Draw.ESSENTIAL: ("pairvo.features.psc_ransac", "essential_ransac", 3),
    Draw.ROTATION: ("pairvo.features.psc_ransac", "fit_rotation", 3),
    Draw.SUPPORT_PLANE: ("pairvo.features.psc_ransac", "fit_ground_plane", 1),
    Draw.ROAD_PLANE: ("pairvo.features.pair", "fit_road_plane", 6),
}


def _shifted(seed: int, shift: int) -> int:
    return (int(seed) + 7919 * shift) % (2**31 - 1)


class _ReseededCV2:
    """``cv2`` as ``pairvo.features.pair`` sees it, its ``setRNGSeed`` (FLANN's seed, set just
    before matching) shifted."""

    def __init__(self, shift: int):
        import cv2

        self._cv2, self._shift = cv2, shift

    def __getattr__(self, name: str):
        return getattr(self._cv2, name)

    def setRNGSeed(self, seed: int) -> None:  # noqa: N802 (OpenCV's name)
        self._cv2.setRNGSeed(_shifted(seed, self._shift))


@contextlib.contextmanager
def _one_draw(draw: Draw, shift: int):
    """While open, the feature stage's ``draw`` stage runs with its seeds shifted by ``shift``
    (nothing changes for ALL, whose runs change the preset's seed, or a shift of 0). The essential
    matrix is wrapped in ``two_view`` too, whose ``fit_essential`` refits on the PSC inliers."""
    with contextlib.ExitStack() as stack:
        if draw is Draw.MATCHES and shift:
            stack.enter_context(mock.patch("pairvo.features.pair.cv2", _ReseededCV2(shift)))
        elif draw is not Draw.ALL and shift:
            module, name, arg = _SEEDED[draw]
            mods = [module] + (["pairvo.features.two_view"] if draw is Draw.ESSENTIAL else [])
            for mod in map(importlib.import_module, mods):
                f = getattr(mod, name)

                @functools.wraps(f)
                def call(*args, _f=f, _arg=arg, **kwargs):
                    args = (*args[:_arg], _shifted(args[_arg], shift), *args[_arg + 1 :])
                    return _f(*args, **kwargs)

                stack.enter_context(mock.patch.object(mod, name, call))
        yield


def _reader(clip: Path, scale: float = 0.5):
    return kitti_clip(clip, scale)


def _model_run(model, clip: Path, seed: int) -> tuple[float, np.ndarray]:
    """Drift (%) of ``model`` (a :class:`pairvo.models.session.VOModel`) on ``clip``, its preset's
    seed set to ``seed``, frames resized as ``vo-infer`` resizes them, and its step per pair (m)."""
    from pairvo.core.evaluation import evaluate_poses
    from pairvo.core.metrics import Alignment
    from pairvo.models.session import VOSession
    from pairvo.pipelines.readers import ResizedReader, open_sequence

    reader = open_sequence(f"kitti:{clip}")
    h, w = reader.read_image(0).shape[:2]
    frames = ResizedReader(reader, model.frame_scale(w, h))
    model.conf = dataclasses.replace(model.conf, seed=seed)
    session = VOSession(model, frames.intrinsics.K)
    for i in range(len(frames)):
        session.push(frames.read_image(i), float(frames.timestamps[i]))
    res = session.close()
    poses = np.asarray(res.poses, np.float64)
    steps = np.linalg.norm((np.linalg.inv(poses[:-1]) @ poses[1:])[:, :3, 3], axis=1)
    return float(evaluate_poses(reader.poses, res.poses, Alignment.NONE, reader.timestamps).drift_pct), steps


def _fitted_rules(streamed: tuple, name: str) -> dict:
    """The two road rules fitted on one streamed clip (its mean speed: their fallback)."""
    from pairvo.pipelines.baselines import build_baseline

    base, _ = baseline_sequence(streamed, name)
    return {rule: build_baseline(rule).fit([base], []) for rule in ("ground_plane", "ground_plane_tracked")}


def _score_seed(conf, model, scale: float = 0.5) -> dict[str, dict]:
    """One run over both clips with the feature preset ``conf``, the rules' frames at ``scale`` of
    the recorded size: per clip, each method's drift and the cue ratio (the rules fitted on the
    other clip). The shipped model always streams vo-infer's frames (its own resolution)."""
    streamed = {clip: stream_pairs(_reader(path, scale), conf) for clip, path in CLIPS.items()}
    rows = {}
    for clip in CLIPS:
        other = next(c for c in CLIPS if c != clip)
        rules = _fitted_rules(streamed[other], f"kitti/{other}-clip")
        res = rule_on(
            None,
            conf,
            rules["ground_plane"],
            streamed[clip],
            f"kitti/{clip}-clip",
            {"ground_plane_tracked": rules["ground_plane_tracked"]},
        )
        row = {m: res[m]["drift_pct"] for m in METHODS if m in res}
        drift, steps = _model_run(model, CLIPS[clip], conf.seed)
        # the model's step over the tracked rule's (the fused step, in metres at KITTI's height)
        over_fused = steps / (HEIGHT * streamed_road_cue(*streamed[clip]).carried.fused)
        rows[clip] = row | {
            "shipped_all": drift,
            "cue_ratio_median": res["cue_ratio_median"],
            "all_over_fused_median": float(np.nanmedian(over_fused)),
            "all_over_fused_iqr": float(np.subtract(*np.nanpercentile(over_fused, [75, 25]))),
        }
    return rows


def spread(seeds: int, preset: str = "sift", draw: Draw = Draw.ALL, scale: float = 0.5) -> dict:
    """Per clip and seed (of the ``draw``: the preset's, or one stage's with the preset's at 0):
    each method's drift and the cue ratio; per clip: mean and std over seeds."""
    from pairvo.features.preset import load_feature_preset
    from pairvo.models.session import VOModel

    base_conf, _ = load_feature_preset(preset)
    model = VOModel.load("all", "torch")
    runs: dict[str, list[dict]] = {clip: [] for clip in CLIPS}
    for seed in range(seeds):
        conf = dataclasses.replace(base_conf, seed=seed if draw is Draw.ALL else 0)
        with _one_draw(draw, seed):
            runs_of_seed = _score_seed(conf, model, scale)
        for clip, row in runs_of_seed.items():
            runs[clip].append({"seed": seed, **row})
            print(
                f"{draw.value} seed {seed} kitti {clip}: " + ", ".join(f"{k} {v:.3f}" for k, v in row.items()),
                flush=True,
            )
    summary = {
        clip: {
            key: {"mean": float(np.mean([r[key] for r in rows])), "std": float(np.std([r[key] for r in rows]))}
            for key in (*METHODS, "cue_ratio_median", "all_over_fused_median", "all_over_fused_iqr")
        }
        for clip, rows in runs.items()
    }
    return {"preset": preset, "draw": draw.value, "seeds": seeds, "runs": runs, "summary": summary}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, help="seeds 0 … N−1 of each draw (default 6)")
    p.add_argument(
        "--draw",
        type=Draw,
        nargs="+",
        default=[Draw.ALL],
        metavar="DRAW",
        help="whose random choices vary: all (the preset's seed; results/seed_spread.json) or one stage's, "
        f"the others at seed 0 (results/seed_spread_<draw>.json): {', '.join(d.value for d in Draw)}",
    )
    p.add_argument(
        "--recorded",
        action="store_true",
        help="stream the rules' frames at the recorded size (1241×376 / 1226×370) instead of half "
        "(results/seed_spread[_<draw>]_recorded.json); the shipped model streams its own resolution either way",
    )
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error(f"--seeds: at least 1, got {args.seeds}")
    missing = [str(path) for path in CLIPS.values() if not path.is_dir()]
    if missing:
        raise FileNotFoundError(f"{missing[0]}: the real KITTI clips are needed")
    out = {}
    for draw in args.draw:
        res = out[draw.value] = spread(args.seeds, draw=draw, scale=1.0 if args.recorded else 0.5)
        for clip, rows in res["summary"].items():
            print(
                f"{draw.value}, kitti {clip}: "
                + ", ".join(f"{k} {v['mean']:.2f} ± {v['std']:.2f}" for k, v in rows.items())
            )
        name = "seed_spread" if draw is Draw.ALL else f"seed_spread_{draw.value}"
        write_results(
            f"{name}_recorded" if args.recorded else name,
            {
                "clips": {clip: str(path) for clip, path in CLIPS.items()},
                "resolution": "recorded (the rules; the shipped model at its own, half)"
                if args.recorded
                else "half (vo-infer's resize for the shipped SIFT models)",
                **res,
            },
        )
    return out


if __name__ == "__main__":
    main()
