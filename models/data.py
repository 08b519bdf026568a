"""The Parquet feature dataset → :class:`~pairvo.models.windows.SequenceTensors`.

A sequence's pairs and matches are read from the dataset and turned into sentences by
:func:`pairvo.models.sentences.sentence_tensors` (the construction streaming inference shares); a dataset
of another schema version is refused.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pairvo.core.constants import DEFAULT_CAMERA_HEIGHT_M
from pairvo.core.errors import InputError
from pairvo.features.pair import unreadable_row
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


@dataclass(frozen=True)
class FrameDrop:
    """Frames of a sequence read as unreadable: ``fraction`` of them on average, in runs of 1 to
    ``max_run`` frames, drawn from ``seed`` and the sequence's name (the same frames every time).
    Training can so see the pairs a dropped, corrupt or covered frame flags
    (``TrainConfig.unreadable_frames``; it did not teach the network a rotation for them, so the
    step rule gives it, :mod:`pairvo.models.motion_rules`), and ``benchmarks/bench_dropped_frames.py``
    measures a trajectory over them."""

    fraction: float
    max_run: int = 3
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction <= 0.5:
            raise ValueError(f"fraction {self.fraction}: a share of the frames from 0 to 0.5")
        if self.max_run < 1:
            raise ValueError(f"max_run {self.max_run}: runs of at least 1 frame")

    def frames(self, name: str, n_frames: int) -> np.ndarray:
        """The dropped frame indices (sorted, ≥ 1) of sequence ``name`` with ``n_frames`` frames;
        runs are separated by at least two readable frames, so a pair between runs stays."""
        rng = np.random.default_rng([self.seed, zlib.crc32(name.encode())])
        start = self.fraction / ((1 + self.max_run) / 2)  # a run starts here with this chance
        out: list[int] = []
        f = 1
        while f < n_frames:
            if rng.random() < start:
                run = int(rng.integers(1, self.max_run + 1))
                out.extend(range(f, min(f + run, n_frames)))
                f += run + 2
            else:
                f += 1
        return np.asarray(out, np.int64)


def mark_unreadable(pairs: pa.Table, matches: pa.Table, frames: np.ndarray) -> tuple[pa.Table, pa.Table]:
    """One sequence's pairs and matches tables as the feature stage writes them when ``frames``
    could not be read: the pairs they are in become :func:`pairvo.features.pair.unreadable_row`
    and lose their matches. (The pairs after a gap keep their own columns: in a stream their
    motion prior would start afresh, a second-order change the tables cannot replay.)"""
    dropped = set(int(f) for f in frames)
    rows = pairs.to_pylist()
    flagged = []
    for i, row in enumerate(rows):
        sides = tuple(s for s, f in (("0", row["frame0"]), ("1", row["frame1"])) if f in dropped)
        if sides:
            rows[i] = unreadable_row(row, sides)
            flagged.append(row["pair"])
    if not flagged:
        return pairs, matches
    keep = pc.invert(pc.is_in(matches["pair"], value_set=pa.array(flagged, matches.schema.field("pair").type)))
    return pa.Table.from_pylist(rows, schema=pairs.schema), matches.filter(keep)


def pair_heights(cols: dict[str, np.ndarray], camera_height_m: float | None) -> np.ndarray:
    """(P,) camera height of each pair (m): the source's own (rendered sequences) where it has
    one, else ``camera_height_m`` (NaN where neither is known)."""
    h = np.asarray(cols["camera_height"], np.float64)
    return h if camera_height_m is None else np.where(np.isfinite(h), h, float(camera_height_m))


def load_sequence(
    features_dir: Path,
    key: SequenceKey,
    tokens_per_pair: int,
    camera_height_m: float | None = DEFAULT_CAMERA_HEIGHT_M,
    drop: FrameDrop | None = None,
):
    """One sequence of the dataset as a :class:`pairvo.models.windows.SequenceTensors` (pairs in order).

    Pairs without a camera height of their own (real sources) get ``camera_height_m`` (m); with
    ``drop``, its frames are read as unreadable (:func:`mark_unreadable`)."""
    flt = (pc.field("scenario") == key.scenario) & (pc.field("sequence") == key.sequence)
    pairs = open_table(features_dir, "pairs").to_table(filter=flt).sort_by("pair")
    n = len(pairs)
    if n == 0:
        raise InputError(features_dir, f"sequence {key.scenario}/{key.sequence} has no pairs")
    first = pairs["pair"][0].as_py()
    if not np.array_equal(pairs["pair"].to_numpy(), np.arange(first, first + n)):
        raise InputError(features_dir, f"sequence {key.scenario}/{key.sequence}: pairs are not consecutive")
    matches = open_table(features_dir, "matches").to_table(columns=MATCH_COLUMNS, filter=flt)
    if drop is not None:
        pairs, matches = mark_unreadable(pairs, matches, first + drop.frames(f"{key.scenario}/{key.sequence}", n + 1))
    cols = {c: pairs[c].to_numpy(zero_copy_only=False) for c in pairs.column_names}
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
    drop: FrameDrop | None = None,
) -> list:
    """All sequences of ``split`` in ``scenarios`` (``drop``: see :func:`load_sequence`). Refuses a
    dataset of another schema version."""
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
    return [load_sequence(features_dir, k, tokens_per_pair, camera_height_m, drop) for k in keys]
