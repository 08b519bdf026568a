"""``vo-infer --view`` / ``--view-save``: the run as it is computed, in the Rerun viewer (``rerun-sdk``).

An optional extra (``pip install 'pairvo[view]'``): nothing here imports ``rerun`` until a viewer is
asked for (:func:`require_rerun`), so vo-infer without the flags neither needs nor loads it.

One :class:`RerunViewer` logs each frame a :class:`~pairvo.models.session.VOSession` pushes (it is the
session's ``observer``: it reads what the step made and changes nothing, so the trajectory is
bit-identical with or without it), on the timelines ``frame`` (the frame index) and ``time`` (the
frame's timestamp):

- ``world/camera/image``: the frame (JPEG-encoded: raw frames of a long run fill gigabytes), under
  a static pinhole with the session's intrinsics; ``…/inliers`` and ``…/rejected``: the pair's
  matched points in this frame (PSC inliers green, the rest red), ``…/flow``: the inliers' image
  motion from the previous frame;
- ``world/camera``: the camera pose (camera-to-world, the first camera's frame is the world);
  ``world/trajectory``: the path, one segment per pair (the default layout shows every segment up
  to the time cursor, so the recording grows by one segment a frame, not by the whole path);
- ``speed``: metres per second over each pair; ``matches``: the pair's matches and PSC inliers;
- ``status``: the pair's status and each frame reported, as a text log.

``--view`` spawns a viewer and streams to it; ``--view-save PATH`` writes the same stream to
``PATH.partial``, locked like the trajectory's, and renames it to ``PATH`` when the run completes
(a failed run keeps ``PATH.partial``, readable up to its last frame, and leaves ``PATH`` as it was).
Both are one code path: only the sinks differ (:func:`open_viewer`).
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import shutil
import socket
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import cv2
import numpy as np

from pairvo.core import atomic
from pairvo.core.errors import ConfigError
from pairvo.features.pair import PairResult
from pairvo.models.motion_rules import UNSUPPORTED
from pairvo.models.session import FAILED, PoseStep, VOSession
from pairvo.pipelines.common import guards

logger = logging.getLogger("pairvo.infer")

#: the application id recordings carry (the viewer groups recordings by it)
APP_ID = "pairvo"
#: the oldest rerun-sdk with the API used here (``set_time``, ``Scalars``, ``set_sinks``)
MIN_RERUN = (0, 23)
INSTALL_HINT = "pip install 'pairvo[view]' (rerun-sdk)"
#: a timestamp above this (s) is taken as seconds since the epoch (TUM, EuRoC), below as time since the start
EPOCH_LIKE_S = 1e8
#: depth of the camera frustum drawn in the 3D view (m): visible at a car's step of about a metre
FRUSTUM_M = 1.0
JPEG_QUALITY = 90
INLIER_RGB = (40, 200, 60)
REJECTED_RGB = (230, 50, 40)
PATH_RGB = (60, 140, 255)
#: the port a spawned viewer listens on (rerun's default)
VIEWER_PORT = 9876
#: how long closing waits for a spawned viewer to take the last frames (s); a file sink is waited for fully
VIEWER_FLUSH_S = 30.0


#: entity paths, as the tests read them back
IMAGE = "world/camera/image"
INLIERS = f"{IMAGE}/inliers"
REJECTED = f"{IMAGE}/rejected"
FLOW = f"{IMAGE}/flow"
CAMERA = "world/camera"
TRAJECTORY = "world/trajectory"
SPEED = "speed"
MATCHES = "matches"
STATUS = "status"


def require_rerun(flag: str = "--view") -> ModuleType:
    """The ``rerun`` module; ConfigError (one line: how to install it) when it cannot be imported
    or is older than :data:`MIN_RERUN`. ``flag``: the option that asked for it, named in the error."""
    try:
        rr = importlib.import_module("rerun")
    except ImportError:
        raise ConfigError(f"{flag} needs the viewer extra: {INSTALL_HINT}") from None
    version = str(getattr(rr, "__version__", "0"))
    found = tuple(int(p) if p.isdigit() else 0 for p in version.split(".")[:2])
    if found < MIN_RERUN:
        raise ConfigError(
            f"{flag} needs rerun-sdk >= {'.'.join(map(str, MIN_RERUN))}, found {version}: pip install -U 'pairvo[view]'"
        )
    return rr


def recording_outputs(path: str | os.PathLike) -> list[guards.Output]:
    """The files ``--view-save PATH`` writes: ``PATH`` and ``PATH.partial`` while the run streams."""
    return [
        guards.Output(Path(path), "--view-save"),
        guards.Output(guards.partial_path(path), "the partial recording <view-save>.partial"),
    ]


def _blueprint(rrb: ModuleType) -> Any:
    """The default layout: the 3D path and camera beside the frame with its matches, the speed,
    the match counts and the status log. The path keeps every segment up to the time cursor."""
    so_far = [
        rrb.VisibleTimeRange(
            timeline, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
        )
        for timeline in ("frame", "time")
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="trajectory", overrides={TRAJECTORY: so_far}),
            rrb.Vertical(
                rrb.Spatial2DView(origin=IMAGE, name="frame and matches"),
                rrb.TimeSeriesView(origin=SPEED, name="speed (m/s)"),
                rrb.TimeSeriesView(origin=MATCHES, name="matches"),
                rrb.TextLogView(origin=STATUS, name="pair status"),
            ),
        ),
    )


class RerunViewer:
    """Logs a session's frames to the Rerun recording ``rec`` (module ``rr``); made by :func:`open_viewer`.

    :meth:`attach` makes it a session's observer; the session then calls :meth:`observe` once a frame."""

    def __init__(self, rr: ModuleType, rec: Any):
        self.rr, self.rec = rr, rec
        self.K: np.ndarray | None = None
        self.frames = 0
        self._pinhole = False
        self._epoch: bool | None = None  # whether the timestamps are seconds since the epoch, from the first frame
        self._prev: tuple[float, np.ndarray] | None = None  # the previous frame's timestamp and camera position

    def attach(self, session: VOSession) -> None:
        """Observe ``session``'s pushes from now on (its intrinsics place the frame in the 3D view)."""
        self.K = np.asarray(session.stream.K, np.float64)
        session.observer = self.observe

    def _set_time(self, index: int, timestamp: float) -> None:
        if self._epoch is None:
            self._epoch = timestamp > EPOCH_LIKE_S
        self.rec.set_time("frame", sequence=index)
        if self._epoch:
            self.rec.set_time("time", timestamp=timestamp)
        else:
            self.rec.set_time("time", duration=timestamp)

    def observe(self, step: PoseStep, frame: np.ndarray | None, pair: PairResult | None) -> None:
        """Log one pushed frame: its image, the pair's matches in it, the pose, the path's new
        segment, the speed and the pair's status (``pair`` None: the first frame). Returns nothing."""
        rr, rec = self.rr, self.rec
        self._set_time(step.index, step.timestamp)
        if frame is not None:
            self._log_image(frame)
        position = np.asarray(step.pose[:3, 3], np.float64)
        rec.log(CAMERA, rr.Transform3D(translation=position, mat3x3=step.pose[:3, :3]))
        if pair is not None:
            self._log_pair(pair)
        if self._prev is not None and step.motion is not None:
            prev_t, prev_pos = self._prev
            rec.log(TRAJECTORY, rr.LineStrips3D([np.stack([prev_pos, position])], colors=[PATH_RGB]))
            dt = step.timestamp - prev_t
            if dt > 0:  # repeated timestamps give no speed
                rec.log(SPEED, rr.Scalars(float(np.linalg.norm(step.motion[:3])) / dt))
        if step.status is not None:
            level = "WARN" if step.status in UNSUPPORTED else "INFO"  # flagged: its step is the decaying rule's
            rec.log(STATUS, rr.TextLog(self._status_line(step, pair), level=level))
        for issue in step.issues:
            if issue.kind not in {s.value for s in FAILED}:  # a failed pair's own line is the status above
                rec.log(STATUS, rr.TextLog(f"frame {issue.index}: {issue.kind}: {issue.message}", level="WARN"))
        self._prev = (step.timestamp, position)
        self.frames += 1

    def _log_image(self, frame: np.ndarray) -> None:
        rr, rec = self.rr, self.rec
        if not self._pinhole and self.K is not None:
            h, w = frame.shape[:2]
            rec.log(
                IMAGE,
                rr.Pinhole(image_from_camera=self.K, resolution=[w, h], image_plane_distance=FRUSTUM_M),
                static=True,
            )
            self._pinhole = True
        ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok:
            rec.log(IMAGE, rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg"))

    def _log_pair(self, pair: PairResult) -> None:
        rr, rec, m = self.rr, self.rec, pair.matches
        u0, v0, u1, v1 = (np.asarray(m[c], np.float32) for c in ("u0", "v0", "u1", "v1"))
        inlier = np.asarray(m["psc_inlier"], bool)
        now = np.stack([u1, v1], axis=1)
        # every pair logs all three, empty ones included, so a frame never shows the previous pair's points
        rec.log(INLIERS, rr.Points2D(now[inlier], colors=[INLIER_RGB], radii=2.0))
        rec.log(REJECTED, rr.Points2D(now[~inlier], colors=[REJECTED_RGB], radii=2.0))
        flow = np.stack([np.stack([u0, v0], axis=1), now], axis=1)[inlier]
        rec.log(FLOW, rr.LineStrips2D(flow, colors=[INLIER_RGB]))
        rec.log(MATCHES, rr.Scalars([len(inlier), int(inlier.sum())]))

    @staticmethod
    def _status_line(step: PoseStep, pair: PairResult | None) -> str:
        status = "?" if step.status is None else step.status.value
        line = f"pair {step.index - 1}→{step.index}: {status}"
        if pair is not None:
            line += f" ({pair.row['n_matches']} matches, {pair.row['n_psc_inliers']} PSC inliers)"
        return line

    def log_static(self) -> None:
        """What every frame shares: the world's axes (the first camera's: x right, y down, z
        forward) and the series' names. Returns nothing."""
        rr, rec = self.rr, self.rec
        rec.log("world", rr.ViewCoordinates.RDF, static=True)
        rec.log(SPEED, rr.SeriesLines(names=["speed (m/s)"]), static=True)
        rec.log(
            MATCHES, rr.SeriesLines(names=["matches", "PSC inliers"], colors=[REJECTED_RGB, INLIER_RGB]), static=True
        )


@contextlib.contextmanager
def open_viewer(
    spawn: bool = False, save: str | os.PathLike | None = None, name: str | None = None
) -> Iterator[RerunViewer]:
    """A :class:`RerunViewer` streaming to a spawned viewer (``spawn``), to the file ``save``, or
    both; ``name``: the recording's name in the viewer. Yields the viewer; on leaving, every frame
    logged is flushed and the sinks closed.

    ``save`` goes to ``save.partial`` (locked against a second run, like the trajectory's) and is
    renamed to ``save`` when the block completes; on an error or interruption it stays in
    ``save.partial``, complete up to the last frame logged, ``save`` is left as it was, and a note
    saying so is added to the exception. Check ``save`` with :func:`recording_outputs` first.
    """
    if not (spawn or save is not None):
        raise ValueError("open_viewer needs spawn=True or a save path")
    rr = require_rerun("--view" if spawn else "--view-save")
    import rerun.blueprint as rrb

    rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4())
    if not rec.is_enabled():  # RERUN=off in the environment: every sink call would be ignored
        raise ConfigError("--view/--view-save: Rerun logging is switched off (RERUN=off in the environment)")
    path = None if save is None else Path(save)
    partial = None if path is None else guards.partial_path(path)
    sinks: list[Any] = []
    if spawn:
        port = VIEWER_PORT  # rerun's default: a viewer already open there is reused
        if not _can_show(port):
            raise ConfigError(
                f"--view: no screen here (DISPLAY and WAYLAND_DISPLAY are unset) and no Rerun viewer is listening "
                f"on port {port}; write the recording with --view-save PATH and open it with: rerun PATH "
                f"(or forward a viewer's port {port} to this machine)"
            )
        try:
            rr.spawn(port=port, connect=False, executable_path=_viewer_executable(), recording=rec)
        except RuntimeError as exc:  # no viewer executable, or it could not start
            why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ConfigError(
                f"--view could not start the Rerun viewer ({why}); write the recording with --view-save PATH "
                "and open it with: rerun PATH"
            ) from None
        sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/relay"))
    fd = None
    if path is not None and partial is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        # the lock a second run with the same --view-save meets; the sink opens the same file by name
        fd = guards.open_locked(partial, path, "recording")
    viewer = RerunViewer(rr, rec)
    try:
        if partial is not None:
            sinks.append(rr.FileSink(partial))
        rec.set_sinks(*sinks, default_blueprint=_blueprint(rrb))
        if name:
            rec.send_recording_name(name)
        viewer.log_static()
        yield viewer
        _close(rec, saving=path is not None)
        if path is not None and partial is not None:
            atomic.refuse_replacing(path)  # never renamed over a device, FIFO or folder put there meanwhile
            os.replace(partial, path)
            logger.info("viewer recording: %d frames → %s (open it with: rerun %s)", viewer.frames, path, path)
    except BaseException as exc:
        with contextlib.suppress(Exception):  # the frames so far still get the file's footer
            _close(rec, saving=path is not None)
        if partial is not None and partial.exists():
            if viewer.frames == 0:  # nothing recorded: no file to look at
                with contextlib.suppress(OSError):
                    partial.unlink()
            else:
                before = "; an earlier complete one is unchanged" if path is not None and path.exists() else ""
                exc.add_note(f"the viewer recording so far ({viewer.frames} frames) is in {partial}{before}")
        raise
    finally:
        if fd is not None:
            os.close(fd)  # releases the lock, after the rename


def _can_show(port: int) -> bool:
    """Whether a spawned viewer could show anything: a viewer already listens on ``port`` (on this
    machine, or forwarded to it), or this is not a Linux box without a display (where the viewer
    would start, fail to open a window and leave the run talking to nobody)."""
    if not sys.platform.startswith("linux") or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return True
    with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.2):
        return True
    return False


def _viewer_executable() -> str | None:
    """The ``rerun`` viewer to spawn: the one on PATH, else the one rerun-sdk installed beside this
    Python (a virtual environment's ``bin/``, not on PATH when vo-infer is run by its full path);
    None: let rerun search (and say it found none)."""
    return shutil.which("rerun") or shutil.which("rerun", path=os.path.dirname(sys.executable))


def _close(rec: Any, saving: bool) -> None:
    """Flush ``rec`` and close its sinks (a file sink gets its footer). A file is waited for; a
    spawned viewer alone for :data:`VIEWER_FLUSH_S` at most, and one that has gone away (closed
    by the user) does not fail the run."""
    if saving:
        rec.flush()
    else:
        try:
            rec.flush(timeout_sec=VIEWER_FLUSH_S)
        except Exception as exc:  # rerun raises its own error types for a timed-out flush
            logger.warning("the viewer did not take the last frames: %s", exc)
    rec.disconnect()
