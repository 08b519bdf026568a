"""The Parquet feature dataset → :class:`~pairvo.models.windows.SequenceTensors`.

A sequence's pairs and matches are read from the dataset and turned into sentences by
:func:`pairvo.models.sentences.sentence_tensors` (the construction streaming inference shares); a dataset
of another schema version is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.compute as pc

from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import InputError
from pairvo.features.pair_tables import open_table, read_manifest
from pairvo.features.schema import SCHEMA_VERSION

from .feature_spec import TARGET
from .sentences import MATCH_COLUMNS, sentence_tensors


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


def pair_heights(cols: dict[str, np.ndarray], camera_height_m: float | None) -> np.ndarray:
    """(P,) camera height of each pair (m): the source's own (rendered sequences) where it has
    one, else ``camera_height_m`` (NaN where neither is known)."""
    h = np.asarray(cols["camera_height"], np.float64)
    return h if camera_height_m is None else np.where(np.isfinite(h), h, float(camera_height_m))


def load_sequence(
    features_dir: Path, key: SequenceKey, tokens_per_pair: int, camera_height_m: float | None = DEFAULT_CAMERA_HEIGHT_M
):
    """One sequence of the dataset as a :class:`pairvo.models.windows.SequenceTensors` (pairs in order).

    Pairs without a camera height of their own (real sources) get ``camera_height_m`` (m)."""
    flt = (pc.field("scenario") == key.scenario) & (pc.field("sequence") == key.sequence)
    pairs = open_table(features_dir, "pairs").to_table(filter=flt).sort_by("pair")
    cols = {c: pairs[c].to_numpy(zero_copy_only=False) for c in pairs.column_names}
    n = len(pairs)
    if n == 0:
        raise InputError(features_dir, f"sequence {key.scenario}/{key.sequence} has no pairs")
    if not np.array_equal(cols["pair"], np.arange(cols["pair"][0], cols["pair"][0] + n)):
        raise InputError(features_dir, f"sequence {key.scenario}/{key.sequence}: pairs are not consecutive")
    matches = open_table(features_dir, "matches").to_table(columns=MATCH_COLUMNS, filter=flt)
    m = {c: matches[c].to_numpy(zero_copy_only=False) for c in MATCH_COLUMNS}
    pair_idx = (m["pair"] - cols["pair"][0]).astype(np.int64)
    tokens, mask, pair_cols = sentence_tensors(m, cols, pair_idx, tokens_per_pair)
    heights = pair_heights(cols, camera_height_m)
    if not (heights > 0).all():
        raise InputError(
            features_dir,
            f"sequence {key.scenario}/{key.sequence}: no camera height for its pairs (give camera_height_m)",
        )
    target = np.stack([cols[c] for c in TARGET], 1).astype(np.float32)
    has_target = not np.isnan(target).all()
    stamps = np.concatenate([cols["t0"][:1], cols["t1"]])
    from .windows import SequenceTensors  # here: pairvo.models.windows imports torch and lightning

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
    camera_height_m: float | None = DEFAULT_CAMERA_HEIGHT_M,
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
    return [load_sequence(features_dir, k, tokens_per_pair, camera_height_m) for k in keys]
