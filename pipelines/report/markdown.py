"""report.md: the results object rendered as Markdown (the tables of :mod:`pairvo.pipelines.report.tables`)."""

from __future__ import annotations

from pairvo.pipelines.report.results import ReportResults
from pairvo.pipelines.report.spread import spread_tables
from pairvo.pipelines.report.tables import Table, data_tables, fmt, generalization_rows, method_rows


def _table(table: Table) -> list[str]:
    lines = ["", f"## {table.title}", "", "| " + " | ".join(table.header) + " |", "|" + "---|" * len(table.header)]
    lines += ["| " + " | ".join(r) + " |" for r in table.rows]
    return lines + (["", table.caption] if table.caption else [])


def _goal_line(goal: dict) -> str:
    figures = ", ".join(
        f"{k} {fmt(v) if not isinstance(v, dict) else {kk: fmt(vv) for kk, vv in v.items()}}"
        for k, v in goal.items()
        if k not in ("goal", "met", "set")  # the set is named in the goal's text
    )
    return f"- {'MET' if goal['met'] else 'NOT MET'}: {goal['goal']} — " + figures


def render_markdown(results: ReportResults) -> str:
    """report.md's text."""
    lines = [
        "# pairvo scenario generalization report",
        "",
        f"Generated {results.generated}; feature preset `{results.feature_preset}`; "
        f"wall time {results.wall_time_s:.0f} s.",
        "",
        "## Goals",
        "",
    ]
    lines += [_goal_line(g) for g in results.goals]
    lines += ["", "## Methods", "", "| method | description |", "|---|---|"]
    lines += [f"| {m} | {d} |" for m, d in method_rows(results)]
    lines += [
        "",
        "## Generalization (mean cross-scenario ATE / mean in-scenario ATE; lower is better)",
        "",
        "| method | figure |",
        "|---|---|",
    ]
    lines += [f"| {m} | {v} |" for m, v in generalization_rows(results)]
    for table in data_tables(results) + spread_tables(results):
        lines += _table(table)
    lines += ["", "## Notes", ""] + [f"- {n}" for n in results.notes] + [""]
    return "\n".join(lines)
