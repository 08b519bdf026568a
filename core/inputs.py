"""The one check every reader and loader runs on an input path before opening it.

Opening a FIFO blocks until a writer appears (a job then hangs in ``open()`` and cannot be
stopped cleanly), a character device such as ``/dev/zero`` never ends, and a folder where a file
is expected, a symlink loop or a dangling link are easy to misread as "missing". So an input is
looked at first (``stat``, without opening it) and refused with one line saying what the path is.
"""

from __future__ import annotations

import errno
import os
import stat
from enum import Enum
from pathlib import Path

from pairvo.core.atomic import path_kind
from pairvo.core.errors import InputError


class Expect(str, Enum):
    """What an input path must be."""

    FILE = "file"
    FOLDER = "folder"
    FILE_OR_FOLDER = "file or folder"


def check_input(
    path: str | os.PathLike,
    expect: Expect | str = Expect.FILE,
    what: str = "input",
    missing: str | None = None,
    inside: str | None = None,
) -> Path:
    """``path`` if it is what ``expect`` says (a regular file, a folder, or either; symlinks
    followed), else InputError naming the path and what it is: missing (``missing``, default
    ``"<what> does not exist"``), a symlink loop, a dangling symlink, a FIFO, socket or device,
    a folder where a file is expected (``inside``: a file name to suggest when the folder holds
    it, e.g. ``calib.txt``) or a file where a folder is expected. Nothing is opened."""
    path = Path(path)
    expect = Expect(expect)
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise InputError(path, _unreachable(path, exc, what, missing)) from None
    except ValueError:  # an embedded NUL byte
        raise InputError(path, f"{what}: not a valid path") from None
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):  # a FIFO, socket or device
        special = path_kind(mode)
        wanted = {Expect.FILE: "a regular file", Expect.FOLDER: "a folder"}.get(expect, "a regular file or a folder")
        raise InputError(
            path, f"{what} is {special}, not {wanted}: pairvo reads inputs from files (save a stream to a file first)"
        )
    if stat.S_ISDIR(mode) and expect is Expect.FILE:
        hint = f" (did you mean {path / inside}?)" if inside and (path / inside).is_file() else ""
        raise InputError(path, f"{what} is a folder, expected a file{hint}")
    if not stat.S_ISDIR(mode) and expect is Expect.FOLDER:
        raise InputError(path, f"{what} is a file, expected a folder")
    return path


def _unreachable(path: Path, exc: OSError, what: str, missing: str | None) -> str:
    """Why ``os.stat(path)`` failed, in words."""
    if exc.errno == errno.ELOOP:
        return f"{what}: symlink loop (the link leads back to itself)"
    if exc.errno == errno.ENOENT and os.path.islink(path):
        return f"{what}: dangling symlink (it points to {os.readlink(path)}, which does not exist)"
    if exc.errno in (errno.ENOENT, errno.ENOTDIR):
        return missing or f"{what} does not exist"
    if exc.errno == errno.EACCES:
        return f"{what}: permission denied"
    return f"{what}: {exc.strerror or exc}"
