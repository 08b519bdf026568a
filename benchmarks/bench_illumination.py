"""Illumination normalisation before detection (issue 13) → benchmarks/results/illumination.json.

Every method of ``features.detect.Normalise`` (none = "raw", clahe, blur_clahe, gamma,
denoise_clahe, auto) with the ``sift`` preset, the frames streamed through the real feature
stage (``features.pair.PairStream``, what ``vo-infer`` and ``benchmarks.common.stream_pairs`` run), on:

- **synthetic**: freshly rendered test sequences (``pipelines.synthesize``, split test, seed 0) of
  ``night``, and of the day scenarios ``open_road`` and ``park`` (where AUTO must do nothing);
- **real**: the KITTI 06 clip ×0.5 (``ResizedReader``, 613×185);
- **derived**: each ``pipelines.report.derived.NIGHT_VARIANTS`` entry, written with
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
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bench_features import _match_truth, _pair_flow
from benchmarks.bench_real_scale import DEMO, rule_baseline, rule_on
from benchmarks.common import SHARED_DATA, stream_pairs, write_results
from core.geometry import invert_pose
from core.scenarios import SCENARIOS
from features.detect import Normalise, frame_stats, normalise_illumination
from features.pair import PairStream
from pipelines.readers import ResizedReader, open_sequence
from pipelines.report.illumination import median_of, pose_errors, with_normalisation
from pipelines.synth import load_object_ids

CLIP = SHARED_DATA / "kitti" / "06-clip"
SCALE = 0.5
METHODS = {
    "raw": Normalise.NONE,
    "clahe": Normalise.CLAHE,
    "blur_clahe": Normalise.BLUR_CLAHE,
    "gamma": Normalise.GAMMA,
    "denoise_clahe": Normalise.DENOISE_CLAHE,
    "auto": Normalise.AUTO,
}
SWEEP_CLIPS = (2.0, 3.0, 4.0)
SWEEP_SIGMAS = (0.5, 0.7, 1.0)
TRUE_PX = 1.0  # a true static correspondence: is_static and within this of the static flow
LOOSE_PX = 2.0  # the same at 2 px (a check that the 1 px reading is not set by localisation noise)


def with_detect(conf, **kw):
    return dataclasses.replace(conf, detect=dataclasses.replace(conf.detect, **kw))


def _q(values) -> dict:
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], np.float64)
    if not len(v):
        return {"median": None, "min": None, "max": None}
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


# ---------------------------------------------------------------- datasets


@dataclasses.dataclass
class Dataset:
    """Preloaded frames of one or more sequences. ``truth``: per sequence, per pair, what
    :func:`bench_features._match_truth` needs (rendered only); ``reader`` for real/derived."""

    name: str
    kind: str  # synthetic / real / derived
    sequences: list[dict]  # {"images", "poses", "stamps", "K", "ids", "flows", "reader"}
    note: str = ""

    @property
    def frames(self) -> list[np.ndarray]:
        return [img for s in self.sequences for img in s["images"]]


def rendered(scenario: str, tmp: Path, n_seq: int, n_frames: int) -> Dataset:
    from pipelines.synthesize import synthesize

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
                "flows": [_pair_flow(d, reader, i) for i in range(n - 1)],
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
    from pipelines.report import derived

    variants = getattr(derived, "NIGHT_VARIANTS", None)
    if variants:
        return dict(variants), "pipelines.report.derived.NIGHT_VARIANTS"
    return {"derived_night_dim": derived.NightEffect()}, (
        "pipelines.report.derived.NIGHT_VARIANTS is not there yet: "
        "only the default NightEffect(), named derived_night_dim"
    )


def cue_rule() -> tuple[object | None, str]:
    """The ``ground_plane`` rule as ``bench_real_scale`` fits it (on the demo's training split).
    Where the demo's features are of an older schema, its one parameter — the training split's
    mean ground-truth speed, the fallback before the first road plane — is read from their
    ``speed`` column instead; where they are missing, None."""
    from core.errors import InputError

    if not (DEMO / "features" / "_manifest.json").is_file():
        return None, f"{DEMO / 'features'} missing (run `make demo`): the ground_plane column is skipped"
    try:
        return rule_baseline(), "ground_plane fitted on the demo's training split (outputs/demo/features)"
    except InputError as exc:
        import pyarrow.dataset as pads

        from pipelines.baselines import build_baseline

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


# ---------------------------------------------------------------- one method on one dataset


def run(ds: Dataset, conf, rule=None, want_drift: bool = True) -> dict:
    """``conf`` on every sequence of ``ds``: the summary dict of one table cell."""
    rows, rot, tdir, methods = [], [], [], []
    tp = n_in = n_static = 0
    tp_true = n_true = tp_loose = n_loose = 0
    drift = None
    for s in ds.sequences:
        if s["reader"] is not None:  # real / derived: exactly what vo-infer streams
            results, cols = stream_pairs(s["reader"], conf)
        else:
            stream = PairStream(s["K"], conf)
            results = [
                r
                for i, img in enumerate(s["images"])
                if (r := stream.push(img, i, float(s["stamps"][i]), pose=s["poses"][i])) is not None
            ]
            cols = None
        for k, r in enumerate(results):
            row = r.row
            if k == 0:
                methods.append(row.get("norm0"))
            methods.append(row.get("norm1"))
            rows.append(row)
            f0, f1 = int(row["frame0"]), int(row["frame1"])
            T = invert_pose(s["poses"][f0]) @ s["poses"][f1]
            e_rot, e_tdir = pose_errors(r.R, r.t, T)
            if e_rot is not None:
                rot.append(e_rot)
            if e_tdir is not None:
                tdir.append(e_tdir)
            if s["ids"] is not None:
                m = r.matches
                u0, u1 = np.c_[m["u0"], m["v0"]].astype(np.float64), np.c_[m["u1"], m["v1"]].astype(np.float64)
                truth = _match_truth(u0, u1, s["ids"][f0], s["ids"][f1], s["flows"][f0])
                keep, st = np.asarray(m["psc_inlier"], bool), truth["static"]
                true = st & (truth["off_static_px"] <= TRUE_PX)
                tp += int((keep & st).sum())
                n_in += int(keep.sum())
                n_static += int(st.sum())
                tp_true += int((keep & true).sum())
                n_true += int(true.sum())
                loose = st & (truth["off_static_px"] <= LOOSE_PX)
                tp_loose += int((keep & loose).sum())
                n_loose += int(loose.sum())
        if s["reader"] is not None and want_drift:
            d = rule_on(s["reader"], conf, rule, streamed=(results, cols))
            drift = {
                "true_step_drift_pct": d["true_step"]["drift_pct"],
                "ground_plane_drift_pct": d["ground_plane"]["drift_pct"] if "ground_plane" in d else None,
                "ground_plane_speed_rmse_mps": d["ground_plane"]["speed_rmse_mps"] if "ground_plane" in d else None,
                "cue_ratio_median": d["cue_ratio_median"],
            }
    counts = {m: methods.count(m) for m in sorted(set(methods), key=str)}
    out = {
        "pairs": len(rows),
        "matches_median": median_of([r["n_matches"] for r in rows]),
        "ransac_inliers_median": median_of([r["n_ransac_inliers"] for r in rows]),
        "psc_inliers_median": median_of([r["n_psc_inliers"] for r in rows]),
        "pairs_not_ok": sum(r["status"] != "ok" for r in rows),
        "rot_err_deg_median": median_of(rot),
        "tdir_err_deg_median": median_of(tdir),
        "tdir_err_deg_mean": float(np.mean(tdir)) if tdir else None,
        "pairs_with_pose": len(tdir),
        "frames": len(methods),
        "frames_by_method": counts,
        "share_frames_normalised": sum(v for m, v in counts.items() if m not in (None, "none")) / max(len(methods), 1),
    }
    if ds.sequences[0]["ids"] is not None:
        out.update(
            precision=tp / max(n_in, 1),
            recall=tp / max(n_static, 1),
            precision_true=tp_true / max(n_in, 1),
            recall_true=tp_true / max(n_true, 1),
            precision_true_2px=tp_loose / max(n_in, 1),
            recall_true_2px=tp_loose / max(n_loose, 1),
            psc_inliers=n_in,
            static_matches=n_static,
            true_static_matches=n_true,
        )
    if drift is not None:
        out.update(drift)
    return out


def cost(ds: Dataset, dconf, frames: int) -> dict:
    """ms per frame of ``normalise_illumination`` (statistics + choice + method), median over frames,
    and of ``frame_stats`` alone (what every method pays, NONE included)."""
    imgs = ds.frames[:frames]
    normalise_illumination(imgs[0], dconf)  # warm-up (CLAHE object, LUT, caches)
    t_norm, t_stats = [], []
    for img in imgs:
        t0 = time.perf_counter()
        normalise_illumination(img, dconf)
        t_norm.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        frame_stats(img)
        t_stats.append(time.perf_counter() - t0)
    return {"norm_ms_median": float(np.median(t_norm) * 1000), "stats_ms_median": float(np.median(t_stats) * 1000)}


def frame_statistics(ds: Dataset) -> dict:
    st = [frame_stats(img) for img in ds.frames]
    return {
        "frames": len(st),
        "brightness": _q([s.brightness for s in st]),
        "dark_fraction": _q([s.dark_fraction for s in st]),
        "dynamic_range": _q([s.dynamic_range for s in st]),
        "noise": _q([s.noise for s in st]),
        "stretched_noise": _q([s.stretched_noise for s in st]),
    }


def sweep(ds: Dataset, base, rule, known: dict) -> dict:
    """clahe over ``SWEEP_CLIPS``, blur_clahe over clips × ``SWEEP_SIGMAS``; the preset's own
    setting is taken from ``known`` (the method table) instead of being run twice."""
    d = base.detect
    out = {}
    for clip in SWEEP_CLIPS:
        out[f"clahe/clip{clip:g}"] = (
            known["clahe"]
            if clip == d.clahe_clip and "clahe" in known
            else run(ds, with_detect(base, normalise=Normalise.CLAHE, clahe_clip=clip), rule)
        )
        for sigma in SWEEP_SIGMAS:
            same = clip == d.clahe_clip and sigma == d.blur_sigma and "blur_clahe" in known
            out[f"blur_clahe/clip{clip:g}/sigma{sigma:g}"] = (
                known["blur_clahe"]
                if same
                else run(ds, with_detect(base, normalise=Normalise.BLUR_CLAHE, clahe_clip=clip, blur_sigma=sigma), rule)
            )
    return out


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
    from features.preset import load_preset

    base = load_preset("sift")[0]
    t_start = time.perf_counter()
    notes = []
    variants, vnote = night_variants()
    notes.append(vnote)
    rule, rnote = cue_rule()
    notes.append(rnote)
    results: dict = {
        "setup": {
            "preset": "sift (load_preset), normalise varied",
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
            from pipelines.report.derived import write_kitti_variant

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
