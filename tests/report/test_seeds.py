"""The scenario report over several training seeds: the ``seeds`` key, the spread (mean ± std of
every cell's figures and of the generalization figure) and its tables; one seed: no spread."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest
import yaml

from pairvo import configs


def _write_report_yaml(folder, **keys):
    """The packaged report.yaml with ``keys`` replaced (None: left out), written to ``folder``."""
    data = yaml.safe_load(configs.config_path(None, "report").read_text())
    for k, v in keys.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    path = folder / "report.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("seeds", "message"),
    [
        ([], "seeds is empty"),
        ([0, 1, 0], "seeds must be distinct"),
        ([0, -1], r"seeds\[1\] must be >= 0, got -1"),
        ([0, 1.5], r"seeds\[1\] must be an integer, got 1.5"),
        (["a"], r"seeds\[0\] must be an integer, got 'a'"),
        (True, r"seeds\[0\] must be an integer, got True"),
    ],
)
def test_bad_seeds_are_one_line_at_the_file(tmp_path, seeds, message):
    from pairvo.core.errors import ConfigError
    from pairvo.pipelines.report.config import load_report_config

    path = _write_report_yaml(tmp_path, seeds=seeds)
    with pytest.raises(ConfigError, match=message) as err:
        load_report_config(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_seeds_default_to_one_and_an_int_is_a_list_of_one(tmp_path):
    from pairvo.core.errors import ConfigError
    from pairvo.pipelines.report.config import load_report_config

    assert load_report_config("report").seeds == (0,)  # the packaged report: one seed, today's numbers
    assert load_report_config(_write_report_yaml(tmp_path, seeds=None)).seeds == (0,)
    assert load_report_config(_write_report_yaml(tmp_path, seeds=3)).seeds == (3,)
    assert load_report_config(_write_report_yaml(tmp_path, seeds=[2, 0, 1])).seeds == (2, 0, 1)
    with pytest.raises(ConfigError, match=r"lstm.seed is the report's seeds: give seeds: \[4\]"):
        load_report_config(_write_report_yaml(tmp_path, lstm={"max_epochs": 2, "seed": 4}))


def _constructed_seed_cells(seeds):
    """{seed: cells} on a straight constructed path: pairvo_lstm overshoots each step by a factor
    that depends on the seed (and more off its own scenario), geometric (deterministic) only in
    the first seed's cells, as the grid scores it."""
    from pairvo.core.geometry import compose_relative
    from pairvo.pipelines.report.scoring import Cell, score

    rel = np.zeros((30, 6))
    rel[:, 2] = 1.0
    gt, stamps = compose_relative(rel), np.arange(31) * 0.1
    scenarios = ["open_road", "park"]
    out = {}
    for k, seed in enumerate(seeds):
        cells = []
        for m, over in (("pairvo_lstm", 0.01 * (1 + seed)), ("geometric", 0.05)):
            if m == "geometric" and k > 0:
                continue
            for tr in scenarios:
                for te in scenarios:
                    est = rel.copy()
                    est[:, 2] *= 1.0 + over * (1.0 if tr == te else 3.0)
                    row = {"sequence": f"{te}/00", "pairs": 30, "ms_per_frame": 1.0}
                    row.update(score(gt, compose_relative(est), stamps, 2.0))
                    cells.append(Cell(m, tr, te, "synthetic", [row]))
        out[seed] = cells
    return out


def test_the_spread_is_mean_and_sample_std_of_each_seed(tmp_path):
    from pairvo.pipelines.report.scoring import generalization
    from pairvo.pipelines.report.spread import seed_spread, stats

    assert stats([1.0, 2.0, None, 4.0]) == {
        "mean": pytest.approx(7 / 3),
        "std": pytest.approx(float(np.std([1, 2, 4], ddof=1))),
        "n": 3,
        "values": [1.0, 2.0, None, 4.0],
    }
    assert stats([5.0])["std"] is None and stats([None])["mean"] is None
    seed_cells = _constructed_seed_cells([0, 1, 2])
    assert seed_spread({0: seed_cells[0]}, {"pairvo_lstm"}, ["pairvo_lstm", "geometric"]) is None
    spread = seed_spread(seed_cells, {"pairvo_lstm"}, ["pairvo_lstm", "geometric"])
    assert spread is not None and spread["seeds"] == [0, 1, 2] and len(spread["cells"]) == 8
    lstm = next(c for c in spread["cells"] if (c["method"], c["train"], c["test"]) == ("pairvo_lstm", "park", "park"))
    expected = [
        next(c for c in seed_cells[s] if c.method == "pairvo_lstm" and c.train == c.test == "park") for s in (0, 1, 2)
    ]
    ate = [c.to_dict()["ate_se3_m"] for c in expected]
    assert lstm["metrics"]["ate_se3_m"]["values"] == ate and len(set(ate)) == 3
    assert lstm["metrics"]["ate_se3_m"]["std"] == pytest.approx(float(np.std(ate, ddof=1)))
    assert lstm["motion_subsets"]["straight"]["t_rmse_pct"]["mean"] == pytest.approx(2.0, rel=1e-6)  # 1, 2, 3 %
    assert "n_pairs" not in lstm["metrics"] and "sequences" not in lstm["metrics"]
    geometric = next(c for c in spread["cells"] if c["method"] == "geometric")
    assert geometric["deterministic"] and geometric["seeds"] == [0] and geometric["metrics"]["ate_se3_m"]["std"] is None
    gen = spread["generalization_ate"]
    per_seed = [generalization(seed_cells[s], "pairvo_lstm") for s in (0, 1, 2)]
    measured = [v for v in per_seed if v is not None]
    assert len(measured) == 3 and gen["pairvo_lstm"]["values"] == per_seed
    assert gen["pairvo_lstm"]["mean"] == pytest.approx(np.mean(measured))
    assert gen["pairvo_lstm"]["std"] == pytest.approx(np.std(measured, ddof=1))
    assert gen["geometric"]["deterministic"] and gen["geometric"]["n"] == 1
    json.dumps(spread)  # plain JSON


@pytest.fixture(scope="module")
def two_seed_report(tiny_features, tmp_path_factory):
    """A 2-seed report on the tiny park dataset (pairvo_lstm 3 epochs without the rule-deviation
    penalty, each seed its own training; geometric; a 1-epoch deepvo)."""
    from pairvo.pipelines.report.config import RealConfig, load_report_config
    from pairvo.pipelines.report.grid import run_grid

    root = tmp_path_factory.mktemp("seeds")
    baselines = yaml.safe_load(configs.config_path(None, "baselines").read_text())
    (root / "baselines.yaml").write_text(
        yaml.safe_dump({"geometric": {}, "deepvo": {**baselines["deepvo"], "epochs": 1, "width": 96, "height": 32}})
    )
    conf = dataclasses.replace(
        load_report_config("report"),
        features=tiny_features,
        runs=root / "runs",
        train_scenarios=("park",),
        test_scenarios=("park",),
        methods=("pairvo_lstm", "geometric", "deepvo"),
        real=RealConfig(clips=None, compare_normalisations=False),
        lstm={"max_epochs": 3, "rule_deviation_weight": 0.0},
        baselines=root / "baselines.yaml",
        seeds=(0, 1),
    )
    return conf, run_grid(conf, root / "out"), root


def _spread_cell(spread, method):
    return next(c for c in spread["cells"] if c["method"] == method)


def test_a_two_seed_report_has_the_spread_of_each_seeded_method(two_seed_report):
    from pairvo.pipelines.report.html_page import render_html
    from pairvo.pipelines.report.markdown import render_markdown
    from pairvo.pipelines.report.spread import SPREAD_GENERALIZATION_TITLE, SPREAD_TITLE

    conf, results, root = two_seed_report
    spread = results.to_dict()["seed_spread"]
    assert spread["seeds"] == [0, 1]
    for c in spread["cells"]:
        for key, s in c["metrics"].items():
            got = [v for v in s["values"] if v is not None]
            assert s["n"] == len(got), key
            if got:
                assert s["mean"] == pytest.approx(np.mean(got)), key
    lstm, deepvo, geometric = (_spread_cell(spread, m) for m in ("pairvo_lstm", "deepvo", "geometric"))
    assert not lstm["deterministic"] and lstm["seeds"] == [0, 1]
    ate = lstm["metrics"]["ate_se3_m"]["values"]
    runs = root / "runs"
    folders = sorted(p.parent for p in runs.glob("park-*/summary.json"))
    summaries = [json.loads((p / "summary.json").read_text()) for p in folders]
    assert len(summaries) == 2 and len(ate) == 2
    # another seed, another training: the validation curves differ
    curves = [[r["val_loss"] for r in csv.DictReader((p / "metrics.csv").open()) if r["val_loss"]] for p in folders]
    assert curves[0] != curves[1]
    if any(not s["kept_initial_model"] for s in summaries):
        assert ate[0] != ate[1]  # another model
    else:  # on this tiny set the road rule can outlast 3 epochs: both seeds keep it, and score alike
        assert ate[0] == ate[1]
    assert lstm["metrics"]["ate_se3_m"]["std"] == pytest.approx(float(np.std(ate, ddof=1)))
    assert not deepvo["deterministic"] and deepvo["metrics"]["ate_se3_m"]["n"] == 2
    assert geometric["deterministic"] and geometric["metrics"]["ate_se3_m"]["n"] == 1
    # the first seed's values are the report's own cells
    first = next(c for c in results.cells if c["method"] == "pairvo_lstm")
    assert ate[0] == first["ate_se3_m"]
    # each seed its own folder: two LSTM runs, two deepvo fits, one geometric fit
    assert len([p for p in runs.glob("park-*") if (p / "summary.json").is_file()]) == 2
    assert len(list((runs / "baselines" / "park").glob("deepvo-*"))) == 2
    assert len(list((runs / "baselines" / "park").glob("geometric-*"))) == 1
    md = render_markdown(results)
    assert f"## {SPREAD_TITLE}" in md and f"## {SPREAD_GENERALIZATION_TITLE}" in md
    assert "over 2 training seeds (0, 1)" in md and "deterministic methods (geometric)" in md
    row = next(line for line in md.splitlines() if line.startswith("| pairvo_lstm | park | park (synthetic) | 2 |"))
    assert " ± " in row
    row = next(line for line in md.splitlines() if line.startswith("| geometric | park | park (synthetic) |"))
    assert "| deterministic |" in row and "±" not in row
    assert SPREAD_TITLE in render_html(results)


def test_a_second_run_reuses_every_seed_and_one_seed_is_todays_report(two_seed_report):
    from pairvo.pipelines.report.grid import run_grid
    from pairvo.pipelines.report.markdown import render_markdown
    from pairvo.pipelines.report.methods import fit_baselines_for, train_lstm_for

    conf, results, root = two_seed_report
    stamps = {p: p.stat().st_mtime_ns for p in (root / "runs").rglob("*") if p.is_file()}
    assert train_lstm_for(conf, "park", conf.features, conf.runs, 1).parent == conf.runs
    assert set(fit_baselines_for(conf, "park", conf.features, conf.runs, seed=1, seeded_only=True)) == {"deepvo"}
    one = run_grid(dataclasses.replace(conf, seeds=(0,)), root / "out-one")
    assert {p: p.stat().st_mtime_ns for p in (root / "runs").rglob("*") if p.is_file()} == stamps  # all reused
    assert one.seed_spread is None and "seed_spread" not in one.to_dict()
    assert "Spread over seeds" not in render_markdown(one)

    def timeless(cells):  # prediction time is measured anew each run
        return [
            {**c, "ms_per_frame": None, "sequences": [{**s, "ms_per_frame": None} for s in c["sequences"]]}
            for c in cells
        ]

    assert timeless(one.cells) == timeless(results.cells)  # the tables are the first seed's
    assert one.generalization_ate == results.generalization_ate and one.goals == results.goals
