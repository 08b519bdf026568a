"""The report's test data beyond the rendered splits, and what it measures on the frames
themselves: the real KITTI clip and its derived-night copies (written and extracted here), the
illumination each test set's frames got, the normalisations compared on the real sets, and the
feature stage's time per frame."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pyarrow.compute as pc

from pairvo.core.errors import ConfigError, InputError
from pairvo.features.pair import FeatureConfig
from pairvo.features.pair_tables import open_table, read_manifest
from pairvo.pipelines.extraction import extract
from pairvo.pipelines.extraction.sources import Source
from pairvo.pipelines.readers import open_sequence
from pairvo.pipelines.report.config import RealConfig, check_real_clips, night_variants, normalisation_methods
from pairvo.pipelines.report.derived import NIGHT_VARIANTS, write_kitti_variant
from pairvo.pipelines.report.illumination import compare_normalisations, stream_results

logger = logging.getLogger("pairvo.report")

#: a frame without a recorded normalisation (a dataset written before the norm columns existed)
NA = "n/a"


def prepare_real_sets(real: RealConfig, features: Path, data_dir: Path) -> list[str]:
    """Write each resized real clip and the derived-night copies of the first under ``data_dir``
    (KITTI layout, one folder per set) and extract them into ``features``; → the set names (none
    without a clip). A missing clip folder is an InputError at its line of the config."""
    if not real.clips:
        return []
    check_real_clips(real)
    sources = [
        Source(f"kitti:{write_kitti_variant(Path(clip), data_dir / name, real.scale)}", name, "test")
        for name, clip in real.clips.items()
    ]
    first = Path(next(iter(real.clips.values())))  # the derived nights: the first clip's only (their cost)
    for variant in night_variants(real):
        name = f"kitti_{variant}"
        night = write_kitti_variant(first, data_dir / name, real.scale, night=NIGHT_VARIANTS[variant])
        sources.append(Source(f"kitti:{night}", name, "test"))
    manifest = read_manifest(features)
    if manifest is None:
        raise InputError(features, "no feature dataset here (no _manifest.json); run extract-features first")
    fconf = FeatureConfig.from_dict(manifest["config"], features / "_manifest.json")
    # the real sets are the report's own: extracted under the dataset's latest config, redone
    # when an earlier config wrote them (a preset upgrade), reused otherwise
    ours = {s.scenario for s in sources}
    stale = any(
        e.get("fingerprint") != manifest.get("fingerprint")
        for e in manifest.get("sequences", [])
        if e.get("scenario") in ours
    )
    extract.extract_features(  # looked up on its module at call time (a test replaces it there)
        fconf, sources, features, chunk_frames=int(manifest.get("chunk_frames", 200)), overwrite=stale, progress=False
    )
    return [s.scenario for s in sources]


def illumination_comparison(
    real: RealConfig, manifest: dict, features: Path, data_dir: Path, real_sets: list[str], kinds: dict[str, str]
) -> dict | None:
    """:func:`pairvo.pipelines.report.illumination.compare_normalisations` on each of ``real_sets`` (the
    KITTI-layout folders :func:`prepare_real_sets` wrote under ``data_dir``) under the feature
    dataset's config; None when there are none or the config turns it off."""
    fconf = FeatureConfig.from_dict(manifest["config"], features / "_manifest.json")
    preset = fconf.detect.normalise.value
    methods = normalisation_methods(real, preset)
    if not methods or not real_sets:
        return None
    t0 = time.perf_counter()
    sets = {}
    for name in real_sets:
        try:
            reader = open_sequence(f"kitti:{data_dir / name}")
            sets[name] = {
                "data": kinds.get(name, "real"),
                **compare_normalisations(reader, fconf, methods),
            }
        except InputError as exc:
            logger.warning("%s: normalisations not compared: %s", name, exc)
    seconds = time.perf_counter() - t0
    logger.info("illumination normalisations %s compared on %d sets in %.1f s", methods, len(sets), seconds)
    return {"methods": methods, "preset": preset, "feature_preset": fconf.name, "seconds": seconds, "sets": sets}


def feature_stage_timing(
    manifest: dict, features: Path, data_dir: Path, real_sets: list[str], comparison: dict | None = None
) -> dict | None:
    """The streaming feature stage's time per frame (what ``vo-infer`` runs before the model:
    :class:`pairvo.features.pair.PairStream` under the feature dataset's config, detection, description,
    matching, PSC-RANSAC, road plane), measured once here on the first of ``real_sets`` (the first
    real clip; without one, on the first test sequence the dataset holds). Frames are decoded before
    the clock starts. None when no sequence can be read. When the illumination ``comparison``
    already streamed that set under the dataset's own setting, its time is used instead of
    streaming it again."""
    comp = comparison or {}
    timed = real_sets[0] if real_sets else None
    done = (comp.get("sets") or {}).get(timed) if timed else None
    preset = comp.get("preset")
    if done and preset in done.get("stream_seconds", {}):
        seconds = done["stream_seconds"][preset]
        return {
            "set": timed,
            "frames": done["frames"],
            "seconds": seconds,
            "ms_per_frame": 1e3 * seconds / max(done["frames"], 1),
            "feature_preset": comp["feature_preset"],
        }
    if timed is not None:
        name, source = timed, f"kitti:{data_dir / timed}"
    else:
        test = [e for e in manifest.get("sequences", []) if e.get("split") == "test" and e.get("source")]
        if not test:
            return None
        name, source = f"{test[0]['scenario']}/{test[0]['sequence']}", test[0]["source"]
    try:
        fconf = FeatureConfig.from_dict(manifest["config"], features / "_manifest.json")
        reader = open_sequence(source)
        images, errors = [], []
        for i in range(len(reader)):
            img, why, _ = reader.try_read_image(i)
            images.append(img)
            errors.append(why)
        t0 = time.perf_counter()
        stream_results(images, errors, np.asarray(reader.timestamps, np.float64), reader.intrinsics.K, fconf)
        seconds = time.perf_counter() - t0
    except (InputError, ConfigError, OSError, KeyError) as exc:
        logger.warning("feature stage not timed on %s: %s", name, exc)
        return None
    return {
        "set": name,
        "frames": len(images),
        "seconds": seconds,
        "ms_per_frame": 1e3 * seconds / max(len(images), 1),
        "feature_preset": fconf.name,
    }


def illumination(features: Path, test_sets: dict, kinds: dict[str, str]) -> dict[str, dict]:
    """Per test set: the share of its frames by the illumination normalisation they got before
    detection (the pairs table's ``norm0`` / ``norm1``: each pair's first frame, plus the last
    pair's second), and the median ``n_matches`` and ``n_psc_inliers`` per pair.

    A dataset written before the normalisation columns existed (or a pair without a value)
    counts as ``"n/a"``."""
    table = open_table(features, "pairs")
    has_norm = {"norm0", "norm1"} <= set(table.schema.names)
    columns = ["pair", "n_matches", "n_psc_inliers"] + (["norm0", "norm1"] if has_norm else [])
    out = {}
    for name, seqs in test_sets.items():
        norms: list[str] = []
        matches: list[np.ndarray] = []
        inliers: list[np.ndarray] = []
        for seq in seqs:
            scenario, _, sequence = seq.tensors.name.partition("/")
            flt = (pc.field("scenario") == scenario) & (pc.field("sequence") == sequence)
            # part files older than the schema's norm columns read as nulls under its explicit schema
            t = table.to_table(columns=columns, filter=flt).sort_by("pair")
            if t.num_rows == 0:
                continue
            matches.append(t["n_matches"].to_numpy(zero_copy_only=False).astype(np.float64))
            inliers.append(t["n_psc_inliers"].to_numpy(zero_copy_only=False).astype(np.float64))
            if has_norm:
                frame_norms = t["norm0"].to_pylist() + t["norm1"].to_pylist()[-1:]
            else:
                frame_norms = [None] * (t.num_rows + 1)
            norms += [n if n else NA for n in frame_norms]
        counts: dict[str, int] = {}
        for n in norms:
            counts[n] = counts.get(n, 0) + 1
        m = np.concatenate(matches) if matches else np.zeros(0)
        i = np.concatenate(inliers) if inliers else np.zeros(0)
        out[name] = {
            "data": kinds.get(name, "synthetic"),
            "frames": len(norms),
            "pairs": int(len(m)),
            "normalisation": {k: counts[k] / len(norms) for k in sorted(counts)} if norms else {},
            "median_n_matches": float(np.nanmedian(m)) if len(m) else None,
            "median_n_psc_inliers": float(np.nanmedian(i)) if len(i) else None,
        }
    return out
