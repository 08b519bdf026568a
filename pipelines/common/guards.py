"""Guards every pairvo command shares, so each refuses bad input the same way.

- numeric options checked at parse time (argparse ``type=`` callables: the reason is in the error);
- every file a command writes is checked before anything is written: not one of the inputs, not a
  device, FIFO, socket or folder under a file's name, in a writable folder; a streamed output is
  locked, so a second run writing the same file is refused;
- worker processes die with their parent, and SIGTERM / SIGHUP stop a job like Ctrl-C does;
- folders are removed only when they carry pairvo's own marker.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import dataclasses
import errno
import fcntl
import json
import math
import os
import signal
import stat
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from pairvo.core import atomic
from pairvo.core.errors import InputError, Interrupted
from pairvo.core.limits import (  # noqa: F401  (MIN_FRAME_SIDE: the readers' size check, re-exported)
    MAX_FPS,
    MAX_SCALE,
    MAX_THREADS,
    MIN_FPS,
    MIN_FRAME_SIDE,
    check_camera_height,
    max_threads,
)

# ---------------------------------------------------------------------------------------------- numbers


def _number(text: str, kind: type) -> Any:
    try:
        value = kind(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(
            f"expected {'an integer' if kind is int else 'a number'}, got {text!r}"
        ) from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def int_at_least(low: int, why: str = "", high: int | None = None, why_high: str = "") -> Callable[[str], int]:
    """argparse type: an integer >= ``low`` (and <= ``high``); ``why``, ``why_high`` are added to
    the refusals."""

    def parse(text: str) -> int:
        value = _number(text, int)
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}{f' ({why})' if why else ''}, got {text!r}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(
                f"expected at most {high}{f' ({why_high})' if why_high else ''}, got {text!r}"
            )
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


def float_in(low: float, high: float = math.inf, *, low_open: bool = True, why: str = "") -> Callable[[str], float]:
    """argparse type: a finite number in ``(low, high]`` (``[low, high]`` with ``low_open=False``);
    ``why`` explains the upper bound."""

    def parse(text: str) -> float:
        value = _number(text, float)
        if value < low or (low_open and value == low):
            raise argparse.ArgumentTypeError(
                f"expected a finite number {'>' if low_open else '>='} {low:g}, got {text!r}"
            )
        if value > high:
            raise argparse.ArgumentTypeError(f"expected at most {high:g}{f' ({why})' if why else ''}, got {text!r}")
        return value

    parse.__name__ = "number"
    return parse


#: argparse types used across the commands
positive_int = int_at_least(1)
nonnegative_int = int_at_least(0)
positive_float = float_in(0.0)
nonnegative_float = float_in(0.0, low_open=False)
finite_float = float_in(-math.inf, low_open=False)
scale = float_in(0.0, MAX_SCALE, why="upscaling beyond 4x adds no detail and multiplies the work")
fps = float_in(MIN_FPS, MAX_FPS, low_open=False, why="frames per second")


def count_per_core(what: str) -> Callable[[str], int]:
    """argparse type: a count of ``what`` (threads, worker processes) from 1 to
    :func:`pairvo.core.limits.max_threads` (four per core, at most 256): far more than there are cores
    only runs out of memory creating them (``libgomp: Out of memory``)."""
    at_least_one = int_at_least(1, f"one or more {what}")

    def parse(text: str) -> int:
        value = at_least_one(text)
        bound = max_threads()
        if value > bound:
            raise argparse.ArgumentTypeError(
                f"expected at most {bound} {what} (four per core of this machine's {os.cpu_count() or 1}, "
                f"at most {MAX_THREADS}), got {text!r}"
            )
        return value

    parse.__name__ = f"number of {what}"
    return parse


threads = count_per_core("threads")
workers = count_per_core("worker processes")


def camera_height_m(text: str) -> float:
    """argparse type: a camera height in metres, within :data:`pairvo.core.limits.CAMERA_HEIGHT_RANGE`."""
    value = _number(text, float)
    try:
        return check_camera_height(value)
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.what) from None


def check_scaled_size(width: int, height: int, factor: float, where: Any = None) -> tuple[int, int]:
    """The frame size after resizing ``width``×``height`` by ``factor``, or InputError when too small."""
    w, h = round(width * factor), round(height * factor)
    if min(w, h) < MIN_FRAME_SIDE:
        raise InputError(
            where,
            f"--scale {factor:g} makes {width}x{height} frames {w}x{h}: at least "
            f"{MIN_FRAME_SIDE} px a side are needed to find features",
        )
    return w, h


# ---------------------------------------------------------------------------------------------- outputs


def output_file(text: str) -> Path:
    """argparse type: a file to write. A path ending in ``/`` names a folder, which ``Path`` would
    silently drop (``--out runs/`` wrote a file named ``runs``): refused, asking for a file name."""
    if text.endswith(("/", os.sep)):
        raise argparse.ArgumentTypeError(
            f"{text!r} ends with '/', which names a folder; this output is a file: give a file path (e.g. {text}NAME)"
        )
    return Path(text)


def _identity(path: str | os.PathLike) -> tuple[int, int] | None:
    try:
        st = os.stat(path)  # follows symlinks
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def refuse_output_among_inputs(
    output: str | os.PathLike | None, inputs: Iterable[str | os.PathLike | None], option: str = "--out"
) -> None:
    """Raise InputError when ``output`` is one of ``inputs`` (symlinks followed, hard links too).

    A path that does not exist yet cannot be an input. Inputs are files or folders; an output
    equal to an input folder is refused as well (it would write into, or over, the input).
    """
    if output is None:
        return
    ident = _identity(output)
    if ident is None:
        return
    for inp in inputs:
        if inp is not None and _identity(inp) == ident:
            same = "" if os.path.realpath(output) == os.path.realpath(inp) else f" (it is {inp})"
            raise InputError(
                output,
                f"{option} is one of the inputs{same}; writing it would destroy that input: choose another output path",
            )


@dataclasses.dataclass(frozen=True)
class Output:
    """One path a command writes: ``option`` is how the user named it (``--out``, ``the run record
    <out>.json``); ``folder``: the output is a folder (files are written inside it)."""

    path: Path
    option: str = "--out"
    folder: bool = False


def _nearest_existing(path: Path) -> Path:
    path = Path(os.path.abspath(path))
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


def _refuse_unwritable(folder: Path, output: Path, option: str) -> None:
    """InputError unless files can be created in ``folder`` (checked up front, not after the run)."""
    if os.access(folder, os.W_OK | os.X_OK):
        return
    try:
        read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        read_only = False
    why = "is on a read-only file system" if read_only else "is not writable (permission denied)"
    raise InputError(output, f"{option} cannot be written: {folder} {why}")


def check_output_path(path: str | os.PathLike, option: str = "--out", folder: bool = False) -> Path:
    """Refuse, before anything is written, an output pairvo cannot write safely; returns the path.

    A file output must be a regular file or not exist yet: a folder, a device, a FIFO or a socket
    is refused (outputs are written to a temporary file and renamed, which would replace it; pairvo
    never writes to a device or a pipe). A folder output must be a folder or not exist yet. The
    folder the output goes in, or the nearest existing one above it, must be writable.
    """
    path = Path(path)
    try:
        found = atomic.existing_kind(path)
    except OSError as exc:  # a symlink loop, a folder that cannot be searched, …
        raise InputError(path, f"{option} cannot be used: {exc.strerror}") from None
    if found is None:
        above = _nearest_existing(path.parent)
        if not above.exists():
            raise InputError(path, f"{option} cannot be created: {above} is a dangling symlink")
        if not above.is_dir():
            kind = atomic.path_kind(os.stat(above).st_mode)
            raise InputError(path, f"{option} cannot be created: {above} is {kind}, not a folder")
        _refuse_unwritable(above, path, option)
        return path
    mode, kind = found
    if folder and not stat.S_ISDIR(mode):
        raise InputError(path, f"{option} is {kind}, not a folder: this output is a folder, give a folder path")
    if not folder and stat.S_ISDIR(mode):
        raise InputError(path, f"{option} is a folder: this output is a file, give a file path (e.g. {path}/NAME)")
    if not folder and not stat.S_ISREG(mode):
        raise InputError(
            path,
            f"{option} is {kind}, not a regular file: pairvo never writes to devices, pipes or sockets "
            "(an output is a temporary file renamed over its path, which would replace it); give a file path",
        )
    _refuse_unwritable(path if folder else Path(os.path.abspath(path)).parent, path, option)
    return path


def check_outputs(outputs: Iterable[Output], inputs: Iterable[str | os.PathLike | None] = ()) -> None:
    """Refuse up front every output of a command that is one of its ``inputs``, that is another of
    its outputs (two options naming one file: the second write would replace the first), or that it
    cannot write safely (:func:`check_output_path`); a command lists all it writes, side files included."""
    inputs = list(inputs)
    seen: dict[str, Output] = {}
    for out in outputs:
        here = os.path.abspath(out.path)
        if here in seen:
            raise InputError(
                out.path, f"{out.option} is also {seen[here].option}: give each output its own path (e.g. run.rrd)"
            )
        seen[here] = out
        refuse_output_among_inputs(out.path, inputs, out.option)
        check_output_path(out.path, out.option, out.folder)


def _lock_holder(fd: int) -> int | None:
    """The pid holding a lock on ``fd``'s file, from /proc/locks (Linux); None where unknown."""
    st = os.fstat(fd)
    where = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/locks").read_text().splitlines():
            fields = line.split()
            if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == where:
                return int(fields[4])
    return None


def open_locked(partial: Path, path: Path, what: str) -> int:
    """Open ``partial`` for writing, exclusively locked, WITHOUT truncating it first: another run
    writing the same output is refused, its file untouched."""
    for _ in range(10):
        # O_NONBLOCK: a FIFO put there meanwhile must not hang the open (it is refused below)
        try:
            fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_NONBLOCK, 0o666)
        except OSError as exc:
            if exc.errno != errno.ENXIO:  # ENXIO: a FIFO without a reader
                raise
            raise InputError(partial, "is a FIFO (named pipe), not a regular file") from None
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise InputError(partial, f"is {atomic.path_kind(os.fstat(fd).st_mode)}, not a regular file")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = _lock_holder(fd)
                raise InputError(
                    path,
                    f"another run{f' (pid {pid})' if pid else ''} is writing this output (its {what} go to "
                    f"{partial}); wait for it to finish, or choose another output path",
                ) from None
            # a lock on a file another run has just renamed onto PATH is no lock on PATH.partial
            if _identity(partial) == (os.fstat(fd).st_dev, os.fstat(fd).st_ino):
                fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)
    raise InputError(path, f"{partial} keeps being replaced: is another run writing this output?")


def partial_path(path: str | os.PathLike) -> Path:
    """Where :func:`partial_output` streams ``path`` while it grows: ``PATH.partial``."""
    return Path(path).with_name(Path(path).name + ".partial")


@contextlib.contextmanager
def partial_output(path: str | os.PathLike, what: str = "lines") -> Iterator[Any]:
    """Stream text into ``PATH.partial`` (readable while it grows); rename it to ``PATH`` on success.

    The partial file is locked for the whole run (``flock``), the final rename included, so a
    second run with the same ``PATH`` is refused at once without touching it, and whatever the
    caller writes beside ``PATH`` inside the block (a run record) is this run's as well. On any
    error or interruption the partial file is kept, ``PATH`` (an earlier complete output, say) is
    left as it was, and a note saying so is added to the exception; an OSError that names no file
    (a full disk) names the partial file.
    """
    path = Path(path)
    partial = partial_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fh = open(open_locked(partial, path, what), "w", encoding="utf-8")
    try:
        fh.truncate(0)
        yield fh
        fh.flush()
        atomic.refuse_replacing(path)  # never renamed over a device, FIFO or folder put there meanwhile
        os.replace(partial, path)
    except BaseException as exc:
        if isinstance(exc, OSError) and exc.errno is not None and exc.filename is None:
            exc.filename = str(partial)
        with contextlib.suppress(OSError):  # a full disk fails the close's flush again
            fh.close()
        before = "; an earlier complete one is unchanged" if path.exists() else ""
        exc.add_note(f"the {what} written so far are in {partial}{before}")
        raise
    finally:
        with contextlib.suppress(OSError):
            fh.close()  # releases the lock, after the rename


# ---------------------------------------------------------------------------------------------- models

#: the files of a run folder (train-lstm) or a shipped model's folder that are the model: inputs
#: no output may replace (an output written beside them, under a new name, is fine)
MODEL_FOLDER_FILES = ("model.pt", "model.onnx", "card.json", "summary.json", "config.yaml", "metrics.csv")


def model_files(model: str | os.PathLike | None) -> list[Path]:
    """A model argument as inputs: the path, and the model files of the folder it is or is in
    (``model.pt``, ``model.onnx``, ``card.json``, …: :data:`MODEL_FOLDER_FILES`)."""
    if model is None:
        return []
    path = Path(model)
    folder = path if path.is_dir() else path.parent
    if path.is_dir() or any((folder / name).is_file() for name in MODEL_FOLDER_FILES[:3]):
        return [path, *(folder / name for name in MODEL_FOLDER_FILES)]
    return [path]


# ---------------------------------------------------------------------------------------------- processes

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int) -> None:
    """Worker-process initializer: the worker is killed when ``parent_pid`` dies, however it dies.

    On Linux the kernel sends SIGKILL at the parent's death (``PR_SET_PDEATHSIG``); everywhere a
    daemon thread also watches for the worker being re-parented. Ctrl-C is left to the parent,
    which stops the pool. Picklable by reference (a module-level function).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before this worker got here
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="pairvo-parent-watch", daemon=True).start()


def _watch_parent(parent_pid: int, interval: float = 0.5) -> None:
    while True:
        time.sleep(interval)
        if os.getppid() != parent_pid:
            os._exit(1)


def stop_processes(processes: Iterable[Any], timeout: float = 5.0) -> None:
    """Terminate ``multiprocessing`` processes, then kill the ones still alive after ``timeout`` s."""
    procs = [p for p in processes if p is not None]
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    deadline = time.monotonic() + timeout
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(max(deadline - time.monotonic(), 0.0))
            if p.is_alive():
                p.kill()
                p.join(1.0)


@contextlib.contextmanager
def signals_as_interrupts(
    signums: tuple[int, ...] = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n)),
) -> Iterator[None]:
    """While inside, SIGTERM and SIGHUP raise :class:`~pairvo.core.errors.Interrupted` in the main
    thread (so ``finally`` blocks run and pools are stopped); a repeat of the signal during that
    clean-up is ignored. Outside the main thread it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        for s in signums:
            signal.signal(s, signal.SIG_IGN)
        raise Interrupted(signum)

    old = {s: signal.signal(s, handler) for s in signums}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


# ---------------------------------------------------------------------------------------------- markers


def written_by_pairvo(folder: str | os.PathLike) -> bool:
    """True when ``folder`` is a sequence ``synthesize`` wrote: its ``scene.json`` (the last file the
    renderer writes) is a JSON object with pairvo's ``fingerprint`` and ``generator_version``."""
    try:
        scene = json.loads((Path(folder) / "scene.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(scene, dict) and "fingerprint" in scene and "generator_version" in scene
