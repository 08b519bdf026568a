"""Writing so that nothing half-written is ever seen: a temporary sibling, then a rename.

The rename never replaces what is not the kind of thing written (a device, a FIFO, a socket or a
folder under a file's name; a file under a folder's name): that is refused with an
:class:`~pairvo.core.errors.InputError`. An OSError from the writer or the rename names the final path,
never the temporary one (a full disk gives ``OUT: No space left on device``).
"""

from __future__ import annotations

import os
import shutil
import stat
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pairvo.core.errors import InputError

_KINDS = (
    (stat.S_ISREG, "a regular file"),
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
)


def path_kind(mode: int) -> str:
    """What an ``st_mode`` is, in words: ``a regular file``, ``a character device``, ``a FIFO (named pipe)`` …"""
    return next((name for test, name in _KINDS if test(mode)), "a special file")


def existing_kind(path: str | os.PathLike) -> tuple[int, str] | None:
    """``(st_mode, kind in words)`` of what ``path`` names (symlinks followed), None when nothing is there."""
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None
    return mode, path_kind(mode)


def refuse_replacing(path: str | os.PathLike, folder: bool = False) -> None:
    """InputError unless ``path`` is absent or the kind written there (a regular file, or a folder)."""
    found = existing_kind(path)
    if found is None:
        return
    mode, kind = found
    if folder and not stat.S_ISDIR(mode):
        raise InputError(path, f"is {kind}, not a folder: not replaced")
    if not folder and not stat.S_ISREG(mode):
        raise InputError(path, f"is {kind}, not a regular file: not replaced")


def _rename_in(exc: OSError, tmp: Path, path: Path) -> None:
    """Name ``path`` in ``exc`` where it names ``tmp`` (or something inside it) or no file at all
    (an OSError without an errno is a message of its own: left alone)."""
    if exc.errno is None:
        return

    def rename(name):
        text = None if name is None else os.fsdecode(name)
        if text is not None and (text == str(tmp) or text.startswith(str(tmp) + os.sep)):
            return str(path) + text[len(str(tmp)) :]
        return name

    exc.filename = str(path) if exc.filename is None else rename(exc.filename)
    exc.filename2 = None if rename(exc.filename2) == exc.filename else rename(exc.filename2)


@contextmanager
def atomic_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temp folder beside ``path``; on success it replaces ``path`` whole, on error it is removed."""
    path = Path(path)
    refuse_replacing(path, folder=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex[:8]}")
    tmp.mkdir()
    try:
        yield tmp
        refuse_replacing(path, folder=True)
        old = None
        if path.exists():
            old = path.with_name(f".{path.name}.old-{uuid.uuid4().hex[:8]}")
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as exc:
        _rename_in(exc, tmp, path)
        raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def atomic_file(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary sibling of ``path`` (same suffix) to write; on success it is renamed onto
    ``path``, on error it is removed. For writers that want a file name (``torch.save``, ``savefig``)."""
    path = Path(path)
    refuse_replacing(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # a unique name, not a file: the writer creates it, so it gets the umask's mode (mkstemp's is 0600)
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}{path.suffix or '.tmp'}")
    try:
        yield tmp
        refuse_replacing(path)  # checked again: something may have appeared there meanwhile
        os.replace(tmp, path)
    except OSError as exc:
        _rename_in(exc, tmp, path)
        raise
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary sibling and a rename."""
    with atomic_file(path) as tmp:
        with open(tmp, "xb") as fh:
            fh.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary sibling and a rename (UTF-8)."""
    return atomic_write_bytes(path, text.encode("utf-8"))
