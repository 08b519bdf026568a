"""Illumination normalisation before detection (issue 13) → benchmarks/results/illumination.json.

Every method of ``pairvo.features.detect.Normalise`` (none = "raw", clahe, blur_clahe, gamma,
denoise_clahe, auto) with the ``sift`` preset, the frames streamed through the real feature
stage (``pairvo.features.pair.PairStream``, what ``vo-infer`` and ``benchmarks.common.stream_pairs`` run), on:

- **synthetic**: freshly rendered test sequences (``pairvo.pipelines.synthesize``, split test, seed 0) of
  ``night``, and of the day scenarios ``open_road`` and ``park`` (where AUTO must do nothing);
- **real**: the KITTI 06 clip ×0.5 (``ResizedReader``, 613×185);
- **derived**: each ``pairvo.pipelines.report.derived.NIGHT_VARIANTS`` entry, written with
  ``write_kitti_variant(clip, tmp, 0.5, night=..., seed=0)`` as the scenario report does.

Per method × dataset: median matches, E (RANSAC) and PSC inliers per pair, pairs not OK, median
rotation and translation-direction error of the pair's E pose against ground truth, the share of
frames normalised and by which method, and the cost of the normalisation alone (ms per frame,
median; ``normalise_illumination``, frame statistics included, one OpenCV thread). Rendered sets
add the pooled precision / recall of the PSC inlier flag against ``is_static`` (object-id truth,
as ``bench_features`` scores it) and against *true static correspondences* (``is_static`` and
within 1 px of the depth-derived static flow: a wrong match between two static points is not
one). Real and derived sets add the drift (final position error, anchored at the first true pose,
no alignment, % of distance) of the E motion with the true step length (``geometric_oracle``) and
of the ``ground_plane`` rule (road-plane cue), both as ``bench_real_scale.rule_on`` computes them.

Then a parameter sweep (clahe: clip 2 / 3 / 4; blur_clahe: clip × σ 0.5 / 0.7 / 1.0) on the
rendered night and the derived nights, and the frame statistics AUTO looks at (brightness,
dark fraction, 2–98 % range, noise, stretched noise: median, min, max) of every dataset, beside its thresholds.

``make bench`` runs the full set (≈ 10 min on 2 shared cores); ``--quick`` is a small smoke run
whose results are printed, not written.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.common import write_results
from benchmarks.illumination_measure import LOOSE_PX, TRUE_PX, cost, frame_statistics, run, sweep
from benchmarks.illumination_sets import CLIP, SCALE, Dataset, cue_rule, kitti, night_variants, rendered
from pairvo.features.detect import Normalise
from pairvo.pipelines.readers import ResizedReader, open_sequence
from pairvo.pipelines.report.illumination import with_normalisation

METHODS = {
    "raw": Normalise.NONE,
    "clahe": Normalise.CLAHE,
    "blur_clahe": Normalise.BLUR_CLAHE,
    "gamma": Normalise.GAMMA,
    "denoise_clahe": Normalise.DENOISE_CLAHE,
    "auto": Normalise.AUTO,
}


SWEEP_KEYS = (
    "ransac_inliers_median",
    "psc_inliers_median",
    "rot_err_deg_median",
    "tdir_err_deg_median",
    "recall_true",
    "precision_true",
    "precision",
    "recall",
    "true_step_drift_pct",
    "ground_plane_drift_pct",
    "pairs_not_ok",
)


PRINT_KEYS = (
    ("in", "ransac_inliers_median"),
    ("psc", "psc_inliers_median"),
    ("rot", "rot_err_deg_median"),
    ("dir", "tdir_err_deg_median"),
    ("P", "precision"),
    ("R", "recall"),
    ("P_true", "precision_true"),
    ("R_true", "recall_true"),
    ("drift", "true_step_drift_pct"),
    ("cue", "ground_plane_drift_pct"),
    ("notok", "pairs_not_ok"),
    ("normed", "share_frames_normalised"),
    ("ms", "norm_ms_median"),
)


def _fmt(v) -> str:
    return "-" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="1 x 10 rendered frames, two methods, no sweep")
    ap.add_argument("--sequences", type=int, default=3, help="rendered night sequences (default 3)")
    ap.add_argument("--day-sequences", type=int, default=2, help="rendered open_road / park sequences (default 2)")
    ap.add_argument("--frames", type=int, default=30, help="frames per rendered sequence (default 30)")
    ap.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated subset of {list(METHODS)}")
    ap.add_argument(
        "--sets",
        default="rendered_night,rendered_open_road,rendered_park,real,derived",
        help="comma-separated subset of rendered_night, rendered_open_road, rendered_park, real, derived",
    )
    ap.add_argument("--no-sweep", action="store_true")
    args = ap.parse_args(argv)
    if args.quick:
        args.sequences = args.day_sequences = 1
        args.frames = 10
        args.no_sweep = True
        if args.methods == ",".join(METHODS):
            args.methods = "raw,auto"
    methods = [m for m in args.methods.split(",") if m]
    bad = set(methods) - set(METHODS)
    if bad:
        raise SystemExit(f"unknown method(s) {sorted(bad)}, expected some of {list(METHODS)}")
    sets = [s for s in args.sets.split(",") if s]
    cv2.setNumThreads(1)
    from pairvo.features.preset import load_feature_preset

    base = load_feature_preset("sift")[0]
    t_start = time.perf_counter()
    notes = []
    variants, vnote = night_variants()
    notes.append(vnote)
    rule, rnote = cue_rule()
    notes.append(rnote)
    results: dict = {
        "setup": {
            "preset": "sift (load_feature_preset), normalise varied",
            "opencv_threads": 1,
            "opencv": cv2.__version__,
            "scale_real": SCALE,
            "rendered": f"night {args.sequences} x {args.frames}, day "
            f"{args.day_sequences} x {args.frames} frames, split test, seed 0",
            "true_correspondence_px": TRUE_PX,
            "true_correspondence_loose_px": LOOSE_PX,
            "camera_height_m": 1.65,
            "detect_defaults": {
                k: (v.value if hasattr(v, "value") else v) for k, v in dataclasses.asdict(base.detect).items()
            },
        },
        "labels": {},
        "notes": notes,
        "datasets": {},
        "frame_stats": {},
        "sweep": {},
    }

    def do(ds: Dataset, do_sweep: bool):
        t0 = time.perf_counter()
        entry = {"data": ds.kind, "note": ds.note, "methods": {}}
        results["labels"][ds.name] = ds.kind
        results["frame_stats"][ds.name] = frame_statistics(ds)
        for name in methods:
            conf = with_normalisation(base, METHODS[name])
            entry["methods"][name] = {**run(ds, conf, rule), **cost(ds, conf.detect, 40)}
            cell = entry["methods"][name]
            print(
                f"{ds.name:24s} {name:14s} " + " ".join(f"{label}={_fmt(cell.get(key))}" for label, key in PRINT_KEYS),
                flush=True,
            )
        results["datasets"][ds.name] = entry
        if do_sweep:
            results["sweep"][ds.name] = sweep(ds, base, rule, entry["methods"])
            for k, v in results["sweep"][ds.name].items():
                print(
                    f"  sweep {ds.name} {k:28s} "
                    + " ".join(f"{label}={_fmt(v.get(key))}" for label, key in PRINT_KEYS if key in SWEEP_KEYS),
                    flush=True,
                )
        entry["seconds"] = time.perf_counter() - t0

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for scenario in ("night", "open_road", "park"):
            if f"rendered_{scenario}" in sets:
                n_seq = args.sequences if scenario == "night" else args.day_sequences
                do(rendered(scenario, tmp, n_seq, args.frames), scenario == "night" and not args.no_sweep)
        if ("real" in sets or "derived" in sets) and not CLIP.is_dir():
            notes.append(f"{CLIP} missing: real and derived sets skipped")
        else:
            from pairvo.pipelines.report.derived import write_kitti_variant

            if "real" in sets:
                do(
                    kitti(
                        "real_day_clip",
                        "real",
                        ResizedReader(open_sequence(f"kitti:{CLIP}"), SCALE),
                        "KITTI 06 clip, frames 0-50, ResizedReader x0.5 (613x185)",
                    ),
                    False,
                )
            if "derived" in sets:
                for vname, effect in variants.items():
                    folder = write_kitti_variant(CLIP, tmp / vname, SCALE, night=effect, seed=0)
                    do(
                        kitti(
                            vname,
                            "derived",
                            open_sequence(f"kitti:{folder}"),
                            f"KITTI 06 clip x0.5 through {vname} ({effect!r}), seed 0",
                        ),
                        not args.no_sweep,
                    )
    results["seconds"] = time.perf_counter() - t_start
    print(f"{results['seconds']:.0f} s", flush=True)
    if args.quick:  # a smoke run: printed, not stored among the results
        print(json.dumps(results, indent=1, default=str)[:4000])
    else:
        write_results("illumination", results)
    return results


if __name__ == "__main__":
    main()
