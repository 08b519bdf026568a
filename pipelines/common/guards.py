"""Guards every pairvo command shares, so each refuses bad input the same way.

- numeric options checked at parse time (argparse ``type=`` callables: the reason is in the error);
- an output path that is one of the inputs is refused before anything is written;
- worker processes die with their parent, and SIGTERM / SIGHUP stop a job like Ctrl-C does;
- folders are removed only when they carry pairvo's own marker.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from core.errors import InputError, Interrupted
from core.limits import (  # noqa: F401  (MIN_FRAME_SIDE: the readers' size check, re-exported)
    MAX_SCALE,
    MAX_THREADS,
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


def int_at_least(low: int, why: str = "") -> Callable[[str], int]:
    """argparse type: an integer >= ``low``; ``why`` is added to the refusal."""

    def parse(text: str) -> int:
        value = _number(text, int)
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}{f' ({why})' if why else ''}, got {text!r}")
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
workers = int_at_least(1, "one or more worker processes")
scale = float_in(0.0, MAX_SCALE, why="upscaling beyond 4x adds no detail and multiplies the work")


def threads(text: str) -> int:
    """argparse type: a thread count from 1 to :func:`core.limits.max_threads` (four per core, at
    most 256): far more threads than cores only run out of memory creating them."""
    value = int_at_least(1, "one or more threads")(text)
    bound = max_threads()
    if value > bound:
        raise argparse.ArgumentTypeError(
            f"expected at most {bound} threads (four per core of this machine's {os.cpu_count() or 1}, "
            f"at most {MAX_THREADS}), got {text!r}"
        )
    return value


def camera_height(text: str) -> float:
    """argparse type: a camera height in metres, within :data:`core.limits.CAMERA_HEIGHT_RANGE`."""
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


@contextlib.contextmanager
def partial_output(path: str | os.PathLike, what: str = "lines") -> Iterator[Any]:
    """Stream text into ``PATH.partial`` (readable while it grows); rename it to ``PATH`` on success.

    On any error or interruption the partial file is kept, ``PATH`` (an earlier complete output,
    say) is left as it was, and a note saying so is added to the exception.
    """
    path = Path(path)
    partial = path.with_name(path.name + ".partial")
    path.parent.mkdir(parents=True, exist_ok=True)
    fh = open(partial, "w", encoding="utf-8")
    try:
        yield fh
    except BaseException as exc:
        fh.close()
        before = "; an earlier complete one is unchanged" if path.exists() else ""
        exc.add_note(f"the {what} written so far are in {partial}{before}")
        raise
    fh.close()
    os.replace(partial, path)


# ---------------------------------------------------------------------------------------------- models


def model_files(model: str | os.PathLike | None) -> list[Path]:
    """A model argument as inputs: the path, and for a run folder the ``model.pt`` it holds."""
    if model is None:
        return []
    path = Path(model)
    return [path, path / "model.pt"] if path.is_dir() else [path]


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
    """While inside, SIGTERM and SIGHUP raise :class:`~core.errors.Interrupted` in the main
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
