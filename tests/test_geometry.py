import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pairvo.core.geometry import (
    QuatOrder,
    compose_relative,
    euler_to_matrix,
    invert_pose,
    is_rotation,
    make_pose,
    matrix_to_euler,
    matrix_to_quat,
    matrix_to_rotvec,
    path_lengths,
    pose_from_6dof,
    pose_to_6dof,
    project_to_rotation,
    quat_to_matrix,
    relative_motion_6dof,
    relative_poses,
    rotvec_to_matrix,
)

finite = st.floats(-50, 50, allow_nan=False, allow_infinity=False)
# Rotation vectors of angle < π (the rotation vector of angle π is not unique).
rotvecs = arrays(np.float64, 3, elements=st.floats(-1.8, 1.8)).filter(lambda v: np.linalg.norm(v) < 3.1)
vec6 = st.tuples(arrays(np.float64, 3, elements=finite), rotvecs).map(lambda tr: np.concatenate(tr))


@settings(max_examples=200, deadline=None)
@given(vec6)
def test_pose_6dof_round_trip(v):
    T = pose_from_6dof(v)
    assert is_rotation(T[:3, :3], 1e-9)
    np.testing.assert_allclose(pose_to_6dof(T), v, atol=1e-9)
    np.testing.assert_allclose(pose_from_6dof(pose_to_6dof(T)), T, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.lists(vec6, min_size=1, max_size=12), vec6)
def test_composing_relative_motions_rebuilds_the_trajectory(steps, start):
    first = pose_from_6dof(start)
    poses = compose_relative(np.array(steps), first)
    np.testing.assert_allclose(compose_relative(relative_poses(poses), poses[0]), poses, atol=1e-7)
    np.testing.assert_allclose(compose_relative(relative_motion_6dof(poses), poses[0]), poses, atol=1e-7)


def test_relative_motion_is_in_the_first_cameras_axes():
    # Camera 0 faces world +x (its z axis); it moves 1 m forward: relative motion is +z.
    R = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])  # camera x→-world y, y→-world z, z→world x
    T0 = make_pose(R, [5.0, 2.0, 0.0])
    T1 = make_pose(R, [6.0, 2.0, 0.0])
    np.testing.assert_allclose(relative_motion_6dof(np.stack([T0, T1]))[0], [0, 0, 1, 0, 0, 0], atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1))
def test_quaternion_conventions(q):
    q = q / np.linalg.norm(q)
    R = quat_to_matrix(q, QuatOrder.XYZW)
    wxyz = q[[3, 0, 1, 2]]
    np.testing.assert_allclose(quat_to_matrix(wxyz, QuatOrder.WXYZ), R, atol=1e-12)
    back = matrix_to_quat(R, QuatOrder.XYZW)
    # q and -q are the same rotation; the canonical form has w >= 0
    assert back[3] >= 0
    assert np.allclose(back, q, atol=1e-9) or np.allclose(back, -q, atol=1e-9)
    np.testing.assert_allclose(matrix_to_quat(R, QuatOrder.WXYZ), back[[3, 0, 1, 2]], atol=1e-12)


def test_quaternion_order_is_not_silently_swapped():
    # 90° about z: TUM order (0, 0, s, c), EuRoC order (c, 0, 0, s).
    s = c = np.sqrt(0.5)
    Rz = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(quat_to_matrix([0, 0, s, c], QuatOrder.XYZW), Rz, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix([c, 0, 0, s], QuatOrder.WXYZ), Rz, atol=1e-12)
    assert not np.allclose(quat_to_matrix([c, 0, 0, s], QuatOrder.XYZW), Rz)


@pytest.mark.parametrize("seq", ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx"])
@settings(max_examples=100, deadline=None)
@given(a=st.floats(-3.1, 3.1), b=st.floats(-1.55, 1.55), c=st.floats(-3.1, 3.1))
def test_euler_round_trip_past_90_degrees(seq, a, b, c):
    angles = np.array([a, b, c])
    R = euler_to_matrix(angles, seq)
    np.testing.assert_allclose(matrix_to_euler(R, seq), angles, atol=1e-7)


def test_heading_of_120_degrees_stays_120():
    R = euler_to_matrix([np.radians(120), 0.1, -0.05], "yxz")  # heading about camera y
    assert np.degrees(matrix_to_euler(R, "yxz")[0]) == pytest.approx(120.0)


def test_euler_gimbal_lock_still_reproduces_the_rotation():
    R = euler_to_matrix([0.7, np.pi / 2, 0.3], "zyx")
    np.testing.assert_allclose(euler_to_matrix(matrix_to_euler(R, "zyx"), "zyx"), R, atol=1e-9)


def test_rotvec_near_pi_and_near_zero():
    for angle in [np.pi - 1e-9, np.pi, 1e-12, 0.0]:
        v = np.array([0.0, angle, 0.0])
        np.testing.assert_allclose(
            rotvec_to_matrix(matrix_to_rotvec(rotvec_to_matrix(v))), rotvec_to_matrix(v), atol=1e-9
        )


def test_invert_and_batches():
    rng = np.random.default_rng(0)
    T = pose_from_6dof(rng.normal(size=(5, 6)))
    np.testing.assert_allclose(invert_pose(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-12)


def test_project_to_rotation_and_path_lengths():
    R = rotvec_to_matrix([0.1, 0.2, 0.3]) + 1e-4
    assert not is_rotation(R, 1e-6)
    assert is_rotation(project_to_rotation(R), 1e-9)
    poses = compose_relative(np.tile([0, 0, 2.0, 0, 0, 0], (3, 1)))
    np.testing.assert_allclose(path_lengths(poses), [0, 2, 4, 6])


def test_bad_euler_sequence():
    with pytest.raises(ValueError, match="permutation"):
        euler_to_matrix([0, 0, 0], "xxy")
