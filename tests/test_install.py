"""A non-editable install works: the wheel of this checkout, installed into a fresh virtual environment,
runs its console scripts from a folder outside the checkout, finding the presets (configs/) and the
renderer's shaders as package data.

The fresh environment gets the project's dependencies from this environment's site-packages through a
plain path line in a .pth file: such a line only extends sys.path, so the editable install's finder
(itself started by a .pth over there) never runs, and ``pairvo`` can come from the wheel alone.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest
from infer_helpers import CX, CY, FX, FY, save_untrained, write_frames

from pairvo.core.trajectory_io import read_tum
from pairvo.features.pair_tables import read_manifest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("core", "configs", "features", "models", "pipelines")
#: what never belongs in a wheel's source tree (also what a copy of the checkout leaves out without git)
NOT_SOURCE = (
    ".git",
    ".venv",
    "build",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    ".hypothesis",
    ".mypy_cache",
    "outputs",
    "*.ckpt",
    "*.onnx",
)


def _missing(why: str) -> None:
    """Skip for a missing tool, but fail under CI=true (as tests/conftest.py's shared_data does)."""
    if os.environ.get("CI") == "true":
        pytest.fail(f"{why}, and CI=true requires the install test")
    pytest.skip(why)


def _copy_checkout(dest: Path) -> Path:
    """The checkout's files, as a checkout holds them: tracked and untracked-but-not-ignored ones.

    The wheel is built from this copy, not in place: an in-place build writes build/ and *.egg-info
    into the checkout, and setuptools would package a stale build/lib left there by an earlier build.
    """
    git = shutil.which("git")
    listed = (
        subprocess.run(
            [git, "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=REPO,
            capture_output=True,
            check=False,
        )
        if git
        else None
    )
    if listed is None or listed.returncode != 0:
        return Path(shutil.copytree(REPO, dest, ignore=shutil.ignore_patterns(*NOT_SOURCE)))
    for name in filter(None, listed.stdout.decode().split("\0")):
        src = REPO / name
        if src.is_file():  # a tracked file deleted in the working tree is not part of it
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    return dest


def _env() -> dict[str, str]:
    """The environment of the installed tools: nothing that points back into the checkout."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PAIRVO_CONFIGS", "VIRTUAL_ENV")}
    env["PYTHONNOUSERSITE"] = "1"
    return env


def _run(args: list, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [str(a) for a in args], cwd=cwd, env=_env(), capture_output=True, text=True, check=False, timeout=timeout
    )
    assert proc.returncode == 0, f"{args[0]} exited {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The bin/ folder of a fresh venv holding the wheel of this checkout (installed with --no-deps)."""
    try:
        import pip  # noqa: F401
    except ImportError:
        _missing("pip is not installed in this environment (it builds and installs the wheel)")
    root = tmp_path_factory.mktemp("install")
    src = _copy_checkout(root / "src")
    wheels = root / "wheels"
    # offline: no index, no build isolation (setuptools and wheel come from this environment)
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-q",
            "-w",
            wheels,
            src,
        ],
        cwd=root,
    )
    (wheel,) = wheels.glob("pairvo-*.whl")
    shutil.copy(wheel, root / "built.whl")  # for the top-level test
    venv = root / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=root)
    python = venv / "bin" / "python"
    site = Path(
        _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=root).stdout.strip()
    )
    (site / "_pairvo_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index", "-q", wheel], cwd=root)
    return venv / "bin"


def test_the_wheel_installs_one_top_level_name_pairvo(installed):
    """Nothing but ``pairvo`` (and its dist-info) at the top of the wheel: no ``core`` or ``models`` to
    shadow, or be shadowed by, another package's."""
    with zipfile.ZipFile(installed.parent.parent / "built.whl") as whl:
        top = {name.split("/")[0] for name in whl.namelist()}
    assert {t for t in top if not t.endswith(".dist-info")} == {"pairvo"}, sorted(top)
    with zipfile.ZipFile(installed.parent.parent / "built.whl") as whl:
        below = {name.split("/")[1] for name in whl.namelist() if name.startswith("pairvo/")}
    assert below == set(PACKAGES), sorted(below)


def test_pyproject_lists_every_package_folder():
    """setuptools' package-dir mapping needs the packages listed: a new folder with an ``__init__.py``
    that is not in pyproject.toml would be left out of the wheel."""
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        "pairvo." + ".".join(init.parent.relative_to(REPO).parts)
        for package in PACKAGES
        for init in (REPO / package).rglob("__init__.py")
        if "__pycache__" not in init.parts
    }
    assert listed == found, f"pyproject.toml lists {sorted(listed - found)} and misses {sorted(found - listed)}"


@pytest.fixture
def outside(tmp_path) -> Path:
    """A working folder outside the checkout."""
    work = tmp_path / "work"
    work.mkdir()
    assert REPO not in work.parents
    return work


def write_clip(folder: Path, n: int = 8) -> Path:
    """A KITTI-layout clip (image_0/, calib.txt, times.txt, poses.txt) of ``n`` frames of
    infer_helpers' moving camera, intrinsics FX FY CX CY."""
    write_frames(folder / "image_0", n)
    (folder / "calib.txt").write_text(f"P0: {FX} 0 {CX} 0 0 {FY} {CY} 0 0 0 1 0\n")
    (folder / "times.txt").write_text("".join(f"{i / 10:.6f}\n" for i in range(n)))
    (folder / "poses.txt").write_text("".join(f"1 0 0 {0.04 * i} 0 1 0 0 0 0 1 {0.25 * i}\n" for i in range(n)))
    return folder


def test_the_installed_package_is_the_wheel_not_the_checkout(installed, outside):
    site = Path(
        _run(
            [installed / "python", "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=outside
        ).stdout.strip()
    )
    code = (
        "import json, sys\n"
        f"from pairvo import {', '.join(PACKAGES)}\n"
        "from pairvo.pipelines.synth.gl import shader_source\n"
        f"print(json.dumps({{'files': [m.__file__ for m in ({', '.join(PACKAGES)})],\n"
        "                   'editable': sorted(m for m in sys.modules if 'editable' in m),\n"
        "                   'presets': configs.names('extract'), 'shader': len(shader_source('scene.frag'))}))\n"
    )
    found = json.loads(_run([installed / "python", "-c", code], cwd=outside).stdout)
    for file in map(Path, found["files"]):
        assert site in file.parents and REPO not in file.parents, file
    assert found["editable"] == []  # the editable finder of the checkout never ran
    assert "sift" in found["presets"] and found["shader"] > 1000


def test_installed_extract_features_and_vo_infer_run_outside_the_checkout(installed, outside):
    clip = write_clip(outside / "clip", n=8)
    _run(
        [
            installed / "extract-features",
            "--source",
            f"kitti:{clip}",
            "--scenario",
            "k",
            "--preset",
            "sift",
            "--out",
            outside / "ds",
            "--workers",
            "1",
            "--no-progress",
        ],
        cwd=outside,
    )
    manifest = read_manifest(outside / "ds")
    assert [s["n_pairs"] for s in manifest["sequences"]] == [7]
    assert list((outside / "ds").rglob("*.parquet"))

    run = save_untrained(outside / "run", preset="orb")
    _run(
        [
            installed / "vo-infer",
            "--model",
            run,
            "--input",
            clip / "image_0",
            "--fx",
            FX,
            "--fy",
            FY,
            "--cx",
            CX,
            "--cy",
            CY,
            "--out",
            outside / "traj.txt",
            "--format",
            "tum",
            "--no-progress",
        ],
        cwd=outside,
    )
    assert len(read_tum(outside / "traj.txt")) == 8


def test_installed_synthesize_renders_with_the_packaged_shaders(installed, outside):
    _run(
        [
            installed / "synthesize",
            "--scenario",
            "park",
            "--frames",
            "2",
            "--trajectory",
            "procedural",
            "--out",
            outside / "render",
            "--no-progress",
        ],
        cwd=outside,
    )
    seq = outside / "render" / "park" / "train" / "00"
    assert sorted(p.name for p in (seq / "image_0").glob("*.png")) == ["000000.png", "000001.png"]
    assert json.loads((seq / "scene.json").read_text())["frames"] == 2
