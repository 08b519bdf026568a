"""What every benchmark shares: timing medians, machine description, atomic JSON results."""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def parse_no_options(doc: str | None, argv: list[str] | None = None) -> argparse.Namespace:
    """The command line of a benchmark without options: ``--help`` prints its docstring and exits,
    and any argument is refused (a mistyped option must not start a long run)."""
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    return p.parse_args(argv)


def median_seconds(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` over ``repeats`` runs after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent
        ).stdout.strip()
    except OSError:
        commit = ""
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "commit": commit,
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
    }


def write_results(name: str, results: dict) -> Path:
    """Write ``results/<name>.json`` atomically, with the machine and date."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps({"benchmark": name, "machine": machine(), **results}, indent=2) + "\n")
    os.replace(tmp, path)
    print(f"wrote {path}")
    return path


def kitti_clip(path: Path, scale: float = 1.0):
    """The KITTI-layout clip at ``path`` as a sequence reader, its frames at ``scale`` of the recorded
    size (1: as recorded; otherwise :class:`pairvo.pipelines.readers.ResizedReader`, intrinsics
    scaled with them)."""
    from pairvo.pipelines.readers import ResizedReader, open_sequence

    reader = open_sequence(f"kitti:{path}")
    return reader if scale == 1.0 else ResizedReader(reader, scale)


def stream_pairs(reader, conf) -> tuple[list, dict]:
    """A whole sequence through the streaming feature stage (what ``vo-infer`` runs): its
    :class:`pairvo.features.pair.PairResult` list and the pairs-table columns as (P,) float arrays
    (``status`` and the other text columns, e.g. ``norm0``/``norm1``, kept as object arrays of strings)."""
    import numpy as np

    from pairvo.features.pair import PairStream

    stream = PairStream(reader.intrinsics.K, conf)
    results = []
    poses = reader.poses
    for i in range(len(reader)):
        r = stream.push(reader.read_image(i), i, float(reader.timestamps[i]), pose=None if poses is None else poses[i])
        if r is not None:
            results.append(r)
    text = {k for r in results for k, v in r.row.items() if isinstance(v, str)} | {"status"}
    cols = {
        k: np.array([np.nan if r.row[k] is None else r.row[k] for r in results], dtype=np.float64)
        for k in results[0].row
        if k not in text | {"split"}
    }
    for k in sorted(text):  # status and the other text columns (norm0/norm1: the normalisation applied)
        cols[k] = np.array([r.row.get(k) for r in results], dtype=object)
    return results, cols


def match_columns(results: list, keys=("x0", "y0", "x1", "y1", "road_inlier", "psc_inlier")) -> tuple[dict, Any]:
    """The match columns ``keys`` of what :func:`stream_pairs` returned, concatenated over its
    pairs, and each match's pair row (M,): the inputs of :func:`pairvo.features.road_plane.road_cue`."""
    import numpy as np

    m = {k: np.concatenate([np.asarray(r.matches[k]) for r in results]) for k in keys}
    return m, np.concatenate([np.full(len(r.matches["x0"]), i, np.int64) for i, r in enumerate(results)])


def streamed_road_cue(results: list, cols: dict):
    """The road cue (:func:`pairvo.features.road_plane.road_cue`) of what :func:`stream_pairs` returned,
    from the pairs' own matches as the model's inputs build it."""
    from pairvo.features.road_plane import road_cue

    return road_cue(cols, *match_columns(results))
