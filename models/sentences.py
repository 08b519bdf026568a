"""One pair's *sentence*: its match tokens and pair columns, the model's inputs.

Each pair becomes a fixed budget of ``tokens_per_pair`` match tokens, chosen deterministically
(PSC inliers first, then by the match's rank — its Lowe ratio order), with a mask, plus the
pair's columns (in the order of :mod:`pairvo.models.feature_spec`). :func:`sentence_tensors` is the one
construction both the Parquet loader (:func:`pairvo.models.data.load_sequence`) and streaming inference
(:func:`pair_tensors`) use.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pairvo.core.geometry import rotvec_to_matrix
from pairvo.features.road_plane import RoadCue, RoadTracker, inverse_depths, road_cue
from pairvo.features.schema import MATCHES, PAIRS, PairStatus

#: the match columns a sentence is built from (as the ``matches`` table stores them)
MATCH_COLUMNS = [
    "pair",
    "rank",
    "x0",
    "y0",
    "x1",
    "y1",
    "distance",
    "ratio",
    "response0",
    "size0",
    "ransac_inlier",
    "psc_inlier",
    "cluster",
    "sampson",
    "road_inlier",
]

ROAD_DEPTH_RATIO_CLIP = 4.0


def _nan_to(x: np.ndarray, nan: float = 0.0) -> np.ndarray:
    """``np.nan_to_num(x, nan=nan)`` of a float array, the same values (±inf → the dtype's largest
    finite), at a third of its cost on a streamed pair's one-element columns."""
    info = np.finfo(x.dtype)
    out = np.clip(x, info.min, info.max)
    out[np.isnan(out)] = nan
    return out


def road_depth_ratios(
    m: dict[str, np.ndarray],
    e_r: np.ndarray,
    e_t: np.ndarray,
    normal: np.ndarray,
    road_step: np.ndarray,
    curvature: np.ndarray,
) -> np.ndarray:
    """Each match's inverse depth over the road's at its pixel (1 on the road, > 1 nearer:
    an obstacle or a raised point; 0 where undefined: above the horizon, no plane, no pose).

    ``m``: match columns (M,); ``e_r``, ``e_t`` (M, 3): the match's pair rotation vector and
    direction (``T_t⁻¹ T_{t+1}``); ``normal`` (M, 3) the road normal under the camera, ``road_step``
    (M,) its step in camera heights and ``curvature`` (M,) the road's vertical curvature (κ·h) for
    the match's pair (NaN: no plane), as :class:`pairvo.features.road_plane.RoadCue` has them. → (M,) float64."""
    R = np.transpose(rotvec_to_matrix(e_r.astype(np.float64)), (0, 2, 1))  # X1 = R X0 + t (the fit's convention)
    t = -np.einsum("mij,mj->mi", R, e_t.astype(np.float64))
    x0 = np.stack([m["x0"], m["y0"]], 1).astype(np.float64)
    x1 = np.stack([m["x1"], m["y1"]], 1).astype(np.float64)
    s, _ = inverse_depths(x0, x1, R, t)  # 1 / depth, in 1 / step
    P = np.c_[x0, np.ones(len(x0))]
    forward = np.array([0.0, 0.0, 1.0]) - normal[:, 2:3] * normal
    with np.errstate(divide="ignore", invalid="ignore"):
        forward /= np.linalg.norm(forward, axis=1, keepdims=True)
        u = np.einsum("mi,mi->m", normal, P)
        along = np.einsum("mi,mi->m", forward, P)
        road = road_step * (u + 0.5 * curvature * along * along / u)  # the curved road (road_plane)
        ratio = s / road
    ok = np.isfinite(ratio) & (road > 1e-3) & (np.abs(e_t).sum(1) > 0)
    return np.where(ok, np.clip(ratio, 0.0, ROAD_DEPTH_RATIO_CLIP), 0.0)


def token_features(cols: dict[str, np.ndarray], fx: np.ndarray, depth_ratio: np.ndarray) -> np.ndarray:
    """Match columns (M,) each, their pair's focal length (M,) and road depth ratios (M,) →
    (M, len(TOKEN_FEATURES)) float32."""
    sampson = _nan_to(cols["sampson"].astype(np.float64), nan=1.0) / fx
    f = np.stack(
        [
            cols["x0"],
            cols["y0"],
            cols["x1"] - cols["x0"],
            cols["y1"] - cols["y0"],
            cols["distance"],
            cols["ratio"],
            np.log1p(np.maximum(cols["response0"], 0) * 1e3),
            cols["size0"] / fx,
            cols["ransac_inlier"],
            cols["psc_inlier"],
            cols["cluster"] >= 0,
            1e3 * np.minimum(sampson, 0.01),
            cols["road_inlier"],
            depth_ratio,
        ],
        axis=1,
    )
    return f.astype(np.float32)


def pair_geometry(cols: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pair columns → rotation vectors (P, 3) and directions (P, 3), zero where the geometry
    failed, with their validity flags (P,) each."""
    e_r = np.stack([cols["e_rx"], cols["e_ry"], cols["e_rz"]], 1).astype(np.float32)
    e_t = np.stack([cols["e_tx"], cols["e_ty"], cols["e_tz"]], 1).astype(np.float32)
    rot_valid = np.isfinite(e_r).all(1)
    assert isinstance(rot_valid, np.ndarray)  # (P, 3) → (P,): numpy's stubs allow a scalar
    dir_valid = np.isfinite(e_t).all(1) & (cols["status"] == PairStatus.OK.value)
    e_r[~rot_valid] = 0.0
    e_t[~dir_valid] = 0.0
    return e_r, e_t, rot_valid, dir_valid


def pair_features(cols: dict[str, np.ndarray], road: RoadCue) -> np.ndarray:
    """Pair columns (P,) each and their road cue → (P, len(PAIR_FEATURES)) float32."""
    status = cols["status"]
    e_r, e_t, rot_valid, dir_valid = pair_geometry(cols)
    log = lambda k: np.log1p(np.maximum(_nan_to(cols[k].astype(np.float64)), 0))  # noqa: E731
    num = lambda k: _nan_to(cols[k].astype(np.float64))  # noqa: E731
    # the frame was illumination-normalised before detection (pairvo.features.detect; null: unreadable)
    normalised = lambda k: np.array([v not in (None, "none") for v in cols[k]], np.float64)  # noqa: E731
    has = np.isfinite(road.step)
    n = _nan_to(road.normal)
    n[:, 1] = np.where(np.isfinite(road.normal[:, 1]), n[:, 1], 1.0)
    parts = [e_r, e_t, rot_valid[:, None], dir_valid[:, None]] + [
        v[:, None]
        for v in (
            log("n_kp0"),
            log("n_kp1"),
            log("n_matches"),
            log("n_ransac_inliers"),
            log("n_psc_inliers"),
            num("n_clusters"),
            num("n_rejected_clusters"),
            num("median_flow") / cols["fx"].astype(np.float64),
            num("brightness0"),
            num("brightness1"),
            normalised("norm0"),
            normalised("norm1"),
            log("blur0"),
            log("blur1"),
            cols["t1"] - cols["t0"],
            np.where(has, road.step, 0.0),
            np.where(has, log("road_n_inliers"), 0.0),
            np.where(has, num("road_spread"), 0.0),
            np.degrees(np.arctan2(n[:, 2], n[:, 1])),
            np.degrees(np.arctan2(n[:, 0], n[:, 1])),
            _nan_to(road.smoothed),
            np.log1p(road.support),
            road.curvature,
            _nan_to(road.carried.log_ratio),
            _nan_to(road.carried.sigma),
            np.log1p(road.carried.links),
            _nan_to(road.carried.fused),
            _nan_to(road.carried.fused_sigma),
        )
    ]
    parts += [(status == s.value)[:, None] for s in PairStatus]
    return np.concatenate([np.asarray(p, dtype=np.float32) for p in parts], 1)


def _select_tokens(
    pair_idx: np.ndarray, feats: np.ndarray, priority: np.ndarray, n_pairs: int, budget: int
) -> tuple[np.ndarray, np.ndarray]:
    """Scatter up to ``budget`` tokens per pair, lowest ``priority`` first. → (P, N, F), (P, N)."""
    order = np.lexsort((priority, pair_idx))
    pair_idx, feats = pair_idx[order], feats[order]
    starts = np.searchsorted(pair_idx, np.arange(n_pairs))
    slot = np.arange(len(pair_idx)) - starts[pair_idx]
    keep = slot < budget
    tokens = np.zeros((n_pairs, budget, feats.shape[1]), np.float32)
    mask = np.zeros((n_pairs, budget), bool)
    tokens[pair_idx[keep], slot[keep]] = feats[keep]
    mask[pair_idx[keep], slot[keep]] = True
    return tokens, mask


def sentence_tensors(
    m: dict[str, np.ndarray],
    cols: dict[str, np.ndarray],
    pair_idx: np.ndarray,
    tokens_per_pair: int,
    tracker: RoadTracker | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Typed match columns (M,) and pair columns (P,) → tokens (P, N, Ft), mask (P, N), pairs (P, Fp).

    ``pair_idx`` (M,) maps each match to its pair's row; pairs are in sequence order (the road
    cue's state is tracked over them, continuing ``tracker`` when given). The one construction both
    the Parquet loader and streaming inference use.
    """
    n = len(cols["status"])
    e_r, e_t, _, _ = pair_geometry(cols)
    road = road_cue(cols, m, pair_idx, tracker)
    ratio = road_depth_ratios(
        m, e_r[pair_idx], e_t[pair_idx], road.normal[pair_idx], road.step[pair_idx], road.curvature[pair_idx]
    )
    priority = (~m["psc_inlier"].astype(bool)).astype(np.int64) * (1 << 32) + m["rank"].astype(np.int64)
    fx = cols["fx"].astype(np.float64)[pair_idx]
    tokens, mask = _select_tokens(pair_idx, token_features(m, fx, ratio), priority, n, tokens_per_pair)
    return tokens, mask, pair_features(cols, road)


def _storage(field) -> tuple[Any, bool]:
    """A Parquet field's numpy dtype as pandas reads it back, and whether it is a float."""
    dtype = field.type.to_pandas_dtype()
    return dtype, dtype is not object and np.issubdtype(np.dtype(dtype), np.floating)


#: each column's storage, looked up once (streaming converts every pair's ~80 columns)
_MATCH_STORAGE = {c: _storage(MATCHES.field(c)) for c in MATCH_COLUMNS}
_PAIR_STORAGE = {f.name: _storage(f) for f in PAIRS}


def _typed(values, storage: tuple[Any, bool]) -> np.ndarray:
    """Values cast as the Parquet schema stores them (so both paths see the same numbers);
    ``storage``: the column's :func:`_storage`."""
    dtype, floating = storage
    if isinstance(values, np.ndarray) and values.dtype != object and dtype is not object:
        return values.astype(dtype)
    if dtype is object:
        return np.asarray(values, dtype=object)
    if floating or any(v is None for v in values):
        # a null integer reads back from Parquet as a float NaN: the same here
        return np.asarray([np.nan if v is None else v for v in values], dtype=np.float64).astype(
            dtype if floating else np.float64
        )
    return np.asarray(values).astype(dtype)


def _typed_row(row) -> dict[str, np.ndarray]:
    """A pair's row as the one-element columns :func:`_typed` makes of each value, in
    :data:`_PAIR_STORAGE`'s order: the values bound for one float dtype converted in one call
    (the same numbers; _typed column by column cost 0.2 ms a pair, twice this, on real 06)."""
    out: dict[str, np.ndarray] = {}
    blocks: dict[Any, list[tuple[str, Any]]] = {}
    for name, (dtype, floating) in _PAIR_STORAGE.items():
        v = row.get(name)
        if dtype is object:
            out[name] = np.asarray([v], dtype=object)
        elif floating or v is None:  # as _typed: a null integer is a float64 NaN
            blocks.setdefault(dtype if floating else np.float64, []).append((name, np.nan if v is None else v))
        else:
            out[name] = np.asarray([v]).astype(dtype)
    for dtype, items in blocks.items():
        block = np.asarray([v for _, v in items], dtype=np.float64).astype(dtype)
        out.update((name, block[i : i + 1]) for i, (name, _) in enumerate(items))
    return {name: out[name] for name in _PAIR_STORAGE}


def pair_tensors(result, tokens_per_pair: int, tracker: RoadTracker) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One :class:`pairvo.features.pair.PairResult` → the model inputs of that pair, exactly as the
    Parquet path builds them (same float32 casts): tokens (N, Ft), mask (N,), pair columns (Fp,).

    ``tracker`` carries the road cue's state from pair to pair (one per stream, started empty).
    This is what streaming inference calls; :func:`pairvo.models.data.load_sequence` is the offline twin.
    """
    m = {c: _typed(result.matches[c], _MATCH_STORAGE[c]) for c in MATCH_COLUMNS}
    row = _typed_row(result.row)
    tokens, mask, pairs = sentence_tensors(m, row, np.zeros(len(m["pair"]), np.int64), tokens_per_pair, tracker)
    return tokens[0], mask[0], pairs[0]
