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

from features.dataset import open_table, read_manifest
from features.psc_ransac import PairStatus
from features.schema import SCHEMA_VERSION
from pipelines.errors import InputError


#: token features, in order (computed in :func:`token_features`)
TOKEN_FEATURES = ("x0", "y0", "dx", "dy", "distance", "ratio", "log_response0", "size0", "octave0",
                  "ransac_inlier", "psc_inlier", "clustered", "sampson_clipped", "ground_step", "on_ground_ray")
#: pair columns, in order; the first six are the geometry prior of :class:`models.net.MotionNet`
PAIR_FEATURES = ("e_rx", "e_ry", "e_rz", "e_tx", "e_ty", "e_tz", "rot_valid", "dir_valid",
                 "log_n_kp0", "log_n_kp1", "log_n_matches", "log_n_ransac", "log_n_psc", "n_clusters",
                 "n_rejected_clusters", "median_flow", "brightness0", "brightness1", "log_blur0",
                 "log_blur1", "dt", "ground_step_median", "log_n_ground") + tuple(f"status_{s.value}" for s in PairStatus)
TARGET = ("gt_tx", "gt_ty", "gt_tz", "gt_rx", "gt_ry", "gt_rz")
GEOMETRY_COLUMNS = 8  # e_r, e_t, and their validity flags: what the "no geometry" ablation drops

_MATCH_COLUMNS = ["pair", "rank", "x0", "y0", "x1", "y1", "distance", "ratio", "response0", "size0", "octave0",
                  "ransac_inlier", "psc_inlier", "cluster", "sampson"]


#: camera height above the ground (m) assumed by the ground-plane scale cue (KITTI: 1.65 m)
DEFAULT_CAMERA_HEIGHT = 1.65
#: rows below this normalised image coordinate (about 2.3° under the optical axis) count as ground rays
GROUND_MIN_Y = 0.04
GROUND_STEP_CLIP = 5.0  # m per frame; beyond it a token is not a ground point (or not static)


def default_net_config() -> dict:
    """The MotionNet options that point into :data:`PAIR_FEATURES` (the geometry and ground priors)."""
    return {"prior_rot_idx": (0, 1, 2), "prior_dir_idx": (3, 4, 5),
            "rot_valid_idx": PAIR_FEATURES.index("rot_valid"), "dir_valid_idx": PAIR_FEATURES.index("dir_valid"),
            "ground_step_idx": PAIR_FEATURES.index("ground_step_median"),
            "ground_count_idx": PAIR_FEATURES.index("log_n_ground")}


def code_version() -> str:
    """Hash of the model and data code: a run trained by other code is not reused."""
    import hashlib

    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def feature_spec(tokens_per_pair: int, camera_height: float = DEFAULT_CAMERA_HEIGHT) -> dict:
    return {"schema_version": SCHEMA_VERSION, "tokens_per_pair": tokens_per_pair, "camera_height_m": camera_height,
            "token_features": list(TOKEN_FEATURES), "pair_features": list(PAIR_FEATURES)}


def check_spec(spec: dict, dataset_schema_version: int, source: str) -> None:
    """Refuse a dataset that a checkpoint was not trained for."""
    if spec.get("schema_version") != dataset_schema_version:
        raise InputError(source, f"feature schema version {dataset_schema_version} does not match the model's "
                                 f"{spec.get('schema_version')}; re-extract features or retrain")
    if list(spec.get("pair_features", [])) != list(PAIR_FEATURES) or \
            list(spec.get("token_features", [])) != list(TOKEN_FEATURES):
        raise InputError(source, "the model was trained on other feature columns than this code computes")


def ground_steps(m: dict[str, np.ndarray], e_r: np.ndarray, e_t: np.ndarray, camera_height: float) -> np.ndarray:
    """Metric step length each match implies if it lies on a flat ground plane (NaN where it cannot).

    A point seen at normalised row ``y0 > 0`` below the optical axis of a camera ``h`` metres above
    a flat road lies at depth ``Z = h / y0``. After removing the pair's rotation ``R`` (from the
    essential matrix), its flow is that of a translation ``s · d`` along the essential-matrix
    direction ``d``: ``R·x1 ∝ Z·x0 − s·d``, solved for ``s`` in least squares. Static road points
    all give the true step; everything else scatters — the pair column takes a robust median.
    ``m``: match columns (M,); ``e_r``, ``e_t``: (M, 3) the match's pair rotation and direction.
    """
    from pipelines.geometry import rotvec_to_matrix

    R = rotvec_to_matrix(e_r.astype(np.float64))
    p1 = np.stack([m["x1"], m["y1"], np.ones_like(m["x1"])], 1).astype(np.float64)
    q = np.einsum("mij,mj->mi", R, p1)
    with np.errstate(divide="ignore", invalid="ignore"):
        x1r, y1r = q[:, 0] / q[:, 2], q[:, 1] / q[:, 2]
        x0, y0 = m["x0"].astype(np.float64), m["y0"].astype(np.float64)
        Z = camera_height / y0
        u0, u1 = x0 - x1r, y0 - y1r
        v0, v1 = e_t[:, 0] - x1r * e_t[:, 2], e_t[:, 1] - y1r * e_t[:, 2]
        s = Z * (u0 * v0 + u1 * v1) / (v0 * v0 + v1 * v1)
    ok = (y0 > GROUND_MIN_Y) & np.isfinite(s) & (np.abs(e_t).sum(1) > 0) & (s > 0) & (s < GROUND_STEP_CLIP)
    return np.where(ok, s, np.nan)


def token_features(cols: dict[str, np.ndarray], ground: np.ndarray) -> np.ndarray:
    """Match columns (M,) each and their ground steps (M,) → (M, len(TOKEN_FEATURES)) float32."""
    sampson = np.nan_to_num(cols["sampson"].astype(np.float32), nan=10.0)
    f = np.stack([
        cols["x0"], cols["y0"], cols["x1"] - cols["x0"], cols["y1"] - cols["y0"],
        cols["distance"], cols["ratio"], np.log1p(np.maximum(cols["response0"], 0) * 1e3),
        cols["size0"], cols["octave0"].astype(np.float32) % 256,
        cols["ransac_inlier"], cols["psc_inlier"], cols["cluster"] >= 0, np.minimum(sampson, 10.0),
        np.nan_to_num(ground, nan=0.0), np.isfinite(ground),
    ], axis=1)
    return f.astype(np.float32)


def pair_geometry(cols: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pair columns → rotation vectors (P, 3) and directions (P, 3), zero where the geometry
    failed, with their validity flags (P,) each."""
    e_r = np.stack([cols["e_rx"], cols["e_ry"], cols["e_rz"]], 1).astype(np.float32)
    e_t = np.stack([cols["e_tx"], cols["e_ty"], cols["e_tz"]], 1).astype(np.float32)
    rot_valid = np.isfinite(e_r).all(1)
    dir_valid = np.isfinite(e_t).all(1) & (cols["status"] == PairStatus.OK.value)
    e_r[~rot_valid] = 0.0
    e_t[~dir_valid] = 0.0
    return e_r, e_t, rot_valid, dir_valid


def _ground_summary(ground: np.ndarray, pair_idx: np.ndarray, inlier: np.ndarray, n_pairs: int) -> np.ndarray:
    """Per pair: median ground step over PSC inliers with a ground step, and their count. → (P, 2)."""
    out = np.zeros((n_pairs, 2), np.float64)
    ok = np.isfinite(ground) & inlier
    idx, vals = pair_idx[ok], ground[ok]
    order = np.argsort(idx, kind="stable")
    idx, vals = idx[order], vals[order]
    bounds = np.searchsorted(idx, np.arange(n_pairs + 1))
    for p in range(n_pairs):
        part = vals[bounds[p]:bounds[p + 1]]
        if part.size:
            out[p] = np.median(part), part.size
    return out


def pair_features(cols: dict[str, np.ndarray], ground_summary: np.ndarray) -> np.ndarray:
    """Pair columns (P,) each and (P, 2) ground summaries → (P, len(PAIR_FEATURES)) float32."""
    status = cols["status"]
    e_r, e_t, rot_valid, dir_valid = pair_geometry(cols)
    log = lambda k: np.log1p(np.maximum(np.nan_to_num(cols[k].astype(np.float64)), 0))  # noqa: E731
    num = lambda k: np.nan_to_num(cols[k].astype(np.float64))  # noqa: E731
    parts = [e_r, e_t, rot_valid[:, None], dir_valid[:, None]] + [
        v[:, None] for v in (log("n_kp0"), log("n_kp1"), log("n_matches"), log("n_ransac_inliers"),
                             log("n_psc_inliers"), num("n_clusters"), num("n_rejected_clusters"),
                             num("median_flow"), num("brightness0"), num("brightness1"), log("blur0"),
                             log("blur1"), cols["t1"] - cols["t0"], ground_summary[:, 0],
                             np.log1p(ground_summary[:, 1]))]
    parts += [(status == s.value)[:, None] for s in PairStatus]
    return np.concatenate([np.asarray(p, dtype=np.float32) for p in parts], 1)


def _select_tokens(pair_idx: np.ndarray, feats: np.ndarray, priority: np.ndarray, n_pairs: int,
                   budget: int) -> tuple[np.ndarray, np.ndarray]:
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


def sentence_tensors(m: dict[str, np.ndarray], cols: dict[str, np.ndarray], pair_idx: np.ndarray,
                     tokens_per_pair: int, camera_height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Typed match columns (M,) and pair columns (P,) → tokens (P, N, Ft), mask (P, N), pairs (P, Fp).

    ``pair_idx`` (M,) maps each match to its pair's row. The one construction both the Parquet
    loader and streaming inference use.
    """
    n = len(cols["status"])
    e_r, e_t, _, _ = pair_geometry(cols)
    ground = ground_steps(m, e_r[pair_idx], e_t[pair_idx], camera_height)
    priority = (~m["psc_inlier"].astype(bool)).astype(np.int64) * (1 << 32) + m["rank"].astype(np.int64)
    tokens, mask = _select_tokens(pair_idx, token_features(m, ground), priority, n, tokens_per_pair)
    summary = _ground_summary(ground, pair_idx, m["psc_inlier"].astype(bool), n)
    return tokens, mask, pair_features(cols, summary)


def load_sequence(features_dir: Path, key: SequenceKey, tokens_per_pair: int,
                  camera_height: float = DEFAULT_CAMERA_HEIGHT):
    """One sequence of the dataset as a :class:`models.windows.SequenceTensors` (pairs in order)."""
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
    tokens, mask, pair_cols = sentence_tensors(m, cols, pair_idx, tokens_per_pair, camera_height)
    target = np.stack([cols[c] for c in TARGET], 1).astype(np.float32)
    has_target = not np.isnan(target).all()
    stamps = np.concatenate([cols["t0"][:1], cols["t1"]])
    from .windows import SequenceTensors  # here, so streaming inference (pair_tensors) needs no torch

    return SequenceTensors(f"{key.scenario}/{key.sequence}", tokens, mask, pair_cols,
                           target if has_target else None, key.scenario, key.split or "", stamps,
                           {"first_pair": int(cols["pair"][0]), "speed": cols["speed"].astype(np.float64)})


def load_split(features_dir: Path, scenarios: list[str], split: str, tokens_per_pair: int,
               camera_height: float = DEFAULT_CAMERA_HEIGHT) -> list:
    """All sequences of ``split`` in ``scenarios``. Refuses a dataset of another schema version."""
    features_dir = Path(features_dir)
    manifest = read_manifest(features_dir)
    if manifest is None:
        raise InputError(features_dir, "not a pairvo feature dataset (no _manifest.json); run extract-features")
    version = manifest.get("schema_version")
    if version != SCHEMA_VERSION:
        raise InputError(features_dir / "_manifest.json",
                         f"schema version {version}, this pairvo reads version {SCHEMA_VERSION}")
    keys = [k for k in list_sequences(features_dir) if k.scenario in scenarios and (k.split or "") == split]
    return [load_sequence(features_dir, k, tokens_per_pair, camera_height) for k in keys]


def _typed(values, field) -> np.ndarray:
    """Values cast as the Parquet schema stores them (so both paths see the same numbers)."""
    dtype = field.type.to_pandas_dtype()
    if isinstance(values, np.ndarray) and values.dtype != object and dtype is not object:
        return values.astype(dtype)
    if dtype is object:
        return np.asarray(values, dtype=object)
    return np.asarray([np.nan if v is None else v for v in values], dtype=np.float64).astype(dtype) \
        if np.issubdtype(np.dtype(dtype), np.floating) else np.asarray(values).astype(dtype)


def pair_tensors(result, tokens_per_pair: int,
                 camera_height: float = DEFAULT_CAMERA_HEIGHT) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One :class:`features.pair.PairResult` → the model inputs of that pair, exactly as the
    Parquet path builds them (same float32 casts): tokens (N, Ft), mask (N,), pair columns (Fp,).

    This is what streaming inference calls; :func:`load_sequence` is the offline twin.
    """
    from features.schema import MATCHES, PAIRS

    m = {c: _typed(result.matches[c], MATCHES.field(c)) for c in _MATCH_COLUMNS}
    row = {f.name: _typed([result.row.get(f.name)], f) for f in PAIRS}
    tokens, mask, pairs = sentence_tensors(m, row, np.zeros(len(m["pair"]), np.int64), tokens_per_pair,
                                           camera_height)
    return tokens[0], mask[0], pairs[0]
