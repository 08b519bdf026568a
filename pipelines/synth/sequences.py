"""Render synthetic monocular sequences with exact ground truth: the library of the ``synthesize`` job.

:func:`synthesize` writes ``OUT/<scenario>/<split>/<NN>/`` per sequence
(KITTI layout plus depth, object ids and ``scene.json``; see :mod:`pairvo.pipelines.synth.writer`)
and returns the split folder. Sequences render in parallel, one EGL context per worker
process; a complete sequence with the same fingerprint is skipped, a different one refused
unless ``overwrite``.

    synthesize --scenario night --sequences 4 --frames 300 --split train --seed 0 --out data/synth

:func:`synthesize_paired_night` (CLI ``--night-route``) renders a day scenario's *paired night*:
``OUT/<day>_night/<split>/<NN>`` drives ``OUT/<day>/<split>/<NN>``'s route with its timing, camera
mount, scene layout and traffic, under the night preset's lighting (see
:func:`pairvo.pipelines.synth.presets.paired_night_config`).

    synthesize --scenario open_road --night-route --split test --frames 120 --seed 0 --out data/synth
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import queue
import shutil
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from tqdm import tqdm

from pairvo.core.errors import ConfigError, InputError
from pairvo.core.trajectory_io import read_tum
from pairvo.pipelines.common import guards

from .config import Split, SynthConfig, TrajectorySource
from .presets import load_synth_preset, paired_night_config
from .trajectory import load_kitti_library
from .writer import SequenceTask, check_writable, existing_state, render_sequence

if TYPE_CHECKING:
    from multiprocessing.queues import Queue

    import numpy as np

logger = logging.getLogger("pairvo.synthesize")


_progress_queue: Queue[int] | None = None  # a worker's queue of rendered-frame counts (set by _init_worker)


def _init_worker(parent_pid: int, q: Queue[int]) -> None:
    """Pool initializer: die with the parent (:func:`pairvo.pipelines.common.guards.die_with_parent`) and keep
    the progress queue (inherited at start, which a Manager's server process is not needed for)."""
    global _progress_queue
    guards.die_with_parent(parent_pid)
    # the pool is stopped with SIGTERM: exit through Python so the sequence's temp folder is removed
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    _progress_queue = q


def _worker(task: SequenceTask, library) -> str:
    q = _progress_queue
    assert q is not None  # set by _init_worker, the pool's initializer
    return str(render_sequence(task, library, progress=lambda n: q.put(n)))


def _checked_request(
    conf: SynthConfig | str,
    split: Split | str,
    sequences: int,
    frames: int,
    workers: int,
    paired_day: SynthConfig | None,
) -> tuple[SynthConfig, Split]:
    """The validated request → (its config, a scenario name loaded from its preset; its split).

    ConfigError for an invalid config, a ``paired_day`` this config cannot drive (the same scenario
    name, or other camera, trajectory or scene sections), an unknown split, fewer than one sequence
    or worker, or fewer than two frames."""
    if not isinstance(conf, SynthConfig):
        conf = load_synth_preset(conf)
    conf.validate()
    if paired_day is not None:
        paired_day.validate()
        if conf.scenario == paired_day.scenario:
            raise ConfigError(f"a paired sequence needs its own scenario name, not the day's {conf.scenario!r}")
        differ = [k for k in ("camera", "trajectory", "scene") if getattr(conf, k) != getattr(paired_day, k)]
        if differ:
            raise ConfigError(
                f"{conf.scenario} cannot drive {paired_day.scenario}'s route: its "
                f"{', '.join(differ)} section(s) differ (only the photometry may)"
            )
    try:
        split = Split(split)
    except ValueError:
        raise ConfigError(f"unknown split {split!r}, expected one of: {', '.join(s.value for s in Split)}") from None
    for name, v in (("sequences", sequences), ("frames", frames), ("workers", workers)):
        if int(v) < 1:
            raise ConfigError(f"{name} must be at least 1, got {v}")
    if frames < 2:
        raise ConfigError(f"frames must be at least 2 (a pair), got {frames}")
    return conf, split


def _trajectory_library(conf: SynthConfig) -> dict[str, np.ndarray] | None:
    """The KITTI ground-truth poses the trajectories are drawn from (None for procedural and TUM ones).

    A mixed source without a KITTI folder falls back to procedural (with a warning); a KITTI source
    without one, or a broken file in one, raises. A TUM source's file is read here too, so a missing
    or broken one (named with its line) stops the job before anything is rendered."""
    if conf.trajectory.source is TrajectorySource.TUM:
        read_tum(conf.trajectory.tum_file)
        return None
    if conf.trajectory.source is TrajectorySource.PROCEDURAL:
        return None
    try:
        return load_kitti_library(conf.trajectory.kitti_dir)
    except Exception:
        if conf.trajectory.source is TrajectorySource.KITTI:
            raise
        # mixed without KITTI data falls back to procedural; a broken file is still an error
        if Path(conf.trajectory.kitti_dir).is_dir():
            raise
        logger.warning("no KITTI poses at %s: mixed trajectories fall back to procedural", conf.trajectory.kitti_dir)
    return None


def _check_existing(tasks: list[SequenceTask], split_dir: Path, overwrite: bool) -> None:
    """Remove what killed runs left beside each task's folder, and refuse (before any frame) a folder of
    another configuration without ``overwrite`` (ConfigError) or, with it, one synthesize did not write
    (InputError); returns None."""
    for t in tasks:
        # left by a killed run (a clean stop removes its own): pairvo.core.atomic.atomic_dir's temporary siblings
        for stale in [*split_dir.glob(f".{t.name}.tmp-*"), *split_dir.glob(f".{t.name}.old-*")]:
            shutil.rmtree(stale, ignore_errors=True)
        if existing_state(t) == "different" and not overwrite:
            raise ConfigError(f"{t.final_dir} exists with a different configuration; use --overwrite to replace it")
        if overwrite and t.final_dir.exists() and not guards.written_by_pairvo(t.final_dir):
            raise InputError(
                t.final_dir,
                "was not written by synthesize (no pairvo scene.json), so --overwrite "
                "does not remove it: move it away or choose another --out",
            )


def _render_in_pool(tasks: list[SequenceTask], library: dict[str, np.ndarray] | None, workers: int, bar: tqdm) -> None:
    """Render ``tasks`` in ``workers`` spawned processes, counting their frames on ``bar``; returns None
    once all are written, and re-raises the first error of a worker."""
    ctx = mp.get_context("spawn")  # a fresh process per worker: EGL contexts do not survive fork
    q = ctx.Queue()
    # leaving the block (an error, Ctrl-C, SIGTERM) terminates the workers; they die with this process too
    with ctx.Pool(workers, initializer=_init_worker, initargs=(os.getpid(), q)) as pool:
        pending = [pool.apply_async(_worker, (t, library)) for t in tasks]
        while pending:
            try:
                bar.update(q.get(timeout=0.2))
            except queue.Empty:
                pass
            for r in [r for r in pending if r.ready()]:
                r.get()  # re-raises a worker's error here
                pending.remove(r)
        # all done: let the workers exit on their own, so the block's terminate() has
        # nobody left to SIGTERM mid-shutdown (which printed tracebacks from their atexit)
        pool.close()
        pool.join()
        while True:
            try:
                bar.update(q.get_nowait())
            except queue.Empty:
                break


def synthesize(
    conf: SynthConfig | str,
    out_dir: str | os.PathLike,
    split: Split | str = Split.TRAIN,
    sequences: int = 1,
    frames: int = 100,
    seed: int = 0,
    workers: int = 1,
    overwrite: bool = False,
    moving: bool = True,
    progress: bool = True,
    paired_day: SynthConfig | None = None,
) -> Path:
    """Render ``sequences`` sequences of ``frames`` frames; returns ``out_dir/<scenario>/<split>``.

    ``conf`` is a :class:`SynthConfig` or a scenario name (its preset in ``configs/synth/``).
    Everything that can be checked is checked before the first frame: the configuration,
    the KITTI trajectory files, the output folder's permissions and existing sequences.

    ``paired_day`` (a day scenario's config) makes each sequence drive that scenario's sequence of the
    same split, index and seed (its scene seed): ``conf`` must then share its camera, trajectory and
    scene sections and differ in name (see :func:`synthesize_paired_night`, which builds it).
    """
    conf, split = _checked_request(conf, split, sequences, frames, workers, paired_day)
    library = _trajectory_library(conf)
    split_dir = check_writable(Path(out_dir) / conf.scenario / split.value)
    workers = min(int(workers), int(sequences))
    threads = max(1, (os.cpu_count() or 1) // workers)
    tasks = [
        SequenceTask(conf, split, i, int(seed), int(frames), str(split_dir), overwrite, threads, moving, paired_day)
        for i in range(int(sequences))
    ]
    _check_existing(tasks, split_dir, overwrite)
    bar = tqdm(total=len(tasks) * frames, unit="frame", desc=f"{conf.scenario}/{split.value}", disable=not progress)
    try:
        if workers == 1:
            for t in tasks:
                render_sequence(t, library, progress=bar.update)
        else:
            _render_in_pool(tasks, library, workers, bar)
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP: the pool is terminated on the way out
        exc.add_note(f"complete sequences are kept in {split_dir}; rerun the same command to render the rest")
        raise
    finally:
        bar.close()
    return split_dir


def synthesize_paired_night(
    day: SynthConfig | str,
    out_dir: str | os.PathLike,
    split: Split | str = Split.TEST,
    sequences: int = 1,
    frames: int = 100,
    seed: int = 0,
    workers: int = 1,
    overwrite: bool = False,
    moving: bool = True,
    progress: bool = True,
    night: SynthConfig | str = "night",
    lamps: bool = True,
    preset_dir: str | os.PathLike | None = None,
) -> Path:
    """Render the paired night of day scenario ``day``; returns ``out_dir/<day>_night/<split>``.

    Sequence ``NN`` follows ``out_dir/<day>/<split>/NN`` (rendered by :func:`synthesize` with the
    same ``day`` config, ``split``, ``frames``, ``seed`` and ``moving``; it need not exist): the same
    poses (bit for bit), times, camera mount, textures, static layout and moving objects, with the
    photometry of ``night`` (a config or preset name) and, unless ``lamps`` is False, its street
    lamps. Its ``scene.json`` records the pair under ``paired_with``. Fingerprints, skip and
    ``overwrite`` work as for any sequence (a change of the day config re-keys the night too).
    """
    if not isinstance(day, SynthConfig):
        day = load_synth_preset(day, preset_dir)
    conf = paired_night_config(day, night, preset_dir, lamps=lamps)
    return synthesize(
        conf, out_dir, split, sequences, frames, seed, workers, overwrite, moving, progress, paired_day=day
    )
