"""Errors pairvo raises for known bad input: one line each, naming the file and line."""

from __future__ import annotations

import signal
from os import PathLike


class PairvoError(Exception):
    """Base of every error the CLIs turn into a one-line message (exit code 2)."""


class InputError(PairvoError):
    """Bad input data: says which file, which line (when there is one) and what was expected.

    >>> str(InputError("poses.txt", "expected 12 numbers, got 11", line=4))
    'poses.txt:4: expected 12 numbers, got 11'
    """

    def __init__(self, path: str | PathLike | None, what: str, line: int | None = None):
        self.path = None if path is None else str(path)
        self.line = line
        self.what = " ".join(str(what).split())  # one line, whatever a library put in its message
        where = self.path if self.path is not None else "<input>"
        if line is not None:
            where = f"{where}:{line}"
        super().__init__(f"{where}: {self.what}")


class FrameReadError(InputError):
    """One frame of a sequence could not be read or decoded (the job may go on without it)."""


class FrameSizeError(FrameReadError):
    """One frame's size differs from the sequence's first frame: it is not used, and the pairs it
    is in are flagged ``frame_size_mismatch`` (a stretched or mixed-resolution frame gives wrong steps)."""


class ConfigError(PairvoError):
    """A configuration value or a command-line choice that pairvo does not know."""


class FieldError(ConfigError, ValueError):
    """A config field's value that its dataclass refuses (a declared range, or a check across fields):
    ``key`` names the field (dotted for a field of a section, ``camera.far``), ``what`` what was
    expected. :func:`pairvo.core.config.build` puts it at that key's ``file:line``; raised from code
    that made the dataclass itself, it reads ``key what``.

    >>> str(FieldError("n_features", "must be >= 8, got 4"))
    'n_features must be >= 8, got 4'
    """

    def __init__(self, key: str, what: str):
        self.key = key
        self.what = " ".join(str(what).split())
        super().__init__(f"{key} {self.what}")


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGHUP (a ``timeout``, a container stop, a closed terminal) as an exception, so a
    job stops the way Ctrl-C stops it: cleanly, with one line saying what was saved and an exit
    code of 128 + the signal number. Jobs attach what they saved with ``add_note``."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(signal.Signals(self.signum).name)
