"""Dropped frames (issue 23, item 3): what a model's trajectory does over the pairs an unreadable
frame flags, on the rendered test sequences of a feature dataset (synthetic).

Writes benchmarks/results/dropped_frames.json. Each test sequence is read twice: as extracted, and
with ``--fraction`` of its frames read as unreadable in runs of 1 to ``--max-run`` frames
(:class:`pairvo.models.data.FrameDrop`, seed ``--seed``: the feature stage's own rows for such a frame,
:func:`pairvo.models.data.mark_unreadable`). Per model and scenario:

- ``flagged_rotation_deg``: over the flagged pairs, the mean angle between the true rotation and
  ``rule`` (the step rule's: the last supported rotation, decaying, :mod:`pairvo.models.motion_rules`),
  ``network`` (the model's own output there, the rule before 2026-12-24) and ``zero`` (no rotation);
  ``flagged_yaw_sum_deg``: the yaw error summed over them (what the heading keeps), |sum| per sequence
  averaged;
- ``clean`` / ``dropped_rule`` / ``dropped_network``: the sequences' t_err (%), r_err (°/100 m) and
  drift (%, anchored, unaligned), means over the scenario's test sequences, for the frames as
  extracted, with the drops and the rule, and with the drops and the network's rotation.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import write_results  # noqa: E402

FEATURES = ROOT / "outputs" / "corpus" / "features"
MODEL = ROOT / "models" / "pretrained" / "all" / "model.pt"
SCENARIOS = ("open_road", "park", "night")


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, 3), (K, 3) rotation vectors → (K,) angle of a⁻¹·b (degrees)."""
    from pairvo.core.geometry import rotation_angle, rotvec_to_matrix

    return np.degrees(rotation_angle(np.swapaxes(rotvec_to_matrix(a), -1, -2) @ rotvec_to_matrix(b)))


def _scores(seq, steps: np.ndarray) -> dict:
    from pairvo.core.evaluation import evaluate_poses
    from pairvo.core.geometry import compose_relative

    gt = compose_relative(seq.target.astype(np.float64))
    m = evaluate_poses(gt, compose_relative(steps), "none", seq.timestamps)
    nan = float("nan")  # no 100 m segment: no t_err / r_err
    return {
        "t_err_pct": nan if m.kitti is None else m.kitti.t_err_pct,
        "r_err_deg_per_100m": nan if m.kitti is None else m.kitti.r_err_deg_per_100m,
        "drift_pct": m.drift_pct,
    }


def score_model(model: Path, features: Path, drop) -> dict:
    """One model on every test sequence of ``features``, as extracted and with ``drop`` →
    {scenario: figures} (see the module docstring)."""
    from pairvo.models.data import load_split
    from pairvo.models.motion_rules import rotation_by_rule, trajectory_steps
    from pairvo.models.train import load_model, predict_sequence

    net, extra = load_model(model)
    budget = int(extra["feature_spec"]["tokens_per_pair"])
    out: dict[str, dict] = {}
    for scenario in SCENARIOS:
        clean = load_split(features, [scenario], "test", budget)
        if not clean:
            continue
        dropped = load_split(features, [scenario], "test", budget, drop=drop)
        rows: dict[str, list] = {k: [] for k in ("clean", "dropped_rule", "dropped_network")}
        err: dict[str, list] = {"rule": [], "network": [], "zero": []}
        yaw: dict[str, list] = {"rule": [], "network": [], "zero": []}
        n_flagged = 0
        for c, d in zip(clean, dropped):
            clean_steps = trajectory_steps(predict_sequence(net, c), c.pairs, heights=c.height_scale()[:, 0])
            rows["clean"].append(_scores(c, clean_steps))
            motion = predict_sequence(net, d)
            steps = trajectory_steps(motion, d.pairs, heights=d.height_scale()[:, 0])
            flagged = rotation_by_rule(d.pairs)  # the pairs whose rotation the rule gives
            network = steps.copy()
            network[flagged, 3:] = motion[flagged, 3:]
            rows["dropped_rule"].append(_scores(d, steps))
            rows["dropped_network"].append(_scores(d, network))
            truth = d.target[flagged, 3:].astype(np.float64)
            n_flagged += int(flagged.sum())
            for name, rot in (("rule", steps[flagged, 3:]), ("network", network[flagged, 3:]), ("zero", 0 * truth)):
                err[name].append(_angles_deg(rot, truth))
                yaw[name].append(abs(float(np.degrees((rot[:, 1] - truth[:, 1]).sum()))))
        out[scenario] = {
            "sequences": len(clean),
            "flagged_pairs": n_flagged,
            "flagged_rotation_deg": {k: float(np.concatenate(v).mean()) for k, v in err.items()},
            "flagged_yaw_sum_deg": {k: float(np.mean(v)) for k, v in yaw.items()},
            **{k: {f: float(np.mean([r[f] for r in v])) for f in v[0]} for k, v in rows.items()},
        }
    return out


def main(argv=None) -> int:
    from pairvo.models.data import FrameDrop

    ap = argparse.ArgumentParser(prog="bench_dropped_frames", description=__doc__.split("\n\n")[0])
    ap.add_argument("--features", type=Path, default=FEATURES, help="a feature dataset with test sequences")
    ap.add_argument("--model", type=Path, action="append", help=f"model.pt (repeatable; default {MODEL})")
    ap.add_argument("--fraction", type=float, default=0.03, help="share of frames dropped (default 0.03)")
    ap.add_argument("--max-run", type=int, default=3, help="longest run of dropped frames (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        drop = FrameDrop(args.fraction, args.max_run, args.seed)
    except ValueError as exc:
        ap.error(str(exc))
    if not (args.features / "_manifest.json").is_file():
        print(f"{args.features}: no feature dataset (make models writes outputs/corpus/features)", file=sys.stderr)
        return 1
    models = args.model or [MODEL]
    results = {
        str(m.relative_to(ROOT) if m.is_relative_to(ROOT) else m): score_model(m, args.features, drop) for m in models
    }
    for name, per in results.items():
        print(name)
        for scenario, r in per.items():
            fr = r["flagged_rotation_deg"]
            r_err = {k: r[k]["r_err_deg_per_100m"] for k in ("clean", "dropped_rule", "dropped_network")}
            print(
                f"  {scenario:9s} {r['flagged_pairs']:3d} flagged: rotation error rule {fr['rule']:.3f}° "
                f"network {fr['network']:.3f}° zero {fr['zero']:.3f}° | r_err clean {r_err['clean']:.2f} "
                f"rule {r_err['dropped_rule']:.2f} network {r_err['dropped_network']:.2f}"
            )
    write_results(
        "dropped_frames",
        {
            "features": str(args.features),
            "drop": {"fraction": args.fraction, "max_run": args.max_run, "seed": args.seed},
            "models": results,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
