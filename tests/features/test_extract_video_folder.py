"""Issue 24: ``extract-features --source video:…`` and ``folder:…`` (listed in its --help) failed with a
TypeError: the job had no way to pass intrinsics. They now take vo-infer's reading options
(``--calib`` or ``--fx --fy --cx --cy``, ``--fps``; folders also ``--times`` and ``--poses``), on
the command line or per source in a job file, and extract like any other source."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from infer_helpers import INTRINSICS, write_frames, write_video

from pairvo.features.pair_tables import open_table, read_manifest
from pairvo.pipelines.extract_features import cli

N = 5  # frames: four pairs each


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> tuple[Path, Path, Path]:
    """A small video, the image folder it was made from, and that folder's KITTI poses (the
    camera moves 0.25 m forward and 0.04 m right per frame: infer_helpers.write_frames)."""
    root = tmp_path_factory.mktemp("clip")
    frames = write_frames(root / "frames", N)
    write_video(root / "clip.avi", frames)
    rows = []
    for i in range(N):
        T = np.eye(4)[:3]
        T[:, 3] = (0.04 * i, 0.0, 0.25 * i)
        rows.append(" ".join(f"{x:.6f}" for x in T.ravel()))
    (root / "poses.txt").write_text("\n".join(rows) + "\n")
    return root / "clip.avi", frames, root / "poses.txt"


def _pairs(out: Path) -> dict[str, list]:
    table = open_table(out, "pairs").to_table(columns=["sequence", "status", "gt_tz"]).to_pydict()
    by_seq: dict[str, list] = {}
    for seq, status, gt in zip(table["sequence"], table["status"], table["gt_tz"]):
        by_seq.setdefault(seq, []).append((status, gt))
    return by_seq


def test_a_video_and_an_image_folder_with_poses_extract_to_a_dataset(clip, tmp_path, capsys):
    video, frames, poses = clip
    out = tmp_path / "ds"
    argv = ["--source", f"video:{video}", "--source", f"folder:{frames}", "--poses", str(poses), *INTRINSICS]
    argv += ["--scenario", "dash", "--preset", "orb", "--workers", "1", "--no-progress", "--out", str(out)]
    assert cli(argv) == 0, capsys.readouterr().err
    kinds = {e["sequence"]: (e["kind"], e["n_pairs"], e["intrinsics"]["fx"]) for e in read_manifest(out)["sequences"]}
    assert kinds == {"clip": ("video", N - 1, 300.0), "frames": ("folder", N - 1, 300.0)}
    pairs = _pairs(out)
    assert all(gt is None or np.isnan(gt) for _, gt in pairs["clip"])  # a video has no ground truth
    assert [round(gt, 6) for _, gt in pairs["frames"]] == [0.25] * (N - 1)  # the folder's poses
    assert any(status == "ok" for status, _ in pairs["frames"])


def test_a_job_file_gives_each_source_its_own_intrinsics(clip, tmp_path, capsys):
    video, frames, poses = clip
    (tmp_path / "calib.txt").write_text("300 300 160 120\n")
    job = tmp_path / "job.yaml"
    job.write_text(
        "preset: orb\nsources:\n"
        f"  - {{source: 'video:{video}', scenario: dash, calib: '{tmp_path / 'calib.txt'}', fps: 5}}\n"
        f"  - {{source: 'folder:{frames}', scenario: dash, fx: 300, fy: 300, cx: 160, cy: 120, poses: '{poses}'}}\n"
    )
    out = tmp_path / "ds"
    assert cli(["--config", str(job), "--workers", "1", "--no-progress", "--out", str(out)]) == 0, capsys.readouterr()
    assert sorted(e["sequence"] for e in read_manifest(out)["sequences"]) == ["clip", "frames"]
    assert [round(gt, 6) for _, gt in _pairs(out)["frames"]] == [0.25] * (N - 1)


@pytest.mark.parametrize(
    "extra, needle",
    [
        ([], "a video needs camera intrinsics: pass --calib FILE or --fx --fy --cx --cy"),
        (["--fx", "300"], "incomplete intrinsics: also pass --fy --cx --cy"),
        ([*INTRINSICS, "--poses", "p.txt"], "--poses: no --source takes it"),
    ],
)
def test_a_video_source_without_usable_options_is_one_line(clip, tmp_path, capsys, extra, needle):
    video, _, _ = clip
    argv = ["--source", f"video:{video}", *extra, "--scenario", "dash", "--out", str(tmp_path / "o")]
    assert cli(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err, err


def test_an_image_folder_source_without_intrinsics_is_one_line(clip, tmp_path, capsys):
    _, frames, _ = clip
    assert cli(["--source", f"folder:{frames}", "--scenario", "dash", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "an image folder needs camera intrinsics" in err and len(err.splitlines()) == 1, err


@pytest.mark.parametrize(
    "entry, needle",
    [
        ("fx: -3, fy: 300, cx: 160, cy: 120", "job.yaml:3: fx: expected a finite number > 0, got -3"),
        ("fx: 300, fy: 300, cx: 160, cy: 120, fps: fast", "job.yaml:7: fps: expected a finite number > 0, got 'fast'"),
        (
            "fx: 300, fy: 300, cx: 160, cy: 120, calib_file: c.txt",
            "unknown key 'calib_file' in sources[0] (did you mean 'calib'?)",
        ),
    ],
)
def test_a_job_file_read_option_is_checked_with_its_line(clip, tmp_path, capsys, entry, needle):
    video, _, _ = clip
    job = tmp_path / "job.yaml"
    job.write_text(f"sources:\n  - source: 'video:{video}'\n    {entry.replace(', ', chr(10) + '    ')}\n")
    assert cli(["--config", str(job), "--scenario", "dash", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err


def test_read_options_on_a_source_that_brings_its_own_are_refused(tmp_path, capsys):
    seq = tmp_path / "seq"
    seq.mkdir()
    job = tmp_path / "job.yaml"
    job.write_text(f"sources:\n  - {{source: 'kitti:{seq}', scenario: x, fps: 30}}\n")
    assert cli(["--config", str(job), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "fps are for video: and folder: sources; kitti: sources take a camera" in err, err
    job.write_text(f"sources:\n  - {{source: 'euroc:{seq}', scenario: x, fx: 300}}\n")
    assert cli(["--config", str(job), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "fx are for video: and folder: sources; euroc: sources bring their own" in err, err
