"""Motions without parallax, rendered (issue 23): what the shipped ``all`` model's trajectory does
when the camera pans in place, stops at a junction, creeps in a queue and turns from standstill.

Writes benchmarks/results/motion_cases.json. Synthetic data only (rendered here, 100 frames a
case at 620×188: ``configs/synth/motion_tests.yaml``'s ``pan_in_place``, ``stop_and_go``,
``creep`` and ``junction_turn``, seed 0, :mod:`benchmarks.render_motion_cases`).

Each case streams through vo-infer's path (:class:`pairvo.models.session.VOSession`, onnx, one thread, the
sequence's own camera height) and is scored against its rendered poses:

- ``rotation_rpe_deg``: per consecutive frame, the angle of ``R_trueᵀ·R_est`` (RMSE and median);
- ``path_m``: the estimated path (sum of the step lengths), the true path, and ``network_path_m``,
  the path of the network's own motions composed without :mod:`pairvo.models.motion_rules` (what the
  learned fallback walks where the rules hold the pose or step it by evidence);
- ``standing``: the pairs whose true step is under 1 mm and how far the pose moved over them;
- ``recovery_s``: after each pull-away from a stand (the first pair moving ≥ 1 mm after one that
  did not), the time until the estimated speed is within ``max(25 %, 0.3 m/s)`` of the true speed
  for 3 pairs in a row (None: never within the sequence); the worst over the sequence;
- ``status``: the pairs' statuses.

Issue 23's goals read off these: pan in place, rotation RPE ≤ 0.3° per frame and the path ≤ 2 % of
the fallback's; a stop, 0.00 m while the car stands and the speed back within 1 s of pulling away.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import parse_no_options, write_results  # noqa: E402

CASES = ("pan_in_place", "stop_and_go", "creep", "junction_turn", "handheld")
FRAMES = 100
MODEL = ROOT / "models" / "pretrained" / "all"
STANDING_M = 1e-3  # a true step shorter than this is standing
SPEED_TOLERANCE = (0.25, 0.3)  # relative, m/s: the estimated speed counts as recovered within the larger
RECOVERED_PAIRS = 3


def stream_case(folder: Path) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rendered sequence ``folder`` through the shipped model → (the session's statuses,
    estimated poses (F, 4, 4) anchored at the first true pose, true poses (F, 4, 4), timestamps (F,),
    the network's own motions (F−1, 6) before the step rules)."""
    from pairvo.models.motion_rules import StepRule
    from pairvo.pipelines.common.streaming import frames, open_stream

    class RecordingRule(StepRule):
        """The session's step rule, keeping the network's motions it is given."""

        def __init__(self) -> None:
            super().__init__()
            self.network: list[np.ndarray] = []

        def steps(self, motion, pairs, model=None, first_pair=0, *, heights):
            self.network.append(np.array(motion, np.float64))
            return super().steps(motion, pairs, model, first_pair, heights=heights)

    stream = open_stream(MODEL / "model.onnx", f"synthetic:{folder}", "onnx", threads=1)  # its own height
    stream.session.rule = rule = RecordingRule()
    for _ in stream.session.run(frames(stream.reader)):
        pass
    res = stream.session.close()
    gt = np.asarray(stream.reader.poses, np.float64)
    return res.status, gt[0] @ res.poses, gt, np.asarray(res.timestamps), np.array(rule.network).reshape(-1, 6)


def _relative(poses: np.ndarray) -> np.ndarray:
    return np.linalg.inv(poses[:-1]) @ poses[1:]


def score_case(est: np.ndarray, gt: np.ndarray, stamps: np.ndarray, network: np.ndarray) -> dict:
    """The figures of the module docstring for one case."""
    from pairvo.core.geometry import pose_from_6dof

    rel_est, rel_gt = _relative(est), _relative(gt)
    cos = (np.einsum("kij,kij->k", rel_gt[:, :3, :3], rel_est[:, :3, :3]) - 1.0) / 2.0
    rot_err = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    step_est = np.linalg.norm(rel_est[:, :3, 3], axis=1)
    step_gt = np.linalg.norm(rel_gt[:, :3, 3], axis=1)
    network_pose = np.eye(4)
    network_path = 0.0
    for m in network:
        network_pose = network_pose @ pose_from_6dof(m)
        network_path += float(np.linalg.norm(m[:3]))
    dt = np.diff(stamps)
    speed_est, speed_gt = step_est / dt, step_gt / dt
    standing = step_gt < STANDING_M
    recoveries: list[float | None] = []
    for k in np.flatnonzero(~standing[1:] & standing[:-1]) + 1:  # the first moving pair after a stand
        ok = np.abs(speed_est - speed_gt) <= np.maximum(SPEED_TOLERANCE[0] * speed_gt, SPEED_TOLERANCE[1])
        held = [j for j in range(k, len(ok) - RECOVERED_PAIRS + 1) if ok[j : j + RECOVERED_PAIRS].all()]
        recoveries.append(float(stamps[held[0]] - stamps[k]) if held else None)
    return {
        "pairs": len(rel_est),
        "rotation_rpe_deg": {"rmse": float(np.sqrt(np.mean(rot_err**2))), "median": float(np.median(rot_err))},
        "path_m": {"estimated": float(step_est.sum()), "true": float(step_gt.sum()), "network": network_path},
        "standing": {"pairs": int(standing.sum()), "moved_m": float(step_est[standing].sum())},
        "recovery_s": {
            "pull_aways": len(recoveries),
            "worst": None if not recoveries or None in recoveries else max(recoveries),  # type: ignore[type-var]
            "each": recoveries,
        },
    }


def main() -> dict:
    from benchmarks.render_motion_cases import render_cases

    t0 = time.perf_counter()
    results: dict = {"model": "models/pretrained/all (onnx, one thread)", "frames": FRAMES, "cases": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, folder in render_cases(Path(tmp), FRAMES, list(CASES)).items():
            status, est, gt, stamps, network = stream_case(folder)
            results["cases"][name] = {**score_case(est, gt, stamps, network), "status": status}
            c = results["cases"][name]
            print(
                f"{name:>14}: rot RPE {c['rotation_rpe_deg']['rmse']:.3f}° rmse; path {c['path_m']['estimated']:.2f} m "
                f"(true {c['path_m']['true']:.2f}, network {c['path_m']['network']:.2f}); standing "
                f"{c['standing']['pairs']} pairs moved {c['standing']['moved_m']:.3f} m; recovery "
                f"{c['recovery_s']['each']} s; {json.dumps(status)}",
                flush=True,
            )
    results["wall_time_s"] = time.perf_counter() - t0
    write_results("motion_cases", results)
    return results


if __name__ == "__main__":
    parse_no_options(__doc__)
    main()
