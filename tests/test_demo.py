import json

import pytest

from pipelines.demo import cli, run_demo
from pipelines.trajectory_io import read_kitti_poses, read_tum


def test_demo_runs_on_the_real_data(shared_data, tmp_path):
    summary = json.loads(run_demo(shared_data, tmp_path).read_text())
    clip = summary["kitti06_clip"]
    assert clip["frames"] == 51 and clip["image_size"] == [1226, 370]
    assert clip["fx"] == pytest.approx(707.0912)
    assert len(read_kitti_poses(clip["kitti_file"])) == 51 and len(read_tum(clip["tum_file"])) == 51
    assert summary["kitti00_orbslam"]["aligned"] == "se3"
    assert summary["tum_fr1xyz_orbmono"]["aligned"] == "sim3"
    assert summary["kitti00_orbslam"]["t_err_pct"] > 0


def test_demo_without_shared_data_is_one_line(tmp_path, capsys):
    assert cli(["--shared", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "shared data folder is missing" in err and "Traceback" not in err
