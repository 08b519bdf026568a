"""Where the rendered night's rotation error comes from (issue 23's night goal) — synthetic.

Writes benchmarks/results/night_rotation.json. On the corpus's rendered test sequences
(``outputs/corpus``: ``make models`` writes them) of each scenario, the r_err (°/100 m, the KITTI
protocol) of trajectories that all take the true step and translation and differ only in where
each pair's rotation comes from:

- ``e``: the feature stage's own (the pairs table's E motion; a pair without one keeps the last);
- ``e_without_{pitch,yaw,roll}_error``: the same with that axis of its error (the rotation vector
  of R_e·R_trueᵀ) removed, what each axis contributes;
- ``true_direction``: E's rotation refitted on the pair's PSC inliers with the translation
  direction held at the true one: the best any prior on the direction can give;
- ``matches_from_truth``: the pose refitted on the PSC inliers, starting at the true pose: what the
  matches themselves support, whatever basin a solver falls into;
- ``static_matches_from_truth``: the same without the inliers on moving objects (the render's
  object-id maps): what a perfect rejection of moving objects would add;
- ``near_static_matches_from_truth``: the same, only the static inliers within 3 px of where the
  render's depth and poses put them (no gross errors either);
- ``near_static_matches_from_e``: the same inliers refitted from E's own pose instead: whether
  choosing the inliers better would move the pipeline's rotation, whose solver starts there;
- ``exact_plus_shuffled_errors``: the static inliers with a true depth moved to where the render's
  depth and poses put them, plus the real match errors shuffled among the points: the errors'
  sizes without their spatial pattern (refitted from the truth);
- ``exact_plus_noise``: the same points with isotropic Gaussian errors of the real errors' RMS.

Every refit minimises the Sampson error (Huber, 1 px) over the rotation and the direction (two
angles), with SciPy's ``least_squares``. Per sequence it also writes the PSC inliers per pair, the
share of them on moving objects and the RMS of the match errors (against the static flow of the
true depth, the matches within 3 px of it). Options: ``--features`` / ``--synth`` (the corpus's
folders), ``--scenarios``, ``--seed`` (the shuffle and the noise).
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import write_results  # noqa: E402

CORPUS = ROOT / "outputs" / "corpus"
SCENARIOS = ("open_road", "park", "night")
HUBER_PX = 1.0
NEAR_STATIC_PX = 3.0  # a match this near its static flow counts in the error statistics


def direction_from_angles(angles: np.ndarray) -> np.ndarray:
    """(2,) lateral and pitch angles (radians; x right, y down, z forward) → the unit direction (3,)."""
    lat, pitch = angles
    return np.array([np.sin(lat) * np.cos(pitch), np.sin(pitch), np.cos(lat) * np.cos(pitch)])


def angles_from_direction(d: np.ndarray) -> np.ndarray:
    """(3,) direction → (2,) lateral and pitch angles, the inverse of :func:`direction_from_angles`."""
    d = np.asarray(d, np.float64) / np.linalg.norm(d)
    return np.array([np.arctan2(d[0], d[2]), np.arcsin(np.clip(d[1], -1.0, 1.0))])


def essential_of_motion(rotvec: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """E (3, 3) of a motion given as the pairs table gives it: ``rotvec`` (3,) camera 1's
    orientation in camera-0 axes, ``direction`` (3,) its unit translation in camera-0 axes
    (E's convention X1 = R·X0 + t with R = R_mᵀ, t = −R_mᵀ·d)."""
    from pairvo.core.geometry import rotvec_to_matrix

    R = rotvec_to_matrix(np.asarray(rotvec, np.float64)).T
    t = -R @ (np.asarray(direction, np.float64) / np.linalg.norm(direction))
    return np.cross(np.eye(3), t) @ R


def sampson_residuals(E: np.ndarray, x0: np.ndarray, x1: np.ndarray, f: float) -> np.ndarray:
    """Signed Sampson errors (N,) in pixels of normalised matches x0 → x1 (N, 2) under E (3, 3)."""
    from pairvo.features.two_view import sampson_px, signed_epipolar_px

    return np.sign(signed_epipolar_px(E, x0, x1, f)) * sampson_px(E, x0, x1, f)


def refit_rotation(
    x0: np.ndarray, x1: np.ndarray, f: float, rotvec: np.ndarray, direction: np.ndarray, hold_direction: bool
) -> np.ndarray:
    """The rotation vector (3,) that minimises the Huber Sampson error of x0 → x1 (N, 2,
    normalised), from the start ``rotvec`` (3,), ``direction`` (3,); with ``hold_direction`` the
    direction stays as given, else it is refitted too (two angles)."""
    from scipy.optimize import least_squares

    if hold_direction:
        d = np.asarray(direction, np.float64)
        res = least_squares(
            lambda r: sampson_residuals(essential_of_motion(r, d), x0, x1, f),
            np.asarray(rotvec, np.float64),
            loss="huber",
            f_scale=HUBER_PX,
        )
        return res.x
    start = np.r_[np.asarray(rotvec, np.float64), angles_from_direction(direction)]
    res = least_squares(
        lambda p: sampson_residuals(essential_of_motion(p[:3], direction_from_angles(p[3:])), x0, x1, f),
        start,
        loss="huber",
        f_scale=HUBER_PX,
    )
    return res.x[:3]


def rotation_r_err(true_motion: np.ndarray, rotvecs: np.ndarray) -> float:
    """r_err (°/100 m) of the trajectory with the true translations of ``true_motion`` (M, 6: t, rotvec)
    and the rotations ``rotvecs`` (M, 3); NaN where the path is too short for a KITTI segment."""
    from pairvo.core.geometry import compose_relative
    from pairvo.core.metrics import kitti_segment_errors

    seg = kitti_segment_errors(
        compose_relative(true_motion), compose_relative(np.concatenate([true_motion[:, :3], rotvecs], 1))
    )
    return float("nan") if seg is None else float(seg.r_err_deg_per_100m)


def without_axis_error(est: np.ndarray, true: np.ndarray, axis: int) -> np.ndarray:
    """Rotation vectors (M, 3) ``est`` with ``axis`` (0 pitch, 1 yaw, 2 roll: camera x, y, z) of
    their error against ``true`` (M, 3) removed."""
    from pairvo.core.geometry import matrix_to_rotvec, rotvec_to_matrix

    err = matrix_to_rotvec(rotvec_to_matrix(est) @ np.swapaxes(rotvec_to_matrix(true), -1, -2))
    err[:, axis] = 0.0
    return matrix_to_rotvec(rotvec_to_matrix(err) @ rotvec_to_matrix(true))


def _carried(rotvecs: np.ndarray, has: np.ndarray) -> np.ndarray:
    """``rotvecs`` (M, 3) with each pair without a rotation (``has`` False) keeping the last one."""
    out, last = rotvecs.copy(), np.zeros(3)
    for i in range(len(out)):
        if has[i]:
            last = out[i]
        else:
            out[i] = last
    return out


VARIANTS = (
    "true_direction",
    "matches_from_truth",
    "static_matches_from_truth",
    "near_static_matches_from_truth",
    "near_static_matches_from_e",
    "exact_plus_shuffled_errors",
    "exact_plus_noise",
)


def pair_rotations(
    u0: np.ndarray,
    u1: np.ndarray,
    exact: np.ndarray,
    static: np.ndarray,
    K: np.ndarray,
    e_motion: np.ndarray,
    true_motion: np.ndarray,
    rng: np.random.Generator,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One pair's rotation vector (3,) per :data:`VARIANTS` name it can measure, and its match
    errors (K, 2) of the static inliers near their static flow. ``u0`` → ``u1`` (N, 2) the pair's
    PSC inliers in pixels, ``exact`` (N, 2) where a static point at its true depth goes (NaN: no
    depth), ``static`` (N,) bool both ends on the static world, ``K`` (3, 3), ``e_motion`` (6,)
    the pair's E motion (direction, rotvec), ``true_motion`` (6,) its true t, rotvec."""
    Ki, f = np.linalg.inv(K), float(K[0, 0])

    def norm(u: np.ndarray) -> np.ndarray:
        return (np.c_[u, np.ones(len(u))] @ Ki.T)[:, :2]

    err = u1 - exact
    near = static & (np.linalg.norm(np.nan_to_num(err, nan=np.inf), axis=1) < NEAR_STATIC_PX)
    x0, x1 = norm(u0), norm(u1)
    t_true, r_true = true_motion[:3], true_motion[3:]
    out = {
        "true_direction": refit_rotation(x0, x1, f, e_motion[3:], t_true, hold_direction=True),
        "matches_from_truth": refit_rotation(x0, x1, f, r_true, t_true, hold_direction=False),
    }
    if static.sum() >= 8:
        out["static_matches_from_truth"] = refit_rotation(x0[static], x1[static], f, r_true, t_true, False)
    if near.sum() >= 8:
        e_near = err[near]
        rms = float(np.sqrt((e_near**2).sum(1).mean() / 2.0))  # per coordinate
        shuffled = norm(exact[near] + e_near[rng.permutation(len(e_near))])
        noisy = norm(exact[near] + rng.normal(0.0, rms, e_near.shape))
        out["near_static_matches_from_truth"] = refit_rotation(x0[near], x1[near], f, r_true, t_true, False)
        out["near_static_matches_from_e"] = refit_rotation(x0[near], x1[near], f, e_motion[3:], e_motion[:3], False)
        out["exact_plus_shuffled_errors"] = refit_rotation(x0[near], shuffled, f, r_true, t_true, False)
        out["exact_plus_noise"] = refit_rotation(x0[near], noisy, f, r_true, t_true, False)
    return out, err[near]


def _read_sequence(features: Path, scenario: str, sequence: str):
    """(pairs DataFrame sorted by pair, the PSC inliers grouped by pair) of one sequence."""
    import pyarrow.compute as pc

    from pairvo.features.pair_tables import open_table

    where = (pc.field("scenario") == scenario) & (pc.field("sequence") == sequence)
    pairs = open_table(features, "pairs").to_table(filter=where).to_pandas().sort_values("pair")
    if not len(pairs):
        raise FileNotFoundError(f"{features}: no pairs of {scenario}/{sequence}")
    matches = open_table(features, "matches").to_table(
        filter=where & pc.field("psc_inlier"), columns=["pair", "u0", "v0", "u1", "v1"]
    )
    return pairs, matches.to_pandas().groupby("pair")


def sequence_breakdown(features: Path, synth: Path, scenario: str, sequence: str, seed: int = 0) -> dict:
    """The r_err of every rotation source of the module docstring on one rendered sequence
    (``synth``/<scenario>/<split>/<index>, its features in ``features``)."""
    from benchmarks.rendered_truth import pair_flow, static_truth
    from pairvo.pipelines.readers import open_sequence
    from pairvo.pipelines.synth import load_object_ids

    split, index = sequence.rsplit("-", 1)
    seq_dir = synth / scenario / split / index
    pairs, by_pair = _read_sequence(features, scenario, sequence)
    reader = open_sequence(f"synthetic:{seq_dir}")
    true = pairs[["gt_tx", "gt_ty", "gt_tz", "gt_rx", "gt_ry", "gt_rz"]].to_numpy(np.float64)
    e_motion = pairs[["e_tx", "e_ty", "e_tz", "e_rx", "e_ry", "e_rz"]].to_numpy(np.float64)
    e_rot = e_motion[:, 3:]
    has = (pairs["status"].to_numpy() == "ok") & np.isfinite(e_motion).all(1)
    rng = np.random.default_rng(seed)
    rots = {name: np.where(has[:, None], e_rot, 0.0) for name in VARIANTS}
    ids = functools.lru_cache(maxsize=2)(lambda i: load_object_ids(seq_dir, i))  # each frame's map read once
    n_inliers, moving_share, errors = [], [], []
    for row, (pair, f0) in enumerate(zip(pairs["pair"].to_numpy(), pairs["frame0"].to_numpy(), strict=True)):
        if not has[row] or pair not in by_pair.groups:
            continue
        m = by_pair.get_group(pair)
        u0, u1 = m[["u0", "v0"]].to_numpy(np.float64), m[["u1", "v1"]].to_numpy(np.float64)
        static = static_truth(ids(int(f0)), ids(int(f0) + 1), u0, u1)
        flow = pair_flow(seq_dir, reader, int(f0))
        c = np.clip(np.rint(u0).astype(np.int64), 0, [flow.shape[1] - 1, flow.shape[0] - 1])
        found, err = pair_rotations(
            u0, u1, u0 + flow[c[:, 1], c[:, 0]], static, reader.intrinsics.K, e_motion[row], true[row], rng
        )
        for name, rotvec in found.items():
            rots[name][row] = rotvec
        n_inliers.append(len(u0))
        moving_share.append(float((~static).mean()))
        errors.append(err)
    e_all = _carried(e_rot, has)
    out = {"e": rotation_r_err(true, e_all)}
    for axis, name in enumerate(("pitch", "yaw", "roll")):
        out[f"e_without_{name}_error"] = rotation_r_err(true, without_axis_error(e_all, true[:, 3:], axis))
    for name in VARIANTS:
        out[name] = rotation_r_err(true, _carried(rots[name], has))
    all_err = np.concatenate(errors) if errors else np.zeros((0, 2))
    return {
        "r_err_deg_per_100m": {k: round(v, 3) for k, v in out.items()},
        "pairs": int(len(pairs)),
        "pairs_with_rotation": int(has.sum()),
        "psc_inliers_median": float(np.median(n_inliers)) if n_inliers else 0.0,
        "moving_object_share_of_inliers": round(float(np.mean(moving_share)) if moving_share else 0.0, 4),
        "match_error_rms_px": round(float(np.sqrt((all_err**2).sum(1).mean())) if len(all_err) else float("nan"), 3),
        "match_error_mean_px": [round(float(v), 3) for v in all_err.mean(0)] if len(all_err) else [],
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(prog="bench_night_rotation", description=__doc__.split("\n\n")[0])
    ap.add_argument("--features", type=Path, default=CORPUS / "features")
    ap.add_argument("--synth", type=Path, default=CORPUS / "synth")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if not (args.features / "pairs").is_dir() or not args.synth.is_dir():
        raise FileNotFoundError(f"{args.features} / {args.synth}: no corpus (make models writes outputs/corpus)")
    results: dict = {
        "data": "synthetic: the corpus's rendered test sequences (configs/corpus.yaml), 400 frames each",
        "metric": "r_err, deg per 100 m (KITTI protocol), every trajectory with the true translations",
        "sequences": {},
        "means": {},
    }
    for scenario in args.scenarios:
        tests = sorted(p.name for p in (args.synth / scenario / "test").iterdir() if p.is_dir())
        per = {}
        for index in tests:
            sequence = f"test-{index}"
            per[sequence] = sequence_breakdown(args.features, args.synth, scenario, sequence, args.seed)
            print(scenario, sequence, per[sequence]["r_err_deg_per_100m"], flush=True)
        results["sequences"][scenario] = per
        names = next(iter(per.values()))["r_err_deg_per_100m"]
        results["means"][scenario] = {
            k: round(float(np.mean([s["r_err_deg_per_100m"][k] for s in per.values()])), 3) for k in names
        }
    write_results("night_rotation", results)
    return results


if __name__ == "__main__":
    main()
