"""Geometry of the renderer: essential matrix, ground-truth flow, moving-object labels, layout."""

from __future__ import annotations

import json

import cv2
import numpy as np

from pairvo.core.geometry import invert_pose, rotation_angle
from pairvo.pipelines.readers import KittiReader
from pairvo.pipelines.synth import load_depth, load_object_ids, static_flow


def _sift_pairs(reader, ids):
    """(i, points in frame i (M, 2), matched points in frame i+1 (M, 2)) per consecutive pair."""
    sift = cv2.SIFT_create()
    feats = [sift.detectAndCompute(reader.read_image(i), None) for i in range(len(reader))]
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    for i in range(len(reader) - 1):
        (k0, d0), (k1, d1) = feats[i], feats[i + 1]
        good = [m for m, n in matcher.knnMatch(d0, d1, k=2) if m.distance < 0.7 * n.distance]
        p0 = np.float64([k0[m.queryIdx].pt for m in good])
        p1 = np.float64([k1[m.trainIdx].pt for m in good])
        yield i, p0, p1


def test_kitti_reader_reads_the_layout(day_sequence):
    seq, _ = day_sequence
    r = KittiReader(seq)
    meta = json.loads((seq / "scene.json").read_text())
    assert len(r) == meta["frames"] == 8
    assert (r.intrinsics.width, r.intrinsics.height) == (620, 188)
    assert np.allclose(r.poses[0], np.eye(4))
    assert np.allclose(np.diff(r.timestamps), 0.1)
    assert r.read_image(0).dtype == np.uint8
    assert meta["trajectory"]["source"] == "procedural"
    for key in ("scenario", "split", "sequence", "seed", "frames", "camera", "generator_version"):
        assert key in meta
    assert load_depth(seq, 0).dtype == np.float32 and load_object_ids(seq, 0).dtype == np.uint16


def _pose_errors(seq) -> tuple[list[float], list[float]]:
    """Per pair: rotation error (deg) and translation-direction error (deg) of E + recoverPose."""
    r = KittiReader(seq)
    K = r.intrinsics.K
    rot_err, dir_err = [], []
    for i, p0, p1 in _sift_pairs(r, None):
        assert len(p0) > 30
        E, mask = cv2.findEssentialMat(p0, p1, K, cv2.RANSAC, 0.999, 0.5)
        _, R, t, _ = cv2.recoverPose(E, p0, p1, K, mask=mask)
        # recoverPose gives x1 = R x0 + t, i.e. the pose of camera 0 in camera 1: invert the GT motion
        T_rel = invert_pose(r.poses[i + 1]) @ r.poses[i]
        rot_err.append(np.degrees(rotation_angle(R.T @ T_rel[:3, :3])))
        tg = T_rel[:3, 3] / np.linalg.norm(T_rel[:3, 3])
        dir_err.append(np.degrees(np.arccos(np.clip(float(t.ravel() @ tg), -1, 1))))
    print("rotation error deg", np.round(rot_err, 3), "direction error deg", np.round(dir_err, 2))
    return rot_err, dir_err


def sift_match_counts(seq) -> list[int]:
    """SIFT matches (0.7 ratio test) per consecutive pair of a written sequence."""
    return [len(p0) for _, p0, _ in _sift_pairs(KittiReader(seq), None)]


def test_essential_matrix_recovers_ground_truth(day_sequence):
    rot_err, dir_err = _pose_errors(day_sequence[0])
    assert np.median(rot_err) <= 0.2
    assert np.median(dir_err) <= 3.0


def test_ground_truth_flow_matches_tracked_flow(day_sequence):
    seq, _ = day_sequence
    r = KittiReader(seq)
    errs = []
    for i in range(len(r) - 1):
        img0, img1 = r.read_image(i), r.read_image(i + 1)
        depth, ids = load_depth(seq, i), load_object_ids(seq, i)
        # static points on smooth surfaces: flow at a depth edge is not defined by one depth
        dmin = cv2.erode(depth, np.ones((5, 5)))
        dmax = cv2.dilate(depth, np.ones((5, 5)))
        ok = (depth > 0) & (ids == 0) & (cv2.dilate(ids, np.ones((5, 5))) == 0) & (dmax - dmin < 0.05 * depth)
        flow = static_flow(depth, r.intrinsics, r.poses[i], r.poses[i + 1])
        # and where the tracker's model holds: LK fits one shift per window, which close surfaces along
        # the road (parked cars, hedges, walls: flow changing by many pixels across the window) break
        win = np.ones((15, 15), np.uint8)
        f = np.nan_to_num(flow, nan=1e4).astype(np.float32)
        spread = np.max([cv2.dilate(f[..., k], win) - cv2.erode(f[..., k], win) for k in (0, 1)], axis=0)
        ok &= spread < 6.0
        pts = cv2.goodFeaturesToTrack(img0, 400, 0.01, 5, mask=ok.astype(np.uint8))
        assert pts is not None and len(pts) > 50
        lk = dict(winSize=(15, 15), maxLevel=4, criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 0.001))
        p1, st, _ = cv2.calcOpticalFlowPyrLK(img0, img1, pts, None, **lk)
        # the usual forward-backward check drops tracks the tracker itself cannot confirm
        back, st_b, _ = cv2.calcOpticalFlowPyrLK(img1, img0, p1, None, **lk)
        p0 = pts[:, 0]
        u, v = np.round(p0[:, 0]).astype(int), np.round(p0[:, 1]).astype(int)
        # goodFeaturesToTrack returns integer pixel positions, so the lookup is exact
        gt = flow[v, u]
        good = (st[:, 0] == 1) & (st_b[:, 0] == 1) & (np.linalg.norm(back - pts, axis=2)[:, 0] < 0.5)
        assert good.sum() > 10
        e = np.linalg.norm(p1[:, 0] - p0 - gt, axis=1)[good]
        errs.append(np.nanmedian(e))
    print("median flow error px", np.round(errs, 3))
    assert np.median(errs) <= 0.5


def test_moving_object_pixels_are_exactly_the_labelled_ones(day_sequence):
    with_objs, without = day_sequence
    a, b = KittiReader(with_objs), KittiReader(without)
    seen = 0
    for i in range(len(a)):
        ids = load_object_ids(with_objs, i)
        assert not load_object_ids(without, i).any()
        differs = a.read_image(i) != b.read_image(i)
        moving = ids > 0
        seen += int(moving.sum())
        # every pixel a moving object changed is labelled, and labelled pixels did change
        assert not (differs & ~moving).any()
        if moving.any():
            assert differs[moving].mean() >= 0.9
        # static depth is the same wherever no object is in front
        da, db = load_depth(with_objs, i), load_depth(without, i)
        assert np.array_equal(da[~moving], db[~moving])
    assert seen > 500, "the traffic scene should show moving objects"


def test_park_geometry_meets_the_same_thresholds(park_sequence):
    meta = json.loads((park_sequence / "scene.json").read_text())
    assert meta["scenario"] == "park" and meta["moving_objects"], "the park should have pedestrians/cyclists"
    rot_err, dir_err = _pose_errors(park_sequence)
    assert np.median(rot_err) <= 0.2
    assert np.median(dir_err) <= 3.0


def test_night_has_markedly_fewer_matches_than_day_but_not_zero(night_and_day):
    night, day = night_and_day
    n, d = np.median(sift_match_counts(night)), np.median(sift_match_counts(day))
    print("median SIFT matches per pair: night", n, "day", d)
    assert 0 < n < 0.8 * d
    assert min(sift_match_counts(night)) > 0
