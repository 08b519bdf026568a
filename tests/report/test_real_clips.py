"""The report's real test sets: ``real.clips`` ({set name: real KITTI clip folder}) takes both
dev clips, refuses what cannot be a clip's set at the config's file:line, and every real clip is
scored as a set of its own with its road-cue ratio and its own goals."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil

import numpy as np
import pytest

from pairvo import configs

PACKAGED_CLIPS = re.compile(r"  clips:.*\n(?: +#.*\n)*(?:    kitti_\d\d: .*\n)+")


def _report_yaml(folder, clips_block: str, paired_routes: str = "{}"):
    """The packaged report.yaml with its ``real.clips`` block replaced by ``clips_block`` (YAML
    text, indented as under ``real:``) and its ``paired_routes``, written to ``folder``; → (path, its text)."""
    text = configs.config_path(None, "report").read_text()
    assert PACKAGED_CLIPS.search(text), "the packaged report.yaml lists its clips under real.clips"
    text = PACKAGED_CLIPS.sub(lambda _: clips_block, text, count=1)
    text = re.sub(r"(?m)^paired_routes: \{\}", f"paired_routes: {paired_routes}", text, count=1)
    path = folder / "report.yaml"
    path.write_text(text)
    return path, text


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def _clips(**folders) -> str:
    return "  clips:\n" + "".join(f"    {name}: {folder}\n" for name, folder in folders.items())


def test_the_packaged_report_scores_both_real_clips(shared_data):
    from pairvo.pipelines.report.config import DERIVED_SETS, load_report_config

    for name in ("report", "configs/report.yaml"):
        real = load_report_config(name, base=configs.checkout_root()).real
        assert real.real_sets == ["kitti_06", "kitti_01"] and real.derived_from == "kitti_06"
        assert real.clips["kitti_01"].resolve() == (shared_data / "kitti" / "01-clip").resolve()
        assert real.set_kinds() == {"kitti_06": "real", "kitti_01": "real", **DERIVED_SETS}


@pytest.mark.parametrize("names", [["kitti_06", "kitti_01"], ["kitti_01", "kitti_06"], ["only_06"]])
def test_real_clips_take_any_names_in_order(tmp_path, shared_data, names):
    from pairvo.pipelines.report.config import check_real_clips, load_report_config

    folders = {"kitti_06": "06-clip", "kitti_01": "01-clip", "only_06": "06-clip"}
    path, _ = _report_yaml(tmp_path, _clips(**{n: shared_data / "kitti" / folders[n] for n in names}))
    real = load_report_config(path).real
    assert real.real_sets == names and real.derived_from == names[0]
    check_real_clips(real)  # every folder is there


@pytest.mark.parametrize(
    ("clips", "error", "message", "at"),
    [
        # a missing folder: refused when the report prepares its real sets, at the clip's own line
        (
            _clips(kitti_06="{kitti}/06-clip", kitti_09="{kitti}/09-clip"),
            "InputError",
            "real.clips.kitti_09: the real KITTI clip '.*09-clip' is not a folder",
            "kitti_09:",
        ),
        (_clips(kitti_06="{kitti}/06-clip") + "    kitti_06: {kitti}/01-clip\n", "InputError", "duplicate", "01-clip"),
        (
            _clips(kitti_06="{kitti}/06-clip", kitti_derived_night_dim="{kitti}/01-clip"),
            "InputError",
            "set name 'kitti_derived_night_dim' is a derived-night set's name",
            "kitti_derived_night_dim:",
        ),
        (_clips(park="{kitti}/01-clip"), "InputError", "set name 'park' is a train scenario's name", "park:"),
        (_clips(open_road_night="{kitti}/01-clip"), "InputError", "is also a synthetic test set's", "open_road_night:"),
        (_clips(**{"KITTI-01": "{kitti}/01-clip"}), "InputError", "must be lower-case letters, digits", "KITTI-01"),
        (_clips(a="{kitti}/06-clip", b="{kitti}/06-clip/"), "InputError", "a and b are the same folder", "    b:"),
        (_clips(kitti_06=""), "InputError", "real.clips.kitti_06 must be a folder", "kitti_06:"),
        ("  clip: {kitti}/06-clip\n", "ConfigError", "unknown key 'clip' .*did you mean 'clips'", "clip:"),
    ],
)
def test_bad_real_clips_are_one_line_at_the_file(tmp_path, shared_data, clips, error, message, at):
    from pairvo.core.errors import ConfigError, InputError
    from pairvo.pipelines.report.config import check_real_clips, load_report_config

    # a paired night set is a synthetic test set of the report (the demo's open_road_night)
    path, text = _report_yaml(tmp_path, clips.format(kitti=shared_data / "kitti"), "{open_road_night: open_road}")
    with pytest.raises({"ConfigError": ConfigError, "InputError": InputError}[error], match=message) as err:
        check_real_clips(load_report_config(path).real)
    msg = str(err.value)
    assert msg.startswith(str(path)) and "\n" not in msg
    if at is not None:
        assert msg.startswith(f"{path}:{_line_of(text, at)}:"), msg


def test_a_missing_clip_stops_the_report_before_any_set_is_written(tmp_path, shared_data, tiny_features):
    from pairvo.core.errors import InputError
    from pairvo.pipelines.report.config import load_report_config
    from pairvo.pipelines.report.data import prepare_real_sets

    path, text = _report_yaml(tmp_path, _clips(kitti_06=shared_data / "kitti" / "06-clip", kitti_09=tmp_path / "no"))
    with pytest.raises(InputError, match=f"^{re.escape(str(path))}:{_line_of(text, 'kitti_09:')}: real.clips.kitti_09"):
        prepare_real_sets(load_report_config(path).real, tiny_features, tmp_path / "data")
    assert not (tmp_path / "data").exists()


@pytest.fixture(scope="module")
def two_clip_report(tiny_features, shared_data, tmp_path_factory):
    """The report on the tiny park dataset and both real KITTI clips (two road rules, the oracle; no
    derived nights, no normalisation comparison: the real sets are what is tested)."""
    from pairvo.pipelines.report.config import RealConfig, load_report_config
    from pairvo.pipelines.report.grid import run_grid

    root = tmp_path_factory.mktemp("clips")
    features = shutil.copytree(tiny_features, root / "features")  # the shared dataset stays as it is
    kitti = shared_data / "kitti"
    conf = dataclasses.replace(
        load_report_config("report", base=configs.checkout_root()),
        features=features,
        runs=root / "runs",
        train_scenarios=("park",),
        test_scenarios=("park",),
        methods=("ground_plane", "ground_plane_tracked", "geometric_oracle"),
        real=RealConfig(
            clips={"kitti_06": kitti / "06-clip", "kitti_01": kitti / "01-clip"},
            derived_night=False,
            compare_normalisations=False,
        ),
    )
    return run_grid(conf, root / "out"), features


def test_each_real_clip_is_a_test_set_with_its_road_cue_ratio(two_clip_report):
    from pairvo.pipelines.report.build import write_report
    from pairvo.pipelines.report.tables import ROAD_CUE_TITLE

    results, _ = two_clip_report
    assert {n: v["data"] for n, v in results.test_sets.items()} == {
        "park": "synthetic",
        "kitti_06": "real",
        "kitti_01": "real",
    }
    for name in ("kitti_06", "kitti_01"):
        cells = [c for c in results.cells if c["test"] == name]
        assert {c["method"] for c in cells} == {"ground_plane", "ground_plane_tracked", "geometric_oracle"}
        assert all(c["data"] == "real" and c["sequences"][0]["pairs"] == 50 for c in cells)
    data = json.loads(results.to_json())
    assert set(data["road_cue"]) == {"kitti_06", "kitti_01"}  # the real clips only, not the synthetic set
    for name, cue in data["road_cue"].items():
        assert cue["data"] == "real" and cue["camera_height_m"] == 1.65 and cue["pairs"] == 50
        for column in ("road_step", "road_step_fused"):
            s = cue[column]
            assert 40 <= s["pairs"] <= 50, (name, column)  # a road plane under the camera in most pairs
            # real, halved: the benchmark (bench_real_clips, half size) measures 0.99-1.01, |r − 1| 0.02-0.06
            assert 0.8 < s["median_ratio"] < 1.2 and 0 <= s["median_abs_error"] < 0.2, (name, column, s)
    html = write_report(results, results.figures["matrices"][0].parent.parent).read_text()
    md = (results.figures["matrices"][0].parent.parent / "report.md").read_text()
    for text in (md, html):
        assert ROAD_CUE_TITLE in text and "kitti_06 (real)" in text and "kitti_01 (real)" in text
    row = next(line for line in md.splitlines() if line.startswith("| kitti_01 (real) | 50 |"))
    assert f"{data['road_cue']['kitti_01']['road_step_fused']['median_ratio']:.3f}" in row
    assert any("traj-kitti_01__" in p.name for p in results.figures["trajectories"])


def test_the_road_cue_ratio_is_the_benchmarks_summary_of_the_sets_own_pairs(two_clip_report):
    """The report's ratio is step_ratio_stats (the one copy the benchmarks import) over the clip's
    own pair columns and metric targets, as the feature dataset holds them."""
    from pairvo.models.feature_spec import PAIR_FEATURES
    from pairvo.pipelines.baselines import load_baseline_sequences
    from pairvo.pipelines.report.road_cue import step_ratio_stats

    results, features = two_clip_report
    seq = load_baseline_sequences(features, ["kitti_01"], "test", 64, camera_height_m=1.65)[0]
    true = np.linalg.norm(seq.tensors.target[:, :3].astype(np.float64), axis=1)
    fused = seq.tensors.pairs[:, PAIR_FEATURES.index("road_step_fused")]
    assert results.road_cue["kitti_01"]["road_step_fused"] == step_ratio_stats(fused, true, 1.65)
    # a step the cue did not give (0) or that is not finite is not counted; the ratio is height × step / true
    assert step_ratio_stats([0.0, np.nan, 1.0, 2.0], [1.0, 1.0, 1.65, 1.65], 1.65) == {
        "pairs": 2,
        "median_ratio": 1.5,
        "median_abs_error": 0.5,
    }


def test_the_real_goals_are_evaluated_per_clip():
    from pairvo.pipelines.report.config import RealConfig, load_report_config
    from pairvo.pipelines.report.results import goals

    conf = dataclasses.replace(
        load_report_config("report", base=configs.checkout_root()),
        train_scenarios=("all",),
        test_scenarios=("park",),
        methods=("pairvo_lstm",),
        real=RealConfig(clips={"kitti_06": "a", "kitti_01": "b"}),
    )
    figures = {"kitti_06": (2.5, 0.4), "kitti_01": (7.0, 1.3)}  # 06 meets both goals, 01 neither
    cells = [
        {"method": "pairvo_lstm", "train": "all", "test": t, "drift_pct": d, "speed_rmse_mps": s}
        for t, (d, s) in figures.items()
    ]
    real = [g for g in goals(conf, cells, {}, "all") if "set" in g]
    assert [(g["set"], g["met"], g["value"]) for g in real] == [
        ("kitti_06", True, 2.5),
        ("kitti_06", True, 0.4),
        ("kitti_01", False, 7.0),
        ("kitti_01", False, 1.3),
    ]
    assert all(g["set"] in g["goal"] and "(real)" in g["goal"] for g in real)
