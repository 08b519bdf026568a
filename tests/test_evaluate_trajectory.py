import json
import re
import subprocess
import sys

import numpy as np
import pytest

from pairvo.core.geometry import compose_relative
from pairvo.core.trajectory_io import Trajectory, write_kitti, write_tum
from pairvo.pipelines.evaluate_trajectory import cli


@pytest.fixture
def kitti_pair(tmp_path):
    gt = compose_relative(np.tile([0.1, 0, 1.0, 0, 0.01, 0], (150, 1)))
    est = compose_relative(np.tile([0.1, 0, 1.02, 0, 0.0101, 0], (150, 1)))
    return write_kitti(tmp_path / "gt.txt", gt), write_kitti(tmp_path / "est.txt", est)


def test_json_has_the_documented_keys(kitti_pair, capsys):
    gt, est = kitti_pair
    assert cli(["--gt", str(gt), "--est", str(est), "--format", "kitti", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in [
        "t_err_pct",
        "r_err_deg_per_100m",
        "ate_rmse_m",
        "rpe_trans_m",
        "rpe_rot_deg",
        "drift_pct",
        "drift_aligned_pct",
        "n_poses",
        "aligned",
    ]:
        assert key in out
    assert out["n_poses"] == 151 and out["aligned"] == "none"
    assert out["t_err_pct"] > 0 and out["r_err_deg_per_100m"] > 0


def test_table_and_plot(kitti_pair, tmp_path, capsys):
    gt, est = kitti_pair
    png = tmp_path / "plots" / "traj.png"
    assert cli(["--gt", str(gt), "--est", str(est), "--format", "kitti", "--align", "se3", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "KITTI t_err" in out and "ATE rmse" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sim3_on_tum_without_metric_scale(tmp_path, capsys):
    stamps = np.arange(40) * 0.05
    gt = compose_relative(np.tile([0.02, 0.0, 0.05, 0.01, 0.02, 0.0], (39, 1)))
    est = gt.copy()
    est[:, :3, 3] *= 0.3  # a monocular estimate at the wrong scale
    g = write_tum(tmp_path / "gt.tum", Trajectory(gt, stamps))
    e = write_tum(tmp_path / "est.tum", Trajectory(est, stamps + 0.003))
    assert cli(["--gt", str(g), "--est", str(e), "--format", "tum", "--align", "sim3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ate_rmse_m"] < 1e-6 and out["scale"] == pytest.approx(1 / 0.3)


@pytest.mark.parametrize(
    "case, expected",
    [
        ("short_row", r"est\.txt:3: expected 12 numbers \(a 3x4 row-major pose\), got 11"),
        ("nan", r"est\.txt:2: non-finite value"),
        ("not_rotation", r"est\.txt:1: rotation is not orthonormal"),
        ("length", r"has 150 poses but .*gt\.txt has 151"),
        ("missing", r"missing\.txt: file not found"),
    ],
)
def test_bad_input_is_one_line_without_traceback(kitti_pair, tmp_path, capsys, case, expected):
    gt, est = kitti_pair
    lines = est.read_text().splitlines()
    if case == "short_row":
        lines[2] = " ".join(lines[2].split()[:11])
    elif case == "nan":
        lines[1] = lines[1].rsplit(" ", 1)[0] + " nan"
    elif case == "not_rotation":
        lines[0] = "2 0 0 0 0 1 0 0 0 0 1 0"
    elif case == "length":
        lines = lines[:-1]
    est.write_text("\n".join(lines) + "\n")
    target = tmp_path / "missing.txt" if case == "missing" else est
    assert cli(["--gt", str(gt), "--est", str(target), "--format", "kitti"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("evaluate-trajectory: error: ")
    assert re.search(expected, err), err


def test_unknown_format_is_rejected_by_the_parser(kitti_pair, capsys):
    gt, est = kitti_pair
    assert cli(["--gt", str(gt), "--est", str(est), "--format", "euroc"]) == 2
    assert "invalid choice: 'euroc'" in capsys.readouterr().err


def test_installed_command_runs(kitti_pair):
    gt, est = kitti_pair
    exe = [sys.executable, "-m", "pairvo.pipelines.evaluate_trajectory"]
    res = subprocess.run(
        exe + ["--gt", str(gt), "--est", str(est), "--format", "kitti", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert json.loads(res.stdout)["n_poses"] == 151
    help_text = subprocess.run(exe + ["--help"], capture_output=True, text=True, check=True).stdout
    assert "--align {none,se3,sim3}" in help_text


def test_json_has_the_paper_figures_and_motion_subsets(tmp_path, capsys):
    rel = np.tile([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (60, 1))
    rel[20:40, 4] = np.radians(1.0)  # 10°/s at KITTI's 10 Hz
    gt = compose_relative(rel)
    est_rel = rel.copy()
    est_rel[:, 2] *= 1.05
    g, e = write_kitti(tmp_path / "gt.txt", gt), write_kitti(tmp_path / "est.txt", compose_relative(est_rel))
    assert cli(["--gt", str(g), "--est", str(e), "--format", "kitti", "--align", "sim3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["t_rmse_pct"] == pytest.approx(5.0, rel=1e-4)  # metric: the sim3 alignment does not enter
    assert out["r_rmse_deg"] == pytest.approx(0.0, abs=1e-4)
    sub = out["motion_subsets"]
    assert sub["turn_threshold_deg_s"] == 2.0
    assert (sub["straight"]["n_pairs"], sub["turning"]["n_pairs"]) == (40, 20)
    assert cli(["--gt", str(g), "--est", str(e), "--format", "kitti", "--json", "--turn-threshold", "15"]) == 0
    assert json.loads(capsys.readouterr().out)["motion_subsets"]["turning"]["n_pairs"] == 0
    assert cli(["--gt", str(g), "--est", str(e), "--format", "kitti"]) == 0
    assert "paper RMSE translation / rotation" in capsys.readouterr().out
