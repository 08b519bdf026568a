"""pairvo.core.config (build, fingerprint) and configs (the YAML loader, package data, the override folder)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import pytest

from pairvo import configs
from pairvo.core.config import build, fingerprint, to_plain
from pairvo.core.errors import ConfigError, InputError


class Colour(str, Enum):
    RED = "red"
    GREEN = "green"


@dataclass(frozen=True)
class Inner:
    colour: Colour = Colour.RED
    sizes: tuple[int, ...] = (1, 2)


@dataclass(frozen=True)
class Outer:
    lr: float = 0.003
    inner: Inner = field(default_factory=Inner)
    note: str | None = None


def test_build_recurses_converts_enums_and_tuples():
    conf = build(Outer, {"lr": 0.01, "inner": {"colour": "green", "sizes": [3, 4]}})
    assert conf == Outer(0.01, Inner(Colour.GREEN, (3, 4)))
    assert build(Outer, None) == Outer()


def test_unknown_key_names_file_line_and_the_closest_key():
    data = configs.parse_yaml("lr: 0.01\ninner:\n  colur: green\n", "conf.yaml")
    with pytest.raises(ConfigError) as err:
        build(Outer, data)
    assert str(err.value).startswith("conf.yaml:3: unknown key 'colur' in inner (did you mean 'colour'?)")


def test_a_bad_choice_names_the_choices():
    data = configs.parse_yaml("inner:\n  colour: gren\n", "conf.yaml")
    with pytest.raises(ConfigError, match=r"conf.yaml:2: inner.colour is 'gren' \(did you mean 'green'\?\)"):
        build(Outer, data)


def test_yaml_errors_and_duplicate_keys_carry_the_line():
    with pytest.raises(InputError, match=r"bad.yaml:2: not valid YAML"):
        configs.parse_yaml("a: 1\n  b: 2\n", "bad.yaml")
    with pytest.raises(InputError, match=r"dup.yaml:2: duplicate key 'a'"):
        configs.parse_yaml("a: 1\na: 2\n", "dup.yaml")


def test_fingerprint_is_canonical_and_sees_every_value():
    a = fingerprint({"x": 1, "conf": Outer()})
    assert a == fingerprint({"conf": Outer(), "x": 1})  # key order does not matter
    assert a != fingerprint({"x": 1, "conf": Outer(lr=0.004)})
    assert len(a) == 16 and len(fingerprint(1, digits=12)) == 12
    assert to_plain(Outer())["inner"] == {"colour": "red", "sizes": [1, 2]}


def test_packaged_presets_and_the_override_folder(tmp_path, monkeypatch):
    assert {"sift", "orb", "akaze"} <= set(configs.names("extract"))
    packaged = configs.config_path("extract", "sift")
    assert packaged.is_file() and packaged.parent.parent == configs.checkout_root() / "configs"
    (tmp_path / "extract").mkdir()
    (tmp_path / "extract" / "sift.yaml").write_text("name: mine\n")
    (tmp_path / "extract" / "mine.yaml").write_text("name: mine\n")
    monkeypatch.setenv(configs.OVERRIDE_ENV, str(tmp_path))
    assert configs.config_path("extract", "sift") == tmp_path / "extract" / "sift.yaml"
    assert "mine" in configs.names("extract")
    assert configs.load_config("extract", "mine")["name"] == "mine"
    with pytest.raises(ConfigError, match=r"unknown extract preset 'sfit' \(did you mean 'sift'\?\)"):
        configs.config_path("extract", "sfit")
