"""The report's ``pairvo_shipped`` rows: the shipped model of each train scenario
(models/pretrained/<train>/) scored as it is, nothing trained for it; a missing or mismatched
shipped model is skipped with a warning and a line in the notes, never scored."""

from __future__ import annotations

import dataclasses
import json

import pytest
from shipped_helpers import save_shipped

from pairvo.features.pair_tables import read_manifest
from pairvo.models.pretrained import PRETRAINED_ENV


def _report(features, runs, **fields):
    from pairvo.pipelines.report.config import RealConfig, load_report_config

    return dataclasses.replace(
        load_report_config("report"),
        features=features,
        runs=runs,
        train_scenarios=("park",),
        test_scenarios=("park",),
        methods=("pairvo_lstm", "pairvo_shipped"),
        real=RealConfig(clips=None, compare_normalisations=False),
        lstm={"max_epochs": 1},
        **fields,
    )


def _camera(features) -> dict:
    from pairvo.pipelines.training.lstm import training_camera

    manifest = read_manifest(features)
    assert manifest is not None
    names = [f"{e['scenario']}/{e['sequence']}" for e in manifest["sequences"] if e["split"] == "train"]
    camera = training_camera(manifest, names)
    assert camera is not None  # the tiny dataset has one camera
    return camera


@pytest.fixture(scope="module")
def shipped_report(tiny_features, tmp_path_factory):
    """A report with pairvo_lstm and pairvo_shipped on the tiny park dataset, a shipped ``park``
    matching it (sift, 128 tokens, its camera); → (config, results, root, train_lstm calls)."""
    import pairvo.pipelines.report.methods as methods
    from pairvo.pipelines.report.grid import run_grid

    root = tmp_path_factory.mktemp("shipped")
    save_shipped(root / "pretrained", "park", "sift", _camera(tiny_features), 128, "card-fp-park")
    calls: list[str] = []
    real_train = methods.train_lstm

    def counted_train(sc, **kw):
        calls.append(sc.scenario)
        return real_train(sc, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(PRETRAINED_ENV, str(root / "pretrained"))
        mp.setattr(methods, "train_lstm", counted_train)
        conf = _report(tiny_features, root / "runs")
        results = run_grid(conf, root / "out")
    return conf, results, root, calls


def test_the_shipped_rows_appear_and_nothing_is_trained_for_them(shipped_report):
    from pairvo.pipelines.report.markdown import render_markdown
    from pairvo.pipelines.report.methods import FEATURE_STAGE_METHODS, LstmMethod

    conf, results, root, calls = shipped_report
    assert calls == ["park"]  # one training run: pairvo_lstm's
    assert [p.name.split("-")[0] for p in (root / "runs").iterdir() if p.is_dir()] == ["park"]
    shipped = [c for c in results.cells if c["method"] == "pairvo_shipped"]
    assert [(c["train"], c["test"]) for c in shipped] == [("park", "park")]
    mine = next(c for c in results.cells if c["method"] == "pairvo_lstm")
    assert shipped[0]["ate_se3_m"] is not None and shipped[0]["ate_se3_m"] != mine["ate_se3_m"]
    assert "not retrained" in results.methods["pairvo_shipped"]["description"]
    assert "pairvo_shipped" in FEATURE_STAGE_METHODS
    cost = results.cost["methods"]["pairvo_shipped"]
    assert cost["train_wall_time_s"] == 12.5  # the card's, there is no summary.json
    assert cost["parameters"] == LstmMethod(root / "pretrained" / "park").cost()["parameters"]
    assert not any("pairvo_shipped" in n for n in results.notes)
    assert all("pairvo_shipped" not in json.dumps(g) for g in results.goals)  # not a baseline the goals beat
    assert "pairvo_shipped" in render_markdown(results)


def test_a_missing_or_mismatched_shipped_model_is_skipped_with_a_note(
    shipped_report, tiny_features, tmp_path, monkeypatch, caplog
):
    from pairvo.pipelines.report.grid import run_grid
    from pairvo.pipelines.report.html_page import render_html
    from pairvo.pipelines.report.markdown import render_markdown
    from pairvo.pipelines.report.methods import shipped_method_for

    conf, _, root, _ = shipped_report
    caplog.set_level("WARNING", logger="pairvo.report")
    monkeypatch.setenv(PRETRAINED_ENV, str(tmp_path / "empty"))
    results = run_grid(conf, tmp_path / "out")  # pairvo_lstm's run is reused
    assert {c["method"] for c in results.cells} == {"pairvo_lstm"}
    note = next(n for n in results.notes if n.startswith("pairvo_shipped trained on park: not scored"))
    assert "make models" in note and "make models" in caplog.text
    markdown = render_markdown(results)  # a listed method without cells renders (its rows are absent)
    assert note in markdown and note.split(",")[0] in render_html(results)
    # a shipped model of another preset, tokens or camera: skipped, and the note says why
    cam = _camera(tiny_features)
    for args, why in (
        (("orb", cam, 128), "it was trained on 'orb' features"),
        (("sift", cam, 64), "it reads 64 tokens per pair, the report loads 128"),
        (("sift", {**cam, "width": cam["width"] * 2}, 128), "px wide images"),
        (("sift", None, 128), "no camera width"),
    ):
        pretrained = tmp_path / "other" / why[:8].replace(" ", "_")
        save_shipped(pretrained, "park", *args)
        notes: list[str] = []
        assert shipped_method_for(conf, "park", notes, root=pretrained) == {}
        assert len(notes) == 1 and why in notes[0], notes
    notes = []
    assert list(shipped_method_for(conf, "park", notes, root=root / "pretrained")) == ["pairvo_shipped"] and not notes
