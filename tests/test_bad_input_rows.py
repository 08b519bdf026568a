"""Issue 12, defect 1: real benchmark files load — repeated, unsorted, blank and comment rows of
trajectories and frame lists are repaired with a warning instead of failing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from trajectory_fixtures import tum_rows

from pairvo.core.trajectory_io import read_tum
from pairvo.pipelines.evaluate_trajectory import cli as evaluate_trajectory

REPO = Path(__file__).resolve().parents[1]


def test_tum_repeated_unsorted_blank_and_comment_rows_are_repaired(tmp_path, caplog):
    rows = tum_rows()
    clean = tmp_path / "clean.txt"
    clean.write_text("\n".join(rows) + "\n")
    ref = read_tum(clean)
    repeat = rows[:10] + [rows[9].rsplit(" ", 7)[0] + " 9 9 9 0 0 0 1"] + rows[10:]  # same stamp, another pose
    messy = tmp_path / "messy.txt"
    shuffled = repeat[:20] + repeat[25:30] + repeat[20:25] + repeat[30:]
    messy.write_bytes(("# TUM ground truth\r\n" + "\r\n".join(shuffled) + "\r\n\r\n   \r\n\r\n").encode())
    caplog.set_level("WARNING", logger="pairvo")
    got = read_tum(messy)
    np.testing.assert_array_equal(got.timestamps, ref.timestamps)
    np.testing.assert_allclose(got.poses, ref.poses)  # the first of the repeated rows is kept
    msgs = [r.getMessage() for r in caplog.records]
    assert any("messy.txt" in m and "not in time order" in m and "sorted" in m for m in msgs), msgs
    assert any("messy.txt" in m and "1 row(s) with a repeated timestamp dropped" in m for m in msgs), msgs


def test_evaluate_trajectory_reads_a_ground_truth_with_a_repeated_timestamp(tmp_path, capsys):
    rows = tum_rows()
    gt = tmp_path / "gt.txt"
    gt.write_text("\n".join(rows[:15] + [rows[14]] + rows[15:]) + "\n")  # as in a real TUM RGB-D file
    est = tmp_path / "est.txt"
    est.write_text("\n".join(rows) + "\n")
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "pairvo.pipelines.evaluate_trajectory",
            "--gt",
            str(gt),
            "--est",
            str(est),
            "--format",
            "tum",
            "--json",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["n_poses"] == 40
    assert "gt.txt: 1 row(s) with a repeated timestamp dropped" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.shared_data
def test_real_tum_ground_truth_with_a_repeated_row_scores_as_without_it(shared_data, tmp_path, capsys):
    traj = shared_data / "trajectories"
    rows = (traj / "freiburg1_xyz-groundtruth.txt").read_text().splitlines(keepends=True)
    data = [k for k, r in enumerate(rows) if r.strip() and not r.startswith("#")]
    k = data[len(data) // 2]
    (tmp_path / "gt.txt").write_text("".join(rows[: k + 1] + [rows[k]] + rows[k + 1 :]))
    args = ["--est", str(traj / "freiburg1_xyz-ORB_kf_mono.txt"), "--format", "tum", "--align", "sim3", "--json"]
    assert evaluate_trajectory(["--gt", str(traj / "freiburg1_xyz-groundtruth.txt"), *args]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert evaluate_trajectory(["--gt", str(tmp_path / "gt.txt"), *args]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["ate_rmse_m"] == pytest.approx(ref["ate_rmse_m"], rel=1e-12)


def test_sequence_readers_sort_and_drop_repeated_frames(tmp_path, caplog):
    import cv2

    from pairvo.pipelines.readers import TumReader

    root = tmp_path / "rgbd_dataset_freiburg1_xyz"
    (root / "rgb").mkdir(parents=True)
    for i in range(5):
        cv2.imwrite(str(root / "rgb" / f"{i}.png"), np.full((48, 64), 40 * i, np.uint8))
    lines = [f"{100 + 0.1 * i:.4f} rgb/{i}.png" for i in range(5)]
    (root / "rgb.txt").write_text(
        "\n".join([lines[0], lines[2], lines[1], lines[3], lines[3].split()[0] + " rgb/4.png", lines[4]]) + "\n\n"
    )
    caplog.set_level("WARNING", logger="pairvo")
    reader = TumReader(root)
    assert len(reader) == 5 and np.all(np.diff(reader.timestamps) > 0)
    assert [reader.frame_name(i).rsplit("/", 1)[1] for i in range(5)] == ["0.png", "1.png", "2.png", "3.png", "4.png"]
    assert sum("rgb.txt" in r.getMessage() for r in caplog.records) == 2  # sorted; one repeat dropped
