from __future__ import annotations

import pytest

from pairvo.core.errors import ConfigError
from pairvo.pipelines.baselines import BaselineKind, build_baseline, fit_baselines, load_baseline, load_baselines_config
from pairvo.pipelines.baselines.common import plain


def test_yaml_defaults_are_the_code_defaults():
    conf = load_baselines_config()
    assert set(conf) == {k.value for k in BaselineKind}
    for name, options in conf.items():
        assert plain(build_baseline(name, options).config) == plain(build_baseline(name).config), name


def test_bad_config_names_the_file(tmp_path):
    bad = tmp_path / "b.yaml"
    bad.write_text("deepvo: {epochz: 3}\n")  # a config file's error, as every config's: ConfigError at file:line
    with pytest.raises(ConfigError, match=r"b.yaml:1: unknown option 'epochz' in deepvo"):
        load_baselines_config(bad)
    bad.write_text("lstm: {}\n")
    with pytest.raises(ConfigError, match="b.yaml:1: unknown baseline"):
        load_baselines_config(bad)


def test_fit_baselines_reuses_finished_work(tiny_features, tmp_path):
    conf = {"geometric": {}, "geometric_oracle": {}}
    first = fit_baselines(conf, tiny_features, ["park"], tmp_path)
    assert {p.parent for p in first.values()} == {tmp_path} and len(set(first.values())) == 2
    stamp = {n: (p / "baseline.json").stat().st_mtime_ns for n, p in first.items()}
    again = fit_baselines(conf, tiny_features, ["park"], tmp_path)
    assert again == first and {n: (p / "baseline.json").stat().st_mtime_ns for n, p in again.items()} == stamp
    assert load_baseline(first["geometric_oracle"]).oracle
    assert not list(tmp_path.glob(".*"))  # no temp folders left behind
