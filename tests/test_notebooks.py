"""The walk-through notebook is generated from notebooks/build_walkthrough.py (it is executed on
demo outputs in tests/test_demo.py)."""

import importlib.util
from pathlib import Path

import nbformat

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def test_notebook_is_built_from_its_source():
    spec = importlib.util.spec_from_file_location("build_walkthrough", NOTEBOOKS / "build_walkthrough.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    on_disk = nbformat.read(NOTEBOOKS / "walkthrough.ipynb", as_version=4)
    assert [c.source for c in on_disk.cells] == [c.source for c in mod.build().cells], (
        "notebooks/walkthrough.ipynb is stale: run notebooks/build_walkthrough.py"
    )
