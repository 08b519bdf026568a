"""benchmarks/bench_dropped_frames.py: the rotations it scores over the pairs dropped frames flag."""

from __future__ import annotations

import numpy as np
import pytest
from infer_helpers import save_untrained

from benchmarks.bench_dropped_frames import main, score_model
from pairvo.models.data import FrameDrop


def test_flagged_pairs_are_scored_for_the_rule_the_network_and_no_rotation(tiny_features, tmp_path):
    model = save_untrained(tmp_path / "run", preset="sift") / "model.pt"
    drop = FrameDrop(0.3, max_run=2, seed=0)
    out = score_model(model, tiny_features, drop)
    park = out["park"]
    frames = drop.frames("park/test-00", 14)
    assert park["flagged_pairs"] == len(set(frames) | set(frames - 1)) > 0
    rot = park["flagged_rotation_deg"]
    # an untrained network starts at zero corrections: over a pair without a rotation it turns by none
    assert rot["network"] == pytest.approx(rot["zero"], abs=1e-9)
    assert rot["zero"] > 0 and rot["rule"] != pytest.approx(rot["zero"])
    for key in ("clean", "dropped_rule", "dropped_network"):
        assert np.isfinite(park[key]["drift_pct"])  # 14 frames: no 100 m segment, t_err / r_err NaN
        assert np.isnan(park[key]["r_err_deg_per_100m"])


@pytest.mark.parametrize("args", [["--fraction", "0.9"], ["--max-run", "0"]])
def test_a_share_or_run_out_of_range_is_one_line(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "fraction" in err or "max_run" in err
