"""One streaming path: a model and a source made ready to stream, and the frames pushed through it.

``vo-infer`` (:func:`pairvo.pipelines.infer.infer`), the shipping stage's real-clip scores
(:func:`pairvo.pipelines.corpus.ship.stream_real_clip`) and the benchmarks all open a stream here, so they
resize, thread and set the camera height alike, and step a :class:`~pairvo.models.session.VOSession`
over :func:`frames`: the same frames give the same trajectory whichever job runs them.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from pairvo.core.limits import CameraHeight, check_camera_matrix, choose_camera_height
from pairvo.core.timing import StageClock, timed
from pairvo.models.session import VOModel, VOSession, is_unit_scale
from pairvo.models.stepper import Backend, MotionStepper
from pairvo.pipelines.readers import ResizedReader, SequenceReader, open_input


@dataclass
class Stream:
    """A source opened for a model: ``reader`` as the session sees it (resized by ``scale`` to
    the model's frames), ``session`` ready for its first frame, ``height`` the camera height
    chosen (and where from)."""

    vo: VOModel
    reader: SequenceReader
    session: VOSession
    height: CameraHeight
    scale: float


def open_stream(
    model: VOModel | str | os.PathLike | MotionStepper | None,
    source: str | os.PathLike | SequenceReader,
    backend: Backend | str | None = None,
    preset: str | os.PathLike | None = None,
    threads: int | None = 1,
    camera_height_m: float | None = None,
    scale: float | None = None,
    clock: StageClock | None = None,
) -> Stream:
    """``model`` (a loaded :class:`~pairvo.models.session.VOModel`, or what :meth:`VOModel.load` takes
    with ``backend``, ``preset``, ``threads``) and ``source`` (a reader or what
    :func:`~pairvo.pipelines.readers.open_input` takes) → a :class:`Stream`.

    The camera matrix is checked; the camera height is ``camera_height_m``, else the source's own,
    else KITTI's (:func:`pairvo.core.limits.choose_camera_height`); frames are resized by ``scale``, else
    towards the model's training width (:meth:`VOModel.frame_scale`); ``threads`` sets OpenCV's
    (None: the process's settings stay); ``clock`` times the session's stages."""
    vo = model if isinstance(model, VOModel) else VOModel.load(model, backend, preset, threads)
    reader = source if isinstance(source, SequenceReader) else open_input(source)
    K = reader.intrinsics
    check_camera_matrix(K.fx, K.fy, K.cx, K.cy, K.width, K.height, f"{reader.root} (its calibration)")
    height = choose_camera_height(camera_height_m, reader.camera_height_m, reader.root)
    used = vo.frame_scale(K.width, K.height, scale, reader.root)
    if not is_unit_scale(used):
        reader = ResizedReader(reader, used)
    if threads is not None:
        cv2.setNumThreads(int(threads))
    return Stream(vo, reader, VOSession(vo, reader.intrinsics.K, height.metres, clock=clock), height, used)


def frames(
    reader: SequenceReader, n: int | None = None, clock: StageClock | None = None
) -> Iterator[tuple[np.ndarray | None, float, str | None, bool]]:
    """The first ``n`` frames of ``reader`` (None: all) as :meth:`VOSession.run` takes them:
    ``(image or None, timestamp, why it could not be read, whether it has another size)``, each
    decoded when asked for (timed as ``decode`` on ``clock``)."""
    count = len(reader) if n is None else min(len(reader), int(n))
    for i in range(count):
        with timed(clock, "decode"):
            image, error, odd_size = reader.try_read_image(i)
        yield image, float(reader.timestamps[i]), error, odd_size
