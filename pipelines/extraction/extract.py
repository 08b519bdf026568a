"""Frame sequences → the Parquet feature dataset (matches + pairs tables): :func:`extract_features`
(``conf, sources, out_dir → Path``).

Work is split into tasks of one chunk of one sequence (chunks overlap by one frame, so every
frame of a chunk is decoded and described once and every pair belongs to exactly one chunk).
Each task writes its two part files atomically; a chunk whose files exist with the job's
fingerprint is skipped, so a killed job restarted finishes with the same dataset. The manifest
records, per sequence, the fingerprint it was written under, and the features code version
(:func:`code_version`).
"""

from __future__ import annotations

import logging
import os
import time
from collections import Counter
from collections.abc import Generator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from enum import Enum
from importlib import metadata
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from pairvo.core.config import code_digest
from pairvo.core.errors import ConfigError, InputError
from pairvo.features import pair_tables as fds
from pairvo.features.body_mask import WINDOW as BODY_WINDOW
from pairvo.features.body_mask import BodyMask
from pairvo.features.detect import make_detector
from pairvo.features.pair import (
    FeatureConfig,
    FrameFeatures,
    body_mask_on,
    body_rows_after,
    describe_frame,
    flag_frame_size_mismatch,
    match_pair,
    warm_chooser,
)
from pairvo.features.preset import DEFAULT_CHUNK
from pairvo.features.psc_ransac import MotionPrior
from pairvo.features.schema import SCHEMA_VERSION
from pairvo.pipelines.common import guards
from pairvo.pipelines.synth import load_object_ids

from .presets import mix_after_extraction
from .sources import SequenceJob, Source, open_job, resolve_sources

logger = logging.getLogger("pairvo.extract")

#: the features modules whose code decides a pair's content (its detection, matching, geometry,
#: clustering, road plane and columns): :func:`code_version` hashes these, not the Parquet I/O
#: (:mod:`pairvo.features.pair_tables`) nor the test scenes (:mod:`pairvo.features.scenes`)
CONTENT_MODULES = (
    "pairvo.features.detect",
    "pairvo.features.match",
    "pairvo.features.two_view",
    "pairvo.features.clustering",
    "pairvo.features.psc_ransac",
    "pairvo.features.road_plane",
    "pairvo.features.road_photometric",
    "pairvo.features.body_mask",
    "pairvo.features.pair",
    "pairvo.features.schema",
)


class Engine(str, Enum):
    LOCAL = "local"
    RAY = "ray"


def code_version() -> str:
    """Package version plus 10 hex digits over the source of :data:`CONTENT_MODULES`."""
    try:
        version = metadata.version("pairvo")
    except metadata.PackageNotFoundError:
        version = "0+unknown"
    return f"{version}+src.{code_digest(CONTENT_MODULES, digits=10)}"


def chunk_ranges(n_frames: int, chunk: int) -> list[tuple[int, int]]:
    """Frame ranges [a, b] (inclusive) of the chunks; consecutive chunks share one frame."""
    return [(a, min(a + chunk, n_frames - 1)) for a in range(0, max(n_frames - 1, 0), chunk)]


class _ChunkReads:
    """A chunk's reader that decodes each frame once: the warm-ups of the illumination window, the
    motion prior and the body mask read the same frames before the chunk, and the chunk its first
    frame again (every other attribute is the reader's)."""

    def __init__(self, reader):
        self.reader = reader
        self.read: dict[int, tuple[np.ndarray | None, str | None, bool]] = {}

    def try_read_image(self, index: int) -> tuple[np.ndarray | None, str | None, bool]:
        if index not in self.read:
            self.read[index] = self.reader.try_read_image(index)
        return self.read[index]

    def __getattr__(self, name: str) -> Any:
        return getattr(self.reader, name)


def _images_before(reader, first: int, count: int) -> list[np.ndarray | None]:
    """The last ``count`` readable frames before frame ``first`` (oldest first): the frames whose
    statistics a stream's illumination window would hold on reaching ``first``."""
    images: list[np.ndarray | None] = []  # all readable; typed as warm_chooser takes them
    i = first - 1
    while i >= 0 and len(images) < count:
        image, _, _ = reader.try_read_image(i)
        if image is not None:
            images.append(image)
        i -= 1
    return images[::-1]


def _prior_before(reader, conf: FeatureConfig, detector, first: FrameFeatures, a: int) -> MotionPrior | None:
    """The motion prior a stream carries into pair ``a`` → ``a + 1``: the evidence of pair
    ``a − 1`` → ``a`` (None for the sequence's first chunk). Evidence depends on its own pair alone
    (:class:`pairvo.features.psc_ransac.MotionPrior`), so one extra pair makes a chunk start as a stream
    does: frame ``a − 1`` described with the illumination window a stream would hold there."""
    if a == 0:
        return None
    image, error, _ = reader.try_read_image(a - 1)
    chooser = warm_chooser(conf, _images_before(reader, a - 1, conf.detect.auto_window - 1))
    before = describe_frame(
        image, conf, a - 1, float(reader.timestamps[a - 1]), error=error, detector=detector, chooser=chooser
    )
    return match_pair(before, first, reader.intrinsics.K, conf).evidence


def _body_before(reader, conf: FeatureConfig, a: int) -> BodyMask:
    """The body mask a stream holds on reaching pair ``a`` → ``a + 1``: its state is the last
    :data:`~pairvo.features.body_mask.WINDOW` pairs of readable frames alone, so those up to frame
    ``a`` are pushed (fewer at the sequence's start)."""
    body = BodyMask(float(reader.intrinsics.K[0, 0]))
    if a == 0 or not body_mask_on(conf):
        return body
    images = [reader.try_read_image(a)[0]]  # frame a, then back
    pairs, i = 0, a - 1
    while i >= 0 and pairs < BODY_WINDOW:
        images.append(reader.try_read_image(i)[0])
        pairs += images[-1] is not None and images[-2] is not None
        i -= 1
    images.reverse()
    for img0, img1 in zip(images[:-1], images[1:]):
        body.push(img0, img1)
    return body


def process_chunk(task: dict[str, Any]) -> dict[str, Any]:
    """Extract one chunk (frames task['a']..task['b']) and write its two part files.

    Runs in a worker: OpenCV single-threaded (parallelism is across processes)."""
    cv2.setNumThreads(1)
    t_start = time.perf_counter()
    conf = FeatureConfig.from_dict(task["conf"])
    job = SequenceJob(**task["job"])
    reader = _ChunkReads(open_job(job))
    K = reader.intrinsics.K
    detector = make_detector(conf.detect)
    seq_dir = Path(job.spec.split(":", 1)[1])
    poses, speeds = reader.poses, reader.speeds
    frames, wrong_size = [], set()
    chooser = warm_chooser(conf, _images_before(reader, task["a"], conf.detect.auto_window - 1))
    for i in range(task["a"], task["b"] + 1):
        image, error, odd_size = reader.try_read_image(i)
        if odd_size:
            wrong_size.add(i)
            logger.warning("frame %d not used: %s", i, error)
        elif error is not None:
            logger.warning("frame %d unreadable: %s", i, error)
        ids = None
        if job.synthetic:  # truth map; a missing/broken one (like a broken image) leaves is_static null
            try:
                ids = load_object_ids(seq_dir, i)
            except InputError as exc:
                logger.warning("frame %d: no object ids: %s", i, exc)
        pose = None if poses is None or not np.isfinite(poses[i]).all() else poses[i]  # NaN: no truth there
        frames.append(
            describe_frame(
                image,
                conf,
                i,
                float(reader.timestamps[i]),
                pose,
                None if speeds is None else float(speeds[i]),
                ids,
                error,
                detector,
                chooser,
            )
        )
    match_cols: dict[str, list] = {}
    rows = []
    prior = _prior_before(reader, conf, detector, frames[0], task["a"]) if frames else None
    body = _body_before(reader, conf, task["a"])
    for prev, cur in zip(frames[:-1], frames[1:]):
        body_rows = body_rows_after(body, prev, cur, conf)
        res = match_pair(prev, cur, K, conf, job.split, reader.camera_height_m, prior=prior, body_rows=body_rows)
        prior = res.evidence  # before any frame-size flag, as pairvo.features.pair.PairStream keeps it
        if prev.index in wrong_size or cur.index in wrong_size:
            res = flag_frame_size_mismatch(res)
        rows.append(res.row)
        for k, v in res.matches.items():
            if v is None:  # a column without values (is_static off synthetic sources): one null per match
                pair_col = res.matches["pair"]
                assert pair_col is not None  # the pair column always has values
                v = np.full(len(pair_col), None, object)
            match_cols.setdefault(k, []).append(v)
    cols: dict[str, Any] = {k: np.concatenate(v) if v else [] for k, v in match_cols.items()}  # arrays, or []
    meta = {"fingerprint": task["fingerprint"], "schema_version": SCHEMA_VERSION, "chunk": task["chunk"]}
    mpath = fds.part_path(task["out"], "matches", job.scenario, job.sequence, task["chunk"])
    ppath = fds.part_path(task["out"], "pairs", job.scenario, job.sequence, task["chunk"])
    fds.write_parquet_atomic(fds.to_table("matches", cols) if rows else fds.to_table("matches", []), mpath, meta)
    fds.write_parquet_atomic(fds.to_table("pairs", rows), ppath, meta)  # pairs last: it marks the chunk done
    return {
        "scenario": job.scenario,
        "sequence": job.sequence,
        "chunk": task["chunk"],
        "n_pairs": len(rows),
        "n_frames": len(frames),
        "n_matches": int(sum(r["n_matches"] for r in rows)),
        "status": dict(Counter(r["status"] for r in rows)),
        "seconds": time.perf_counter() - t_start,
    }


def _chunk_done(out: Path, job: SequenceJob, chunk: int, fingerprint: str) -> bool:
    for table in ("matches", "pairs"):
        meta = fds.part_metadata(fds.part_path(out, table, job.scenario, job.sequence, chunk))
        if meta is None or meta.get("fingerprint") != fingerprint:
            return False
    return True


def _check_existing(out: Path, jobs: list[SequenceJob], fingerprint: str, overwrite: bool) -> None:
    """Refuse to mix fingerprints in one dataset; with ``overwrite``, clear only this run's sequences.

    Without ``overwrite`` any sequence of the dataset written under another fingerprint (per the
    manifest or a part file of this run's sequences) is a ConfigError. With it, the sequences of
    this run are removed and redone; the dataset's other sequences keep their data and their
    fingerprint (the manifest records one per sequence, and every config under ``configs``)."""
    manifest = fds.read_manifest(out)
    if manifest is not None and not overwrite:
        present = {e.get("fingerprint") for e in manifest.get("sequences", [])} | {manifest.get("fingerprint")}
        other = sorted(fp for fp in present - {fingerprint} if fp is not None)
        if other:
            raise ConfigError(
                f"{out} holds features with fingerprint {other[0]} "
                f"(preset {manifest.get('config', {}).get('name')!r}), this config is {fingerprint}: "
                "use --overwrite (replaces this run's sequences) or another --out"
            )
    for job in jobs:
        for table in fds.TABLES:
            folder = fds.sequence_dir(out, table, job.scenario, job.sequence)
            fds.remove_temp_files(folder)
            for part in sorted(folder.glob("part-*.parquet")) if folder.is_dir() else []:
                meta = fds.part_metadata(part)
                if meta is not None and meta.get("fingerprint") != fingerprint and not overwrite:
                    raise ConfigError(
                        f"{part} was written with fingerprint {meta.get('fingerprint')}, "
                        f"this config is {fingerprint}: use --overwrite or another --out"
                    )
        if overwrite:
            logger.info("--overwrite: redoing %s/%s", job.scenario, job.sequence)
            fds.remove_sequence(out, job.scenario, job.sequence)


def _run_tasks(
    tasks: list[dict], engine: Engine, workers: int, address: str | None
) -> Generator[dict[str, Any], None, None]:
    """Results of ``tasks`` as they finish. Closing the generator (an error, Ctrl-C, SIGTERM) stops
    the work: local workers are terminated (they also die by themselves if this process is killed,
    :func:`pairvo.pipelines.common.guards.die_with_parent`), Ray tasks are cancelled and a Ray started
    here is shut down."""
    if engine is Engine.RAY:
        import ray  # ray only for engine ray

        started = not ray.is_initialized()
        if started:
            cpus: dict[str, Any] = {} if address else {"num_cpus": workers}
            ray.init(address=address, include_dashboard=False, log_to_driver=False, **cpus)
        remote = ray.remote(num_cpus=1)(process_chunk)
        pending = [remote.remote(t) for t in tasks]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        except BaseException:
            for ref in pending:
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001  (already finished, or the cluster is gone)
                    pass
            if started:
                ray.shutdown()
            raise
    elif workers <= 1:
        for t in tasks:
            yield process_chunk(t)
    else:
        pool = ProcessPoolExecutor(
            workers, mp_context=get_context("spawn"), initializer=guards.die_with_parent, initargs=(os.getpid(),)
        )
        try:
            for fut in as_completed([pool.submit(process_chunk, t) for t in tasks]):
                yield fut.result()
        except BaseException:
            # stop now: shutdown() alone would wait for every running task to finish
            guards.stop_processes(list((getattr(pool, "_processes", None) or {}).values()))
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()


def _sequence_entry(out: Path, job: SequenceJob, fingerprint: str) -> dict[str, Any]:
    """Manifest entry of a finished sequence, read back from its pairs parts."""
    table = fds.open_table(out, "pairs").to_table(
        filter=(fds.ds.field("scenario") == job.scenario) & (fds.ds.field("sequence") == job.sequence),
        columns=["status", "n_matches"],
    )
    status = Counter(table.column("status").to_pylist())
    return {
        "scenario": job.scenario,
        "sequence": job.sequence,
        "split": job.split,
        "source": job.spec,
        "kind": job.kind,
        "n_frames": job.n_frames,
        "n_pairs": table.num_rows,
        "n_matches": int(np.sum(table.column("n_matches").to_numpy())) if table.num_rows else 0,
        "status": dict(sorted(status.items())),
        "intrinsics": job.intrinsics,
        **({"intrinsics_from": job.intrinsics_from} if job.intrinsics_from is not None else {}),
        "fingerprint": fingerprint,
        **({"notices": list(job.notices)} if job.notices else {}),
    }


def _open_output(
    conf: FeatureConfig, jobs: list[SequenceJob], out: Path, fingerprint: str, overwrite: bool
) -> str | None:
    """Create ``out`` and check what it holds; returns the warning that this run mixes presets in it
    (None if it does not). Without ``overwrite`` a dataset of another fingerprint is a ConfigError,
    with it this run's sequences are removed (:func:`_check_existing`)."""
    out.mkdir(parents=True, exist_ok=True)
    mix = mix_after_extraction(fds.read_manifest(out), out, conf, [(j.scenario, j.sequence) for j in jobs])
    _check_existing(out, jobs, fingerprint, overwrite)  # without --overwrite, refuses another preset
    return mix


def _plan_tasks(
    conf: FeatureConfig, jobs: list[SequenceJob], out: Path, chunk_frames: int, fingerprint: str
) -> tuple[list[dict[str, Any]], int]:
    """The tasks of the chunks not yet written under ``fingerprint`` (sequence by sequence, chunk by
    chunk) → (tasks, number of chunks already done)."""
    tasks, done_before = [], 0
    for job in jobs:
        for k, (a, b) in enumerate(chunk_ranges(job.n_frames, chunk_frames)):
            if _chunk_done(out, job, k, fingerprint):
                done_before += 1
                continue
            tasks.append(
                {
                    "conf": conf.to_dict(),
                    "job": job.__dict__,
                    "a": a,
                    "b": b,
                    "chunk": k,
                    "out": str(out),
                    "fingerprint": fingerprint,
                }
            )
    return tasks, done_before


def _run_with_progress(
    tasks: list[dict],
    engine: Engine,
    workers: int,
    address: str | None,
    progress: bool,
    out: Path,
    done_before: int,
) -> list[dict[str, Any]]:
    """Run ``tasks`` (:func:`_run_tasks`) under a progress bar → their results, in the order they finished.

    A KeyboardInterrupt (Ctrl-C, SIGTERM, SIGHUP) goes on with a note of how many chunks are complete."""
    results: list[dict[str, Any]] = []
    bar = tqdm(total=len(tasks), unit="chunk", disable=not progress or not tasks, desc="extract-features")
    run = _run_tasks(tasks, engine, workers, address)
    try:
        for res in run:
            results.append(res)
            bar.update(1)
            bar.set_postfix(pairs=sum(r["n_pairs"] for r in results))
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP
        exc.add_note(
            f"{done_before + len(results)} of {done_before + len(tasks)} chunks are complete in {out}; "
            "rerun the same command to finish the rest"
        )
        raise
    finally:
        run.close()  # stops the workers now, whatever happened
        bar.close()
    return results


def _write_dataset_manifest(
    out: Path, conf: FeatureConfig, fingerprint: str, chunk_frames: int, entries: list[dict[str, Any]]
) -> None:
    """Write the manifest of ``out``: this run's sequence ``entries`` merged over the ones it held (by
    scenario and sequence), with the config of every fingerprint still present; returns None."""
    old = fds.read_manifest(out) or {}
    keep = {(e["scenario"], e["sequence"]): e for e in old.get("sequences", [])}
    keep.update({(e["scenario"], e["sequence"]): e for e in entries})
    sequences = [keep[k] for k in sorted(keep)]
    # every fingerprint still present (several only after --overwrite of some sequences)
    configs = {fp: c for fp, c in (old.get("configs") or {}).items()}
    if old.get("fingerprint") and old.get("config") is not None:
        configs.setdefault(old["fingerprint"], {"config": old["config"], "chunk_frames": old.get("chunk_frames")})
    configs[fingerprint] = {"config": conf.to_dict(), "chunk_frames": chunk_frames}
    present = {e["fingerprint"] for e in sequences}
    fds.write_manifest(
        out,
        {
            "schema_version": SCHEMA_VERSION,
            "fingerprint": fingerprint,
            "code_version": code_version(),
            "config": conf.to_dict(),
            "chunk_frames": chunk_frames,
            "configs": {fp: c for fp, c in sorted(configs.items()) if fp in present},
            "layout": "<table>/scenario=<name>/sequence=<id>/part-<k>.parquet, table in {matches, pairs}",
            "sequences": sequences,
            "split": {f"{e['scenario']}/{e['sequence']}": e["split"] for e in sequences},
        },
    )


def _log_done(entries: list[dict[str, Any]], results: list[dict[str, Any]], wall: float) -> None:
    """Log the run's totals: sequences, pairs, matches per pair, statuses, and this run's frame rate."""
    status: Counter[str] = Counter()
    for e in entries:
        status.update(e["status"])
    n_pairs = sum(e["n_pairs"] for e in entries)
    n_frames = sum(r["n_frames"] for r in results)
    logger.info(
        "done: %d sequences, %d pairs, %.0f matches/pair, status %s, %.1f frames/s this run",
        len(entries),
        n_pairs,
        sum(e["n_matches"] for e in entries) / max(n_pairs, 1),
        dict(sorted(status.items())),
        n_frames / wall if wall > 0 and n_frames else 0.0,
    )


def extract_features(
    conf: FeatureConfig,
    sources: Sequence[Source],
    out_dir: str | os.PathLike,
    chunk_frames: int = DEFAULT_CHUNK,
    workers: int = 1,
    engine: Engine | str = Engine.LOCAL,
    address: str | None = None,
    overwrite: bool = False,
    progress: bool = True,
) -> Path:
    """Extract every sequence of ``sources`` into ``out_dir``; returns ``out_dir``.

    Skips chunks already written with this fingerprint; refuses another fingerprint unless
    ``overwrite``. ``engine="ray"`` runs the same tasks on Ray (``address`` of a cluster, or a
    local instance with ``workers`` CPUs)."""
    engine = Engine(engine)
    out = Path(out_dir)
    jobs = resolve_sources(sources)
    if out.exists():  # nothing that does not exist yet can be an input
        for job in jobs:
            guards.refuse_output_among_inputs(out, open_job(job).input_files())
    guards.check_output_path(out, folder=True)  # a file, a FIFO, a read-only place: refused before any work
    fingerprint = conf.fingerprint(chunk_frames=chunk_frames)
    mix = _open_output(conf, jobs, out, fingerprint, overwrite)
    if mix is not None:
        logger.warning("%s", mix)
    tasks, done_before = _plan_tasks(conf, jobs, out, chunk_frames, fingerprint)
    logger.info(
        "%d sequences, %d chunks to extract (%d already done), fingerprint %s, engine %s",
        len(jobs),
        len(tasks),
        done_before,
        fingerprint,
        engine.value,
    )
    t0 = time.perf_counter()
    results = _run_with_progress(tasks, engine, workers, address, progress, out, done_before)
    wall = time.perf_counter() - t0
    entries = [_sequence_entry(out, job, fingerprint) for job in jobs]
    _write_dataset_manifest(out, conf, fingerprint, chunk_frames, entries)
    for job in jobs:  # said when the source was opened too: a long job's first lines scroll away
        for notice in job.notices:
            logger.warning("%s/%s: %s", job.scenario, job.sequence, notice)
    if mix is not None:
        logger.warning("%s", mix)
    _log_done(entries, results, wall)
    return out
