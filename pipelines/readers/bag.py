"""ROS bags: ROS 1 ``.bag`` and ROS 2 (``.db3`` sqlite3, ``.mcap``) through :mod:`rosbags` (pure Python).

One image topic (``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage``) is the sequence; the
``CameraInfo`` in its namespace (``/cam/image_raw`` ↔ ``/cam/camera_info``) gives the camera.
"""

from __future__ import annotations

import difflib
import logging
import os
import struct
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.typesys import Stores, get_typestore

from pairvo.core.config import closest
from pairvo.core.errors import FrameReadError, InputError

from .base import CameraIntrinsics, SequenceReader
from .common import (
    Calibration,
    IntrinsicsLike,
    check_increasing,
    distortion_values,
)
from .lens import Lens, given_camera
from .tum import CAMERA_OPTIONS

logger = logging.getLogger("pairvo.readers")

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
#: what a bag file's name ends with: ROS 1, ROS 2 sqlite3, ROS 2 mcap
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
NOT_A_BAG = (
    "not a ROS bag: expected a ROS 1 .bag file, a ROS 2 .db3 or .mcap file, or a ROS 2 bag folder (metadata.yaml)"
)
#: raw ``sensor_msgs/Image`` encodings read: (channels, bytes per channel, OpenCV conversion to gray)
RAW_ENCODINGS: dict[str, tuple[int, int, int | None]] = {
    "mono8": (1, 1, None),
    "8uc1": (1, 1, None),
    "bgr8": (3, 1, cv2.COLOR_BGR2GRAY),
    "rgb8": (3, 1, cv2.COLOR_RGB2GRAY),
    "bgra8": (4, 1, cv2.COLOR_BGRA2GRAY),
    "rgba8": (4, 1, cv2.COLOR_RGBA2GRAY),
    "mono16": (1, 2, None),
}
#: what a ``CompressedImage``'s ``format`` must name (``"jpeg"``, ``"png"``, ``"bgr8; jpeg compressed bgr8"``)
COMPRESSED_FORMATS = ("jpeg", "jpg", "png")
ENCODINGS = "mono8, bgr8, rgb8, bgra8, rgba8, mono16, or CompressedImage jpeg/png"
#: what the library raises for a damaged or foreign file (its storage backends have their own types)
_BAG_ERRORS = (AnyReaderError, Ros1ReaderError, Ros2ReaderError, OSError, ValueError, KeyError, EOFError, struct.error)


def bag_files(path: Path) -> list[Path]:
    """What :class:`~rosbags.highlevel.AnyReader` opens for ``path``: a ``.bag``/``.db3``/``.mcap``
    file itself, a ROS 2 bag folder (``metadata.yaml``) itself, or the ``.bag`` files of a folder of
    ROS 1 bags (a split recording, read as one); InputError naming ``path`` for anything else."""
    if path.is_file():
        if path.suffix.lower() not in BAG_SUFFIXES:
            raise InputError(path, NOT_A_BAG)
        return [path]
    if (path / "metadata.yaml").is_file():
        return [path]
    ros1 = sorted(p for p in path.glob("*.bag") if p.is_file())
    if not ros1:
        raise InputError(path, NOT_A_BAG)
    return ros1


@dataclass(frozen=True)
class _Scan:
    """What opening a bag learns of one image topic (see :class:`BagReader`): the topic, its
    frames' log times and header stamps (N,) ns, the frame size a raw topic says (None:
    compressed), and the CameraInfo's camera and image size (None, (0, 0): none read)."""

    topic: str
    log_ns: np.ndarray
    header_ns: np.ndarray
    size: tuple[int, int] | None
    info: Calibration | None
    info_size: tuple[int, int]


#: bags scanned in this process, the last few (an extraction worker opens one bag per chunk)
_SCANS: OrderedDict[tuple, _Scan] = OrderedDict()
_SCANS_KEPT = 8


def _signature(paths: list[Path]) -> tuple:
    """Name, size and modification time of every file of the bag: a rewritten bag is scanned again."""
    files = [f for p in paths for f in (sorted(p.iterdir()) if p.is_dir() else [p]) if f.is_file()]
    return tuple((str(f), (st := f.stat()).st_size, st.st_mtime_ns) for f in files)


def _stamp_ns(msg: Any) -> int:
    """A message's ``header.stamp`` in nanoseconds (0: not set)."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _field(msg: Any, name: str) -> Any:
    """A CameraInfo field by its ROS 2 name (``k``, ``d``, ``p``); ROS 1 definitions spell it ``K``."""
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.upper())


def _on(bag: AnyReader, topic: str) -> list[Any]:
    """The connections of ``topic`` in the open ``bag`` (a connection belongs to the reader that
    opened it: one reopened bag has new ones)."""
    return [c for c in bag.connections if c.topic == topic]


def _ranked(name: str, topics: list[str]) -> list[str]:
    """``topics``, the most like ``name`` first."""
    return sorted(topics, key=lambda t: -difflib.SequenceMatcher(None, name, t).ratio())


class BagReader(SequenceReader):
    """The frames of one image topic of a ROS bag, as (H, W) uint8 grayscale.

    ``path``: a ROS 1 ``.bag``, a ROS 2 ``.db3``/``.mcap`` file or bag folder (:func:`bag_files`).
    ``topic``: the ``sensor_msgs/Image`` or ``CompressedImage`` topic; needed when the bag holds
    more than one. Raw encodings :data:`RAW_ENCODINGS` and jpeg/png compressed frames are read;
    16-bit ones (mono16, a 16-bit png) are brought to 8 bit by one right shift for the whole
    sequence, set by the first frame (:meth:`_eight_bit`).

    Timestamps are the messages' header stamps in seconds; when some message has none (zero) the
    bag's log times are used for all, since mixing the two clocks would make nonsense intervals.
    They must increase strictly. There is no ground truth (:attr:`poses` is None).

    The camera, first found wins: ``intrinsics`` (CameraIntrinsics, taken as it is; a
    :class:`~pairvo.pipelines.readers.common.Calibration`, as from ``--fx ..`` or ``--calib``;
    or a calibration file) or the first ``CameraInfo`` of the topic's namespace (``K``, with the
    ``plumb_bob`` distortion ``D``; ``P`` for a rectified ``image_rect*`` topic, which has no
    distortion left). Either is checked on the image (:func:`pairvo.core.limits.check_camera_matrix`).
    Lens distortion is undone in :meth:`read_image` as :class:`~pairvo.pipelines.readers.TumReader`
    does it (``cv2.getOptimalNewCameraMatrix(alpha=0)``, one ``cv2.remap`` per frame).

    Memory: construction reads the topic once (each message deserialized to check its encoding and
    take its stamp, then dropped) and keeps only each frame's log time and its rank among frames of
    the same log time (16 bytes a frame), so a long recording never sits in memory. Frames are
    re-read by log time on demand (:meth:`read_image`): sequential reads continue one open message
    stream; any other index restarts the stream at that frame's log time (the bag indexes by time).
    The scan of the last few bags opened in the process is kept (keyed by their files' size and
    modification time), so reopening one, as every extraction chunk does, does not read it again.
    """

    kind = "bag"

    def __init__(
        self,
        path: str | os.PathLike,
        topic: str | None = None,
        intrinsics: IntrinsicsLike | Calibration | None = None,
        undistort: bool = True,
    ):
        path = Path(path)
        if not path.exists():
            raise InputError(path, "bag does not exist")
        self._paths = bag_files(path)
        super().__init__(path, path.stem if path.is_file() else path.resolve().name)
        self._bag: AnyReader | None = None
        self._cursor: Iterator[tuple[Any, int, bytes]] | None = None
        self._next = 0  # the frame the open cursor gives next
        self._shift: int | None = None  # 16-bit frames: the right shift to 8 bit (set by the first frame)
        key = (str(path), _signature(self._paths), topic, intrinsics is None)
        scan = _SCANS.get(key)
        if scan is None:
            scan = _SCANS[key] = self._scan(topic, with_camera=intrinsics is None)
            while len(_SCANS) > _SCANS_KEPT:
                _SCANS.popitem(last=False)
        _SCANS.move_to_end(key)
        self.topic, self._size, self._info, self._info_size = scan.topic, scan.size, scan.info, scan.info_size
        log_ns, header_ns = scan.log_ns, scan.header_ns
        self._log_ns = log_ns
        _, first = np.unique(log_ns, return_index=True)
        self._rank = np.arange(len(log_ns)) - first[np.searchsorted(log_ns[first], log_ns)]
        self._timestamps = self._seconds(log_ns, header_ns)
        self._poses = None
        self._lens = Lens(*self._find_camera(intrinsics, self._info), undistort)
        self._intrinsics: CameraIntrinsics | None = None

    # -- opening -------------------------------------------------------------------------------

    def _open_bag(self) -> AnyReader:
        """The open AnyReader (opened once; :meth:`close` closes it), or InputError: not a bag."""
        if self._bag is None:
            # ROS 2 bags before Iron store no message definitions: the standard ones are assumed
            bag = AnyReader(self._paths, default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            try:
                bag.open()
            except _BAG_ERRORS as exc:
                raise InputError(
                    self.root, f"cannot be read as a ROS bag (damaged, truncated, or not a bag): {exc}"
                ) from None
            self._bag = bag
        return self._bag

    def _scan(self, topic: str | None, with_camera: bool) -> _Scan:
        """One pass over the bag (see the class); ``with_camera``: read the CameraInfo too (the
        user's camera wins: without one)."""
        bag = self._open_bag()
        try:
            topics = {name: info.msgtype for name, info in bag.topics.items()}
            self.topic = self._pick_topic(topics, topic)
            log_ns, header_ns, size = self._index(bag)
            info, info_size = self._camera_info(bag, topics) if with_camera else (None, (0, 0))
        except _BAG_ERRORS as exc:
            raise InputError(self.root, f"cannot read the bag (damaged or truncated?): {exc}") from None
        finally:
            self.close()
        log_ns.setflags(write=False)  # shared by the readers of one bag (the scan is kept)
        header_ns.setflags(write=False)
        return _Scan(self.topic, log_ns, header_ns, size, info, info_size)

    def _pick_topic(self, topics: dict[str, str | None], topic: str | None) -> str:
        """The image topic to read: ``topic``, or the bag's only one; InputError naming the image
        topics (the closest to ``topic`` first) otherwise."""
        images = sorted(t for t, kind in topics.items() if kind in (IMAGE, COMPRESSED))
        if not images:
            held = ", ".join(f"{t} ({k})" for t, k in sorted(topics.items())) or "none"
            raise InputError(self.root, f"no image topics (sensor_msgs/Image or CompressedImage); topics: {held}")
        if topic is None:
            if len(images) > 1:
                raise InputError(self.root, f"{len(images)} image topics: pass --topic, one of: {', '.join(images)}")
            return images[0]
        if topic in images:
            return topic
        if topic in topics:
            what = f"--topic {topic} is a {topics[topic]}, not an image topic"
        else:
            what = f"no topic {topic!r}{closest(topic, images)}"
        raise InputError(self.root, f"{what}; image topics: {', '.join(_ranked(topic, images))}")

    def _index(self, bag: AnyReader) -> tuple[np.ndarray, np.ndarray, tuple[int, int] | None]:
        """One pass over the topic → (log times (N,) ns, header stamps (N,) ns, (width, height) of
        a raw topic or None for a compressed one); InputError for an empty topic or a frame whose
        encoding is not read (naming the topic and the encoding)."""
        log_ns: list[int] = []
        header_ns: list[int] = []
        size: tuple[int, int] | None = None
        for conn, t, raw in bag.messages(_on(bag, self.topic)):
            msg: Any = bag.deserialize(raw, conn.msgtype)  # a typestore dataclass of the bag's own types
            if conn.msgtype == IMAGE:
                enc = str(msg.encoding)
                if enc.lower() not in RAW_ENCODINGS:
                    what = f"topic {self.topic}: unsupported image encoding {enc!r} (frame {len(log_ns)})"
                    raise InputError(self.root, f"{what}; expected {ENCODINGS}")
                size = size or (int(msg.width), int(msg.height))
            else:
                fmt = str(msg.format).lower()
                if "compresseddepth" in fmt or (fmt and not any(f in fmt for f in COMPRESSED_FORMATS)):
                    what = f"topic {self.topic}: unsupported compressed format {msg.format!r} (frame {len(log_ns)})"
                    raise InputError(self.root, f"{what}; expected {ENCODINGS}")
            log_ns.append(t)
            header_ns.append(_stamp_ns(msg))
        if not log_ns:
            raise InputError(self.root, f"topic {self.topic} holds no messages")
        return np.array(log_ns, dtype=np.int64), np.array(header_ns, dtype=np.int64), size

    def _seconds(self, log_ns: np.ndarray, header_ns: np.ndarray) -> np.ndarray:
        """The frame times in seconds (see the class), checked strictly increasing."""
        stamps, what = header_ns, "header stamps"
        if not np.all(header_ns > 0):
            logger.info("%s %s: some header stamps are zero: using the bag's log times", self.root, self.topic)
            stamps, what = log_ns, "log times"
        try:
            check_increasing(stamps, self.root)
        except InputError as exc:
            raise InputError(self.root, f"topic {self.topic}: {what} (ns) must increase: {exc.what}") from None
        return stamps * 1e-9

    def _camera_info(self, bag: AnyReader, topics: dict[str, str | None]) -> tuple[Calibration | None, tuple[int, int]]:
        """The camera of the first CameraInfo in the topic's namespace and the image size it says
        ((0, 0): none said), or (None, (0, 0)) when there is none."""
        info_topic = f"{self.topic.rsplit('/', 1)[0]}/camera_info"
        if topics.get(info_topic) != CAMERA_INFO:
            return None, (0, 0)
        first = next(iter(bag.messages(_on(bag, info_topic))), None)
        if first is None:
            return None, (0, 0)
        msg: Any = bag.deserialize(first[2], first[0].msgtype)
        origin = f"{self.root} (CameraInfo {info_topic})"
        rectified = self.topic.rsplit("/", 1)[-1].startswith("image_rect")
        if rectified:  # image_proc's rectified frames: their camera is P, nothing left to undo
            K, dist = np.asarray(_field(msg, "p"), dtype=np.float64).reshape(3, 4)[:, :3], np.zeros(0)
            origin = f"{self.root} (CameraInfo {info_topic}, P of the rectified topic)"
        else:
            K = np.asarray(_field(msg, "k"), dtype=np.float64).reshape(3, 3)
            dist = self._plumb_bob(msg, origin)
        if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0):
            raise InputError(
                origin, f"no calibration (fx={K[0, 0]:g} fy={K[1, 1]:g}: an uncalibrated camera); pass {CAMERA_OPTIONS}"
            )
        return Calibration(K, origin, dist), (int(msg.width), int(msg.height))

    @staticmethod
    def _plumb_bob(msg: Any, origin: str) -> np.ndarray:
        """CameraInfo ``D`` as OpenCV's k1 k2 p1 p2 [k3] ((0,): none); InputError for a model
        whose coefficients OpenCV's five cannot say."""
        d = np.asarray(_field(msg, "d"), dtype=np.float64).ravel()
        if not np.any(d):
            return np.zeros(0)
        model = str(msg.distortion_model)
        # rational_polynomial with k4..k6 zero is plumb_bob
        if model in ("plumb_bob", "rational_polynomial") and d.size >= 4 and not np.any(d[5:]):
            return distortion_values(d[:5], origin)
        raise InputError(
            origin,
            f"distortion model {model!r} with {d.size} coefficients is not read (plumb_bob k1 k2 p1 p2 k3 is); "
            f"pass {CAMERA_OPTIONS} for the frames",
        )

    def _find_camera(
        self, given: IntrinsicsLike | Calibration | None, info: Calibration | None
    ) -> tuple[CameraIntrinsics | Calibration, bool]:
        """The camera (see the class) and whether to check it against the image (all but ready intrinsics)."""
        camera = given_camera(given)
        if camera is not None:
            return camera
        if info is None:
            info_topic = f"{self.topic.rsplit('/', 1)[0]}/camera_info"
            raise InputError(
                self.root,
                f"no intrinsics: topic {self.topic} has no CameraInfo on {info_topic}; pass {CAMERA_OPTIONS}",
            )
        return info, True

    # -- the camera ----------------------------------------------------------------------------

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The pinhole camera of the frames :meth:`read_image` gives (undistorted ones' when the
        camera has distortion)."""
        if self._intrinsics is None:
            self._intrinsics = self._frame_intrinsics()
        return self._intrinsics

    def _frame_size(self) -> tuple[int, int]:
        """(width, height) of the frames: a raw topic's message says it; a compressed one's first frame is decoded."""
        if self._size is None:
            img = self._decoded(0)
            self._size = (img.shape[1], img.shape[0])
        return self._size

    def _frame_intrinsics(self) -> CameraIntrinsics:
        cam = self._lens.camera
        if isinstance(cam, CameraIntrinsics):
            return cam
        width, height = self._frame_size()
        info_w, info_h = self._info_size
        if cam is self._info and info_w and info_h and (info_w, info_h) != (width, height):
            raise InputError(cam.origin, f"is for {info_w}x{info_h} images, the frames are {width}x{height}")
        return self._lens.intrinsics(width, height)

    @property
    def intrinsics_from(self) -> str:
        """Where the camera came from and what was undone, as the run record says it."""
        return self._lens.describe(self.intrinsics if self._lens.undistort else None)

    # -- frames --------------------------------------------------------------------------------

    def read_image(self, index: int) -> np.ndarray:
        """Frame ``index`` as (H, W) uint8 gray, undistorted when the camera has distortion;
        :class:`FrameReadError` naming the frame when it cannot be read or decoded."""
        img = self._decoded(index)
        # self.intrinsics builds the undistortion maps, once per sequence
        return self._lens.apply(img, self.intrinsics) if self._lens.undistort else img

    def _decoded(self, index: int) -> np.ndarray:
        """Frame ``index`` decoded to (H, W) uint8 gray, as the bag holds it."""
        img = self._frame(index)
        return self._eight_bit(img, index) if img.dtype == np.uint16 else img

    def _eight_bit(self, img16: np.ndarray, index: int) -> np.ndarray:
        """A 16-bit frame ``index`` as uint8: shifted right by the bits the first frame uses above
        8 (a 12-bit sensor's >> 4; full 16-bit data's >> 8, as OpenCV reads a 16-bit png), one shift
        for the sequence so every frame has the same gain (a per-frame stretch would make the
        brightness flicker); a brighter pixel later saturates at 255."""
        if self._shift is None:
            try:
                first = img16 if index == 0 else self._frame(0)
            except FrameReadError:
                first = img16
            self._shift = max(int(first.max()).bit_length() - 8, 0)
        return np.minimum(img16 >> self._shift, 255).astype(np.uint8)

    def _frame(self, index: int) -> np.ndarray:
        """Frame ``index`` decoded to (H, W) gray, uint8 or uint16 as the bag holds it."""
        where = self.frame_name(index)
        try:
            conn, raw = self._message(index)
            msg = self._open_bag().deserialize(raw, conn.msgtype)
        except _BAG_ERRORS as exc:
            self._cursor = None  # position unknown now: restart at the next call
            raise FrameReadError(where, f"message cannot be read ({exc})") from None
        return decode_compressed(msg, where) if conn.msgtype == COMPRESSED else decode_raw(msg, where)

    def _message(self, index: int) -> tuple[Any, bytes]:
        """(connection, raw bytes) of frame ``index``: from the open stream when it is the next
        frame, else from a stream restarted at its log time (past the frames of the same time before it)."""
        if not 0 <= index < len(self):
            raise IndexError(f"frame {index} out of range for a sequence of {len(self)} frames")
        t = int(self._log_ns[index])
        if self._cursor is None or self._next != index:
            bag = self._open_bag()
            self._cursor = iter(bag.messages(_on(bag, self.topic), start=t))
            for _ in range(int(self._rank[index])):
                next(self._cursor, None)
        item = next(self._cursor, None)
        if item is None or item[1] != t:  # the bag changed since it was indexed
            self._cursor = None
            raise FrameReadError(self.frame_name(index), "message is no longer in the bag (was it rewritten?)")
        self._next = index + 1
        return item[0], item[2]

    def frame_name(self, index: int) -> str:
        return f"{self.root} ({self.topic}, frame {index})"

    def input_files(self) -> list[Path | None]:
        inside = [p for p in self.root.iterdir() if p.is_file()] if self.root.is_dir() else []
        return [self.root, *(p for p in self._paths if p != self.root), *inside, self._lens.input_file()]

    def close(self) -> None:
        """Close the bag (a later :meth:`read_image` reopens it)."""
        bag = getattr(self, "_bag", None)  # None too before __init__ got that far
        self._cursor = None
        if bag is not None:
            self._bag = None
            try:
                bag.close()
            except _BAG_ERRORS:
                pass

    def __del__(self):
        self.close()

    def __getstate__(self) -> dict:
        """What a copy in another process needs: everything but the open bag and stream."""
        state = dict(self.__dict__)
        state["_bag"], state["_cursor"], state["_next"] = None, None, 0
        return state


def decode_raw(msg: Any, where: str) -> np.ndarray:
    """A ``sensor_msgs/Image`` of an encoding in :data:`RAW_ENCODINGS` → (H, W) gray, uint8 (uint16
    for mono16), a copy; :class:`FrameReadError` naming ``where`` when its data does not hold the image its
    header describes."""
    enc = str(msg.encoding).lower()
    if enc not in RAW_ENCODINGS:  # checked when the bag was indexed; a rewritten bag may differ
        raise FrameReadError(where, f"unsupported image encoding {msg.encoding!r}; expected {ENCODINGS}")
    channels, depth, to_gray = RAW_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).ravel()
    row = w * channels * depth
    if h <= 0 or w <= 0 or step < row or data.size < step * h:
        raise FrameReadError(
            where, f"{msg.encoding} image {w}x{h} (step {step}) needs {step * h} bytes, the message holds {data.size}"
        )
    rows = data[: step * h].reshape(h, step)[:, :row]
    if depth == 2:
        return np.ascontiguousarray(rows).view(">u2" if msg.is_bigendian else "<u2").reshape(h, w).astype(np.uint16)
    if to_gray is None:
        return np.array(rows)
    return cv2.cvtColor(np.ascontiguousarray(rows).reshape(h, w, channels), to_gray)


def decode_compressed(msg: Any, where: str) -> np.ndarray:
    """A jpeg or png ``sensor_msgs/CompressedImage`` → (H, W) gray, uint8 (uint16 for a 16-bit
    png); :class:`FrameReadError` naming ``where`` when it cannot be decoded."""
    data = np.asarray(msg.data, dtype=np.uint8).ravel()
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH) if data.size else None
    if img is None or img.dtype not in (np.uint8, np.uint16):
        raise FrameReadError(where, f"{msg.format or 'compressed'} image cannot be decoded (unreadable or truncated)")
    return img
