"""vo-infer with the shipped models (models/pretrained/): a bare name picks one, ``all`` is the
default, an unknown name is one line naming the shipped ones, and a path works as before."""

from __future__ import annotations

import json

import numpy as np
import pytest
from infer_helpers import INTRINSICS, folder_reader
from shipped_helpers import save_shipped

from pairvo.models.pretrained import DEFAULT_MODEL, PRETRAINED_ENV, SHIPPED, pretrained_root, shipped_names
from pairvo.models.stepper import resolve_model
from pairvo.pipelines.infer import build_parser, cli, infer


@pytest.fixture(scope="module")
def shipped_root(tmp_path_factory):
    """A pretrained root holding ``all`` and ``park`` (no ``open_road``, no ``night``)."""
    root = tmp_path_factory.mktemp("pretrained")
    save_shipped(root, "all", run_fingerprint="card-fp-all")
    save_shipped(root, "park")
    return root


@pytest.fixture
def shipped(shipped_root, monkeypatch):
    monkeypatch.setenv(PRETRAINED_ENV, str(shipped_root))
    return shipped_root


def run_cli(frames, out, *extra: str) -> int:
    return cli(["--input", str(frames), *INTRINSICS, "--out", str(out), "--no-progress", *extra])


def test_the_environment_names_the_pretrained_root(shipped):
    assert pretrained_root() == shipped and pretrained_root("/elsewhere").as_posix() == "/elsewhere"
    assert shipped_names() == ["park", "all"]
    assert DEFAULT_MODEL == "all" and build_parser().parse_args(["--input", "x", "--out", "y"]).model == "all"
    assert resolve_model(None) == resolve_model("all")
    assert resolve_model(None).shipped == "all" and resolve_model(None).path == shipped / "all"
    assert resolve_model("park", "onnx").path == shipped / "park" / "model.onnx"
    assert resolve_model(str(shipped / "park")).shipped is None  # a path is a path


def test_no_model_runs_the_shipped_all_and_records_its_card(shipped, orb_run, frames, tmp_path, capsys):
    assert run_cli(frames, tmp_path / "t.txt") == 0
    assert "10 poses" in capsys.readouterr().out
    record = json.loads((tmp_path / "t.txt.json").read_text())
    assert record["shipped_model"] == {"name": "all", "run_fingerprint": "card-fp-all"}
    assert record["model"] == str(shipped / "all") and record["backend"] == "torch"
    # the same weights as a run folder given by path: the same trajectory, and no shipped entry
    ref = infer(str(shipped / "all"), folder_reader(frames), tmp_path / "p.txt", progress=False)
    assert ref.shipped is None and json.loads((tmp_path / "p.txt.json").read_text())["shipped_model"] is None
    mine = infer("all", folder_reader(frames), tmp_path / "a.txt", progress=False)
    np.testing.assert_array_equal(mine.poses, ref.poses)
    # an untrained orb run built the same way (torch seed 0) is the same model
    np.testing.assert_array_equal(
        infer(orb_run, folder_reader(frames), tmp_path / "o.txt", progress=False).poses, ref.poses
    )


def test_a_shipped_name_with_the_onnx_backend_runs_its_export(shipped, frames, tmp_path):
    assert run_cli(frames, tmp_path / "t.txt", "--model", "park", "--backend", "onnx") == 0
    record = json.loads((tmp_path / "t.txt.json").read_text())
    assert record["backend"] == "onnx" and record["model"] == str(shipped / "park" / "model.onnx")
    assert record["shipped_model"] == {"name": "park", "run_fingerprint": "fp-park"}
    assert record["frames"] == 10


def test_an_unknown_name_is_one_line_naming_the_shipped_models(shipped, frames, tmp_path, capsys):
    rc = run_cli(frames, tmp_path / "t.txt", "--model", "al")
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "model does not exist" in lines[0] and "(did you mean 'all'?)" in lines[0]
    assert f"shipped names: {', '.join(SHIPPED)}" in lines[0]
    # a shipped name whose files are not there says how to build them
    assert run_cli(frames, tmp_path / "t.txt", "--model", "night") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "lacks model.pt" in err and "make models" in err
    assert not (tmp_path / "t.txt").exists()


def test_a_path_still_works(shipped, orb_run, frames, tmp_path):
    assert run_cli(frames, tmp_path / "t.txt", "--model", str(orb_run)) == 0
    record = json.loads((tmp_path / "t.txt.json").read_text())
    assert record["model"] == str(orb_run) and record["shipped_model"] is None
