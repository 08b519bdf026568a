"""The scenario report, config in, files out: :func:`scenario_report` runs the grid
(:func:`pairvo.pipelines.report.grid.run_grid`) and writes what it found, each file atomically:
``results.json``, ``report.md`` and ``report.html`` (beside ``figures/`` and ``data/``)."""

from __future__ import annotations

import os
from pathlib import Path

from pairvo.core.atomic import atomic_write_text
from pairvo.pipelines.report.config import ReportConfig
from pairvo.pipelines.report.grid import run_grid
from pairvo.pipelines.report.html_page import render_html
from pairvo.pipelines.report.markdown import render_markdown
from pairvo.pipelines.report.results import ReportResults

#: the files :func:`write_report` writes in the report folder
REPORT_FILES = ("results.json", "report.md", "report.html")


def write_report(results: ReportResults, out: str | os.PathLike) -> Path:
    """Write ``results`` into ``out``: results.json, report.md, report.html; → report.html."""
    out = Path(out)
    atomic_write_text(out / "results.json", results.to_json())
    atomic_write_text(out / "report.md", render_markdown(results))
    return atomic_write_text(out / "report.html", render_html(results))


def scenario_report(config: ReportConfig, out: str | os.PathLike) -> Path:
    """Train what is missing, evaluate every method everywhere, write the report; → report.html."""
    return write_report(run_grid(config, Path(out)), out)
