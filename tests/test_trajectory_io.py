import numpy as np
import pytest

from pairvo.core.errors import InputError
from pairvo.core.geometry import pose_from_6dof
from pairvo.core.trajectory_io import (
    Trajectory,
    associate,
    read_kitti_poses,
    read_trajectory,
    read_tum,
    write_kitti,
    write_trajectory,
    write_tum,
)

IDENTITY_ROW = "1 0 0 0 0 1 0 0 0 0 1 0"


def _poses(n=6, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 6))
    v[:, 3:] *= 0.5
    return pose_from_6dof(v)


@pytest.mark.parametrize("fmt", ["kitti", "tum"])
def test_round_trip(tmp_path, fmt):
    traj = Trajectory(_poses(), np.arange(6) * 0.1 + 1305031102.175304)
    path = write_trajectory(tmp_path / f"t.{fmt}", traj, fmt)
    back = read_trajectory(path, fmt)
    np.testing.assert_allclose(back.poses, traj.poses, atol=1e-8)
    if fmt == "tum":
        np.testing.assert_allclose(back.timestamps, traj.timestamps, atol=1e-6)
    assert not list(tmp_path.glob(".*")), "temporary files left behind"


@pytest.mark.parametrize(
    "row, message",
    [
        (" ".join(["1"] * 11), r"bad\.txt:2: expected 12 numbers \(a 3x4 row-major pose\), got 11"),
        ("1 0 0 0 0 1 0 0 0 0 1 nan", r"bad\.txt:2: non-finite value"),
        ("1 0 0 0 0 2 0 0 0 0 1 0", r"bad\.txt:2: rotation is not orthonormal"),
        ("1 0 0 0 0 1 0 0 0 0 -1 0", r"bad\.txt:2: rotation is not orthonormal"),  # a reflection
        ("1 0 0 0 0 1 0 0 0 0 1 x", r"bad\.txt:2: expected a number, got 'x'"),
    ],
)
def test_bad_kitti_rows_name_file_and_line(tmp_path, row, message):
    path = tmp_path / "bad.txt"
    path.write_text(f"{IDENTITY_ROW}\n{row}\n{IDENTITY_ROW}\n")
    with pytest.raises(InputError, match=message):
        read_kitti_poses(path)


def test_out_of_order_and_repeated_tum_rows_are_repaired(tmp_path):
    """As evo reads real files (issue 12): rows sorted, a repeated timestamp's first row kept."""
    path = tmp_path / "t.txt"
    path.write_text("# comment\n0.9 0 0 0 0 0 0 1\n0.5 1 0 0 0 0 0 1\n0.9 2 0 0 0 0 0 1\n\n\n")
    traj = read_tum(path)
    np.testing.assert_array_equal(traj.timestamps, [0.5, 0.9])
    np.testing.assert_array_equal(traj.positions[:, 0], [1, 0])


@pytest.mark.parametrize(
    "row, message",
    [
        ("1.0 0 0 0 0 0 0", r"t\.txt:3: expected 8 numbers"),
        ("1.0 0 0 0 0 0 0 0.5", r"t\.txt:3: quaternion norm is 0\.5"),
        ("1.0 0 nan 0 0 0 0 1", r"t\.txt:3: non-finite"),
    ],
)
def test_bad_tum_rows(tmp_path, row, message):
    path = tmp_path / "t.txt"
    path.write_text(f"# comment\n0.9 0 0 0 0 0 0 1\n{row}\n")
    with pytest.raises(InputError, match=message):
        read_tum(path)


def test_missing_empty_and_unknown(tmp_path):
    with pytest.raises(InputError, match="nope.txt: file not found"):
        read_kitti_poses(tmp_path / "nope.txt")
    (tmp_path / "empty.txt").write_text("\n# only a comment\n")
    with pytest.raises(InputError, match="no poses"):
        read_tum(tmp_path / "empty.txt")
    with pytest.raises(InputError, match="unknown trajectory format 'euroc'"):
        read_trajectory(tmp_path / "empty.txt", "euroc")


def test_kitti_times_must_match(tmp_path):
    p = write_kitti(tmp_path / "p.txt", _poses(3))
    (tmp_path / "times.txt").write_text("0.0\n0.1\n")
    with pytest.raises(InputError, match="2 timestamps for 3 poses"):
        read_trajectory(p, "kitti", tmp_path / "times.txt")


def test_write_tum_needs_timestamps(tmp_path):
    with pytest.raises(ValueError, match="timestamps"):
        write_tum(tmp_path / "x.txt", Trajectory(_poses(2)))


def test_associate_nearest_within_tolerance():
    a = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    b = np.array([0.004, 0.205, 0.29, 0.7])
    ia, ib = associate(a, b, max_diff=0.011)
    assert ia.tolist() == [0, 2, 3] and ib.tolist() == [0, 1, 2]
    ia, ib = associate(b, a, max_diff=0.011)  # symmetric
    assert ia.tolist() == [0, 1, 2] and ib.tolist() == [0, 2, 3]


def test_associate_matches_evo():
    sync = pytest.importorskip("evo.core.sync")
    rng = np.random.default_rng(3)
    a = np.sort(rng.uniform(0, 10, 300))
    b = np.sort(rng.uniform(0, 10, 120))
    ours = associate(a, b, 0.02)
    ia, ib = sync.matching_time_indices(b, a, 0.02)  # evo starts from the shorter series
    assert ours[1].tolist() == ia and ours[0].tolist() == ib
