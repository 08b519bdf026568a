"""Issue 24, defects 2–4 and the weak items about outputs: an output path is never a device, a FIFO,
a socket or a folder under a file's name (refused up front: pairvo writes through a temporary
file and a rename, which would replace it); two runs with one ``--out`` never mix (the second is
refused while the first holds ``OUT.partial``'s lock); side files (``<out>.json``) never replace an
input or a model file; a full disk names the file; an unwritable output is refused before the run.

These tests run as root on a real /dev: every test that names a device runs under ``no_device_harm``,
which turns any rename or removal of a device node into a test failure before it happens.
"""

from __future__ import annotations

import errno
import fcntl
import io
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from infer_helpers import INTRINSICS, save_untrained, write_frames
from trajectory_fixtures import tum_rows

from pairvo.core import atomic
from pairvo.core.errors import InputError
from pairvo.pipelines.common import guards
from pairvo.pipelines.common.cli import describe_os_error

REPO = Path(__file__).resolve().parents[1]


def _is_device_node(path) -> bool:
    try:
        mode = os.lstat(path).st_mode
    except (OSError, TypeError, ValueError):
        return False
    return stat.S_ISCHR(mode) or stat.S_ISBLK(mode)


@pytest.fixture
def no_device_harm(monkeypatch):
    """A safety net: renaming onto, or removing, a device node fails the test instead of doing it."""

    def guard(name, real):
        def guarded(*args, **kwargs):
            for arg in args[:2]:
                if _is_device_node(arg):
                    raise AssertionError(f"os.{name} would replace or remove the device {arg}")
            return real(*args, **kwargs)

        return guarded

    for name in ("replace", "rename", "unlink", "remove"):
        monkeypatch.setattr(os, name, guard(name, getattr(os, name)))


def _device(path: str) -> os.stat_result:
    if not _is_device_node(path):
        pytest.skip(f"{path} is not a device node here")
    return os.stat(path)


def _same_node(before: os.stat_result, path) -> bool:
    after = os.lstat(path)
    return (after.st_mode, after.st_rdev, after.st_ino, after.st_dev) == (
        before.st_mode,
        before.st_rdev,
        before.st_ino,
        before.st_dev,
    )


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> dict[str, Path]:
    """Inputs of every kind: an image folder, a rendered sequence (with scene.json), a run folder
    with card.json and model.onnx, TUM trajectories, a feature folder and a runs folder."""
    from pairvo.pipelines.synthesize import synthesize

    root = tmp_path_factory.mktemp("world")
    run = save_untrained(root / "run")
    (run / "card.json").write_text('{"name": "mine"}\n')
    (run / "model.onnx").write_bytes(b"not really onnx")
    gt, est = root / "gt.txt", root / "est.txt"
    gt.write_text("\n".join(tum_rows()) + "\n")
    est.write_text("\n".join(tum_rows()) + "\n")
    features = root / "features"
    features.mkdir()
    (features / "_manifest.json").write_text("{}\n")
    runs = root / "runs"
    runs.mkdir()
    seq = synthesize("park", root / "synth", split="test", sequences=1, frames=3, seed=3, progress=False) / "00"
    assert (seq / "scene.json").is_file()
    return {
        "root": root,
        "run": run,
        "gt": gt,
        "est": est,
        "features": features,
        "runs": runs,
        "seq": seq,
        "frames": write_frames(root / "frames", 4),
    }


def _hashes(*roots: Path) -> dict[str, bytes]:
    files = [p for r in roots for p in ([r] if r.is_file() else sorted(r.rglob("*"))) if p.is_file()]
    return {str(p): p.read_bytes() for p in files}


# ---------------------------------------------------------------------------------------------- devices, FIFOs


def test_vo_infer_refuses_devices_and_fifos_before_writing(world, tmp_path, no_device_harm, capsys):
    from pairvo.pipelines.infer import cli as vo_infer

    fifo = tmp_path / "poses.fifo"
    os.mkfifo(fifo)
    for out in ("/dev/full", "/dev/null", fifo):
        before = _device(str(out)) if str(out).startswith("/dev/") else os.stat(fifo)
        argv = ["--model", str(world["run"]), "--input", str(world["frames"]), *INTRINSICS, "--no-progress"]
        rc = vo_infer([*argv, "--out", str(out)])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1, err
        kind = "a FIFO (named pipe)" if out == fifo else "a character device"
        assert f"--out is {kind}, not a regular file" in err[0] and "never writes to devices" in err[0]
        assert _same_node(before, out)
        for side in (".json", ".partial"):  # nothing created beside it
            assert not os.path.lexists(f"{out}{side}")


def test_evaluate_trajectory_plot_refuses_devices_fifos_and_folders(world, tmp_path, no_device_harm, capsys):
    from pairvo.pipelines.evaluate_trajectory import cli as evaluate_trajectory

    fifo = tmp_path / "plot.png"
    os.mkfifo(fifo)
    before = {str(fifo): os.stat(fifo), "/dev/full": _device("/dev/full")}
    argv = ["--gt", str(world["gt"]), "--est", str(world["est"]), "--format", "tum"]
    for plot, says in (("/dev/full", "a character device"), (fifo, "a FIFO"), (tmp_path, "a folder")):
        rc = evaluate_trajectory([*argv, "--plot", str(plot)])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and f"--plot is {says}" in err[0], err
        assert ".tmp" not in err[0] and "/." not in err[0]  # no internal temporary name
    assert all(_same_node(st, p) for p, st in before.items())
    assert list(tmp_path.iterdir()) == [fifo]


def test_atomic_writers_never_rename_over_a_special_file(tmp_path):
    """The last line of defence: something special appearing at the path while writing."""
    fifo = tmp_path / "out.txt"
    with pytest.raises(InputError, match="is a FIFO"):
        with atomic.atomic_file(fifo) as tmp:
            tmp.write_text("x")
            os.mkfifo(fifo)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and list(tmp_path.iterdir()) == [fifo]
    os.unlink(fifo)
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a folder: not replaced"):
        with atomic.atomic_dir(fifo):
            pass
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


# ---------------------------------------------------------------------------------------------- two runs, one --out


def test_a_second_run_is_refused_while_another_writes_the_same_out(world, tmp_path, capsys):
    from pairvo.pipelines.infer import cli as vo_infer

    out = tmp_path / "conc.txt"
    out.write_text("an earlier complete run\n")
    partial = Path(f"{out}.partial")
    partial.write_text("1 0 0 0 0 0 0 1\n")  # the poses another run has written so far
    with open(partial, "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # what that run holds while it streams
        argv = ["--model", str(world["run"]), "--input", str(world["frames"]), *INTRINSICS, "--no-progress"]
        rc = vo_infer([*argv, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert f"another run (pid {os.getpid()}) is writing this output" in err[-1] and str(partial) in err[-1]
    assert partial.read_text() == "1 0 0 0 0 0 0 1\n"  # untouched: not even truncated
    assert out.read_text() == "an earlier complete run\n"
    assert not (tmp_path / "conc.txt.json").exists()


def test_a_lock_on_a_partial_file_renamed_meanwhile_is_not_trusted(tmp_path, monkeypatch):
    """The first run renames OUT.partial onto OUT between the second's open and its lock: the
    second must lock a fresh OUT.partial, not the first run's finished OUT."""
    out = tmp_path / "conc.txt"
    partial = Path(f"{out}.partial")
    partial.write_text("first run\n")
    real_flock, renamed = fcntl.flock, []

    def flock_after_the_first_run_finished(fd, op):
        if not renamed:
            renamed.append(os.replace(partial, out))
        return real_flock(fd, op)

    monkeypatch.setattr(guards.fcntl, "flock", flock_after_the_first_run_finished)
    with guards.partial_output(out, "poses") as fh:
        fh.write("second run\n")
        fh.flush()
        assert out.read_text() == "first run\n"  # the finished output is not written into
    assert out.read_text() == "second run\n" and not partial.exists()


def test_two_concurrent_runs_leave_exactly_one_runs_output(world, tmp_path, capsys):
    """Two real runs, one --out: the first (another process) is paused with SIGSTOP while it
    streams, holding its lock; the second is refused and says so; the first then completes, and
    its output is byte-identical to a solo run's."""
    from pairvo.pipelines.infer import cli as vo_infer

    frames = write_frames(tmp_path / "frames", 40)
    out, solo = tmp_path / "conc.txt", tmp_path / "solo.txt"
    argv = ["--model", str(world["run"]), "--input", str(frames), *INTRINSICS, "--no-progress", "--out"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")])}
    command = [sys.executable, "-m", "pairvo.pipelines.infer", *argv, str(out)]
    first = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    partial = Path(f"{out}.partial")
    try:
        deadline = time.monotonic() + 120
        while not (partial.exists() and partial.stat().st_size > 0):  # it is in its frame loop
            assert first.poll() is None and time.monotonic() < deadline, first.communicate()
            time.sleep(0.002)
        os.kill(first.pid, signal.SIGSTOP)  # mid-run, holding the lock
        rc = vo_infer([*argv, str(out)])
    finally:
        os.kill(first.pid, signal.SIGCONT)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and f"another run (pid {first.pid}) is writing this output" in err[-1], err
    assert first.wait(120) == 0, first.communicate()
    assert vo_infer([*argv, str(solo)]) == 0
    assert out.read_bytes() == solo.read_bytes() and len(out.read_text().splitlines()) == 40
    assert not partial.exists()
    assert json.loads((tmp_path / "conc.txt.json").read_text())["frames"] == 40


# ---------------------------------------------------------------------------------------------- side files


def test_vo_infer_side_file_never_replaces_scene_json_or_card_json(world, capsys):
    from pairvo.pipelines.infer import cli as vo_infer

    before = _hashes(world["seq"], world["run"])
    for source, out, victim in (
        (f"synthetic:{world['seq']}", world["seq"] / "scene", world["seq"] / "scene.json"),
        (str(world["frames"]), world["run"] / "card", world["run"] / "card.json"),
    ):
        calib = [] if source.startswith("synthetic:") else INTRINSICS
        rc = vo_infer(["--model", str(world["run"]), "--input", source, *calib, "--no-progress", "--out", str(out)])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and f"{victim}: the run record <out>.json is one of the inputs" in err[-1], err
        assert not out.exists()
    assert _hashes(world["seq"], world["run"]) == before


def test_model_files_cover_the_whole_model_folder(world):
    run = world["run"]
    for model in (run, run / "model.pt", run / "model.onnx"):
        files = guards.model_files(model)
        assert {run / "model.pt", run / "model.onnx", run / "card.json"} <= set(files)


# ---------------------------------------------------------------------------------------------- disk full


class _FullDisk(io.RawIOBase):
    """A file whose disk fills after ``room`` bytes: writes then fail with ENOSPC and no file name."""

    def __init__(self, fd: int, room: int):
        self.fd, self.room = fd, room

    def writable(self) -> bool:
        return True

    def write(self, b) -> int:
        if len(b) > self.room:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.room -= len(b)
        return os.write(self.fd, b)

    def seekable(self) -> bool:
        return True

    def seek(self, pos: int, whence: int = 0) -> int:
        return os.lseek(self.fd, pos, whence)

    def tell(self) -> int:
        return os.lseek(self.fd, 0, os.SEEK_CUR)

    def truncate(self, size=None) -> int:
        size = self.tell() if size is None else size
        os.ftruncate(self.fd, size)
        return size

    def close(self) -> None:
        if not self.closed:
            os.close(self.fd)
        super().close()


def test_vo_infer_on_a_full_disk_names_the_file_and_keeps_the_poses(world, tmp_path, monkeypatch, capsys):
    from pairvo.pipelines.infer import cli as vo_infer

    def full_disk_open(file, mode="r", *args, **kwargs):
        fd = file if isinstance(file, int) else os.open(file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        return io.TextIOWrapper(io.BufferedWriter(_FullDisk(fd, 300)), encoding="utf-8")

    monkeypatch.setattr(guards, "open", full_disk_open, raising=False)
    out = tmp_path / "poses.txt"
    rc = vo_infer(["--model", str(world["run"]), "--input", str(world["frames"]), *INTRINSICS, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"vo-infer: error: {out}.partial: No space left on device")
    assert f"the poses written so far are in {out}.partial" in err[0]
    assert Path(f"{out}.partial").read_text().count("\n") == 2 and not out.exists()


def test_atomic_writes_on_a_full_disk_name_the_final_file(tmp_path):
    for make in (atomic.atomic_file, atomic.atomic_dir):
        path = tmp_path / f"out-{make.__name__}"
        with pytest.raises(OSError) as caught:
            with make(path):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        assert describe_os_error(caught.value) == f"{path}: No space left on device"
    with pytest.raises(OSError) as caught:  # a writer naming a file inside the temporary folder
        with atomic.atomic_dir(tmp_path / "run") as tmp:
            raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT), str(tmp / "model.pt"))
    assert caught.value.filename == str(tmp_path / "run" / "model.pt")
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no temporary left


def test_evaluate_trajectory_plot_on_a_full_disk_names_the_plot(world, tmp_path, monkeypatch, capsys):
    import matplotlib.figure

    from pairvo.pipelines.evaluate_trajectory import cli as evaluate_trajectory

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", full)
    plot = tmp_path / "plot.png"
    argv = ["--gt", str(world["gt"]), "--est", str(world["est"]), "--format", "tum", "--plot", str(plot)]
    assert evaluate_trajectory(argv) == 2
    assert capsys.readouterr().err.strip() == f"evaluate-trajectory: error: {plot}: No space left on device"


# ---------------------------------------------------------------------------------------------- checked up front


def test_vo_infer_out_folder_is_refused_before_the_run(world, tmp_path, monkeypatch, capsys):
    from pairvo.models.session import VOModel
    from pairvo.pipelines.infer import cli as vo_infer

    monkeypatch.setattr(VOModel, "load", classmethod(lambda *a, **k: pytest.fail("the run started")))
    rc = vo_infer(["--model", str(world["run"]), "--input", str(world["frames"]), *INTRINSICS, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--out is a folder: this output is a file" in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_build_models_refuses_an_unwritable_to_before_the_build(tmp_path, monkeypatch, capsys):
    import pairvo.pipelines.corpus.chain as chain
    from pairvo.pipelines.build_models import cli as build_models

    monkeypatch.setattr(chain, "run_chain", lambda *a, **k: pytest.fail("the hour-long build started"))
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    rc = build_models(["--out", str(tmp_path / "out"), "--to", str(blocker / "models")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and f"--to cannot be created: {blocker} is a regular file, not a folder" in err[-1], err

    read_only = tmp_path / "ro"
    read_only.mkdir()
    real_access, real_statvfs = os.access, os.statvfs

    class ReadOnly:
        f_flag = os.ST_RDONLY

    monkeypatch.setattr(os, "access", lambda p, m: False if Path(p) == read_only else real_access(p, m))
    monkeypatch.setattr(os, "statvfs", lambda p: ReadOnly() if Path(p) == read_only else real_statvfs(p))
    rc = build_models(["--out", str(tmp_path / "out"), "--to", str(read_only / "models")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and f"--to cannot be written: {read_only} is on a read-only file system" in err[-1], err
    assert not (tmp_path / "out").exists()


def test_extract_features_out_file_says_what_it_is(world, tmp_path, capsys):
    from pairvo.pipelines.extract_features import cli as extract

    out = tmp_path / "features.txt"
    out.write_text("mine\n")
    rc = extract(
        [
            "--source",
            f"synthetic:{world['seq']}",
            "--scenario",
            "park",
            "--out",
            str(out),
            "--no-progress",
            "--workers",
            "1",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and f"{out}: --out is a regular file, not a folder" in err[-1], err
    assert out.read_text() == "mine\n"


# ---------------------------------------------------------------------------------------------- property test


def _commands(w: dict[str, Path], scratch: Path) -> dict[str, tuple[list[str], bool, list[Path]]]:
    """Each command's output option: → (argv before the target, whether the output is a file, its inputs)."""
    seq, run, feats, runs = w["seq"], w["run"], w["features"], w["runs"]
    return {
        "vo-infer --out": (
            ["vo-infer", "--model", str(run), "--input", f"synthetic:{seq}", "--no-progress", "--out"],
            True,
            [seq, run],
        ),
        "evaluate-trajectory --plot": (
            ["evaluate-trajectory", "--gt", str(w["gt"]), "--est", str(w["est"]), "--format", "tum", "--plot"],
            True,
            [w["gt"], w["est"]],
        ),
        "export-model --out": (["export-model", str(run), "--out"], True, [run]),
        "extract-features --out": (
            ["extract-features", "--source", f"synthetic:{seq}", "--no-progress", "--workers", "1", "--out"],
            False,
            [seq],
        ),
        "synthesize --out": (
            ["synthesize", "--scenario", "park", "--sequences", "1", "--frames", "3", "--workers", "1"]
            + ["--trajectory", "procedural", "--no-progress", "--out"],
            False,
            [],
        ),
        "train-lstm --runs": (["train-lstm", "--scenario", "park", "--features", str(feats), "--runs"], False, [feats]),
        "evaluate --out": (["evaluate", str(run), "--features", str(feats), "--out"], False, [run, feats]),
        "scenario-report --out": (
            ["scenario-report", "--features", str(feats), "--runs", str(runs), "--out"],
            False,
            [feats, runs],
        ),
        "build-models --out": (["build-models", "--to", str(scratch / "to"), "--out"], False, []),
        "build-models --to": (["build-models", "--out", str(scratch / "out"), "--to"], False, []),
    }


def _targets(inputs: list[Path], file_output: bool, scratch: Path, w: dict[str, Path]) -> dict[str, Path]:
    """Output paths that must all be refused: special files (and links to them), and every input
    reached directly, through a symlink or a hard link, or through a side file's name."""
    fifo, link_dev, folder, plain = scratch / "fifo", scratch / "link-to-dev-null", scratch / "dir", scratch / "plain"
    if not fifo.exists():
        os.mkfifo(fifo)
        link_dev.symlink_to("/dev/null")
        folder.mkdir()
        plain.write_text("someone's file\n")
    targets = {"/dev/null": Path("/dev/null"), "fifo": fifo, "symlink to /dev/null": link_dev}
    targets["a folder" if file_output else "a regular file"] = folder if file_output else plain
    for inp in inputs:
        files = [inp] if inp.is_file() else [p for p in sorted(inp.rglob("*")) if p.is_file()][:3] + [inp]
        for f in files:
            if f.is_dir() and file_output:
                continue  # a folder as a file output: covered above
            targets[f"input {f.name}"] = f
            link = scratch / f"link-{len(targets)}"
            link.symlink_to(f)
            targets[f"symlink to {f.name}"] = link
            if f.is_file():
                hard = scratch / f"hard-{len(targets)}"
                os.link(f, hard)
                targets[f"hard link to {f.name}"] = hard
    if file_output and w["seq"] in inputs:  # side files: <out>.json onto scene.json, card.json
        targets["OUT.json = scene.json"] = w["seq"] / "scene"
        targets["OUT.json = card.json"] = w["run"] / "card"
    return targets


def test_no_output_option_of_any_command_changes_an_input_a_model_or_a_special_file(
    world, tmp_path, no_device_harm, monkeypatch, capsys
):
    """The property, over every command's output options × regular files, folders, symlinks, hard
    links, a device and a FIFO, inside and beside the inputs and models: the command refuses
    (exit 2, one line) and no input, model or special file changes (bytes; for special files the
    node's type, device number and inode)."""
    import importlib

    import pairvo.pipelines.corpus.chain as chain

    monkeypatch.setattr(chain, "run_chain", lambda *a, **k: pytest.fail("build-models started its build"))
    clis = {
        name: importlib.import_module(f"pairvo.pipelines.{module}").cli
        for name, module in {
            "vo-infer": "infer",
            "evaluate-trajectory": "evaluate_trajectory",
            "export-model": "export_model",
            "extract-features": "extract_features",
            "synthesize": "synthesize",
            "train-lstm": "train_lstm",
            "evaluate": "evaluate",
            "scenario-report": "scenario_report",
            "build-models": "build_models",
        }.items()
    }
    dev_null = _device("/dev/null")
    watched = _hashes(world["seq"], world["run"], world["gt"], world["est"], world["features"], world["runs"])
    failures, cases = [], 0
    for option, (argv, file_output, inputs) in _commands(world, tmp_path).items():
        scratch = tmp_path / option.replace(" ", "_")
        scratch.mkdir()
        for what, target in _targets(inputs, file_output, scratch, world).items():
            specials = {p: os.lstat(p) for p in (target, scratch / "fifo", Path("/dev/null")) if os.path.lexists(p)}
            rc = clis[argv[0]]([*argv[1:], str(target)])
            err = capsys.readouterr().err.strip().splitlines()
            cases += 1
            if rc != 2 or not err or "error:" not in err[-1]:
                failures.append(f"{option} {what}: exit {rc}, {err[-1:] or 'no message'}")
            for p, st in specials.items():
                if not _same_node(st, p) and not stat.S_ISREG(st.st_mode):
                    failures.append(f"{option} {what}: {p} was replaced")
    assert _hashes(world["seq"], world["run"], world["gt"], world["est"], world["features"], world["runs"]) == watched
    assert _same_node(dev_null, "/dev/null")
    assert not failures, "\n".join(failures)
    assert cases > 60
    for side in ("/dev/null.json", "/dev/null.partial"):
        assert not os.path.lexists(side)
    shutil.rmtree(tmp_path, ignore_errors=True)


def test_two_outputs_of_one_command_at_one_path_are_refused(tmp_path):
    """Any command's outputs, not only vo-infer's: the second option naming a file another option
    already writes is refused before anything is written (relative and absolute spellings alike)."""
    first = guards.Output(tmp_path / "run.txt", "--out")
    again = guards.Output(Path(os.path.relpath(tmp_path / "run.txt")), "--plot")
    with pytest.raises(InputError, match=r"--plot is also --out: give each output its own path"):
        guards.check_outputs([first, again])
    guards.check_outputs([first, guards.Output(tmp_path / "run.png", "--plot")])  # apart: fine
    assert not any(tmp_path.iterdir())
