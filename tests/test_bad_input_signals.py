"""Issue 12, defect 3: killed jobs leave nothing running, and an interrupt (SIGTERM, Ctrl-C) is one
line that says what was kept."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pairvo.pipelines.common import cli as cli_module

REPO = Path(__file__).resolve().parents[1]


def _stat(pid: int):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return None
    return None if state in ("Z", "X") else state


def _children(pid: int) -> set[int]:
    out = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                if int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.add(int(entry))
            except (OSError, IndexError, ValueError):
                pass
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.slow  # renders
def test_synthesize_workers_die_with_a_killed_parent(tmp_path):
    args = [
        sys.executable,
        "-m",
        "pairvo.pipelines.synthesize",
        "--scenario",
        "park",
        "--sequences",
        "2",
        "--frames",
        "400",
        "--split",
        "train",
        "--trajectory",
        "procedural",
        "--out",
        str(tmp_path / "out"),
        "--workers",
        "2",
        "--no-progress",
    ]
    proc = subprocess.Popen(args, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 90
    workers: set[int] = set()
    while time.time() < deadline and proc.poll() is None:
        workers = _children(proc.pid)  # the two pool workers (and multiprocessing's helpers)
        frames = list((tmp_path / "out").rglob("image_0/*.png"))
        if len(workers) >= 2 and frames:  # both rendering
            break
        time.sleep(0.05)
    assert proc.poll() is None and len(workers) >= 2, proc.stderr.read() if proc.poll() is not None else workers
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    deadline = time.time() + 5
    while time.time() < deadline and any(_stat(p) for p in workers):
        time.sleep(0.05)
    assert not [p for p in workers if _stat(p)], "workers outlived their parent"


def test_sigterm_becomes_an_interrupt_with_one_line(capsys):
    def main(args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except KeyboardInterrupt as exc:
            exc.add_note("3 of 9 chunks are complete")
            raise

    before = signal.getsignal(signal.SIGTERM)
    rc = cli_module.run(argparse.ArgumentParser(prog="job"), main, [])
    assert rc == 128 + signal.SIGTERM
    assert capsys.readouterr().err.strip() == "job: interrupted (SIGTERM); 3 of 9 chunks are complete"
    assert signal.getsignal(signal.SIGTERM) == before  # restored afterwards


def test_train_lstm_ctrl_c_says_nothing_was_saved(tiny_features, tmp_path, capsys, monkeypatch):
    from pairvo.models.lit import LitMotionModel
    from pairvo.pipelines.train_lstm import cli as train

    def ctrl_c(self, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(LitMotionModel, "training_step", ctrl_c)
    runs = tmp_path / "runs"
    before = signal.getsignal(signal.SIGINT)
    rc = train(
        ["--scenario", "park", "--features", str(tiny_features), "--runs", str(runs), "--epochs", "1", "--no-progress"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 130
    assert err[-1].startswith("train-lstm: interrupted (SIGINT); nothing was saved") and str(runs) in err[-1], err
    assert not [p for p in runs.iterdir()] if runs.exists() else True  # no run folder, no temp folder
    assert signal.getsignal(signal.SIGINT) is before  # Ctrl-C works again
