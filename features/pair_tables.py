"""Parquet IO of the pair tables (the feature dataset: a `matches` and a `pairs` table per sequence).

Layout (one pyarrow dataset per table, Hive-partitioned across scenarios and sequences)::

    <out>/_manifest.json
    <out>/matches/scenario=<name>/sequence=<id>/part-<k>.parquet
    <out>/pairs/scenario=<name>/sequence=<id>/part-<k>.parquet

``part-<k>`` holds the pairs of chunk k of the sequence (``chunk_frames`` pairs each). Each
file carries ``pairvo.fingerprint`` / ``pairvo.schema_version`` / ``pairvo.chunk`` in its
Parquet key-value metadata. Files are written to a dot-prefixed temp file beside the target
and renamed into place (:func:`pairvo.core.atomic.atomic_file`; dot- and underscore-prefixed files are
invisible to pyarrow.dataset).
"""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from pairvo.core.atomic import atomic_file, atomic_write_text
from pairvo.core.config import closest
from pairvo.core.errors import InputError

from .schema import SCHEMA_VERSION, TABLES

MANIFEST = "_manifest.json"
PARTITIONING = ds.partitioning(pa.schema([("scenario", pa.string()), ("sequence", pa.string())]), flavor="hive")


def sequence_dir(out: Path, table: str, scenario: str, sequence: str) -> Path:
    return Path(out) / table / f"scenario={scenario}" / f"sequence={sequence}"


def part_path(out: Path, table: str, scenario: str, sequence: str, chunk: int) -> Path:
    return sequence_dir(out, table, scenario, sequence) / f"part-{chunk:05d}.parquet"


def to_table(table: str, columns: list[dict[str, Any]] | dict[str, list]) -> pa.Table:
    """Rows (list of dicts) or columns (name → list/array) → a table of ``TABLES[table]``."""
    schema = TABLES[table]
    if isinstance(columns, list):
        return pa.Table.from_pylist(columns, schema=schema)
    arrays = [pa.array(columns[f.name], type=f.type) for f in schema]
    return pa.Table.from_arrays(arrays, schema=schema)


def write_parquet_atomic(table: pa.Table, path: Path, metadata: dict[str, str]) -> None:
    """zstd Parquet at ``path`` via a temp file in the same folder + rename (never half-written)."""
    meta = dict(table.schema.metadata or {})
    meta.update({f"pairvo.{k}".encode(): str(v).encode() for k, v in metadata.items()})
    table = table.replace_schema_metadata(meta)
    with atomic_file(path) as tmp:
        pq.write_table(table, tmp, compression="zstd", compression_level=3)


def part_metadata(path: Path) -> dict[str, str] | None:
    """The ``pairvo.*`` key-value metadata of a part file, or None if it cannot be read."""
    try:
        meta = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowInvalid):
        return None
    return {k.decode()[7:]: v.decode() for k, v in meta.items() if k.startswith(b"pairvo.")}


def remove_temp_files(folder: Path) -> None:
    """Drop temp files a killed writer left behind in a sequence folder."""
    if Path(folder).is_dir():
        # atomic_file's temp siblings of part-*.parquet; then those of the writer before it
        for pattern in (".part-*.parquet", ".*.tmp-*"):
            for p in Path(folder).glob(pattern):
                p.unlink(missing_ok=True)


def remove_sequence(out: Path, scenario: str, sequence: str) -> None:
    for table in TABLES:
        shutil.rmtree(sequence_dir(out, table, scenario, sequence), ignore_errors=True)


def open_table(out: Path, table: str = "pairs") -> ds.Dataset:
    """One pyarrow dataset over every scenario and sequence of ``table`` (``matches`` or ``pairs``),
    with ``scenario`` and ``sequence`` as string columns."""
    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}, expected one of {sorted(TABLES)}")
    root = Path(out) / table
    return ds.dataset(
        root,
        format="parquet",
        partitioning=PARTITIONING,
        schema=TABLES[table].append(pa.field("scenario", pa.string())).append(pa.field("sequence", pa.string())),
    )


def no_sequences(features: str | Path, split: str, scenarios: list[str]) -> InputError:
    """The error for a dataset without ``split`` sequences of ``scenarios``, saying what it holds
    (``park/train ×2, park/val``) and the closest scenario or split name: ``--scenario prak`` or
    ``--split tset`` said only that nothing was found."""
    held = Counter(
        f"{e.get('scenario')}/{e.get('split')}" for e in (read_manifest(Path(features)) or {}).get("sequences", [])
    )
    have = ", ".join(f"{k} ×{n}" if n > 1 else k for k, n in sorted(held.items())) or "no sequences"
    names = {k.split("/")[0] for k in held}
    hints = "".join(closest(s, names) for s in scenarios if s not in names)
    hints += closest(split, {k.split("/")[1] for k in held}) if not any(k.endswith(f"/{split}") for k in held) else ""
    return InputError(features, f"no {split!r} sequences of scenario(s) {scenarios}{hints}; the dataset holds: {have}")


def sequence_config(
    manifest: dict[str, Any], entry: dict[str, Any] | None = None
) -> tuple[str | None, dict[str, Any] | None]:
    """The fingerprint and the preset config that extracted the manifest's sequence ``entry``
    (None: the dataset's latest extraction). A sequence without a fingerprint of its own (an older
    manifest) is the latest's; a fingerprint the manifest records no config for gives None."""
    latest = manifest.get("fingerprint")
    fp = latest if entry is None else entry.get("fingerprint", latest)
    record = (manifest.get("configs") or {}).get(fp)
    if isinstance(record, dict) and record.get("config") is not None:
        return fp, record["config"]
    return fp, manifest.get("config") if fp == latest else None


def read_manifest(out: Path) -> dict[str, Any] | None:
    """The dataset's ``_manifest.json``, None when there is none; a damaged one is an InputError naming it."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            manifest = json.load(fh)
    except json.JSONDecodeError as exc:
        raise InputError(
            path, f"not valid JSON ({exc.msg}); delete it and rerun extract-features", line=exc.lineno
        ) from None
    except UnicodeDecodeError:
        raise InputError(path, "not a text file; delete it and rerun extract-features") from None
    if not isinstance(manifest, dict):
        raise InputError(
            path, f"expected a JSON object, got {type(manifest).__name__}; delete it and rerun extract-features"
        )
    return manifest


def write_manifest(out: Path, manifest: dict[str, Any]) -> Path:
    """Write ``_manifest.json`` atomically (sorted keys: same content, same bytes)."""

    def default(o):
        if isinstance(o, np.generic):
            return o.item()
        raise TypeError(type(o).__name__)

    return atomic_write_text(
        Path(out) / MANIFEST, json.dumps(manifest, indent=2, sort_keys=True, default=default) + "\n"
    )


__all__ = [
    "MANIFEST",
    "SCHEMA_VERSION",
    "open_table",
    "part_metadata",
    "part_path",
    "read_manifest",
    "remove_sequence",
    "remove_temp_files",
    "sequence_dir",
    "to_table",
    "write_manifest",
    "write_parquet_atomic",
]
