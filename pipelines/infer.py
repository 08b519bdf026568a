"""``vo-infer``: streaming monocular VO — frames in, one pose per frame appended as it goes.

For each new frame: decode → detect + describe → FLANN match against the previous frame →
PSC-RANSAC (all :class:`pairvo.features.pair.PairStream`, the code ``extract-features`` runs) → the
pair's model inputs (:func:`pairvo.models.sentences.pair_tensors`, the streaming twin of the Parquet loader)
→ one LSTM step with the carried state (``MotionNet.step`` on torch, or the exported graph on
onnxruntime) → ``pose_{t+1} = pose_t · pose_from_6dof(motion_t)`` → one line appended to the
output and flushed. The trajectory is therefore the one ``evaluate`` computes offline from the
same frames. The poses stream into ``OUT.partial`` (readable while it grows), renamed to ``OUT``
when the run completes: a run killed at frame 900 leaves 900 complete poses in ``OUT.partial`` and
an earlier complete ``OUT`` untouched. ``OUT.partial`` is locked while the run writes it (the run
record ``OUT.json`` included), so a second run with the same ``--out`` is refused at once.

A frame that cannot be decoded, or a pair whose geometry fails (too few matches or inliers,
degenerate), is reported once and still gets a pose: the model sees the pair's status
columns and carries on from its state, exactly as in training.

``--model`` is a path or a shipped model's name (:mod:`pairvo.models.pretrained`: ``open_road``, ``park``,
``night``, ``all``; default ``all``), so a dashcam video needs only its intrinsics and camera height.

The per-frame work is :class:`pairvo.models.session.VOSession` (the model backends are
:mod:`pairvo.models.stepper`; the input is opened by :func:`pairvo.pipelines.readers.open_input`). This job
drives a session over a reader: :func:`infer` → :class:`InferResult` (poses, per-stage timings,
reported frames). The onnx backend (:mod:`pairvo.models.onnx_runtime`) needs neither torch nor Lightning.
``--view`` / ``--view-save`` show or record the run in Rerun as it goes (:mod:`pairvo.pipelines.common.viewer`,
the optional ``view`` extra).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from pairvo.core.atomic import atomic_write_text
from pairvo.core.limits import HEIGHT_ORIGIN_NOTES
from pairvo.core.metrics import finite_json
from pairvo.core.timing import StageClock
from pairvo.core.trajectory_io import TrajectoryFormat, format_kitti_row, format_tum_row, parse_format
from pairvo.models.pretrained import DEFAULT_MODEL, SHIPPED
from pairvo.models.session import SESSION_STAGES, PoseStep, SessionResult, VOModel, VOSession
from pairvo.models.stepper import Backend, MotionStepper
from pairvo.pipelines.common import guards
from pairvo.pipelines.common import viewer as viewer_lib
from pairvo.pipelines.common.cli import run as run_cli
from pairvo.pipelines.common.cli import setup_logging
from pairvo.pipelines.common.guards import partial_output
from pairvo.pipelines.common.input_options import (
    HEIGHT_DEFAULT_HELP,
    add_camera_height_option,
    add_input_options,
    input_options,
)
from pairvo.pipelines.common.streaming import frames, open_stream
from pairvo.pipelines.readers import SequenceReader, open_input, split_source

logger = logging.getLogger("pairvo.infer")

#: the stages timed per frame, in pipeline order: the session's between this job's decode and output
STAGES = ("decode", *SESSION_STAGES, "output")
#: stages that exist only from the second frame on (a pair): their statistics skip the first frame
PAIR_STAGES = ("match", "psc_ransac", "road", "pair_other", "tensors", "lstm")


@dataclass(kw_only=True)
class InferResult(SessionResult):
    """What one run produced: the session's trajectory (:class:`~pairvo.models.session.SessionResult`:
    poses, timestamps, motions, status, issues) and where it went. ``stage_seconds`` stage →
    (F,) seconds per frame; ``seconds``: wall time of the whole loop. ``model``: the file or folder
    the model came from (None: a stepper handed in); ``shipped``: the shipped model's ``name`` and
    its card's ``run_fingerprint`` when a shipped name was given (else None)."""

    out: Path
    fmt: TrajectoryFormat
    backend: Backend
    preset: str
    stage_seconds: dict[str, np.ndarray]
    seconds: float
    frame_size: tuple[int, int] = (0, 0)
    meta: dict[str, Any] = field(default_factory=dict)
    scale: float = 1.0
    model: str | None = None
    shipped: dict[str, Any] | None = None
    #: where ``camera_height_m`` came from: "option", "source" (the input records it) or "default"
    camera_height_from: str = "default"
    #: what the source said about itself, repeated at the end (a video that ended early)
    notices: tuple[str, ...] = ()
    #: where the intrinsics came from and what was undone for them (a tum: folder's lens
    #: distortion: :attr:`~pairvo.pipelines.readers.SequenceReader.intrinsics_from`); None: the source's own
    intrinsics_from: str | None = None

    @property
    def record_path(self) -> Path:
        """The run record beside the trajectory: ``<out>.json``."""
        return record_path(self.out)

    @property
    def fps(self) -> float:
        return self.n_poses / self.seconds if self.seconds > 0 else float("nan")

    def stage_ms(self) -> dict[str, dict[str, float]]:
        """Per stage: mean and median milliseconds per frame (pairs-only stages over the pairs)."""
        out = {}
        for stage, s in self.stage_seconds.items():
            vals = s[1:] if stage in PAIR_STAGES and len(s) > 1 else s
            out[stage] = {
                "mean": float(1e3 * np.mean(vals)) if len(vals) else 0.0,
                "median": float(1e3 * np.median(vals)) if len(vals) else 0.0,
            }
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "out": str(self.out),
            "format": self.fmt.value,
            "backend": self.backend.value,
            "preset": self.preset,
            "camera_height_m": self.camera_height_m,
            "camera_height_from": self.camera_height_from,
            "scale": self.scale,
            "frames": self.n_poses,
            "frame_size": list(self.frame_size),
            "intrinsics_from": self.intrinsics_from,
            "seconds": self.seconds,
            "frames_per_s": self.fps,
            "stage_ms": self.stage_ms(),
            "status": self.status,
            "unobservable": dict(zip(("pairs", "metres", "degrees"), self.unobservable_motion())),
            "flagged": dict(zip(("pairs", "metres", "degrees"), self.flagged_motion())),
            "no_scale": dict(zip(("pairs", "metres", "degrees"), self.no_scale_motion())),
            "bounded_by_road_cue": len(self.bounded),
            "body_in_view": {
                "pairs": len(self.body_pairs),
                "first_pair": self.body_pairs[0] if self.body_pairs else None,
                "height_share": self.body_share,
            },
            "issues": [i.__dict__ for i in self.issues],
            "notices": list(self.notices),
        }


def record_path(out: str | os.PathLike) -> Path:
    """The run record beside the trajectory ``out``: ``<out>.json``."""
    return Path(out).with_name(Path(out).name + ".json")


def infer_outputs(out: str | os.PathLike) -> list[guards.Output]:
    """Every file a run writes: the trajectory, ``<out>.partial`` while it streams, the run record."""
    return [
        guards.Output(Path(out)),
        guards.Output(guards.partial_path(out), "the partial output <out>.partial"),
        guards.Output(record_path(out), "the run record <out>.json"),
    ]


def view_outputs(view_save: str | os.PathLike | None) -> list[guards.Output]:
    """The files ``--view-save`` writes (none without it): the recording and its ``.partial``
    (:func:`guards.check_outputs` refuses one that is also a file of the trajectory)."""
    return [] if view_save is None else viewer_lib.recording_outputs(view_save)


def write_run_record(res: InferResult, model: Any = None) -> Path:
    """``<out>.json`` beside the trajectory: the camera height, scale, model and frame size it was
    made with (a trajectory's metres mean nothing without its height). ``model``: the path the
    model came from (default: ``res.model``); ``shipped_model``: the shipped model's name and its
    card's run fingerprint, when one was used (else null)."""
    if model is None:
        model = res.model
    record = {
        "trajectory": res.out.name,
        "model": str(model) if isinstance(model, (str, os.PathLike)) else None,
        "shipped_model": res.shipped,
        **{k: v for k, v in res.to_dict().items() if k not in ("out", "stage_ms", "issues")},
    }
    return atomic_write_text(res.record_path, finite_json(record) + "\n")


def infer(
    model: str | os.PathLike | MotionStepper | None,
    source: str | os.PathLike | SequenceReader,
    out: str | os.PathLike,
    fmt: TrajectoryFormat | str = TrajectoryFormat.TUM,
    backend: Backend | str | None = None,
    preset: str | os.PathLike | None = None,
    threads: int | None = 1,
    progress: bool | None = None,
    max_frames: int | None = None,
    camera_height_m: float | None = None,
    scale: float | None = None,
    view: bool = False,
    view_save: str | os.PathLike | None = None,
) -> InferResult:
    """Stream ``source`` through a :class:`~pairvo.models.session.VOSession`; write one pose per frame to ``out``.

    ``camera_height_m``: the camera's height above the road (m, :data:`pairvo.core.limits.CAMERA_HEIGHT_RANGE`).
    The model works in units of it, so it is the only metric input: twice the height, twice the
    path. None (default): the source's own when it records one (a rendered sequence's
    ``scene.json``), else 1.65 m, KITTI's car (:func:`pairvo.core.limits.choose_camera_height`; the run
    record says which: ``camera_height_from``).
    ``scale``: resize frames by this factor first; None (default) resizes them to the width of
    the model's training images, as the model expects (1: leave them).

    ``model``: run folder, ``model.pt``, ``.onnx``, a shipped model's name (``open_road``, ``park``,
    ``night``, ``all``: :func:`pairvo.models.stepper.resolve_model`; None: ``all``) or a ready
    :class:`~pairvo.models.stepper.MotionStepper`;
    ``source``: a reader or what :func:`~pairvo.pipelines.readers.open_input` takes (``kind:PATH``; a bare
    video or folder needs intrinsics, so open it with ``open_input``). ``threads``: OpenCV and model
    threads (1, the default, is what ``extract-features`` uses per worker, so the features
    are the offline ones); None leaves the process settings. ``progress``: a live line on
    stderr (default: when stderr is a terminal). Each pose is appended to ``out.partial`` and
    flushed as soon as it exists; the file becomes ``out`` when the run completes (an error or
    an interruption keeps it, and leaves an existing ``out`` as it was). ``out`` (and the run
    record beside it) must not be one of the inputs.

    ``view``: stream every frame, its matches, the pose, the path and the speed to a spawned Rerun
    viewer as they are computed; ``view_save``: write the same to this ``.rrd`` file (through
    ``view_save.partial``, as ``out``); both need the ``view`` extra (rerun-sdk:
    :mod:`pairvo.pipelines.common.viewer`) and leave the trajectory as it is without them.
    """
    if view or view_save is not None:  # before any work: a missing extra is one line, at once
        viewer_lib.require_rerun("--view" if view else "--view-save")
    fmt = parse_format(fmt)
    clock = StageClock(STAGES)
    stream = open_stream(model, source, backend, preset, threads, camera_height_m, scale, clock)
    vo, reader, session, height, used_scale = stream.vo, stream.reader, stream.session, stream.height, stream.scale
    n = len(reader) if max_frames is None else min(len(reader), int(max_frames))
    out = Path(out)
    guards.check_outputs(
        [*infer_outputs(out), *view_outputs(view_save)], [*reader.input_files(), *guards.model_files(vo.path)]
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    show = sys.stderr.isatty() if progress is None else progress
    bar = tqdm(total=n, unit="frame", desc="vo-infer", disable=not show, leave=False)
    _log_start(reader, n, vo, out, fmt)
    t_start = time.perf_counter()
    try:
        # OUT.partial, locked against a second run and renamed when done; the run record is
        # written under the same lock, so trajectory and record are always one run's. A viewer
        # opens first (one that cannot start leaves no OUT.partial) and closes after the trajectory
        with _viewer(session, view, view_save, reader.root), partial_output(out, "poses") as fh:
            per_frame = _write_poses(session.run(frames(reader, n, clock)), fh, fmt, clock, bar if show else None)
            seconds = time.perf_counter() - t_start
            res = _result(session, vo, reader, out, fmt, per_frame, seconds, used_scale, height.origin)
            write_run_record(res)
    finally:
        bar.close()
        close = getattr(reader, "close", None)
        if callable(close):
            close()
    logger.info(
        "%d poses in %.2f s: %.1f frames/s; %d frame(s) reported; %d pair(s) without image motion held still",
        res.n_poses,
        seconds,
        res.fps,
        len(res.issues),
        res.held_still,
    )
    return res


def _log_start(reader: SequenceReader, n: int, vo: VOModel, out: Path, fmt: TrajectoryFormat) -> None:
    logger.info(
        "%s: %d frames, %dx%d, preset %r, %s backend → %s (%s)",
        reader.root,
        n,
        reader.intrinsics.width,
        reader.intrinsics.height,
        vo.conf.name,
        vo.backend.value,
        out,
        fmt.value,
    )
    if reader.intrinsics_from is not None:
        logger.info("intrinsics: %s", reader.intrinsics_from)


def _write_poses(
    steps: Iterator[PoseStep], fh: Any, fmt: TrajectoryFormat, clock: StageClock, bar: tqdm | None
) -> list[dict[str, float]]:
    """Each of ``steps``' poses appended to ``fh`` as one ``fmt`` line and flushed at once (a crash
    later leaves every pose so far on disk, each line whole) → the clock's stage times per frame.
    ``bar``: a progress bar to advance (with the frames/s so far), or None."""
    per_frame: list[dict[str, float]] = []
    t_start = time.perf_counter()
    for i, step in enumerate(steps):
        with clock.stage("output"):
            tum = fmt is TrajectoryFormat.TUM
            fh.write((format_tum_row(step.timestamp, step.pose) if tum else format_kitti_row(step.pose)) + "\n")
            fh.flush()
        per_frame.append(clock.take())
        if bar is not None:
            bar.update(1)
            if i % 10 == 0:
                bar.set_postfix(fps=f"{(i + 1) / (time.perf_counter() - t_start):.1f}")
    return per_frame


@contextlib.contextmanager
def _viewer(
    session: VOSession, view: bool, view_save: str | os.PathLike | None, name: Any
) -> Iterator[viewer_lib.RerunViewer | None]:
    """The Rerun viewer observing ``session`` while inside (:func:`pairvo.pipelines.common.viewer.open_viewer`);
    yields None, and leaves the session without an observer, when neither ``view`` nor ``view_save`` asks for one."""
    if not view and view_save is None:
        yield None
        return
    with viewer_lib.open_viewer(view, view_save, f"vo-infer {name}") as viewer:
        viewer.attach(session)
        yield viewer


def _result(
    session: VOSession,
    vo: VOModel,
    reader: SequenceReader,
    out: Path,
    fmt: TrajectoryFormat,
    per_frame: list[dict[str, float]],
    seconds: float,
    used_scale: float,
    height_from: str,
) -> InferResult:
    """The finished run's :class:`InferResult` (closes ``session``); ``height_from``: where the
    camera height came from (:class:`pairvo.core.limits.CameraHeight` ``origin``)."""
    return InferResult(
        **vars(session.close()),
        out=out,
        fmt=fmt,
        backend=vo.backend,
        preset=vo.conf.name,
        stage_seconds={s: np.array([f[s] for f in per_frame]) for s in STAGES},
        seconds=seconds,
        frame_size=(reader.intrinsics.width, reader.intrinsics.height),
        meta=vo.meta,
        scale=used_scale,
        model=None if vo.path is None else str(vo.path),
        shipped=vo.shipped,
        camera_height_from=height_from,
        notices=tuple(reader.notices),
        intrinsics_from=reader.intrinsics_from,
    )


# ---------------------------------------------------------------------------------------------- CLI


def format_report(res: InferResult) -> str:
    """The end-of-run summary: frames/s and the per-stage latency table."""
    ms = res.stage_ms()
    origin = HEIGHT_ORIGIN_NOTES.get(res.camera_height_from, res.camera_height_from)
    lines = [
        f"{res.n_poses} poses → {res.out} ({res.fmt.value}); {res.fps:.1f} frames/s end to end "
        f"({res.backend.value} backend, preset {res.preset}, {res.frame_size[0]}x{res.frame_size[1]}, "
        f"camera height {res.camera_height_m:g} m: {origin})",
        f"{'stage':<12} {'mean ms':>8} {'median ms':>10}",
    ]
    names = {
        "psc_ransac": "PSC-RANSAC",
        "road": "road sweep",
        "lstm": "LSTM",
        "pair_other": "pair cols",
        "output": "pose+write",
    }
    for stage in STAGES:
        lines.append(f"{names.get(stage, stage):<12} {ms[stage]['mean']:>8.2f} {ms[stage]['median']:>10.2f}")
    total = sum(v["mean"] for v in ms.values())
    lines.append(f"{'total':<12} {total:>8.2f}")
    if res.issues:
        lines.append(
            f"{len(res.issues)} frame(s) reported: "
            + ", ".join(f"{i.index} ({i.kind})" for i in res.issues[:10])
            + (" …" if len(res.issues) > 10 else "")
        )
        n_flagged, metres, degrees = res.flagged_motion()
        if n_flagged:
            lines.append(
                f"{n_flagged} flagged pair(s): the pose moved {metres:.3f} m and turned {degrees:.2f}° over them "
                "(the last supported step, decaying)" + (" (zero: the pose held still there)" if metres < 1e-6 else "")
            )
    lines += held_still_lines(res) + unobservable_lines(res) + scale_lines(res)
    if res.intrinsics_from is not None:
        lines.append(f"intrinsics: {res.intrinsics_from}")
    # said when the source was opened too, but a long run's first lines scroll away
    lines += [f"note: {notice}" for notice in res.notices]
    return "\n".join(lines)


def held_still_lines(res: SessionResult) -> list[str]:
    """What the summary says about the pairs without image motion, over which the pose held still
    (:mod:`pairvo.models.motion_rules`): every pair → the camera did not move; some → how many."""
    if not res.held_still:
        return []
    if res.held_still == res.n_pairs:
        return [
            f"the camera did not move: all {res.n_pairs} pair(s) are without image motion (no_motion), "
            "so the pose held still at the start"
        ]
    return [f"{res.held_still} pair(s) without image motion (no_motion): the pose held still over them"]


def unobservable_lines(res: SessionResult) -> list[str]:
    """What the summary says about the pairs whose translation is unobservable (``pure_rotation``:
    :mod:`pairvo.models.motion_rules` steps them by their own rotation and no translation): how many, and
    how far the pose moved and turned over them."""
    n, metres, degrees = res.unobservable_motion()
    if not n:
        return []
    return [
        f"{n} pair(s) with the translation unobservable (pure_rotation): the pose moved {metres:.3f} m "
        f"and turned {degrees:.2f}° over them"
        + (" (no translation: the image motion is explained by rotation alone)" if metres < 1e-6 else "")
    ]


def scale_lines(res: SessionResult) -> list[str]:
    """What the summary says about the ``ok`` pairs whose step the road cue did not give
    (:mod:`pairvo.models.motion_rules`): those without any metric cue (the last length, decaying; no
    road seen: the path there is not metric), those whose learned step the cue's bound moved, and
    the camera's own vehicle in view, which the road cue kept out."""
    lines = []
    n, metres, _ = res.no_scale_motion()
    if n:
        lines.append(
            f"{n} pair(s) without a metric scale (no road plane seen yet, none carried): the pose moved "
            f"{metres:.3f} m over them (the last measured step, decaying; is the road in view, and "
            "--camera-height right?)"
        )
    if res.bounded:
        lines.append(
            f"{len(res.bounded)} pair(s) whose learned step strayed from the road cue by more than its "
            "uncertainty: bounded to it"
        )
    if res.body_pairs:
        lines.append(
            f"the camera's own vehicle is in view (a bonnet or dashboard, up to {100 * res.body_share:.0f} % of "
            f"the frame's height): kept out of the road cue over {len(res.body_pairs)} pair(s), from pair "
            f"{res.body_pairs[0]} on"
        )
    return lines


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="vo-infer",
        description="Streaming visual odometry: a video or image folder "
        "→ a trajectory file, one pose appended per frame.",
    )
    p.add_argument(
        "--model",
        default=DEFAULT_MODEL,
        help=f"a shipped model ({', '.join(SHIPPED)}; default %(default)s: trained on every scenario) "
        "or a train-lstm run folder, model.pt, or an export-model .onnx file; with --backend onnx a "
        "shipped name runs its model.onnx",
    )
    p.add_argument(
        "--input",
        required=True,
        help="video file | image folder | ROS bag | KIND:PATH (kitti:, tum:, euroc:, bag:, …)",
    )
    add_input_options(p)
    p.add_argument("--out", required=True, type=guards.output_file, help="trajectory file to write")
    p.add_argument("--format", choices=[f.value for f in TrajectoryFormat], default=TrajectoryFormat.TUM.value)
    p.add_argument(
        "--backend",
        choices=[b.value for b in Backend],
        help="default: onnx for .onnx, else torch (for a shipped name: its model.pt)",
    )
    p.add_argument("--preset", help="extraction preset (sift, orb, … or a YAML file); default: the model's own")
    p.add_argument(
        "--threads",
        type=guards.threads,
        default=1,
        help=f"OpenCV and model threads, 1 to {guards.max_threads()} (four per core; default 1: one core)",
    )
    add_camera_height_option(
        p, f"default: the source's own when it records one, as rendered sequences do, else {HEIGHT_DEFAULT_HELP}"
    )
    p.add_argument(
        "--scale",
        type=guards.scale,
        default=None,
        help="resize frames by this factor first (intrinsics follow); default: to the width of the "
        "model's training images, which the model expects",
    )
    p.add_argument(
        "--max-frames",
        type=guards.int_at_least(2, "two frames make the first pair"),
        help="stop after this many frames",
    )
    p.add_argument(
        "--view",
        action="store_true",
        help="show the run live in the Rerun viewer (spawned): each frame with its matched points (inliers "
        "green, rejected red), the camera and its path, the speed and each pair's status; needs "
        f"{viewer_lib.INSTALL_HINT}",
    )
    p.add_argument(
        "--view-save",
        type=guards.output_file,
        metavar="PATH",
        help="write what --view shows to this Rerun recording (.rrd; open it with: rerun PATH), through PATH.partial "
        "renamed when the run completes; with --view as well, both",
    )
    p.add_argument("--no-progress", action="store_true", help="no live progress line")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _main(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    if args.view or args.view_save is not None:  # a missing extra says so before anything is opened
        viewer_lib.require_rerun("--view" if args.view else "--view-save")
    input_path = split_source(args.input)[1]
    guards.check_outputs(
        [*infer_outputs(args.out), *view_outputs(args.view_save)],
        [input_path, *guards.model_files(args.model), args.calib, args.times],
    )
    reader = open_input(args.input, **input_options(args))  # the options' camera matrix is checked there
    res = infer(
        args.model,
        reader,
        args.out,
        args.format,
        args.backend,
        args.preset,
        args.threads,
        progress=False if args.no_progress else None,
        max_frames=args.max_frames,
        camera_height_m=args.camera_height_m,
        scale=args.scale,
        view=args.view,
        view_save=args.view_save,
    )
    print(format_report(res))
    return 0


def cli(argv: Sequence[str] | None = None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
