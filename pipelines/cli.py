"""What every pairvo command shares: logging set-up and one-line errors instead of tracebacks."""
from __future__ import annotations

import argparse
import logging
import sys
from typing import Callable, Sequence

from .errors import PairvoError

logger = logging.getLogger("pairvo")


def setup_logging(verbose: bool = False) -> None:
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    quiet_third_party()


def quiet_third_party() -> None:
    """Lightning's start-up notes (GPU available, tips) are noise for pairvo's users; keep its
    warnings. Lightning resets its level when imported, so callers repeat this after importing it."""
    verbose = logging.getLogger("pairvo").getEffectiveLevel() <= logging.DEBUG
    for name in ("lightning", "lightning.pytorch", "lightning.fabric", "numexpr"):
        logging.getLogger(name).setLevel(logging.DEBUG if verbose else logging.WARNING)


def run(parser: argparse.ArgumentParser, main: Callable[[argparse.Namespace], int | None],
        argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and call ``main(args)``; known bad input becomes one line on stderr, exit 2.

    ``--debug`` (added here to every command) re-raises instead, for a full traceback.
    """
    parser.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    args = parser.parse_args(argv)
    try:
        return int(main(args) or 0)
    except (PairvoError, ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
