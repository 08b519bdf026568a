"""report.html: the results object rendered as one self-contained page (the tables of
:mod:`pairvo.pipelines.report.tables`, the figures embedded as PNG data)."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from pairvo.pipelines.report.results import ReportResults
from pairvo.pipelines.report.spread import spread_tables
from pairvo.pipelines.report.tables import data_tables, generalization_rows, method_rows

STYLE = (
    "body{font-family:system-ui,sans-serif;margin:2em;max-width:1200px}table{border-collapse:collapse;"
    "margin:1em 0;font-size:13px}td,th{border:1px solid #ccc;padding:3px 7px;text-align:right}"
    "th{background:#f3f3f3}td:first-child,td:nth-child(2){text-align:left}img{max-width:100%;"
    "margin:.5em 0}.met{color:#176b2c}.miss{color:#a11}"
)


def _img(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    return f'<img alt="{html.escape(Path(path).stem)}" src="data:image/png;base64,{data}">'


def _table(title: str, header: list[str], rows: list[list[str]]) -> list[str]:
    esc = html.escape
    return (
        [f"<h2>{esc(title)}</h2><table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in header) + "</tr>"]
        + ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows]
        + ["</table>"]
    )


def render_html(results: ReportResults) -> str:
    """report.html's text; the figures are ``results.figures``' PNG files, read and embedded."""
    esc = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>pairvo scenario report</title><style>",
        STYLE + "</style></head><body>",
        "<h1>pairvo scenario generalization report</h1>",
        f"<p>Generated {esc(results.generated)}; feature preset <code>{esc(str(results.feature_preset))}"
        f"</code>; wall time {results.wall_time_s:.0f} s. Every column says whether its test data is "
        "real, derived or synthetic.</p><h2>Goals</h2><ul>",
    ]
    for g in results.goals:
        cls = "met" if g["met"] else "miss"
        parts.append(f"<li class='{cls}'><b>{'MET' if g['met'] else 'NOT MET'}</b>: {esc(g['goal'])}</li>")
    parts.append("</ul><h2>Methods</h2><table><tr><th>method</th><th>description</th></tr>")
    parts += [f"<tr><td>{esc(m)}</td><td style='text-align:left'>{esc(d)}</td></tr>" for m, d in method_rows(results)]
    parts.append(
        "</table><h2>Generalization figure</h2><table><tr><th>method</th><th>cross / in-scenario ATE</th></tr>"
    )
    parts += [f"<tr><td>{esc(m)}</td><td>{v}</td></tr>" for m, v in generalization_rows(results)]
    parts.append("</table>")
    for table in data_tables(results) + spread_tables(results):
        parts += _table(table.title, table.header, table.rows)
        if table.caption:
            parts.append(f"<p>{esc(table.caption)}</p>")
    parts.append("<h2>Metric ATE matrices</h2>")
    parts += [_img(p) for p in results.figures.get("matrices", [])]
    parts.append("<h2>Trajectories and error along the path</h2>")
    parts += [_img(p) for p in results.figures.get("trajectories", [])]
    parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{esc(n)}</li>" for n in results.notes) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)
