"""vo-infer --view / --view-save: the run as a Rerun recording, loaded back with rerun's own reader;
the trajectory is the same with or without it, and without rerun-sdk the flags say how to install it."""

from __future__ import annotations

import fcntl
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from infer_helpers import INTRINSICS, folder_reader

from pairvo.core.errors import ConfigError, InputError
from pairvo.pipelines import infer as infer_module
from pairvo.pipelines.common import viewer
from pairvo.pipelines.infer import cli, infer

#: what each frame logs (pair entities from the second frame on)
FRAME_ENTITIES = (viewer.IMAGE, viewer.CAMERA)
PAIR_ENTITIES = (
    viewer.INLIERS,
    viewer.REJECTED,
    viewer.FLOW,
    viewer.TRAJECTORY,
    viewer.SPEED,
    viewer.MATCHES,
    viewer.STATUS,
)


def read_recording(path: Path) -> tuple[dict[str, dict[int, dict]], set[str]]:
    """The recording at ``path`` through rerun's reader: entity path (no leading '/') → frame index
    → component → everything logged there at that frame (with ``time_ns``), and the entity paths
    logged as static."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    [rec] = reader.recordings()
    assert rec.application_id == viewer.APP_ID
    assert reader.blueprints(), "no default layout in the recording"
    rows: dict[str, dict[int, dict]] = {}
    static: set[str] = set()
    for chunk in reader.store().stream():
        entity = chunk.entity_path.lstrip("/")
        if chunk.is_static:
            static.add(entity)
            continue
        batch = chunk.to_record_batch()
        frames = batch.column("frame").to_pylist()
        times = batch.column("time").cast(pa.int64()).to_pylist()
        data = {n: batch.column(n).to_pylist() for n in batch.schema.names if ":" in n}
        for k, (frame, t) in enumerate(zip(frames, times)):
            row = rows.setdefault(entity, {}).setdefault(frame, {"time_ns": t})
            for name, values in data.items():  # two logs at one frame (a status and a frame's issue): both
                row[name] = row.get(name, []) + (values[k] or [])
    return rows, static


def test_view_save_records_every_frame_and_leaves_the_trajectory_as_it_is(orb_run, frames, tmp_path):
    plain = infer(orb_run, folder_reader(frames), tmp_path / "plain.txt", progress=False)
    rrd = tmp_path / "run.rrd"
    viewed = infer(orb_run, folder_reader(frames), tmp_path / "viewed.txt", progress=False, view_save=rrd)
    # the viewer only reads what each step made: the trajectory is bit-identical
    assert (tmp_path / "viewed.txt").read_bytes() == (tmp_path / "plain.txt").read_bytes()
    np.testing.assert_array_equal(viewed.poses, plain.poses)
    assert rrd.is_file() and not (tmp_path / "run.rrd.partial").exists()

    rows, static = read_recording(rrd)
    n = viewed.n_poses
    assert {"world", viewer.IMAGE, viewer.SPEED, viewer.MATCHES} <= static  # axes, pinhole, series names
    for entity in FRAME_ENTITIES:
        assert sorted(rows[entity]) == list(range(n)), entity
    for entity in PAIR_ENTITIES:
        assert sorted(rows[entity]) == list(range(1, n)), entity
    # both timelines: the frame index and the frame's timestamp
    times = [rows[viewer.CAMERA][i]["time_ns"] for i in range(n)]
    np.testing.assert_allclose(times, viewed.timestamps * 1e9, atol=1)

    # the pose, the path and the speed are the run's own
    cam = np.array([rows[viewer.CAMERA][i]["Transform3D:translation"][0] for i in range(n)])
    np.testing.assert_allclose(cam, viewed.poses[:, :3, 3], atol=1e-5)
    segments = np.array([rows[viewer.TRAJECTORY][i]["LineStrips3D:strips"][0] for i in range(1, n)])
    np.testing.assert_allclose(segments[:, 0], viewed.poses[:-1, :3, 3], atol=1e-5)
    np.testing.assert_allclose(segments[:, 1], viewed.poses[1:, :3, 3], atol=1e-5)
    speed = [rows[viewer.SPEED][i]["Scalars:scalars"][0] for i in range(1, n)]
    expected = np.linalg.norm(viewed.motions[:, :3], axis=1) / np.diff(viewed.timestamps)
    np.testing.assert_allclose(speed, expected, rtol=1e-9)

    # the matched points: inliers and rejected split as the pair's counts say
    for i in range(1, n):
        n_matches, n_inliers = rows[viewer.MATCHES][i]["Scalars:scalars"]
        inl, rej = rows[viewer.INLIERS][i]["Points2D:positions"], rows[viewer.REJECTED][i]["Points2D:positions"]
        assert (len(inl), len(inl) + len(rej)) == (n_inliers, n_matches)
        assert len(rows[viewer.FLOW][i]["LineStrips2D:strips"]) == n_inliers
        assert rows[viewer.STATUS][i]["TextLog:text"][0].startswith(f"pair {i - 1}→{i}: ok")
    assert sum(len(rows[viewer.INLIERS][i]["Points2D:positions"]) for i in range(1, n)) > 0
    assert rows[viewer.IMAGE][0]["EncodedImage:media_type"] == ["image/jpeg"]


def test_an_unreadable_frame_is_a_warning_in_the_recording(orb_run, frames, tmp_path):
    folder = tmp_path / "images"
    shutil.copytree(frames, folder)
    (folder / "000004.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    rrd = tmp_path / "run.rrd"
    res = infer(orb_run, folder_reader(folder), tmp_path / "t.txt", progress=False, view_save=rrd)
    rows, _ = read_recording(rrd)
    assert sorted(rows[viewer.IMAGE]) == [0, 1, 2, 3, 5, 6, 7, 8, 9]  # no image for the frame not read
    assert sorted(rows[viewer.CAMERA]) == list(range(10))  # but a pose, as in the trajectory
    for i in (4, 5):  # both its pairs: no matched points, a warning
        assert (
            rows[viewer.INLIERS][i]["Points2D:positions"] == [] and rows[viewer.REJECTED][i]["Points2D:positions"] == []
        )
        assert "unreadable_frame" in rows[viewer.STATUS][i]["TextLog:text"][0]
    texts = rows[viewer.STATUS][4]["TextLog:text"]
    assert len(texts) == 2 and texts[1].startswith("frame 4: unreadable_frame: ")
    assert rows[viewer.STATUS][4]["TextLog:level"] == ["WARN", "WARN"]
    assert res.status["unreadable_frame"] == 2


def test_cli_view_save_writes_the_recording(orb_run, frames, tmp_path, capsys):
    out, rrd = tmp_path / "t.txt", tmp_path / "views" / "run.rrd"
    argv = ["--model", str(orb_run), "--input", str(frames), *INTRINSICS, "--out", str(out)]
    rc = cli([*argv, "--max-frames", "4", "--view-save", str(rrd), "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    rows, _ = read_recording(rrd)
    assert sorted(rows[viewer.IMAGE]) == [0, 1, 2, 3] and sorted(rows[viewer.TRAJECTORY]) == [1, 2, 3]


def test_view_is_the_same_stream_sent_to_a_spawned_viewer(orb_run, frames, tmp_path, monkeypatch):
    """--view differs from --view-save only in its sink: with the spawn faked and the viewer's gRPC
    sink swapped for a file, the same recording comes out (a real viewer needs a display)."""
    import rerun as rr

    spawned, live = [], tmp_path / "live.rrd"
    monkeypatch.setenv("DISPLAY", ":0")  # the spawn is faked; without a display --view stops first
    monkeypatch.setattr(rr, "spawn", lambda **kw: spawned.append(kw))
    monkeypatch.setattr(rr, "GrpcSink", lambda url: rr.FileSink(live))
    res = infer(orb_run, folder_reader(frames), tmp_path / "t.txt", progress=False, max_frames=3, view=True)
    assert len(spawned) == 1 and spawned[0]["connect"] is False
    rows, _ = read_recording(live)
    assert sorted(rows[viewer.CAMERA]) == [0, 1, 2] and sorted(rows[viewer.INLIERS]) == [1, 2]
    assert res.n_poses == 3


def test_view_without_a_screen_or_a_listening_viewer_says_to_record(orb_run, frames, tmp_path, monkeypatch, capsys):
    """On a headless Linux box with no viewer listening, --view stops at once with one line that
    says to record instead (the spawned viewer would fail to open a window and the run would talk
    to nobody); nothing is written."""
    import rerun as rr

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr(viewer, "VIEWER_PORT", _free_port())
    monkeypatch.setattr(rr, "spawn", lambda **kw: pytest.fail("a viewer was spawned"))
    out = tmp_path / "traj.txt"
    rc = cli(["--model", str(orb_run), "--input", str(frames), *INTRINSICS, "--out", str(out), "--view"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no screen here" in err[0] and "--view-save" in err[0], err
    assert not out.exists() and not (tmp_path / "traj.txt.partial").exists()


def _free_port() -> int:
    """A TCP port nothing listens on (bound and released at once)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_viewer_that_cannot_start_is_one_line(orb_run, frames, tmp_path, monkeypatch, capsys):
    import rerun as rr

    def no_viewer(**kw):
        raise RuntimeError("Failed to find Rerun Viewer executable in PATH.\n\n    You can install …")

    monkeypatch.setenv("DISPLAY", ":0")  # a screen, but no viewer executable
    monkeypatch.setattr(rr, "spawn", no_viewer)
    out = tmp_path / "t.txt"
    rc = cli(["--model", str(orb_run), "--input", str(frames), *INTRINSICS, "--out", str(out), "--view"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert "could not start the Rerun viewer (Failed to find Rerun Viewer executable in PATH.)" in err[-1]
    assert "--view-save" in err[-1]
    assert not out.exists() and not (tmp_path / "t.txt.partial").exists()  # it stopped before the trajectory


@pytest.mark.parametrize("flag", ["--view", "--view-save"])
def test_without_the_extra_the_flag_says_how_to_install_it(orb_run, frames, tmp_path, monkeypatch, capsys, flag):
    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` raises ImportError
    monkeypatch.setattr(infer_module, "open_input", lambda *a, **k: pytest.fail("the input was opened"))
    out = tmp_path / "t.txt"
    extra = [str(tmp_path / "run.rrd")] if flag == "--view-save" else []
    rc = cli(["--model", str(orb_run), "--input", str(frames), *INTRINSICS, "--out", str(out), flag, *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err == [f"vo-infer: error: {flag} needs the viewer extra: pip install 'pairvo[view]' (rerun-sdk)"]
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written
    with pytest.raises(ConfigError, match=r"pip install 'pairvo\[view\]'"):
        infer(orb_run, folder_reader(frames), out, progress=False, view=True)
    assert not out.exists()


def test_view_save_is_checked_like_every_output(orb_run, frames, tmp_path, capsys):
    """Refused before the run, one line each: the trajectory's own files, an input, a folder, a
    device, a FIFO; nothing is written and the input is unchanged."""
    out = tmp_path / "t.txt"
    fifo, folder = tmp_path / "fifo", tmp_path / "dir"
    os.mkfifo(fifo)
    folder.mkdir()
    first = sorted(frames.glob("*.png"))[0]
    before = first.read_bytes()
    cases = {
        "--out": (out, "--view-save is also --out"),
        "<out>.json": (tmp_path / "t.txt.json", "--view-save is also the run record"),
        "<out>.partial": (tmp_path / "t.txt.partial", "--view-save is also the partial output"),
        "<view-save>.partial = --out": (tmp_path / "t", "is also --out"),
        "an input": (first, "--view-save is one of the inputs"),
        "a folder": (folder, "--view-save is a folder"),
        "/dev/null": (Path("/dev/null"), "not a regular file"),
        "a FIFO": (fifo, "not a regular file"),
    }
    for what, (target, needle) in cases.items():
        target_out = tmp_path / "t.partial" if what == "<view-save>.partial = --out" else out
        argv = ["--model", str(orb_run), "--input", str(frames), *INTRINSICS, "--out", str(target_out)]
        rc = cli([*argv, "--view-save", str(target), "--no-progress"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and needle in err[0], (what, err)
        assert not target_out.exists() and not Path(f"{target_out}.partial").exists(), what
    assert first.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "fifo"]


def test_a_failed_run_keeps_its_recording_partial_and_an_earlier_one(orb_run, frames, tmp_path):
    rrd = tmp_path / "run.rrd"
    infer(orb_run, folder_reader(frames), tmp_path / "t.txt", progress=False, view_save=rrd)
    before = rrd.read_bytes()
    reader = folder_reader(frames)
    original = reader.read_image

    def failing(index):
        if index == 6:
            raise RuntimeError("camera unplugged")
        return original(index)

    reader.read_image = failing
    with pytest.raises(RuntimeError, match="unplugged") as err:
        infer(orb_run, reader, tmp_path / "t.txt", progress=False, view_save=rrd)
    assert rrd.read_bytes() == before  # the earlier complete recording is kept
    rows, _ = read_recording(tmp_path / "run.rrd.partial")  # and the frames so far are beside it, readable
    assert sorted(rows[viewer.CAMERA]) == list(range(6))
    assert any("run.rrd.partial" in n and "6 frames" in n and "unchanged" in n for n in err.value.__notes__)


def test_a_second_run_writing_the_same_recording_is_refused(orb_run, frames, tmp_path):
    rrd = tmp_path / "run.rrd"
    partial = tmp_path / "run.rrd.partial"
    partial.write_bytes(b"another run's frames")
    with open(partial, "rb+") as other:  # the other run holds its lock
        fcntl.flock(other, fcntl.LOCK_EX)
        with pytest.raises(InputError, match="another run"):
            infer(orb_run, folder_reader(frames), tmp_path / "t.txt", progress=False, view_save=rrd)
    assert partial.read_bytes() == b"another run's frames" and not rrd.exists()
    assert not (tmp_path / "t.txt.partial").exists()  # refused before the trajectory was started


def test_vo_infer_without_the_flags_never_imports_rerun():
    code = (
        "import sys; from pairvo.pipelines import infer; infer.build_parser().parse_args("
        "['--input', 'x', '--out', 'y']); assert 'rerun' not in sys.modules, 'rerun was imported'"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
