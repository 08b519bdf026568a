from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.dataset as ds
import pytest
from feature_fixtures import make_sequence

from pairvo.core.errors import ConfigError
from pairvo.core.geometry import relative_poses, rotation_angle, rotvec_to_matrix
from pairvo.features.pair import FeatureConfig
from pairvo.features.pair_tables import open_table, read_manifest
from pairvo.features.preset import load_feature_preset
from pairvo.pipelines.extract_features import cli
from pairvo.pipelines.extraction.extract import extract_features
from pairvo.pipelines.extraction.sources import Source
from pairvo.pipelines.readers import open_sequence

REPO = Path(__file__).resolve().parents[2]


def _content(out: Path) -> dict:
    """Dataset content, order-independent: sorted rows of both tables."""
    res = {}
    for table, keys in (
        ("pairs", ["scenario", "sequence", "pair"]),
        ("matches", ["scenario", "sequence", "pair", "rank"]),
    ):
        t = open_table(out, table).to_table().sort_by([(k, "ascending") for k in keys])
        res[table] = t.to_pydict()
    return res


@pytest.mark.shared_data
def test_kitti_clip_rotation_matches_ground_truth(shared_data, tmp_path):
    clip = shared_data / "kitti" / "06-clip"
    conf, chunk = load_feature_preset("sift")
    out = extract_features(conf, [Source(f"kitti:{clip}", "real")], tmp_path / "ds", 25, workers=2, progress=False)
    pairs = open_table(out, "pairs").to_table().to_pandas().sort_values("pair")
    assert len(pairs) == 50 and (pairs.status == "ok").all()
    rel = relative_poses(open_sequence(f"kitti:{clip}").poses)
    R = rotvec_to_matrix(pairs[["e_rx", "e_ry", "e_rz"]].to_numpy(np.float64))
    err = np.degrees(rotation_angle(np.swapaxes(R, 1, 2) @ rel[:, :3, :3]))
    assert np.median(err) <= 0.15
    gt = pairs[["gt_tx", "gt_ty", "gt_tz"]].to_numpy(np.float64)
    assert np.allclose(gt, rel[:, :3, 3], atol=1e-5)
    assert (pairs.speed > 0).all()
    man = read_manifest(out)
    assert man["sequences"][0]["n_pairs"] == 50 and man["sequences"][0]["intrinsics"]["width"] == 1226


def test_unreadable_frame_black_frame_and_synthetic_labels(tmp_path, tiny_preset):
    seq = make_sequence(
        tmp_path / "render" / "open_road" / "train" / "00",
        n=7,
        broken={3: b"\x89PNG\r\n\x1a\n truncated"},
        scene={"scenario": "open_road", "split": "train", "sequence": 0, "seed": 1},
    )
    import cv2

    cv2.imwrite(str(seq / "image_0" / "000006.png"), np.zeros((160, 320), np.uint8))  # black frame
    conf, chunk = load_feature_preset(tiny_preset)
    out = extract_features(
        conf, [Source(f"synthetic:{tmp_path / 'render'}", "")], tmp_path / "ds", chunk, progress=False
    )
    pairs = open_table(out, "pairs").to_table().to_pandas().sort_values("pair")
    assert list(pairs.sequence.unique()) == ["train-00"] and list(pairs.scenario.unique()) == ["open_road"]
    assert list(pairs.split.unique()) == ["train"]
    st = dict(zip(pairs.pair, pairs.status))
    assert st[2] == st[3] == "unreadable_frame"
    assert st[5] == "too_few_matches"
    assert st[0] == st[1] == st[4] == "ok"
    m = open_table(out, "matches").to_table().to_pandas()
    assert m.is_static.notna().all()
    on_object = (m.u0.between(200, 259)) & (m.v0.between(20, 59))
    assert not m.is_static[on_object.to_numpy()].any() and m.is_static[~on_object.to_numpy()].mean() > 0.8
    man = read_manifest(out)
    assert man["split"] == {"open_road/train-00": "train"}


def test_resume_refuse_overwrite_and_two_scenario_round_trip(tmp_path, tiny_preset):
    a = make_sequence(tmp_path / "a", n=5)
    b = make_sequence(tmp_path / "b", n=4, step=2.0)
    conf, chunk = load_feature_preset(tiny_preset)
    srcs = [Source(f"kitti:{a}", "park"), Source(f"kitti:{b}", "night")]
    out = extract_features(conf, srcs, tmp_path / "ds", chunk, progress=False)
    dset = open_table(out, "pairs")
    t = dset.to_table()
    assert t.num_rows == 4 + 3
    assert sorted(set(t.column("scenario").to_pylist())) == ["night", "park"]
    assert open_table(out, "matches").count_rows(filter=ds.field("scenario") == "night") > 0
    assert len(list((out / "pairs").rglob("part-*.parquet"))) == 2 + 2
    files = sorted((out / "matches").rglob("*.parquet"))
    mtimes = [f.stat().st_mtime_ns for f in files]
    before = _content(out)
    extract_features(conf, srcs, out, chunk, progress=False)  # resumed: nothing redone
    assert [f.stat().st_mtime_ns for f in files] == mtimes
    other = FeatureConfig.from_dict({"detect": {"detector": "orb"}})
    with pytest.raises(ConfigError, match="fingerprint"):
        extract_features(other, srcs, out, chunk, progress=False)
    assert _content(out) == before
    extract_features(other, srcs, out, chunk, overwrite=True, progress=False)
    assert read_manifest(out)["config"]["detect"]["detector"] == "orb"
    assert _content(out) != before


def test_sigkill_and_restart_gives_the_same_dataset(tmp_path, tiny_preset):
    seq = make_sequence(tmp_path / "s", n=13)
    args = [
        sys.executable,
        "-m",
        "pairvo.pipelines.extract_features",
        "--source",
        f"kitti:{seq}",
        "--scenario",
        "k",
        "--preset",
        str(tiny_preset),
        "--workers",
        "1",
        "--no-progress",
    ]
    ref = tmp_path / "ref"
    subprocess.run(args + ["--out", str(ref)], cwd=REPO, check=True, capture_output=True)
    out = tmp_path / "killed"
    proc = subprocess.Popen(args + ["--out", str(out)], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and len(list(out.rglob("pairs/**/part-*.parquet"))) < 2:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(list(out.rglob("pairs/**/part-*.parquet"))) < 6  # it was killed mid-run
    subprocess.run(args + ["--out", str(out)], cwd=REPO, check=True, capture_output=True)
    assert _content(out) == _content(ref)
    assert not [p for p in out.rglob(".*") if p.is_file()]


def test_ray_engine_writes_the_same_content(tmp_path, tiny_preset):
    ray = pytest.importorskip("ray")
    seq = make_sequence(tmp_path / "s", n=5)
    conf, chunk = load_feature_preset(tiny_preset)
    src = [Source(f"kitti:{seq}", "k")]
    local = extract_features(conf, src, tmp_path / "local", chunk, progress=False)
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        remote = extract_features(conf, src, tmp_path / "ray", chunk, engine="ray", progress=False)
    finally:
        ray.shutdown()
    assert _content(remote) == _content(local)


def test_cli_errors_are_one_line(tmp_path, capsys, tiny_preset):
    assert cli(["--source", f"kitti:{tmp_path / 'nope'}", "--scenario", "x", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "does not exist" in err and len(err.splitlines()) == 1
    seq = make_sequence(tmp_path / "s", n=3)
    assert cli(["--source", f"kitti:{seq}", "--scenario", "x", "--preset", "nosuch", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown preset 'nosuch'" in err and len(err.splitlines()) == 1
    base = [
        "--source",
        f"kitti:{seq}",
        "--scenario",
        "x",
        "--out",
        str(tmp_path / "o"),
        "--workers",
        "1",
        "--no-progress",
    ]
    assert cli(base + ["--preset", str(tiny_preset)]) == 0
    capsys.readouterr()
    assert cli(base + ["--preset", "orb"]) == 2
    err = capsys.readouterr().err.strip()
    assert "fingerprint" in err and len(err.splitlines()) == 1


def test_overwrite_replaces_only_this_runs_sequences(tmp_path, tiny_preset):
    a, b, c = (
        make_sequence(tmp_path / "a", n=4),
        make_sequence(tmp_path / "b", n=4, step=2.0),
        make_sequence(tmp_path / "c", n=3),
    )
    conf, chunk = load_feature_preset(tiny_preset)
    out = extract_features(
        conf, [Source(f"kitti:{a}", "park"), Source(f"kitti:{b}", "night")], tmp_path / "ds", chunk, progress=False
    )
    before = _content(out)
    other = FeatureConfig.from_dict({"detect": {"detector": "orb"}})
    with pytest.raises(ConfigError, match="fingerprint"):  # a new sequence would mix fingerprints
        extract_features(other, [Source(f"kitti:{c}", "park")], out, chunk, progress=False)
    extract_features(other, [Source(f"kitti:{a}", "park")], out, chunk, overwrite=True, progress=False)
    after = _content(out)
    for table in ("pairs", "matches"):
        night = [i for i, s in enumerate(before[table]["scenario"]) if s == "night"]
        night2 = [i for i, s in enumerate(after[table]["scenario"]) if s == "night"]
        assert night and {k: [v[i] for i in night] for k, v in before[table].items()} == {
            k: [v[i] for i in night2] for k, v in after[table].items()
        }  # b untouched
    man = read_manifest(out)
    fps = {e["scenario"]: e["fingerprint"] for e in man["sequences"]}
    assert fps["park"] == other.fingerprint(chunk_frames=chunk) == man["fingerprint"]
    assert fps["night"] == conf.fingerprint(chunk_frames=chunk)
    assert set(man["configs"]) == set(fps.values())
    assert man["configs"][fps["night"]]["config"]["detect"]["detector"] == "sift"
    parts = sorted((out / "pairs" / "scenario=park").rglob("part-*.parquet"))
    from pairvo.features.pair_tables import part_metadata

    assert parts and all(part_metadata(p)["fingerprint"] == fps["park"] for p in parts)
    with pytest.raises(ConfigError, match="fingerprint"):  # the mixed dataset refuses either config
        extract_features(conf, [Source(f"kitti:{b}", "night")], out, chunk, progress=False)


def test_two_workers_give_the_same_dataset_as_one(tmp_path, tiny_preset):
    seq = make_sequence(tmp_path / "s", n=7)
    conf, chunk = load_feature_preset(tiny_preset)  # 2-pair chunks: 3 chunks over 6 pairs
    src = [Source(f"kitti:{seq}", "k")]
    one = extract_features(conf, src, tmp_path / "one", chunk, workers=1, progress=False)
    two = extract_features(conf, src, tmp_path / "two", chunk, workers=2, progress=False)
    assert len(list((two / "pairs").rglob("part-*.parquet"))) == 3
    assert _content(one) == _content(two)
    m1, m2 = read_manifest(one), read_manifest(two)
    assert m1["sequences"] == m2["sequences"] and m1["fingerprint"] == m2["fingerprint"]


def test_auto_illumination_is_chosen_alike_in_chunks_and_in_a_stream(tmp_path, tiny_preset):
    """``normalise: auto`` looks at the frames before each one: a chunked batch job (2-pair
    chunks, each warmed up with the frames before it) chooses exactly as one stream does."""
    from pairvo.features.pair import PairStream
    from pairvo.pipelines.readers import open_sequence

    gains = [1.0, 1.0, 0.1, 0.1, 0.1, 1.0, 0.1, 0.1, 1.0, 1.0, 1.0]  # dusk, a bright flash, dawn
    seq = make_sequence(tmp_path / "s", n=len(gains), gains=gains)
    conf, chunk = load_feature_preset(tiny_preset)
    assert conf.detect.normalise.value == "auto"
    out = extract_features(conf, [Source(f"kitti:{seq}", "k")], tmp_path / "ds", chunk, progress=False)
    batch = open_table(out, "pairs").to_table().sort_by("pair").to_pylist()
    reader = open_sequence(f"kitti:{seq}")
    stream = PairStream(reader.intrinsics.K, conf)
    rows = [r.row for i in range(len(reader)) if (r := stream.push(reader.read_image(i), i, i / 10)) is not None]
    keys = ("norm0", "norm1", "n_matches", "n_psc_inliers")
    assert [{k: b[k] for k in keys} for b in batch] == [{k: r[k] for k in keys} for r in rows]
    methods = [rows[0]["norm0"]] + [r["norm1"] for r in rows]
    assert methods[0] == "none" and methods[5] != "none"  # the lone bright frame stays normalised
    assert methods[-1] == "none"


@pytest.mark.shared_data
def test_the_body_mask_is_alike_in_chunks_and_in_a_stream(shared_data, tmp_path):
    """The real 06 clip at half size with a static bonnet in view (derived): a chunked batch job
    (10-frame chunks, each warmed on the pairs before it) keeps the body out of the road sweep
    exactly as one stream does, and the sweep's columns differ from those with the mask off."""
    import dataclasses

    from pairvo.features.body_mask import MIN_MOVING
    from pairvo.features.pair import PairStream
    from pairvo.features.road_photometric import PHOTO_COLUMNS
    from pairvo.pipelines.report.derived import BonnetOverlay, write_kitti_variant

    clip = write_kitti_variant(shared_data / "kitti" / "06-clip", tmp_path / "b", 0.5, bonnet=BonnetOverlay())
    preset = tmp_path / "p.yaml"
    preset.write_text("name: chunks\ndetect: {detector: sift, n_features: 800}\njob: {chunk_frames: 10}\n")
    conf, chunk = load_feature_preset(preset)
    out = extract_features(conf, [Source(f"kitti:{clip}", "k")], tmp_path / "ds", chunk, progress=False)
    batch = open_table(out, "pairs").to_table().sort_by("pair").to_pylist()
    reader = open_sequence(f"kitti:{clip}")

    def streamed(c):
        stream = PairStream(reader.intrinsics.K, c)
        pushed = (stream.push(reader.read_image(i), i, i / 10) for i in range(len(reader)))
        return [r.row for r in pushed if r is not None]

    rows = streamed(conf)
    assert len(batch) == len(rows) == 50
    as_stored = lambda v: None if v is None else float(np.float32(v))  # noqa: E731 - the table keeps float32
    assert [[b[k] for k in PHOTO_COLUMNS] for b in batch] == [[as_stored(r[k]) for k in PHOTO_COLUMNS] for r in rows]
    off = streamed(dataclasses.replace(conf, road=dataclasses.replace(conf.road, photo_body=False)))
    changed = [any(r[k] != o[k] for k in PHOTO_COLUMNS) for r, o in zip(rows, off)]
    swept = [any(p[k] is not None for k in PHOTO_COLUMNS for p in (r, o)) for r, o in zip(rows, off)]
    assert not any(changed[: MIN_MOVING - 1])  # judged from the MIN_MOVING-th moving pair on ...
    assert all(c for c, s in zip(changed[20:], swept[20:]) if s) and sum(swept[20:]) >= 25  # ... on every sweep after
