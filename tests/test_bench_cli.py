"""Every benchmark script answers ``--help`` with its docstring and refuses unknown options,
instead of starting a run that can take an hour (``benchmarks/common.parse_no_options`` for those
without options of their own)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.common import parse_no_options

ROOT = Path(__file__).resolve().parents[1]
BENCHES = sorted(p.stem for p in (ROOT / "benchmarks").glob("bench_*.py"))


def test_parse_no_options_help_prints_the_docstring(capsys):
    with pytest.raises(SystemExit) as exc:
        parse_no_options("What this benchmark measures.\n\nWrites results/x.json.", ["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "What this benchmark measures." in out and "Writes results/x.json." in out


def test_parse_no_options_refuses_an_argument(capsys):
    with pytest.raises(SystemExit) as exc:
        parse_no_options("doc", ["--seeds", "3"])
    assert exc.value.code == 2
    assert "unrecognized arguments: --seeds 3" in capsys.readouterr().err


def _main_guard_parses(source: str) -> bool:
    """Whether a script's ``if __name__ == "__main__":`` block parses its command line first: a
    call of ``parse_no_options`` there, or an argparse parser in the script."""
    tree = ast.parse(source)
    for node in tree.body:
        if isinstance(node, ast.If) and "__main__" in ast.unparse(node.test):
            calls = {ast.unparse(c.func) for c in ast.walk(node) if isinstance(c, ast.Call)}
            return "parse_no_options" in calls or "argparse.ArgumentParser" in source
    return False


@pytest.mark.parametrize("name", BENCHES)
def test_every_benchmark_parses_its_command_line(name):
    assert _main_guard_parses((ROOT / "benchmarks" / f"{name}.py").read_text()), (
        f"benchmarks/{name}.py runs without parsing its command line: `--help` would start the run"
    )


def test_a_benchmark_answers_help_without_running():
    """``--help`` exits 0 at once with the docstring (before, bench_road_cue ignored it, ran for
    minutes and rewrote its results file)."""
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.bench_road_cue", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("usage:") and "road cue before and after" in proc.stdout
