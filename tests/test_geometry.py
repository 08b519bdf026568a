import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pairvo.core import geometry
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
    rotation_angle,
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


# --- the conventions spelled out, independently of scipy (which now does the conversions) ---


def _axis_rotation(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def _hamilton(p, q):
    """Quaternion product, both in (w, x, y, z)."""
    pw, pv, qw, qv = p[0], np.asarray(p[1:]), q[0], np.asarray(q[1:])
    return np.concatenate([[pw * qw - pv @ qv], pw * qv + qw * pv + np.cross(pv, qv)])


@settings(max_examples=200, deadline=None)
@given(rotvecs)
def test_rotvec_is_rodrigues_and_its_angle_is_the_norm(v):
    theta = np.linalg.norm(v)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / max(theta, 1e-300)
    expected = np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * (K @ K)
    np.testing.assert_allclose(rotvec_to_matrix(v), expected, atol=1e-12)
    assert rotation_angle(expected) == pytest.approx(theta, abs=1e-9)
    np.testing.assert_allclose(matrix_to_rotvec(expected), v, atol=1e-9)


def test_rotvec_is_counter_clockwise_about_its_axis():
    # 90° about +x takes +y to +z (right-handed); beyond π the angle folds back into [0, π].
    np.testing.assert_allclose(rotvec_to_matrix([np.pi / 2, 0, 0]) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(
        matrix_to_rotvec(rotvec_to_matrix([0, 0, 1.5 * np.pi])), [0, 0, -0.5 * np.pi], atol=1e-12
    )
    assert rotation_angle(rotvec_to_matrix([0, 0, 1.5 * np.pi])) == pytest.approx(0.5 * np.pi)


@settings(max_examples=200, deadline=None)
@given(
    arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1),
    arrays(np.float64, 3, elements=finite),
)
def test_quaternion_rotates_as_q_v_q_conjugate(q, v):
    from scipy.spatial.transform import Rotation

    wxyz = q / np.linalg.norm(q)
    rotated = _hamilton(_hamilton(wxyz, np.concatenate([[0.0], v])), wxyz * [1, -1, -1, -1])[1:]
    np.testing.assert_allclose(quat_to_matrix(q, QuatOrder.WXYZ) @ v, rotated, atol=1e-9)
    xyzw = q[[1, 2, 3, 0]]
    np.testing.assert_allclose(quat_to_matrix(xyzw, QuatOrder.XYZW) @ v, rotated, atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(xyzw), Rotation.from_quat(xyzw).as_matrix(), atol=1e-15)


def test_zero_quaternion_is_refused():
    with pytest.raises(ValueError):
        quat_to_matrix([0.0, 0, 0, 0])


@pytest.mark.parametrize("seq", ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx"])
@settings(max_examples=50, deadline=None)
@given(a=st.floats(-3.1, 3.1), b=st.floats(-1.55, 1.55), c=st.floats(-3.1, 3.1))
def test_euler_is_the_intrinsic_product_of_axis_rotations(seq, a, b, c):
    from scipy.spatial.transform import Rotation

    expected = _axis_rotation(seq[0], a) @ _axis_rotation(seq[1], b) @ _axis_rotation(seq[2], c)
    np.testing.assert_allclose(euler_to_matrix([a, b, c], seq), expected, atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix([a, b, c], seq.upper()), expected, atol=1e-12)
    # extrinsic (scipy's lower case) is the product the other way round
    extrinsic = _axis_rotation(seq[2], c) @ _axis_rotation(seq[1], b) @ _axis_rotation(seq[0], a)
    np.testing.assert_allclose(Rotation.from_euler(seq, [a, b, c]).as_matrix(), extrinsic, atol=1e-12)


def test_euler_near_gimbal_lock_is_silent_and_exact():
    import warnings

    for off in [1e-5, 1e-8, 0.0]:
        R = euler_to_matrix([0.7, np.pi / 2 - off, 0.3], "zyx")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            angles = matrix_to_euler(R, "zyx")
        np.testing.assert_allclose(euler_to_matrix(angles, "zyx"), R, atol=3e-8)
        if off < 1e-7:  # locked: the last angle is 0 and the first carries the sum
            assert angles[2] == 0.0
            assert angles[0] == pytest.approx(0.7 - 0.3, abs=1e-7)
        else:
            np.testing.assert_allclose(angles, [0.7, np.pi / 2 - off, 0.3], atol=1e-9)


@pytest.mark.parametrize(
    "R, q_xyzw",
    [
        (np.diag([1.0, -1, -1]), [1, 0, 0, 0]),
        (np.diag([-1.0, 1, -1]), [0, 1, 0, 0]),
        (np.diag([-1.0, -1, 1]), [0, 0, 1, 0]),
        # 180° about (-1, 3, -1)/√11: the largest component (y) is the positive one
        (2 * np.outer([-1, 3, -1], [-1, 3, -1]) / 11 - np.eye(3), np.array([-1, 3, -1, 0]) / np.sqrt(11)),
    ],
)
def test_exactly_180_degrees_keeps_the_largest_component_positive(R, q_xyzw):
    np.testing.assert_allclose(matrix_to_quat(R), q_xyzw, atol=1e-15)
    np.testing.assert_allclose(matrix_to_rotvec(R), np.pi * np.asarray(q_xyzw)[:3], atol=1e-15)
    assert rotation_angle(R) == pytest.approx(np.pi)
    np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-15)


def test_a_matrix_is_taken_as_given():
    # A rotation read with few digits (deviation ~1e-6): the quaternion of the trace branch, normalised,
    # with no projection onto SO(3) first (pairvo's numbers do not move with the scipy version).
    from pairvo.core import geometry

    if not geometry._AS_GIVEN:
        pytest.skip("this scipy has no Rotation.from_matrix(assume_valid=)")
    R = rotvec_to_matrix([0.1, -0.2, 0.3]) + np.random.default_rng(1).normal(size=(3, 3)) * 1e-6
    q = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1], 1 + np.trace(R)])
    np.testing.assert_allclose(matrix_to_quat(R), q / np.linalg.norm(q), atol=1e-15)
    assert np.isnan(matrix_to_rotvec(np.full((3, 3), np.nan))).all()


def test_leading_dimensions_and_float32():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(2, 3, 4, 3))
    R = rotvec_to_matrix(v)
    assert R.shape == (2, 3, 4, 3, 3)
    np.testing.assert_allclose(R[1, 2, 3], rotvec_to_matrix(v[1, 2, 3]), atol=1e-15)
    assert matrix_to_rotvec(R).shape == (2, 3, 4, 3)
    assert rotation_angle(R).shape == (2, 3, 4)
    assert matrix_to_quat(R, QuatOrder.WXYZ).shape == (2, 3, 4, 4)
    assert quat_to_matrix(matrix_to_quat(R)).shape == (2, 3, 4, 3, 3)
    assert matrix_to_euler(R, "yxz").shape == (2, 3, 4, 3)
    assert euler_to_matrix(matrix_to_euler(R, "yxz"), "yxz").shape == (2, 3, 4, 3, 3)
    assert pose_from_6dof(rng.normal(size=(2, 5, 6))).shape == (2, 5, 4, 4)
    assert matrix_to_rotvec(np.zeros((0, 3, 3))).shape == (0, 3)
    R32 = R.astype(np.float32)
    for f in (matrix_to_rotvec, rotation_angle, matrix_to_quat):
        out = f(R32)
        assert out.dtype == np.float64
        np.testing.assert_allclose(out, f(R), atol=1e-6)
    assert rotvec_to_matrix(v.astype(np.float32)).dtype == np.float64


def test_conversions_take_read_only_arrays():
    """Arrays pyarrow and memory maps hand over are read-only; scipy's Cython conversions refuse such
    buffers, so the conversions must not pass them through as they are."""
    rotvec = np.array([[0.1, -0.2, 0.3], [0.0, 0.0, 0.0]])
    R = geometry.rotvec_to_matrix(rotvec)
    frozen = [rotvec.copy(), R.copy()]
    for a in frozen:
        a.flags.writeable = False
    np.testing.assert_array_equal(geometry.rotvec_to_matrix(frozen[0]), R)
    np.testing.assert_allclose(geometry.matrix_to_rotvec(frozen[1]), rotvec, atol=1e-15)
    np.testing.assert_array_equal(geometry.matrix_to_quat(frozen[1]), geometry.matrix_to_quat(R))
    six = np.concatenate([np.ones((2, 3)), rotvec], axis=1)
    six.flags.writeable = False
    np.testing.assert_array_equal(geometry.pose_from_6dof(six)[:, :3, :3], R)
