"""export-model: the ONNX graph equals MotionNet within 1e-5, statefully, and carries its metadata."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from pairvo.core.errors import InputError
from pairvo.models.export import example_inputs, export_onnx
from pairvo.models.feature_spec import PAIR_FEATURES, TOKEN_FEATURES, feature_spec
from pairvo.models.net import MotionNet, MotionNetConfig
from pairvo.models.onnx_runtime import OnnxMotionModel
from pairvo.models.train import load_model, save_model
from pairvo.pipelines.export_model import cli

ROOT = Path(__file__).resolve().parents[2]
N_TOK = 32


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A MotionNet with non-trivial normalisation and two LSTM layers, saved as train-lstm does."""
    torch.manual_seed(1)
    net = MotionNet(
        MotionNetConfig(token_dim=len(TOKEN_FEATURES), pair_dim=len(PAIR_FEATURES), lstm_layers=2, lstm_hidden=48)
    ).eval()
    rng = np.random.default_rng(0)
    net.set_normalization(
        rng.normal(size=len(TOKEN_FEATURES)),
        rng.uniform(0.5, 3, len(TOKEN_FEATURES)),
        rng.normal(size=len(PAIR_FEATURES)),
        rng.uniform(0.5, 3, len(PAIR_FEATURES)),
        rng.uniform(0.01, 1, 6),
    )
    d = tmp_path_factory.mktemp("run")
    save_model(
        d / "model.pt",
        net,
        {
            "feature_spec": feature_spec(N_TOK),
            "features_fingerprint": "f" * 16,
            "feature_config": {"name": "orb"},
            "scenario": "park",
        },
    )
    return d


@pytest.fixture(scope="module")
def exported(run_dir, tmp_path_factory) -> Path:
    return export_onnx(run_dir, tmp_path_factory.mktemp("onnx") / "model.onnx")


def test_onnx_equals_torch_step_by_step(run_dir, exported):
    net, _ = load_model(run_dir)
    onnx_model = OnnxMotionModel(exported)
    seq = example_inputs(net, N_TOK, 1, 12, seed=5)
    seq["mask"][0, 3] = False  # a pair without a single match is a valid input
    state_t, state_o = None, None
    for t in range(12):
        args = [seq[k][0, t] for k in ("tokens", "mask", "pairs")]
        m_t, state_t = net.step(*map(torch.from_numpy, args), state_t)
        m_o, state_o = onnx_model.step(*args, state_o)
        np.testing.assert_allclose(m_o, m_t.numpy(), atol=1e-5, rtol=0)
        for a, b in zip(state_o, state_t):
            np.testing.assert_allclose(a, b.numpy(), atol=1e-5, rtol=0)
    # the offline shape too: a batch of windows at once, equal to the pair-by-pair run
    batch = example_inputs(net, N_TOK, 3, 7, seed=6)
    with torch.no_grad():
        ref, _ = net(*(torch.from_numpy(batch[k]) for k in ("tokens", "mask", "pairs")))
    out, _ = onnx_model.forward(batch["tokens"], batch["mask"], batch["pairs"])
    np.testing.assert_allclose(out, ref.numpy(), atol=1e-5, rtol=0)


def test_metadata_and_reuse(run_dir, exported):
    meta = OnnxMotionModel(exported).meta
    assert meta["feature_spec"] == feature_spec(N_TOK)
    assert meta["feature_config"] == {"name": "orb"} and meta["features_fingerprint"] == "f" * 16
    assert meta["net_config"]["lstm_layers"] == 2 and meta["net_config"]["lstm_hidden"] == 48
    mtime = exported.stat().st_mtime_ns
    assert export_onnx(run_dir, exported) == exported and exported.stat().st_mtime_ns == mtime  # same model: kept
    export_onnx(run_dir / "model.pt", exported, overwrite=True)
    assert exported.stat().st_mtime_ns != mtime
    assert not [p for p in exported.parent.iterdir() if p.name.startswith(".")]  # no temp files left


def test_cli_and_bad_input(run_dir, tmp_path, capsys):
    out = tmp_path / "m.onnx"
    assert cli([str(run_dir), "--out", str(out)]) == 0
    assert "vo-infer --model" in capsys.readouterr().out and out.is_file()
    assert cli([str(tmp_path / "missing"), "--out", str(tmp_path / "x.onnx")]) == 2
    err = capsys.readouterr().err
    assert "not a run folder" in err and "Traceback" not in err and not (tmp_path / "x.onnx").exists()
    (tmp_path / "junk.onnx").write_bytes(b"not onnx")
    with pytest.raises(InputError, match="onnxruntime cannot load"):
        OnnxMotionModel(tmp_path / "junk.onnx")


def test_importing_the_runner_imports_no_torch():
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import pairvo.models.onnx_runtime; "
        "print(json.dumps(sorted(m for m in ('torch', 'lightning') if m in sys.modules)))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", "import json; " + code, str(ROOT)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == []
