"""What the bad-input tests assert of a command's refusal: exit 2, no traceback, one line."""

from __future__ import annotations


def one_line_error(capsys, rc: int, *needles: str) -> str:
    """The command exited 2 with one line on stderr holding every ``needle``; that line."""
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def parse_error(capsys, rc: int, option: str, reason: str) -> None:
    """argparse refused ``option`` (exit 2), saying ``reason``."""
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert f"argument {option}: " in err and reason in err, err
