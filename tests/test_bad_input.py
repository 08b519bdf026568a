"""Issue 12: real benchmark files load, no command destroys its input, killed jobs leave nothing
running, and every bad input is one line (anything else is a traceback with a hint to report it)."""

from __future__ import annotations

import argparse
import errno
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from core.errors import InputError, Interrupted
from core.trajectory_io import read_tum
from pipelines.common import cli as cli_module
from pipelines.common import guards
from pipelines.evaluate_trajectory import cli as evaluate_trajectory

REPO = Path(__file__).resolve().parents[1]


def tum_rows(n: int = 40, t0: float = 1305031102.0) -> list[str]:
    rows = []
    for i in range(n):
        a = 0.02 * i
        rows.append(
            f"{t0 + 0.1 * i:.4f} {0.3 * i:.6f} {0.01 * i * i:.6f} {0.05 * np.sin(i):.6f} "
            f"0 {np.sin(a / 2):.9f} 0 {np.cos(a / 2):.9f}"
        )
    return rows


# ------------------------------------------------------------------------------------------ defect 1


def test_tum_repeated_unsorted_blank_and_comment_rows_are_repaired(tmp_path, caplog):
    rows = tum_rows()
    clean = tmp_path / "clean.txt"
    clean.write_text("\n".join(rows) + "\n")
    ref = read_tum(clean)
    repeat = rows[:10] + [rows[9].rsplit(" ", 7)[0] + " 9 9 9 0 0 0 1"] + rows[10:]  # same stamp, another pose
    messy = tmp_path / "messy.txt"
    shuffled = repeat[:20] + repeat[25:30] + repeat[20:25] + repeat[30:]
    messy.write_bytes(("# TUM ground truth\r\n" + "\r\n".join(shuffled) + "\r\n\r\n   \r\n\r\n").encode())
    caplog.set_level("WARNING", logger="pairvo")
    got = read_tum(messy)
    np.testing.assert_array_equal(got.timestamps, ref.timestamps)
    np.testing.assert_allclose(got.poses, ref.poses)  # the first of the repeated rows is kept
    msgs = [r.getMessage() for r in caplog.records]
    assert any("messy.txt" in m and "not in time order" in m and "sorted" in m for m in msgs), msgs
    assert any("messy.txt" in m and "1 row(s) with a repeated timestamp dropped" in m for m in msgs), msgs


def test_evaluate_trajectory_reads_a_ground_truth_with_a_repeated_timestamp(tmp_path, capsys):
    rows = tum_rows()
    gt = tmp_path / "gt.txt"
    gt.write_text("\n".join(rows[:15] + [rows[14]] + rows[15:]) + "\n")  # as in a real TUM RGB-D file
    est = tmp_path / "est.txt"
    est.write_text("\n".join(rows) + "\n")
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipelines.evaluate_trajectory",
            "--gt",
            str(gt),
            "--est",
            str(est),
            "--format",
            "tum",
            "--json",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["n_poses"] == 40
    assert "gt.txt: 1 row(s) with a repeated timestamp dropped" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.shared_data
def test_real_tum_ground_truth_with_a_repeated_row_scores_as_without_it(shared_data, tmp_path, capsys):
    traj = shared_data / "trajectories"
    rows = (traj / "freiburg1_xyz-groundtruth.txt").read_text().splitlines(keepends=True)
    data = [k for k, r in enumerate(rows) if r.strip() and not r.startswith("#")]
    k = data[len(data) // 2]
    (tmp_path / "gt.txt").write_text("".join(rows[: k + 1] + [rows[k]] + rows[k + 1 :]))
    args = ["--est", str(traj / "freiburg1_xyz-ORB_kf_mono.txt"), "--format", "tum", "--align", "sim3", "--json"]
    assert evaluate_trajectory(["--gt", str(traj / "freiburg1_xyz-groundtruth.txt"), *args]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert evaluate_trajectory(["--gt", str(tmp_path / "gt.txt"), *args]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["ate_rmse_m"] == pytest.approx(ref["ate_rmse_m"], rel=1e-12)


def test_sequence_readers_sort_and_drop_repeated_frames(tmp_path, caplog):
    import cv2

    from pipelines.readers import TumReader

    root = tmp_path / "rgbd_dataset_freiburg1_xyz"
    (root / "rgb").mkdir(parents=True)
    for i in range(5):
        cv2.imwrite(str(root / "rgb" / f"{i}.png"), np.full((48, 64), 40 * i, np.uint8))
    lines = [f"{100 + 0.1 * i:.4f} rgb/{i}.png" for i in range(5)]
    (root / "rgb.txt").write_text(
        "\n".join([lines[0], lines[2], lines[1], lines[3], lines[3].split()[0] + " rgb/4.png", lines[4]]) + "\n\n"
    )
    caplog.set_level("WARNING", logger="pairvo")
    reader = TumReader(root)
    assert len(reader) == 5 and np.all(np.diff(reader.timestamps) > 0)
    assert [reader.frame_name(i).rsplit("/", 1)[1] for i in range(5)] == ["0.png", "1.png", "2.png", "3.png", "4.png"]
    assert sum("rgb.txt" in r.getMessage() for r in caplog.records) == 2  # sorted; one repeat dropped


# ------------------------------------------------------------------------------------------ defect 2


def test_evaluate_trajectory_plot_over_an_input_is_refused(tmp_path, capsys):
    est = tmp_path / "est.txt"
    est.write_text("\n".join(tum_rows()) + "\n")
    before = est.read_bytes()
    rc = evaluate_trajectory(["--gt", str(est), "--est", str(est), "--format", "tum", "--plot", str(est)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "--plot is one of the inputs" in err and len(err.splitlines()) == 1
    assert est.read_bytes() == before


def test_refuse_output_among_inputs_follows_links(tmp_path):
    data = tmp_path / "data.txt"
    data.write_text("x")
    (tmp_path / "sym").symlink_to(data)
    os.link(data, tmp_path / "hard")
    for out in (data, tmp_path / "sym", tmp_path / "hard", tmp_path / "." / "data.txt"):
        with pytest.raises(InputError, match="one of the inputs"):
            guards.refuse_output_among_inputs(out, [None, tmp_path / "other", data])
    guards.refuse_output_among_inputs(tmp_path / "new.txt", [data])  # not there yet: not an input
    with pytest.raises(InputError, match="one of the inputs"):  # an input folder is refused too
        guards.refuse_output_among_inputs(tmp_path, [tmp_path / "."])


def test_extract_features_out_over_its_source_is_refused(tmp_path, capsys):
    from pipelines.extract_features import cli as extract

    seq = tmp_path / "seq"
    (seq / "image_0").mkdir(parents=True)
    import cv2

    for i in range(3):
        cv2.imwrite(str(seq / "image_0" / f"{i:06d}.png"), np.full((48, 64), 9 * i, np.uint8))
    (seq / "calib.txt").write_text("P0: 200 0 32 0 0 200 24 0 0 0 1 0\n")
    for out in (seq, seq / "image_0"):
        rc = extract(["--source", f"kitti:{seq}", "--scenario", "k", "--out", str(out), "--no-progress"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and "one of the inputs" in err[-1], err
    assert sorted(p.name for p in seq.iterdir()) == ["calib.txt", "image_0"]


# ------------------------------------------------------------------------------------------ defect 3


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
def test_synthesize_workers_die_with_a_killed_parent(tmp_path):
    args = [
        sys.executable,
        "-m",
        "pipelines.synthesize",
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


# ------------------------------------------------------------------------------------------ cli


@pytest.mark.parametrize(
    "exc, rc, needle",
    [
        (InputError("a.txt", "expected 12 numbers, got 11", line=3), 2, "job: error: a.txt:3: expected 12 numbers"),
        (
            FileNotFoundError(errno.ENOENT, "No such file or directory", "/x/y.txt"),
            2,
            "job: error: /x/y.txt: No such file or directory",
        ),
        (OSError(errno.ENOSPC, "No space left on device", "/x/out.txt"), 2, "job: error: /x/out.txt: No space left"),
        (KeyboardInterrupt(), 130, "job: interrupted (SIGINT)"),
        (Interrupted(signal.SIGHUP), 128 + signal.SIGHUP, "job: interrupted (SIGHUP)"),
    ],
)
def test_known_errors_are_one_line(capsys, exc, rc, needle):
    def main(args):
        raise exc

    assert cli_module.run(argparse.ArgumentParser(prog="job"), main, []) == rc
    err = capsys.readouterr().err.strip()
    assert err.startswith(needle) and len(err.splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize(
    "exc",
    [
        ValueError("operands could not be broadcast"),
        KeyError("config"),
        OSError(errno.EIO, "Input/output error"),
        RuntimeError("boom"),
    ],
)
def test_anything_else_is_a_bug_with_its_traceback_and_a_hint(capsys, exc):
    def main(args):
        raise exc

    assert cli_module.run(argparse.ArgumentParser(prog="job"), main, []) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and type(exc).__name__ in err
    assert err.strip().splitlines()[-1] == f"job: internal error: {cli_module.REPORT_HINT}"
    with pytest.raises(type(exc)):  # --debug: the plain exception
        cli_module.run(argparse.ArgumentParser(prog="job"), main, ["--debug"])


# ------------------------------------------------------------------------------------------ weak items


def test_synthesize_overwrite_never_removes_a_folder_it_did_not_write(tmp_path, capsys):
    from pipelines.synthesize import cli as synthesize

    mine = tmp_path / "out" / "park" / "train" / "00"
    mine.mkdir(parents=True)
    (mine / "holiday.jpg").write_bytes(b"\xff\xd8 my photo")
    rc = synthesize(
        [
            "--scenario",
            "park",
            "--sequences",
            "1",
            "--frames",
            "3",
            "--out",
            str(tmp_path / "out"),
            "--trajectory",
            "procedural",
            "--overwrite",
            "--workers",
            "1",
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "was not written by synthesize" in err[-1], err
    assert (mine / "holiday.jpg").read_bytes() == b"\xff\xd8 my photo"


@pytest.mark.parametrize(
    "argv, option",
    [
        (["--epochs", "0"], "--epochs"),
        (["--epochs", "-1"], "--epochs"),
        (["--batch-size", "0"], "--batch-size"),
        (["--lr", "nan"], "--lr"),
        (["--patience", "-2"], "--patience"),
    ],
)
def test_train_lstm_numeric_options_are_refused_at_parse_time(capsys, argv, option):
    from pipelines.train_lstm import cli as train

    assert train(["--scenario", "park", *argv]) == 2
    err = capsys.readouterr().err
    assert f"argument {option}: expected" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, option",
    [
        (["--sequences", "0"], "--sequences"),
        (["--frames", "1"], "--frames"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_synthesize_numeric_options_are_refused_at_parse_time(tmp_path, capsys, argv, option):
    from pipelines.synthesize import cli as synthesize

    assert synthesize(["--scenario", "park", "--out", str(tmp_path), *argv]) == 2
    assert f"argument {option}: expected an integer >=" in capsys.readouterr().err


def test_train_lstm_ctrl_c_says_nothing_was_saved(tiny_features, tmp_path, capsys, monkeypatch):
    from models.lit import LitMotionModel
    from pipelines.train_lstm import cli as train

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


def test_a_corrupt_manifest_is_named(tmp_path, capsys):
    from features.dataset import read_manifest
    from pipelines.train_lstm import cli as train

    (tmp_path / "_manifest.json").write_text('{"schema_version": 3, "sequences": [')
    with pytest.raises(InputError, match=r"_manifest\.json:1: not valid JSON"):
        read_manifest(tmp_path)
    assert train(["--scenario", "park", "--features", str(tmp_path), "--runs", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err.strip()
    assert "_manifest.json" in err and len(err.splitlines()) == 1


def test_evaluation_scores_only_the_pairs_with_ground_truth(caplog):
    from types import SimpleNamespace

    from pipelines.evaluate import _scored_pairs

    target = np.zeros((10, 6))
    target[7:] = np.nan
    caplog.set_level(logging.WARNING, logger="pairvo")
    assert _scored_pairs(SimpleNamespace(name="k/06", target=target)) == 7
    assert "first 7 of 10 pairs" in caplog.text
    target[1:] = np.nan
    with pytest.raises(InputError, match="scoring needs 2"):
        _scored_pairs(SimpleNamespace(name="k/06", target=target))
