"""Ground truth of matches on rendered sequences, shared by ``bench_features`` and ``bench_illumination``:
``is_static`` from the object-id maps of both frames, and how far a match is from the flow a static
point at its true depth would have (from the rendered depth and the true poses)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pairvo.pipelines.synth import load_depth, static_flow


def static_truth(ids0: np.ndarray, ids1: np.ndarray, u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
    def at(ids, uv):
        h, w = ids.shape
        c = np.clip(np.rint(uv[:, 0]).astype(np.int64), 0, w - 1)
        r = np.clip(np.rint(uv[:, 1]).astype(np.int64), 0, h - 1)
        return ids[r, c] == 0

    return at(ids0, u0) & at(ids1, u1)


def pair_flow(seq_dir: Path, reader, i: int) -> np.ndarray:
    """(H, W, 2) flow of a static point at its true depth from frame ``i`` to ``i + 1`` of a rendered sequence."""
    return static_flow(load_depth(seq_dir, i), reader.intrinsics, reader.poses[i], reader.poses[i + 1])


def match_truth(u0: np.ndarray, u1: np.ndarray, ids0: np.ndarray, ids1: np.ndarray, flow: np.ndarray) -> dict:
    """Truth of matches ``u0`` → ``u1`` (M, 2): ``static`` (both ends on the static world, object-id
    maps ``ids0``/``ids1``) and ``off_static_px``, how far each match is from where a static point at
    its true depth would have gone (``flow`` from :func:`pair_flow`; inf where there is no depth)."""
    h, w = flow.shape[:2]
    c = np.clip(np.rint(u0).astype(np.int64), 0, [w - 1, h - 1])
    off_static = np.linalg.norm(u0 + flow[c[:, 1], c[:, 0]] - u1, axis=1)
    return {"static": static_truth(ids0, ids1, u0, u1), "off_static_px": np.nan_to_num(off_static, nan=np.inf)}
