"""The synthesize stage: determinism, skipping, refusing, and bad input leaving nothing behind."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from pairvo.core.errors import ConfigError, InputError
from pairvo.pipelines.synth import load_synth_preset
from pairvo.pipelines.synth.config import TrajectoryConfig
from pairvo.pipelines.synth.trajectory import procedural_window
from pairvo.pipelines.synthesize import cli, synthesize


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(p.relative_to(folder).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def _small(scenario="park", **over):
    return load_synth_preset(scenario, overrides={"trajectory": {"source": "procedural"}, **over})


def _leftovers(split_dir: Path) -> list[str]:
    return sorted(p.name for p in split_dir.iterdir()) if split_dir.is_dir() else []


def test_same_seed_same_bytes_and_skip(tmp_path):
    conf = _small("night")
    a = synthesize(conf, tmp_path / "a", "val", 1, 3, seed=7, progress=False)
    b = synthesize(conf, tmp_path / "b", "val", 1, 3, seed=7, progress=False)
    assert _digest(a / "00") == _digest(b / "00")
    mtime = (a / "00" / "scene.json").stat().st_mtime_ns
    synthesize(conf, tmp_path / "a", "val", 1, 3, seed=7, progress=False)  # complete: skipped
    assert (a / "00" / "scene.json").stat().st_mtime_ns == mtime
    with pytest.raises(ConfigError, match="different configuration"):
        synthesize(conf, tmp_path / "a", "val", 1, 3, seed=8, progress=False)
    synthesize(conf, tmp_path / "a", "val", 1, 3, seed=8, overwrite=True, progress=False)
    assert _digest(a / "00") != _digest(b / "00")
    assert _leftovers(a) == ["00"]


def test_unknown_scenario_is_one_line_error(tmp_path, capsys):
    rc = cli(["--scenario", "moon", "--out", str(tmp_path), "--frames", "2"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "unknown scenario 'moon'" in err and len(err.splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_nan_in_trajectory_file_names_file_and_line(tmp_path):
    kitti = tmp_path / "poses"
    kitti.mkdir()
    rows = [f"1 0 0 0 0 1 0 0 0 0 1 {z:g}" for z in range(5)]
    rows[3] = "1 0 0 0 0 1 0 nan 0 0 1 3"
    (kitti / "00.txt").write_text("\n".join(rows) + "\n")
    conf = load_synth_preset("open_road", overrides={"trajectory": {"source": "kitti", "kitti_dir": str(kitti)}})
    with pytest.raises(InputError, match=r"00\.txt:4: non-finite"):
        synthesize(conf, tmp_path / "out", "train", 1, 3, progress=False)
    assert not (tmp_path / "out").exists()


def test_zero_resolution_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="resolution"):
        _small(camera={"width": 0})
    rc = cli(["--scenario", "park", "--out", str(tmp_path / "o"), "--frames", "0"])
    assert rc == 2 and not (tmp_path / "o").exists()


def test_unwritable_output_leaves_nothing(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(InputError, match="parent is a file"):
        synthesize(_small(), blocker / "out", "train", 1, 2, progress=False)
    # tests run as root, where chmod does not stop writes: simulate the permission check failing
    monkeypatch.setattr("pairvo.pipelines.synth.writer.os.access", lambda *a, **k: False)
    with pytest.raises(InputError, match="not writable"):
        synthesize(_small(), tmp_path / "ro", "train", 1, 2, progress=False)
    assert _leftovers(tmp_path / "ro" / "park" / "train") == []


def test_failure_mid_sequence_leaves_no_half_written_folder(tmp_path, monkeypatch):
    calls = {"n": 0}
    import pairvo.pipelines.synth.writer as writer

    real = writer.expose

    def failing(*a, **k):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError("disk full (simulated)")
        return real(*a, **k)

    monkeypatch.setattr(writer, "expose", failing)
    with pytest.raises(OSError, match="disk full"):
        synthesize(_small(), tmp_path, "train", 1, 3, progress=False)
    assert _leftovers(tmp_path / "park" / "train") == []


def test_procedural_trajectory_is_smooth_and_in_speed_range():
    conf = TrajectoryConfig(speed_min=2.0, speed_max=6.0, turn_rate=0.02, turn_curvature=0.1)
    w = procedural_window(300, conf, 10.0, np.random.default_rng(0))
    p = w.poses[:, :3, 3]
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) * 10
    assert np.allclose(w.poses[0], np.eye(4))
    assert 2.0 - 1e-6 <= v.min() and v.max() <= 6.0 + 1e-6
    assert np.abs(np.diff(v)).max() < 0.5  # m/s per frame: smooth speed
    assert all(math.isfinite(x) for x in p.ravel())


def test_kitti_windows_of_splits_are_disjoint_and_avoid_the_real_test_clip():
    from pairvo.pipelines.synth.config import Split
    from pairvo.pipelines.synth.trajectory import split_ranges

    conf = TrajectoryConfig()
    used = {}
    for split in Split:
        for a, b in split_ranges(1101, "06", split, conf):
            for f in range(a, b + 1):
                assert f not in used, f"frame {f} in {used.get(f)} and {split}"
                used[f] = split
    assert not any(f in used for f in range(0, 61))


def test_kitti_trajectory_windows_follow_the_real_ground_truth(shared_data, tmp_path):
    """A `trajectory: kitti` sequence replays (time-scaled) a window of a real KITTI GT file."""
    import json

    from pairvo.pipelines.readers import KittiReader
    from pairvo.pipelines.synth.trajectory import interpolate_poses, load_kitti_library, rebase

    gt_dir = shared_data / "kitti" / "gt_poses"
    conf = load_synth_preset("open_road", overrides={"trajectory": {"source": "kitti", "kitti_dir": str(gt_dir)}})
    seq = synthesize(conf, tmp_path, "test", 1, 4, seed=1, progress=False) / "00"
    meta = json.loads((seq / "scene.json").read_text())
    info = meta["trajectory"]
    assert info["source"].startswith("kitti:")
    real = load_kitti_library(gt_dir)[info["kitti_sequence"]]
    idx = np.linspace(info["kitti_start"], info["kitti_end"], 4)
    expected = rebase(interpolate_poses(real, idx))
    # the camera rides on the KITTI body with the sequence's own mount: camera pose = body pose · mount,
    # written from the first camera (so the window is seen in the mounted camera's axes)
    from pairvo.pipelines.synth import CameraMount
    from pairvo.pipelines.synth.trajectory import mount_camera

    mount = CameraMount(**meta["camera_mount"])
    assert mount == conf.camera.draw_mount(meta["scene_seed"])
    written = KittiReader(seq).poses
    assert np.allclose(written, mount_camera(expected, mount.rotation)[1], atol=1e-6)
    M = np.eye(4)
    M[:3, :3] = mount.rotation
    assert np.allclose(written, np.linalg.inv(M) @ expected @ M, atol=1e-6)
    assert conf.trajectory.speed_min - 1e-6 <= info["mean_speed"] <= conf.trajectory.speed_max + 1e-6
    # test-split windows stay in the last 15 % of their KITTI sequence (and off the real test clip)
    assert info["kitti_start"] >= 0.85 * len(real) - 1
    img = KittiReader(seq).read_image(0)
    assert img.std() > 10, "the rendered frame should show a textured scene"
