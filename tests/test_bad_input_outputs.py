"""Issue 12, defect 2: no command destroys its input — an output that is one of the inputs (through
links too) is refused, and --overwrite never removes a folder the command did not write."""

from __future__ import annotations

import os

import numpy as np
import pytest
from trajectory_fixtures import tum_rows

from pairvo.core.errors import InputError
from pairvo.pipelines.common import guards
from pairvo.pipelines.evaluate_trajectory import cli as evaluate_trajectory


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
    from pairvo.pipelines.extract_features import cli as extract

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


def test_synthesize_overwrite_never_removes_a_folder_it_did_not_write(tmp_path, capsys):
    from pairvo.pipelines.synthesize import cli as synthesize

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
