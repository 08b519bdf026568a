"""Issue 24: inputs that are not what they seem. A FIFO, a device or a folder where a file is read
is refused before it is opened (opening a FIFO blocks: a job hung there ignored SIGTERM); a
symlink loop, a calibration header, an unknown source kind, an ONNX file named .pt and a missing
``$PAIRVO_PRETRAINED`` folder each get a message that says what they are."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from infer_helpers import INTRINSICS

from pairvo import configs
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.trajectory_io import read_timestamps, read_trajectory
from pairvo.models.checkpoint import check_model_file
from pairvo.models.pretrained import PRETRAINED_DIR, PRETRAINED_ENV, shipped_dir
from pairvo.models.stepper import load_stepper, resolve_model
from pairvo.pipelines.extraction.sources import load_job_file
from pairvo.pipelines.readers import open_input, read_camera_matrix

ROOT = Path(__file__).resolve().parents[1]
#: seconds a refusal may take; the landed code blocked in open() for ever
QUICK = 10.0


@pytest.fixture
def fifo(tmp_path) -> Path:
    path = tmp_path / "pipe.txt"
    os.mkfifo(path)
    return path


def refused_without_blocking(call, fifo: Path) -> InputError:
    """Run ``call()`` in a thread; it must raise InputError within QUICK s. A call stuck in
    ``open(fifo)`` is released by opening the FIFO's other end, then the test fails."""
    box: dict = {}

    def target():
        try:
            call()
        except BaseException as exc:  # noqa: BLE001  (handed to the test)
            box["exc"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(QUICK)
    if thread.is_alive():
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)  # the blocked reader is there: this opens
        os.close(fd)  # end of file: the reader goes on
        thread.join(QUICK)
        pytest.fail(f"{call} blocked opening the FIFO {fifo}")
    exc = box.get("exc")
    assert isinstance(exc, InputError), f"expected InputError, got {exc!r}"
    return exc


@pytest.mark.parametrize(
    "reader",
    [
        pytest.param(lambda p: read_trajectory(p, "tum"), id="trajectory"),
        pytest.param(read_timestamps, id="times"),
        pytest.param(read_camera_matrix, id="calib"),
        pytest.param(configs.load_yaml, id="yaml"),
        pytest.param(lambda p: configs.load_config("extract", p), id="preset-path"),
        pytest.param(load_job_file, id="job-file"),
        pytest.param(check_model_file, id="model.pt"),
        pytest.param(lambda p: load_stepper(p, "onnx"), id="onnx"),
        pytest.param(lambda p: open_input(p, fx=300, fy=300, cx=160, cy=120), id="input"),
        pytest.param(lambda p: open_input(f"video:{p}"), id="kind-input"),
    ],
)
def test_a_fifo_is_refused_before_it_is_opened(fifo, reader):
    exc = refused_without_blocking(lambda: reader(fifo), fifo)
    assert str(fifo) in str(exc) and "FIFO (named pipe)" in str(exc), exc


def test_a_fifo_as_calib_or_times_of_an_image_folder_is_refused(frames, fifo):
    exc = refused_without_blocking(lambda: open_input(frames, calib=fifo), fifo)
    assert "calibration file is a FIFO" in str(exc)
    exc = refused_without_blocking(lambda: open_input(frames, *[None] * 5, times=fifo), fifo)
    assert "FIFO" in str(exc) or "intrinsics" in str(exc)  # without intrinsics the folder is refused first
    exc = refused_without_blocking(lambda: open_input(frames, fx=300.0, fy=300.0, cx=160.0, cy=120.0, times=fifo), fifo)
    assert "text file is a FIFO" in str(exc)


def test_vo_infer_refuses_a_fifo_input_at_once(fifo, tmp_path):
    """The command as a user runs it: one line and exit 2, in seconds, not a hang."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pairvo.pipelines.infer",
            "--input",
            str(fifo),
            *INTRINSICS,
            "--out",
            str(tmp_path / "o.txt"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    err = proc.stderr.strip()
    assert proc.returncode == 2, err
    assert err.splitlines()[-1].startswith(f"vo-infer: error: {fifo}: input is a FIFO (named pipe)"), err


@pytest.mark.parametrize(
    "expect, needle",
    [
        ("file", "calibration file is a character device, not a regular file"),
        ("folder", "calibration file is a character device, not a folder"),
    ],
)
def test_a_device_is_named(expect, needle):
    from pairvo.core.inputs import check_input  # new in issue 24

    with pytest.raises(InputError, match=needle):
        check_input("/dev/null", expect, "calibration file")


def test_a_symlink_loop_is_called_a_loop_not_missing(tmp_path):
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    for call in (
        lambda: open_input(loop),
        lambda: open_input(f"kitti:{loop}"),
        lambda: read_trajectory(loop, "kitti"),
        lambda: read_camera_matrix(loop),
        lambda: resolve_model(loop),
    ):
        with pytest.raises(InputError, match="symlink loop") as info:
            call()
        assert "does not exist" not in str(info.value) and "not found" not in str(info.value)


def test_a_dangling_symlink_says_where_it_points(tmp_path):
    link = tmp_path / "est.txt"
    link.symlink_to(tmp_path / "gone.txt")
    with pytest.raises(InputError, match=r"dangling symlink \(it points to .*gone\.txt"):
        read_trajectory(link, "tum")


def test_calib_as_a_folder_is_called_a_folder_and_its_calib_txt_suggested(tmp_path, frames):
    (tmp_path / "calib.txt").write_text("300 300 160 120\n")
    with pytest.raises(
        InputError, match=rf"calibration file is a folder, expected a file \(did you mean {tmp_path}/calib\.txt\?\)"
    ):
        open_input(frames, calib=tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match=r"calibration file is a folder, expected a file$"):
        read_camera_matrix(empty)


@pytest.mark.parametrize(
    "text, line, word",
    [
        ("Camera calibration\n718.8 0 607.2 0 0 718.8 185.2 0 0 0 1 0\n", 1, "Camera"),
        ("fx fy cx cy\n718.8 718.8 607.2 185.2\n", 1, "fx"),
        ("718.8 0 607.2\n0 718.8 185.2\n0 0 one\n", 3, "one"),
    ],
)
def test_a_calibration_header_is_not_counted_as_numbers(tmp_path, text, line, word):
    path = tmp_path / "calib.txt"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_camera_matrix(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}:{line}: not a calibration row ({word!r} is not a number): expected a KITTI"), msg
    assert "numbers, got" not in msg and "start a header or note with '#'" in msg
    path.write_text("# " + text)  # the advice works for a header
    if word != "one":
        assert read_camera_matrix(path).shape == (3, 3)


@pytest.mark.parametrize("spec", ["bogus:/some/path", "kiti:/data/06", "videos:clip.avi"])
def test_an_unknown_source_kind_lists_the_kinds(spec):
    with pytest.raises(InputError) as info:
        open_input(spec)
    msg = str(info.value)
    kind = spec.split(":")[0]
    assert f"unknown source kind {kind!r}" in msg and "expected one of: kitti, tum, euroc" in msg, msg
    assert "does not exist" not in msg
    if kind == "kiti":
        assert "(did you mean 'kitti'?)" in msg


def test_a_file_whose_name_has_a_colon_is_still_a_path(tmp_path, frames, monkeypatch):
    odd = tmp_path / "take:1"
    shutil.copytree(frames, odd)
    monkeypatch.chdir(tmp_path)  # restored after the test: later ones read relative paths
    assert len(open_input("take:1", fx=300.0, fy=300.0, cx=160.0, cy=120.0)) == 10


def test_a_missing_pretrained_folder_names_the_variable(tmp_path, monkeypatch):
    monkeypatch.setenv(PRETRAINED_ENV, str(tmp_path / "nowhere"))
    with pytest.raises(InputError) as info:
        shipped_dir("all")
    msg = str(info.value)
    assert msg.startswith(f"{tmp_path / 'nowhere'}: $PAIRVO_PRETRAINED names this folder") and "does not exist" in msg
    (tmp_path / "empty").mkdir()
    monkeypatch.setenv(PRETRAINED_ENV, str(tmp_path / "empty"))
    with pytest.raises(
        InputError, match=r"lacks model\.pt, model\.onnx, card\.json \(this folder is under \$PAIRVO_PRETRAINED\)"
    ):
        shipped_dir("all")


def test_an_onnx_export_under_another_name_is_called_an_onnx_export(tmp_path):
    from pairvo.models.checkpoint import looks_like_onnx  # new in issue 24

    onnx = PRETRAINED_DIR / "all" / "model.onnx"
    renamed = tmp_path / "model.pt"
    shutil.copyfile(onnx, renamed)
    assert looks_like_onnx(onnx) and looks_like_onnx(renamed)
    assert not looks_like_onnx(PRETRAINED_DIR / "all" / "model.pt")
    with pytest.raises(
        InputError, match="this is an ONNX export, not a PyTorch checkpoint: run it with --backend onnx"
    ):
        check_model_file(renamed)
    with pytest.raises(ConfigError, match=r"is an ONNX export: use --backend onnx \(or name it \.onnx\)"):
        load_stepper(renamed, "torch")
    assert type(load_stepper(renamed)).__name__ == "OnnxStepper"  # no backend given: it runs as what it is
