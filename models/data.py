"""The Parquet feature dataset → :class:`~models.windows.SequenceTensors`, and its streaming twin.

Each pair becomes a fixed budget of ``tokens_per_pair`` match tokens, chosen deterministically
(PSC inliers first, then by the match's rank — its Lowe ratio order), with a mask, plus the
pair's columns. The column lists below are the model's *feature spec*; it travels inside the
checkpoint, and a dataset whose schema version differs from the checkpoint's is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.compute as pc

from core.config import code_digest
from core.errors import InputError
from core.geometry import rotvec_to_matrix
from features.dataset import open_table, read_manifest
from features.road_plane import RoadCue, RoadTracker, inverse_depths, road_cue
from features.schema import MATCHES, PAIRS, SCHEMA_VERSION, PairStatus

#: token features, in order (computed in :func:`token_features`); pixel-valued ones are divided by
#: the focal length, so a model does not depend on the resolution it was trained at
TOKEN_FEATURES = (
    "x0",
    "y0",
    "dx",
    "dy",
    "distance",
    "ratio",
    "log_response0",
    "size0_f",
    "ransac_inlier",
    "psc_inlier",
    "clustered",
    "sampson_f",
    "road_inlier",
    "road_depth_ratio",
)
#: pair columns, in order; the first six are the geometry prior of :class:`models.net.MotionNet`
PAIR_FEATURES = (
    "e_rx",
    "e_ry",
    "e_rz",
    "e_tx",
    "e_ty",
    "e_tz",
    "rot_valid",
    "dir_valid",
    "log_n_kp0",
    "log_n_kp1",
    "log_n_matches",
    "log_n_ransac",
    "log_n_psc",
    "n_clusters",
    "n_rejected_clusters",
    "median_flow_f",
    "brightness0",
    "brightness1",
    "normalised0",
    "normalised1",
    "log_blur0",
    "log_blur1",
    "dt",
    "road_step",
    "log_n_road",
    "road_spread",
    "road_pitch",
    "road_roll",
    "road_step_smooth",
    "log_road_support",
) + tuple(f"status_{s.value}" for s in PairStatus)
TARGET = ("gt_tx", "gt_ty", "gt_tz", "gt_rx", "gt_ry", "gt_rz")
GEOMETRY_COLUMNS = 8  # e_r, e_t, and their validity flags: what the "no geometry" ablation drops

_MATCH_COLUMNS = [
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


#: camera height above the road (m) for pairs whose source does not know it (KITTI's car: 1.65 m)
DEFAULT_CAMERA_HEIGHT = 1.65
ROAD_DEPTH_RATIO_CLIP = 4.0


def default_net_config() -> dict:
    """The MotionNet options that point into :data:`PAIR_FEATURES` (the geometry and road priors)."""
    return {
        "prior_rot_idx": (0, 1, 2),
        "prior_dir_idx": (3, 4, 5),
        "rot_valid_idx": PAIR_FEATURES.index("rot_valid"),
        "dir_valid_idx": PAIR_FEATURES.index("dir_valid"),
        "ground_step_idx": PAIR_FEATURES.index("road_step_smooth"),
        "ground_count_idx": PAIR_FEATURES.index("log_road_support"),
    }


#: the modules whose code decides what a run trains: the tensors built from the dataset (this
#: module, and the road cue it computes with :mod:`features.road_plane`), the windows, the network,
#: its loss and the training loop with its options. :func:`code_version` hashes these and nothing
#: else, so editing the export, the ONNX runtime, the streaming session or the logging does not
#: retrain a model.
TRAINING_MODULES = (
    "models.data",
    "models.windows",
    "models.net",
    "models.lit",
    "models.train",
    "models.train_config",
    "features.road_plane",
)


def code_version() -> str:
    """12 hex digits over the source of :data:`TRAINING_MODULES`: a run trained by other code is not reused."""
    return code_digest(TRAINING_MODULES, digits=12)


def feature_spec(tokens_per_pair: int, camera: dict | None = None) -> dict:
    """What a model was trained on: the columns, and the camera (``width``, ``height``, ``fx`` …)
    of its training images, to which ``vo-infer`` resizes its input by default."""
    return {
        "schema_version": SCHEMA_VERSION,
        "tokens_per_pair": tokens_per_pair,
        "camera": camera,
        "token_features": list(TOKEN_FEATURES),
        "pair_features": list(PAIR_FEATURES),
    }


def check_spec(spec: dict, dataset_schema_version: int | None, source: str) -> None:
    """Refuse a dataset that a checkpoint was not trained for (``dataset_schema_version`` None: the
    dataset records none)."""
    if spec.get("schema_version") != dataset_schema_version:
        raise InputError(
            source,
            f"feature schema version {dataset_schema_version} does not match the model's "
            f"{spec.get('schema_version')}; re-extract features or retrain",
        )
    differences = []
    for kind, ours in (("token", TOKEN_FEATURES), ("pair", PAIR_FEATURES)):
        theirs = list(spec.get(f"{kind}_features", []))
        if theirs == list(ours):
            continue
        only_model = [c for c in theirs if c not in ours]
        only_code = [c for c in ours if c not in theirs]
        differences.append(
            f"{kind} columns "
            + (
                "; ".join(
                    part
                    for part in (
                        f"the model's {only_model} are not computed" if only_model else "",
                        f"{only_code} are new" if only_code else "",
                    )
                    if part
                )
                or "in another order"
            )
        )
    if differences:
        raise InputError(
            source,
            "the model was trained on other feature columns than this code computes ("
            + "; ".join(differences)
            + "): it comes from another version of pairvo; "
            "retrain it with train-lstm (make demo retrains the demo's models)",
        )


def road_depth_ratios(
    m: dict[str, np.ndarray], e_r: np.ndarray, e_t: np.ndarray, normal: np.ndarray, road_step: np.ndarray
) -> np.ndarray:
    """Each match's inverse depth over the road plane's at its pixel (1 on the road, > 1 nearer:
    an obstacle or a raised point; 0 where undefined: above the horizon, no plane, no pose).

    ``m``: match columns (M,); ``e_r``, ``e_t`` (M, 3): the match's pair rotation vector and
    direction (``T_t⁻¹ T_{t+1}``); ``normal`` (M, 3) the tracked road normal and ``road_step`` (M,)
    its step in camera heights for the match's pair (NaN: no plane). → (M,) float64."""
    R = np.transpose(rotvec_to_matrix(e_r.astype(np.float64)), (0, 2, 1))  # X1 = R X0 + t (the fit's convention)
    t = -np.einsum("mij,mj->mi", R, e_t.astype(np.float64))
    x0 = np.stack([m["x0"], m["y0"]], 1).astype(np.float64)
    x1 = np.stack([m["x1"], m["y1"]], 1).astype(np.float64)
    s, _ = inverse_depths(x0, x1, R, t)  # 1 / depth, in 1 / step
    with np.errstate(divide="ignore", invalid="ignore"):
        road = np.einsum("mi,mi->m", normal, np.c_[x0, np.ones(len(x0))]) * road_step
        ratio = s / road
    ok = np.isfinite(ratio) & (road > 1e-3) & (np.abs(e_t).sum(1) > 0)
    return np.where(ok, np.clip(ratio, 0.0, ROAD_DEPTH_RATIO_CLIP), 0.0)


def token_features(cols: dict[str, np.ndarray], fx: np.ndarray, depth_ratio: np.ndarray) -> np.ndarray:
    """Match columns (M,) each, their pair's focal length (M,) and road depth ratios (M,) →
    (M, len(TOKEN_FEATURES)) float32."""
    sampson = np.nan_to_num(cols["sampson"].astype(np.float64), nan=1.0) / fx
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
    log = lambda k: np.log1p(np.maximum(np.nan_to_num(cols[k].astype(np.float64)), 0))  # noqa: E731
    num = lambda k: np.nan_to_num(cols[k].astype(np.float64))  # noqa: E731
    # the frame was illumination-normalised before detection (features.detect; null: unreadable)
    normalised = lambda k: np.array([v not in (None, "none") for v in cols[k]], np.float64)  # noqa: E731
    has = np.isfinite(road.step)
    n = np.nan_to_num(road.normal, nan=0.0)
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
            np.nan_to_num(road.smoothed, nan=0.0),
            np.log1p(road.support),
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


@dataclass(frozen=True)
class SequenceKey:
    scenario: str
    sequence: str
    split: str | None


def list_sequences(features_dir: Path) -> list[SequenceKey]:
    """Every (scenario, sequence, split) in a feature dataset, sorted."""
    table = open_table(features_dir, "pairs").to_table(columns=["scenario", "sequence", "split"])
    rows = {(s, q, sp) for s, q, sp in zip(*(table[c].to_pylist() for c in ("scenario", "sequence", "split")))}
    return [SequenceKey(*r) for r in sorted(rows, key=lambda r: (r[0], r[1], r[2] or ""))]


def sentence_tensors(
    m: dict[str, np.ndarray],
    cols: dict[str, np.ndarray],
    pair_idx: np.ndarray,
    tokens_per_pair: int,
    tracker: RoadTracker | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Typed match columns (M,) and pair columns (P,) → tokens (P, N, Ft), mask (P, N), pairs (P, Fp).

    ``pair_idx`` (M,) maps each match to its pair's row; pairs are in sequence order (the road
    normal is tracked over them, continuing ``tracker`` when given). The one construction both
    the Parquet loader and streaming inference use.
    """
    n = len(cols["status"])
    e_r, e_t, _, _ = pair_geometry(cols)
    road = road_cue(cols, tracker)
    ratio = road_depth_ratios(m, e_r[pair_idx], e_t[pair_idx], road.normal[pair_idx], road.step[pair_idx])
    priority = (~m["psc_inlier"].astype(bool)).astype(np.int64) * (1 << 32) + m["rank"].astype(np.int64)
    fx = cols["fx"].astype(np.float64)[pair_idx]
    tokens, mask = _select_tokens(pair_idx, token_features(m, fx, ratio), priority, n, tokens_per_pair)
    return tokens, mask, pair_features(cols, road)


def pair_heights(cols: dict[str, np.ndarray], camera_height: float | None) -> np.ndarray:
    """(P,) camera height of each pair (m): the source's own (rendered sequences) where it has
    one, else ``camera_height`` (NaN where neither is known)."""
    h = np.asarray(cols["camera_height"], np.float64)
    return h if camera_height is None else np.where(np.isfinite(h), h, float(camera_height))


def load_sequence(
    features_dir: Path, key: SequenceKey, tokens_per_pair: int, camera_height: float | None = DEFAULT_CAMERA_HEIGHT
):
    """One sequence of the dataset as a :class:`models.windows.SequenceTensors` (pairs in order).

    Pairs without a camera height of their own (real sources) get ``camera_height`` (m)."""
    flt = (pc.field("scenario") == key.scenario) & (pc.field("sequence") == key.sequence)
    pairs = open_table(features_dir, "pairs").to_table(filter=flt).sort_by("pair")
    cols = {c: pairs[c].to_numpy(zero_copy_only=False) for c in pairs.column_names}
    n = len(pairs)
    if n == 0:
        raise InputError(features_dir, f"sequence {key.scenario}/{key.sequence} has no pairs")
    if not np.array_equal(cols["pair"], np.arange(cols["pair"][0], cols["pair"][0] + n)):
        raise InputError(features_dir, f"sequence {key.scenario}/{key.sequence}: pairs are not consecutive")
    matches = open_table(features_dir, "matches").to_table(columns=_MATCH_COLUMNS, filter=flt)
    m = {c: matches[c].to_numpy(zero_copy_only=False) for c in _MATCH_COLUMNS}
    pair_idx = (m["pair"] - cols["pair"][0]).astype(np.int64)
    tokens, mask, pair_cols = sentence_tensors(m, cols, pair_idx, tokens_per_pair)
    heights = pair_heights(cols, camera_height)
    if not (heights > 0).all():
        raise InputError(
            features_dir,
            f"sequence {key.scenario}/{key.sequence}: no camera height for its pairs (give camera_height_m)",
        )
    target = np.stack([cols[c] for c in TARGET], 1).astype(np.float32)
    has_target = not np.isnan(target).all()
    stamps = np.concatenate([cols["t0"][:1], cols["t1"]])
    from .windows import SequenceTensors  # here: models.windows imports torch and lightning; pair_tensors needs neither

    return SequenceTensors(
        f"{key.scenario}/{key.sequence}",
        tokens,
        mask,
        pair_cols,
        target if has_target else None,
        key.scenario,
        key.split or "",
        stamps,
        {"first_pair": int(cols["pair"][0]), "speed": cols["speed"].astype(np.float64)},
        heights,
    )


def load_split(
    features_dir: Path,
    scenarios: list[str],
    split: str,
    tokens_per_pair: int,
    camera_height: float | None = DEFAULT_CAMERA_HEIGHT,
) -> list:
    """All sequences of ``split`` in ``scenarios``. Refuses a dataset of another schema version."""
    features_dir = Path(features_dir)
    manifest = read_manifest(features_dir)
    if manifest is None:
        raise InputError(features_dir, "not a pairvo feature dataset (no _manifest.json); run extract-features")
    version = manifest.get("schema_version")
    if version != SCHEMA_VERSION:
        raise InputError(
            features_dir / "_manifest.json", f"schema version {version}, this pairvo reads version {SCHEMA_VERSION}"
        )
    keys = [k for k in list_sequences(features_dir) if k.scenario in scenarios and (k.split or "") == split]
    return [load_sequence(features_dir, k, tokens_per_pair, camera_height) for k in keys]


def _typed(values, field) -> np.ndarray:
    """Values cast as the Parquet schema stores them (so both paths see the same numbers)."""
    dtype = field.type.to_pandas_dtype()
    if isinstance(values, np.ndarray) and values.dtype != object and dtype is not object:
        return values.astype(dtype)
    if dtype is object:
        return np.asarray(values, dtype=object)
    if np.issubdtype(np.dtype(dtype), np.floating) or any(v is None for v in values):
        # a null integer reads back from Parquet as a float NaN: the same here
        return np.asarray([np.nan if v is None else v for v in values], dtype=np.float64).astype(
            dtype if np.issubdtype(np.dtype(dtype), np.floating) else np.float64
        )
    return np.asarray(values).astype(dtype)


def pair_tensors(result, tokens_per_pair: int, tracker: RoadTracker) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One :class:`features.pair.PairResult` → the model inputs of that pair, exactly as the
    Parquet path builds them (same float32 casts): tokens (N, Ft), mask (N,), pair columns (Fp,).

    ``tracker`` carries the road normal from pair to pair (one per stream, started empty).
    This is what streaming inference calls; :func:`load_sequence` is the offline twin.
    """
    m = {c: _typed(result.matches[c], MATCHES.field(c)) for c in _MATCH_COLUMNS}
    row = {f.name: _typed([result.row.get(f.name)], f) for f in PAIRS}
    tokens, mask, pairs = sentence_tensors(m, row, np.zeros(len(m["pair"]), np.int64), tokens_per_pair, tracker)
    return tokens[0], mask[0], pairs[0]
