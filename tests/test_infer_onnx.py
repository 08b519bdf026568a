"""vo-infer --backend onnx: the exported model gives the torch model's trajectory, and neither the
ONNX runner nor the whole ONNX pipeline imports torch or Lightning."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from infer_helpers import folder_reader

from pairvo.models.export import export_onnx
from pairvo.pipelines.infer import infer

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def orb_onnx(orb_run, tmp_path_factory) -> Path:
    return export_onnx(orb_run, tmp_path_factory.mktemp("onnx") / "model.onnx")


def test_torch_and_onnx_backends_agree(orb_run, orb_onnx, frames, tmp_path):
    a = infer(orb_run, folder_reader(frames), tmp_path / "torch.txt", "tum", progress=False)
    b = infer(orb_onnx, folder_reader(frames), tmp_path / "onnx.txt", "tum", progress=False)
    assert (a.backend.value, b.backend.value) == ("torch", "onnx")
    assert a.n_poses == b.n_poses == 10 and a.status == b.status
    assert a.status == {"ok": 9}  # the synthetic frames really match
    np.testing.assert_allclose(b.motions, a.motions, atol=1e-5)
    np.testing.assert_allclose(b.poses, a.poses, atol=1e-5)
    assert not a.issues


ONNX_ONLY = r"""
import sys, json
sys.path.insert(0, sys.argv[1])
from pairvo.models.onnx_runtime import OnnxMotionModel
import numpy as np
m = OnnxMotionModel(sys.argv[2])
spec = m.feature_spec
n, ft, fp = spec["tokens_per_pair"], len(spec["token_features"]), len(spec["pair_features"])
motion, state = m.step(np.zeros((n, ft), np.float32), np.zeros(n, bool), np.zeros(fp, np.float32))
print(json.dumps({"torch": "torch" in sys.modules, "lightning": "lightning" in sys.modules,
                  "finite": bool(np.isfinite(motion).all())}))
"""


def test_onnx_runner_needs_no_torch(orb_onnx):
    proc = subprocess.run(
        [sys.executable, "-c", ONNX_ONLY, str(ROOT), str(orb_onnx)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {"torch": False, "lightning": False, "finite": True}


ONNX_PIPELINE = r"""
import sys, json
sys.path.insert(0, sys.argv[1])
from pairvo.pipelines.infer import infer
from pairvo.pipelines.readers import open_input
res = infer(sys.argv[2], open_input(sys.argv[3], fx=300, fy=300, cx=160, cy=120), sys.argv[4], progress=False)
print(json.dumps({"torch": "torch" in sys.modules, "lightning": "lightning" in sys.modules, "poses": res.n_poses}))
"""


def test_onnx_backend_pipeline_needs_no_torch(orb_onnx, frames, tmp_path):
    """The whole vo-infer --backend onnx run, in a fresh interpreter: torch is never imported."""
    proc = subprocess.run(
        [sys.executable, "-c", ONNX_PIPELINE, str(ROOT), str(orb_onnx), str(frames), str(tmp_path / "t.txt")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {"torch": False, "lightning": False, "poses": 10}
