"""The road cue's scale on the real clips: ``camera height × the cue's step / the true step``,
per pair (``road_step``, the road plane under the camera) and fused with the scale carried through
tracked points (``road_step_fused``, what ground_plane_tracked and the LSTM's prior use).

A ratio of 1 is a cue that gives metres once multiplied by the camera height; the report states
each real clip's median ratio and median |ratio − 1| from the clip's own feature tables (the pair
columns :mod:`pairvo.models.sentences` builds from them). :func:`step_ratio_stats` is the one summary of
the ratio (the road cue benchmarks use it too)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pairvo.pipelines.baselines.common import pair_column

#: the cue columns the report summarises (pair columns of :data:`pairvo.models.feature_spec.PAIR_FEATURES`)
CUE_COLUMNS = ("road_step", "road_step_fused")


def step_ratio_stats(step: Any, true: Any, height: float, use: Any = None) -> dict:
    """The road cue's ratio ``height × step / true`` (all (P,), ``use`` (P,) bool: the pairs to
    count, default all) over the pairs where it is finite and positive (a pair without a cue has
    step 0 or NaN): their count, the median ratio and the median |ratio − 1| (None without any)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = height * np.asarray(step, np.float64) / np.asarray(true, np.float64)
    ok = np.isfinite(r) & (r > 0) & (True if use is None else np.asarray(use, bool))
    if not ok.any():
        return {"pairs": 0, "median_ratio": None, "median_abs_error": None}
    return {
        "pairs": int(ok.sum()),
        "median_ratio": float(np.median(r[ok])),
        "median_abs_error": float(np.median(np.abs(r[ok] - 1))),
    }


def road_cue_ratios(test_sets: dict[str, list], kinds: dict[str, str], height: float) -> dict[str, dict]:
    """{real set: {"data": "real", "camera_height_m", "pairs", and :func:`step_ratio_stats` of each
    of :data:`CUE_COLUMNS`}} over every sequence of each test set of kind "real" (``test_sets``:
    {name: [:class:`pairvo.pipelines.baselines.BaselineSequence`]}, their pair columns and metric targets)."""
    out = {}
    for name, seqs in test_sets.items():
        if kinds.get(name) != "real" or not seqs:
            continue
        true = np.concatenate([np.linalg.norm(s.tensors.target[:, :3].astype(np.float64), axis=1) for s in seqs])
        entry: dict[str, Any] = {"data": "real", "camera_height_m": float(height), "pairs": int(len(true))}
        for column in CUE_COLUMNS:
            step = np.concatenate([pair_column(s.tensors, column) for s in seqs])
            entry[column] = step_ratio_stats(step, true, height)
        out[name] = entry
    return out
