"""Issue 12: every bad input is one line (anything else is a traceback with a hint to report it),
numeric options are refused at parse time, and a corrupt manifest or a sequence without enough
ground truth is named."""

from __future__ import annotations

import argparse
import errno
import logging
import signal

import numpy as np
import pytest

from pairvo.core.errors import InputError, Interrupted
from pairvo.pipelines.common import cli as cli_module


@pytest.mark.parametrize(
    "exc, rc, needle",
    [
        (InputError("a.txt", "expected 12 numbers, got 11", line=3), 2, "job: error: a.txt:3: expected 12 numbers"),
        (
            FileNotFoundError(errno.ENOENT, "No such file or directory", "/x/y.txt"),
            2,
            "job: error: /x/y.txt: No such file or directory",
        ),
        (OSError(errno.ENOSPC, "No space left on device", "/x/out.txt"), 2, "job: error: /x/out.txt: No space left"),
        (KeyboardInterrupt(), 130, "job: interrupted (SIGINT)"),
        (Interrupted(signal.SIGHUP), 128 + signal.SIGHUP, "job: interrupted (SIGHUP)"),
    ],
)
def test_known_errors_are_one_line(capsys, exc, rc, needle):
    def main(args):
        raise exc

    assert cli_module.run(argparse.ArgumentParser(prog="job"), main, []) == rc
    err = capsys.readouterr().err.strip()
    assert err.startswith(needle) and len(err.splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize(
    "exc",
    [
        ValueError("operands could not be broadcast"),
        KeyError("config"),
        OSError(errno.EIO, "Input/output error"),
        RuntimeError("boom"),
    ],
)
def test_anything_else_is_a_bug_with_its_traceback_and_a_hint(capsys, exc):
    def main(args):
        raise exc

    assert cli_module.run(argparse.ArgumentParser(prog="job"), main, []) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and type(exc).__name__ in err
    assert err.strip().splitlines()[-1] == f"job: internal error: {cli_module.REPORT_HINT}"
    with pytest.raises(type(exc)):  # --debug: the plain exception
        cli_module.run(argparse.ArgumentParser(prog="job"), main, ["--debug"])


@pytest.mark.parametrize(
    "argv, option",
    [
        (["--epochs", "0"], "--epochs"),
        (["--epochs", "-1"], "--epochs"),
        (["--batch-size", "0"], "--batch-size"),
        (["--lr", "nan"], "--lr"),
        (["--patience", "-2"], "--patience"),
    ],
)
def test_train_lstm_numeric_options_are_refused_at_parse_time(capsys, argv, option):
    from pairvo.pipelines.train_lstm import cli as train

    assert train(["--scenario", "park", *argv]) == 2
    err = capsys.readouterr().err
    assert f"argument {option}: expected" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, option",
    [
        (["--sequences", "0"], "--sequences"),
        (["--frames", "1"], "--frames"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_synthesize_numeric_options_are_refused_at_parse_time(tmp_path, capsys, argv, option):
    from pairvo.pipelines.synthesize import cli as synthesize

    assert synthesize(["--scenario", "park", "--out", str(tmp_path), *argv]) == 2
    assert f"argument {option}: expected an integer >=" in capsys.readouterr().err


def test_a_corrupt_manifest_is_named(tmp_path, capsys):
    from pairvo.features.pair_tables import read_manifest
    from pairvo.pipelines.train_lstm import cli as train

    (tmp_path / "_manifest.json").write_text('{"schema_version": 3, "sequences": [')
    with pytest.raises(InputError, match=r"_manifest\.json:1: not valid JSON"):
        read_manifest(tmp_path)
    assert train(["--scenario", "park", "--features", str(tmp_path), "--runs", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err.strip()
    assert "_manifest.json" in err and len(err.splitlines()) == 1


def test_evaluation_scores_only_the_pairs_with_ground_truth(caplog):
    from types import SimpleNamespace

    from pairvo.pipelines.evaluate import _scored_pairs

    target = np.zeros((10, 6))
    target[7:] = np.nan
    caplog.set_level(logging.WARNING, logger="pairvo")
    assert _scored_pairs(SimpleNamespace(name="k/06", target=target)) == 7
    assert "first 7 of 10 pairs" in caplog.text
    target[1:] = np.nan
    with pytest.raises(InputError, match="scoring needs 2"):
        _scored_pairs(SimpleNamespace(name="k/06", target=target))
