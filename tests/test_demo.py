"""The demo chain end to end on a tiny config: render → features → train → report, the report's
HTML in headless Chromium, and the walk-through notebook on the demo's outputs."""

import dataclasses
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from pairvo.pipelines.corpus.chain import SynthRun, load_chain_config, run_chain
from pairvo.pipelines.demo import cli

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tiny_demo(tmp_path_factory, shared_data) -> Path:
    root = tmp_path_factory.mktemp("demo")
    baselines = yaml.safe_load((REPO / "configs/baselines.yaml").read_text())
    for name in ("deepvo", "cnn_vo", "cnn_bilstm_vo"):
        baselines[name].update(epochs=1, width=96, height=32)
    (root / "baselines.yaml").write_text(yaml.safe_dump(baselines))
    conf = dataclasses.replace(
        load_chain_config("demo"),
        out=root / "out",
        workers=1,
        synth=[SynthRun(scenario="park", split=s, sequences=1, frames=12) for s in ("train", "val", "test")],
        report_overrides={
            "train_scenarios": ["park"],
            "test_scenarios": ["park"],
            "lstm": {"max_epochs": 2},
            "baselines": str(root / "baselines.yaml"),
        },
    )
    return run_chain(conf, progress=False).report


def test_demo_writes_the_report(tiny_demo):
    out = tiny_demo.parent
    results = json.loads((out / "results.json").read_text())
    assert set(results["test_sets"]) == {
        "park",
        "kitti_06",
        "kitti_01",
        "kitti_derived_night_dim",
        "kitti_derived_night_lit",
    }
    assert {c["data"] for c in results["cells"]} == {"synthetic", "real", "derived"}
    assert {c["method"] for c in results["cells"]} == {
        "pairvo_lstm",
        "pairvo_shipped",  # models/pretrained/park: scored, not retrained
        "geometric",
        "ground_plane",
        "ground_plane_tracked",
        "geometric_oracle",
        "flow_speed",
        "deepvo",
        "cnn_vo",
        "cnn_bilstm_vo",
    }
    assert "road-plane cue" in results["methods"]["ground_plane"]["description"]
    for clip in ("kitti_06", "kitti_01"):  # both real clips, each scored by every method
        real = next(c for c in results["cells"] if c["method"] == "geometric_oracle" and c["test"] == clip)
        assert real["data"] == "real" and real["sequences"][0]["pairs"] == 50
    assert set(results["road_cue"]) == {"kitti_06", "kitti_01"}
    assert {g.get("set") for g in results["goals"] if "drift" in g["goal"]} == {"kitti_06", "kitti_01"}
    for c in results["cells"]:
        assert c["ate_se3_m"] is not None and c["ms_per_frame"] > 0
    md = (out / "report.md").read_text()
    assert "Metric ATE, SE(3) alignment" in md and "(real)" in md and "(derived)" in md
    assert set(results["illumination"]) == set(results["test_sets"])
    for name, ill in results["illumination"].items():
        n_seq = len(results["test_sets"][name]["sequences"])
        assert ill["frames"] == ill["pairs"] + n_seq and abs(sum(ill["normalisation"].values()) - 1) < 1e-9, name
        assert ill["median_n_matches"] >= ill["median_n_psc_inliers"] >= 0
    assert "## Illumination" in md and "kitti_derived_night_lit (derived)" in md
    comparison = results["illumination_comparison"]
    assert set(comparison["sets"]) == {"kitti_06", "kitti_01", "kitti_derived_night_dim", "kitti_derived_night_lit"}
    assert comparison["methods"][:2] == ["none", "auto"] and comparison["preset"] == "auto"
    real = comparison["sets"]["kitti_06"]
    assert real["methods"]["auto"] == real["methods"]["none"]  # auto leaves the day clip alone
    assert comparison["sets"]["kitti_derived_night_dim"]["methods"]["auto"]["share_frames_normalised"] == 1.0
    assert "## Illumination normalisation compared (real and derived sets)" in md
    assert "| kitti_derived_night_dim (derived) | auto (preset) |" in md


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


PROBE = (
    "<script>window.addEventListener('load',()=>{const im=[...document.images];"
    "const bad=im.filter(i=>!(i.complete&&i.naturalWidth>0)).length;const d=document.createElement('pre');"
    "d.id='probe';d.textContent='PROBE '+im.length+' '+bad;document.body.appendChild(d);});</script>"
)


def test_report_html_renders_every_image(tiny_demo, tmp_path):
    chromium = _chromium()
    if chromium is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is missing; make setup installs Debian's chromium package")
        pytest.skip("chromium is not installed (make setup installs it)")
    probe = tmp_path / "probe.html"
    probe.write_text(tiny_demo.read_text().replace("</body>", PROBE + "</body>"))
    res = subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--virtual-time-budget=15000",
            "--dump-dom",
            probe.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    found = re.search(r"PROBE (\d+) (\d+)", res.stdout)
    assert found, res.stderr[-2000:]
    n_images, broken = int(found.group(1)), int(found.group(2))
    assert n_images >= 5 and broken == 0  # 5 matrices + 4 trajectory figures here


def test_walkthrough_notebook_runs_on_the_demo(tiny_demo, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    from nbclient import NotebookClient

    monkeypatch.setenv("PAIRVO_DEMO", str(tiny_demo.parent.parent))
    nb = nbformat.read(REPO / "notebooks/walkthrough.ipynb", as_version=4)
    NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(REPO / "notebooks")}}
    ).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 2


def test_bad_demo_config_is_one_line(tmp_path, capsys):
    assert cli(["--config", str(tmp_path / "missing.yaml")]) == 2
    err = capsys.readouterr().err
    assert "demo config not found" in err and "Traceback" not in err
