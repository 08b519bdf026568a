"""`make setup`: a no-op on an unchanged checkout, a rebuild for a .venv made by another checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")


def fake_checkout(root: Path, venv_of: Path) -> Path:
    """The Makefile, its dependency files and a .venv (no real Python) that ``venv_of`` built."""
    root.mkdir(parents=True)
    shutil.copy(REPO / "Makefile", root / "Makefile")
    for name in ("pyproject.toml", "constraints.txt"):
        (root / name).write_text("# fake\n")
    bin_ = root / ".venv" / "bin"
    bin_.mkdir(parents=True)
    (bin_ / "python").write_text("#!/bin/sh\nexit 0\n")
    (bin_ / "python").chmod(0o755)
    (bin_ / "pip").write_text(f"#!{venv_of}/.venv/bin/python\nimport pip\n")
    site = root / ".venv" / "lib" / "python3.11" / "site-packages"
    site.mkdir(parents=True)
    (site / "__editable___pairvo_0_1_0_finder.py").write_text(
        f"MAPPING: dict[str, str] = {{'features': '{venv_of}/features', 'pipelines': '{venv_of}/pipelines'}}\n"
    )
    stamp = root / ".venv" / ".installed"
    stamp.touch()
    later = time.time() + 5
    os.utime(stamp, (later, later))  # installed after the dependency files last changed
    return root


def make(root: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-C", str(root), *args], capture_output=True, text=True, timeout=60)


def test_setup_is_a_no_op_for_a_venv_of_this_checkout(tmp_path):
    root = tmp_path.resolve() / "here"
    fake_checkout(root, root)
    assert make(root, "-q", "setup").returncode == 0  # up to date: nothing would run


@pytest.mark.parametrize("what", ["moved", "copied-finder"])
def test_a_venv_built_elsewhere_is_rebuilt(tmp_path, what):
    root = tmp_path.resolve() / "here"
    fake_checkout(root, tmp_path.resolve() / "old-checkout")
    if what == "copied-finder":  # scripts rewritten, but the editable install still points at the old source
        (root / ".venv" / "bin" / "pip").write_text(f"#!{root}/.venv/bin/python\n")
    assert make(root, "-q", "setup").returncode != 0
    dry = make(root, "-n", "setup")
    assert dry.returncode == 0, dry.stderr
    assert "built for another checkout" in dry.stdout and "rm -rf .venv" in dry.stdout


def test_this_checkouts_venv_is_not_taken_for_another_ones():
    if not (REPO / ".venv" / ".installed").is_file() or Path(os.sys.prefix).resolve() != (REPO / ".venv").resolve():
        pytest.skip("the tests do not run from this checkout's .venv")
    dry = make(REPO, "-n", "setup")
    assert dry.returncode == 0 and "another checkout" not in dry.stdout and "rm -rf" not in dry.stdout


def test_make_test_runs_every_tier_and_test_fast_leaves_out_the_slow_one():
    """CI's `make test` runs the whole suite; `make test-fast` only deselects the `slow` marker,
    which tests/conftest.py puts on the tests that render, train, build wheels and the like."""
    recipes = make(REPO, "-n", "test", "test-fast").stdout.splitlines()
    pytest_lines = [line for line in recipes if "-m pytest" in line]
    assert len(pytest_lines) == 2
    full, fast = pytest_lines
    assert " -m " not in full.replace("-m pytest", "") and full.rstrip().endswith("pytest -q")
    assert fast.rstrip().endswith('-m "not slow"')


def test_the_slow_tier_holds_what_renders_and_the_fast_tier_holds_the_rest():
    from slow_tier import SLOW_MODULES

    assert all((REPO / "tests" / m).is_file() for m in SLOW_MODULES)  # no stale entry
    listed = subprocess.run(
        [os.sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--collect-only", "-m", "slow"],
        cwd=REPO,
        capture_output=True,
        text=True,
    ).stdout
    slow = {line.split("::")[0] for line in listed.splitlines() if "::" in line}
    assert "tests/test_demo.py" in slow and "tests/test_build_models.py" in slow and "tests/test_install.py" in slow
    assert any("test_road_photometric.py" in line and "feature_stage" in line for line in listed.splitlines())
    assert "tests/test_geometry.py" not in slow and "tests/test_metrics.py" not in slow
