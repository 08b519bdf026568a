"""The report's numbers: one sequence scored (:func:`score`), a grid cell (method × train scenario
× test set, :class:`Cell`) pooled over its sequences, and the generalization figure."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pairvo.core.evaluation import evaluate_poses
from pairvo.core.metrics import MOTION_TYPES, TURN_THRESHOLD_DEG_S, Alignment, PaperErrors, align, ate_errors
from pairvo.core.scenarios import SCENARIOS

#: the per-sequence figures a cell averages over its sequences
HEADLINE = ("ate_se3_m", "ate_sim3_m", "drift_pct", "speed_rmse_mps", "t_err_pct", "r_err_deg_per_100m", "ms_per_frame")


def score(
    gt: np.ndarray, est: np.ndarray, stamps: np.ndarray, turn_threshold_deg_s: float = TURN_THRESHOLD_DEG_S
) -> dict:
    """The report's numbers for one sequence of (N, 4, 4) ground-truth and estimated poses and (N,)
    timestamps [s]: metric (SE(3)) and Sim(3) ATE, drift, speed, KITTI, the paper's per-pair RMSE of
    translation [%] and rotation [°] (``t_rmse_pct``, ``r_rmse_deg``; :func:`pairvo.core.metrics.paper_errors`,
    metric, unaligned) and the same on the straight and the turning pairs (``motion_subsets``).

    ``drift_pct`` is anchored and unaligned (:func:`pairvo.core.metrics.final_drift_pct`); the
    SE(3)-aligned final error is kept beside it as ``drift_se3_pct``."""
    m = evaluate_poses(gt, est, Alignment.SE3, stamps, turn_threshold_deg_s=turn_threshold_deg_s)
    sim, _ = align(gt, est, Alignment.SIM3)
    assert m.paper is not None  # evaluate_poses always computes the paper's figures
    return {
        "ate_se3_m": m.ate.rmse,
        "ate_sim3_m": float(np.sqrt(np.mean(ate_errors(gt, sim) ** 2))),
        "drift_pct": m.drift_pct,
        "drift_se3_pct": m.drift_aligned_pct,
        "speed_rmse_mps": m.speed_rmse_mps,
        "speed_mse": None if m.speed_rmse_mps is None else m.speed_rmse_mps**2,
        "t_err_pct": None if m.kitti is None else m.kitti.t_err_pct,
        "r_err_deg_per_100m": None if m.kitti is None else m.kitti.r_err_deg_per_100m,
        "path_length_m": m.path_length_m,
        "t_rmse_pct": m.paper.t_rmse_pct,
        "r_rmse_deg": m.paper.r_rmse_deg,
        "n_pairs": m.paper.n_pairs,
        "n_pairs_t": m.paper.n_pairs_t,
        "motion_subsets": {k: _paper_dict(v) for k, v in (m.motion_subsets or {}).items()},
    }


def _paper_dict(p: PaperErrors) -> dict:
    return {"t_rmse_pct": p.t_rmse_pct, "r_rmse_deg": p.r_rmse_deg, "n_pairs": p.n_pairs, "n_pairs_t": p.n_pairs_t}


def pool_paper(parts: list[dict]) -> dict:
    """The paper's RMSE figures over the pairs of several sequences (or subsets) pooled: each part's
    mean square weighted by its pairs (``n_pairs_t`` for translation, ``n_pairs`` for rotation)."""

    def pooled(key, count):
        num = sum(p[count] * p[key] ** 2 for p in parts if p.get(key) is not None and p.get(count))
        den = sum(p[count] for p in parts if p.get(key) is not None and p.get(count))
        return float(np.sqrt(num / den)) if den else None

    return {
        "t_rmse_pct": pooled("t_rmse_pct", "n_pairs_t"),
        "r_rmse_deg": pooled("r_rmse_deg", "n_pairs"),
        "n_pairs": int(sum(p.get("n_pairs") or 0 for p in parts)),
        "n_pairs_t": int(sum(p.get("n_pairs_t") or 0 for p in parts)),
    }


def _mean(rows: list[dict], key: str) -> float | None:
    vals = [r[key] for r in rows if r.get(key) is not None and np.isfinite(r[key])]
    return float(np.mean(vals)) if vals else None


@dataclass
class Cell:
    """One method trained on ``train``, scored on test set ``test`` (of kind ``data``): one
    :func:`score` row per sequence (plus its ``sequence``, ``pairs`` and ``ms_per_frame``)."""

    method: str
    train: str
    test: str
    data: str
    sequences: list[dict]

    def to_dict(self) -> dict:
        """results.json's cell: the headline figures averaged over the sequences, the paper's
        figures pooled over every pair, and the sequences' own rows."""
        paper = pool_paper(self.sequences)
        subsets = {
            k: pool_paper([s["motion_subsets"][k] for s in self.sequences if k in s.get("motion_subsets", {})])
            for k in MOTION_TYPES
        }
        return {
            "method": self.method,
            "train": self.train,
            "test": self.test,
            "data": self.data,
            **{k: _mean(self.sequences, k) for k in HEADLINE + ("speed_mse",)},
            # the paper's figures: RMSE over all the test set's pairs (not a mean of sequences)
            "t_rmse_pct": paper["t_rmse_pct"],
            "r_rmse_deg": paper["r_rmse_deg"],
            "motion_subsets": subsets,
            "sequences": self.sequences,
        }


def generalization(cells: list[Cell], method: str, key: str = "ate_se3_m") -> float | None:
    """Mean cross-scenario error over mean in-scenario error, on the synthetic scenarios."""
    diag = [c.to_dict()[key] for c in cells if c.method == method and c.train == c.test]
    off = [
        c.to_dict()[key]
        for c in cells
        if c.method == method and c.train in SCENARIOS and c.test in SCENARIOS and c.train != c.test
    ]
    diag, off = [v for v in diag if v is not None], [v for v in off if v is not None]
    if not diag or not off or np.mean(diag) == 0:
        return None
    return float(np.mean(off) / np.mean(diag))
