"""What every pairvo command shares: logging set-up, one line for known bad input (a traceback with a
hint to report it for anything else), and Ctrl-C / SIGTERM stopping a job cleanly."""

from __future__ import annotations

import argparse
import errno
import logging
import signal
import sys
import traceback
from collections.abc import Callable, Sequence

from pairvo.core.errors import PairvoError
from pairvo.models.logs import quiet_third_party
from pairvo.pipelines.common.guards import signals_as_interrupts

logger = logging.getLogger("pairvo")


def setup_logging(verbose: bool = False) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    quiet_third_party()


#: OSError numbers that are the user's input or environment (a missing or unwritable path, a full
#: disk), not a bug: one line naming the file
KNOWN_OS_ERRORS = frozenset(
    {
        errno.ENOENT,
        errno.EACCES,
        errno.EPERM,
        errno.EISDIR,
        errno.ENOTDIR,
        errno.EEXIST,
        errno.ENOTEMPTY,
        errno.ENOSPC,
        errno.EDQUOT,
        errno.EROFS,
        errno.ENAMETOOLONG,
        errno.ELOOP,
        errno.EFBIG,
        errno.EXDEV,
        errno.EBUSY,
        errno.ETXTBSY,
        errno.EPIPE,
    }
)

REPORT_HINT = (
    "this is a bug in pairvo, not a problem with your input: please report it with the command "
    "line and the traceback above"
)


def _notes(exc: BaseException) -> str:
    notes = getattr(exc, "__notes__", None) or []
    return "".join(f"; {n}" for n in notes)


def describe_os_error(exc: OSError) -> str:
    """``PATH: reason`` for an OSError (both paths of a failed rename)."""
    where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
    reason = exc.strerror or str(exc)
    return f"{where}: {reason}" if where else reason


def run(
    parser: argparse.ArgumentParser, main: Callable[[argparse.Namespace], int | None], argv: Sequence[str] | None = None
) -> int:
    """Parse ``argv`` and call ``main(args)``; known bad input becomes one line on stderr, exit 2.

    Known bad input is a :class:`~pairvo.core.errors.PairvoError` (every reader, config and guard
    raises one) or an OSError about a path (missing, unwritable, disk full). Ctrl-C, SIGTERM and
    SIGHUP stop the job with one line saying what was saved, exit 128 + the signal number.
    Anything else is a bug: its traceback is shown, with a hint to report it, exit 1. Options
    refused at parse time (argparse's usage line and reason) return 2, ``--help`` 0.
    ``--debug`` (added here to every command) re-raises everything instead, for a full traceback.
    """
    parser.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        refuse_empty_values(parser, argv)
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a refused option (argparse printed why) or --help: its exit code
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    try:
        with signals_as_interrupts():
            return int(main(args) or 0)
    except PairvoError as exc:
        if args.debug:
            raise
        print(f"{parser.prog}: error: {exc}{_notes(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        if args.debug:
            raise
        if exc.errno not in KNOWN_OS_ERRORS:
            return _bug(parser.prog)
        print(f"{parser.prog}: error: {describe_os_error(exc)}{_notes(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        if args.debug:
            raise
        signum = int(getattr(exc, "signum", signal.SIGINT))
        print(f"{parser.prog}: interrupted ({signal.Signals(signum).name}){_notes(exc)}", file=sys.stderr)
        return 128 + signum
    except Exception:
        if args.debug:
            raise
        return _bug(parser.prog)


def refuse_empty_values(parser: argparse.ArgumentParser, argv: Sequence[str]) -> None:
    """argparse's error (exit 2) for an empty value (``--out ""``, ``--calib=``, an empty positional):
    as a path it would be ``.``, the current folder, which no option means (``--out ""`` was a
    traceback, ``--input ""`` read the current folder)."""
    for i, token in enumerate(argv):
        if token == "":
            prev = argv[i - 1] if i > 0 else ""
            flag = parser._option_string_actions.get(prev)  # None for an abbreviation (--cal for --calib) too
            takes_value = prev.startswith("-") and len(prev) > 1 and prev != "--" and (flag is None or flag.nargs != 0)
            name = prev if takes_value else "a positional argument"
        elif token.startswith("--") and token.endswith("=") and len(token) > 3:
            name = token[:-1]
        else:
            continue
        parser.error(f"argument {name}: expected a value, got an empty string")


def _bug(prog: str) -> int:
    traceback.print_exc()
    print(f"{prog}: internal error: {REPORT_HINT}", file=sys.stderr)
    return 1
