"""The spread over training seeds (``seeds:`` of the report config): every cell's figures and the
generalization figure of each seed, as mean ± sample standard deviation (results.json's
``seed_spread``, :func:`seed_spread`), and the report's tables of it (:func:`spread_tables`).

Only the seeded methods (pairvo_lstm; the baselines whose config has a ``seed``) are trained once
per seed; a deterministic method is fitted and scored once, so its spread is none by construction
(``"deterministic": true``, one value, std null) rather than a measured zero."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from pairvo.core.scenarios import TRAIN_SCENARIOS
from pairvo.pipelines.report.results import ReportResults
from pairvo.pipelines.report.scoring import Cell, generalization
from pairvo.pipelines.report.tables import Table, fmt

SPREAD_TITLE = "Spread over seeds: headline figures, mean ± std"
SPREAD_GENERALIZATION_TITLE = "Spread over seeds: generalization figure (cross / in-scenario ATE), mean ± std"
#: the main matrices' figures the spread table shows: (cell key, column, shown on real-frame sets only)
SPREAD_COLUMNS = (
    ("t_err_pct", "t_err [%]", False),
    ("r_err_deg_per_100m", "r_err [°/100 m]", False),
    ("ate_se3_m", "ATE SE(3) [m]", False),
    ("speed_rmse_mps", "speed RMSE [m/s]", False),
    ("drift_pct", "drift [% of distance]", True),
)
#: a cell's labels (copied into its spread entry), and the counts that are no metric (the same every seed)
_LABELS = ("method", "train", "test", "data")
_COUNTS = frozenset({"n_pairs", "n_pairs_t"})


def stats(values: Sequence[float | None]) -> dict:
    """{"mean", "std", "n", "values"} of one figure's per-seed ``values`` (None: that seed has no
    such figure, left out of the mean): ``std`` is the sample standard deviation (ddof = 1), None
    for fewer than two values; ``n`` the values counted."""
    got = [float(v) for v in values if v is not None and np.isfinite(v)]
    return {
        "mean": float(np.mean(got)) if got else None,
        "std": float(np.std(got, ddof=1)) if len(got) > 1 else None,
        "n": len(got),
        "values": [None if v is None else float(v) for v in values],
    }


def _metric_keys(cell: dict) -> list[str]:
    """The keys of a cell dict (or one of its motion subsets) that hold a figure: a number or None."""
    return [
        k
        for k, v in cell.items()
        if k not in _LABELS
        and k not in _COUNTS
        and (v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)))
    ]


def cell_spread(per_seed: list[dict], seeds: list[int], deterministic: bool) -> dict:
    """One method × train × test entry of ``seed_spread`` from its :meth:`Cell.to_dict` per seed
    (in ``seeds``' order): :func:`stats` of every figure the cell has, and of each motion subset's."""
    first = per_seed[0]
    subsets = first.get("motion_subsets") or {}
    return {
        **{k: first[k] for k in _LABELS},
        "deterministic": deterministic,
        "seeds": list(seeds),
        "metrics": {k: stats([c.get(k) for c in per_seed]) for k in _metric_keys(first)},
        "motion_subsets": {
            kind: {
                k: stats([(c.get("motion_subsets") or {}).get(kind, {}).get(k) for c in per_seed])
                for k in _metric_keys(figures)
            }
            for kind, figures in subsets.items()
        },
    }


def seed_spread(seed_cells: dict[int, list[Cell]], seeded: set[str], methods: Iterable[str]) -> dict | None:
    """results.json's ``seed_spread`` from {seed: that seed's cells} (the first seed's hold every
    method, a later seed's the ``seeded`` methods only); None for a single seed (no spread).

    → {"seeds": [...], "cells": [:func:`cell_spread` per method × train × test, the first seed's
    order], "generalization_ate": {method: :func:`stats` of the per-seed
    :func:`~pairvo.pipelines.report.scoring.generalization` figure + "seeds", "deterministic"}}."""
    if len(seed_cells) < 2:
        return None
    seeds = list(seed_cells)
    by_seed = {s: {(c.method, c.train, c.test): c.to_dict() for c in cells} for s, cells in seed_cells.items()}
    cells = []
    for key in by_seed[seeds[0]]:
        had = [s for s in seeds if key in by_seed[s]]
        cells.append(cell_spread([by_seed[s][key] for s in had], had, key[0] not in seeded))
    gen = {}
    for m in methods:
        had = [s for s in seeds if any(c.method == m for c in seed_cells[s])]
        gen[m] = {
            **stats([generalization(seed_cells[s], m) for s in had]),
            "seeds": had,
            "deterministic": m not in seeded,
        }
    return {"seeds": seeds, "cells": cells, "generalization_ate": gen}


def mean_pm_std(figure: dict | None, deterministic: bool, digits: int = 3) -> str:
    """A :func:`stats` entry as text: "mean ± std"; a deterministic method's one value alone; "(n = 1)"
    after a seeded method's mean that only one seed measured; "–" for none."""
    if not figure or figure.get("mean") is None:
        return "–"
    mean = fmt(figure["mean"], digits)
    if deterministic:
        return mean
    if figure.get("std") is None:
        return f"{mean} (n = 1)"
    return f"{mean} ± {fmt(figure['std'], digits)}"


def _seeds_label(entry: dict) -> str:
    return "deterministic" if entry["deterministic"] else str(len(entry["seeds"]))


def spread_rows(results: ReportResults) -> tuple[list[str], list[list[str]]]:
    """The headline figures' mean ± std: a row per method × train × test (the matrices' order);
    drift on the real-frame sets (real, derived) only, as in the goals."""
    spread = results.seed_spread or {}
    methods, tests = list(results.methods), list(results.test_sets)

    def order(c: dict) -> tuple[int, int, int]:
        def at(seq: list[str], v: str) -> int:
            return seq.index(v) if v in seq else len(seq)

        return at(methods, c["method"]), at(list(TRAIN_SCENARIOS), c["train"]), at(tests, c["test"])

    header = ["method", "train", "test set", "seeds"] + [label for _, label, _ in SPREAD_COLUMNS]
    rows = []
    for c in sorted(spread.get("cells", []), key=order):
        oracle = (results.methods.get(c["method"]) or {}).get("oracle")
        figures = [
            mean_pm_std(c["metrics"].get(key), c["deterministic"]) if c["data"] != "synthetic" or not real_only else "–"
            for key, _, real_only in SPREAD_COLUMNS
        ]
        rows.append(
            [c["method"] + (" (oracle)" if oracle else ""), c["train"], f"{c['test']} ({c['data']})", _seeds_label(c)]
            + figures
        )
    return header, rows


def spread_generalization_rows(results: ReportResults) -> tuple[list[str], list[list[str]]]:
    """The generalization figure's mean ± std per method, and each seed's value."""
    spread = results.seed_spread or {}
    header = ["method", "seeds", "cross / in-scenario ATE", "per seed"]
    rows = [
        [
            m,
            _seeds_label(g),
            mean_pm_std(g, g["deterministic"]),
            ", ".join(f"{s}: {fmt(v)}" for s, v in zip(g["seeds"], g["values"], strict=True)),
        ]
        for m, g in (spread.get("generalization_ate") or {}).items()
    ]
    return header, rows


def _spread_caption(results: ReportResults) -> str:
    spread = results.seed_spread or {}
    seeds = spread.get("seeds") or []
    deterministic = [
        m for m in results.methods if any(c["method"] == m and c["deterministic"] for c in spread.get("cells", []))
    ]
    return (
        f"Mean ± sample standard deviation (ddof = 1) over {len(seeds)} training seeds "
        f"({', '.join(map(str, seeds))}) of every seeded method, each trained once per seed on the same corpus; "
        + (
            f"deterministic methods ({', '.join(deterministic)}) take no seed: fitted (or loaded) and scored "
            "once, they show their one value. "
            if deterministic
            else ""
        )
        + f"Every other table and figure uses the models of seed {seeds[0] if seeds else '–'}; results.json's "
        'seed_spread holds every figure of every cell per seed. "(n = 1)": only one seed had the figure.'
    )


def spread_tables(results: ReportResults) -> list[Table]:
    """The "Spread over seeds" tables when the results hold a spread (more than one seed), else none."""
    if not results.seed_spread:
        return []
    caption = _spread_caption(results)
    return [
        Table(SPREAD_TITLE, *spread_rows(results), caption),
        Table(SPREAD_GENERALIZATION_TITLE, *spread_generalization_rows(results)),
    ]
