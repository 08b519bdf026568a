"""extract-features --workers 2 killed (SIGTERM, SIGKILL): nothing of it keeps running, and a resumed
run gives the dataset of an uninterrupted one."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from feature_fixtures import make_sequence

from pairvo.features.preset import load_feature_preset
from pairvo.pipelines.extraction.extract import extract_features
from pairvo.pipelines.extraction.sources import Source

REPO = Path(__file__).resolve().parents[2]
N_FRAMES = 61  # 30 chunks of 2 pairs: still running when the first parts appear

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def _stat(pid: int) -> tuple[int, str] | None:
    """(parent pid, state) of a live process, None when it is gone (or a zombie)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    state, ppid = text.rsplit(")", 1)[1].split()[:2]
    return None if state in ("Z", "X") else (int(ppid), state)


def _descendants(root: int) -> set[int]:
    found, frontier = set(), {root}
    while frontier:
        children = set()
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                st = _stat(int(entry))
                if st is not None and st[0] in frontier:
                    children.add(int(entry))
        children -= found
        found |= children
        frontier = children
    return found


def _content(out: Path) -> dict:
    """Both tables as sorted data frames (``DataFrame.equals`` holds NaN equal to NaN)."""
    from pairvo.features.pair_tables import open_table

    res = {}
    for table, keys in (
        ("pairs", ["scenario", "sequence", "pair"]),
        ("matches", ["scenario", "sequence", "pair", "rank"]),
    ):
        t = open_table(out, table).to_table().sort_by([(k, "ascending") for k in keys])
        res[table] = t.to_pandas().reset_index(drop=True)
    return res


@pytest.fixture(scope="module")
def long_sequence(tmp_path_factory) -> tuple[Path, Path, Path]:
    root = tmp_path_factory.mktemp("signals")
    seq = make_sequence(root / "seq", n=N_FRAMES, step=1.0)  # the texture is 400 px wider than a frame
    preset = root / "tiny.yaml"
    preset.write_text("name: tiny\ndetect: {detector: orb, n_features: 300}\njob: {chunk_frames: 2}\n")
    conf, chunk = load_feature_preset(preset)
    ref = extract_features(conf, [Source(f"kitti:{seq}", "k")], root / "ref", chunk, workers=1, progress=False)
    return seq, preset, ref


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_killed_workers_die_and_a_resumed_run_is_complete(long_sequence, tmp_path, sig):
    seq, preset, ref = long_sequence
    out = tmp_path / "ds"
    args = [
        sys.executable,
        "-m",
        "pairvo.pipelines.extract_features",
        "--source",
        f"kitti:{seq}",
        "--scenario",
        "k",
        "--preset",
        str(preset),
        "--workers",
        "2",
        "--no-progress",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not list(out.rglob("pairs/**/part-*.parquet")):
        time.sleep(0.02)
    family = _descendants(proc.pid)
    assert proc.poll() is None, "finished before it could be killed: make the sequence longer"
    assert len(family) >= 2, family  # the two workers (and multiprocessing's helpers)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode != 0
    if sig == signal.SIGTERM:  # stopped cleanly: one line, the exit code of a SIGTERM
        assert proc.returncode == 128 + signal.SIGTERM
        lines = [ln for ln in err.splitlines() if "extract-features:" in ln]
        assert len(lines) == 1 and "interrupted (SIGTERM)" in lines[0] and "rerun" in lines[0], err
        assert "Traceback" not in err
    parts = len(list(out.rglob("pairs/**/part-*.parquet")))
    assert parts < (N_FRAMES - 1) // 2  # it was stopped mid-run
    deadline = time.time() + 5
    while time.time() < deadline and any(_stat(p) is not None for p in family):
        time.sleep(0.05)
    alive = {p: _stat(p) for p in family if _stat(p) is not None}
    assert not alive, f"still running 5 s after {sig.name}: {alive}"
    assert len(list(out.rglob("pairs/**/part-*.parquet"))) == parts  # and nothing wrote since

    resumed = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    got, want = _content(out), _content(ref)
    for table in want:
        assert got[table].equals(want[table]), table
    assert not [p for p in out.rglob(".*") if p.is_file()]
