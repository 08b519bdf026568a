"""The report's figures: each test sequence's trajectories (every method's, top-down) and each
method's train × test matrix of metric ATE, as PNG files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pairvo.core.geometry import compose_relative
from pairvo.core.metrics import Alignment
from pairvo.pipelines.report.config import ReportConfig
from pairvo.pipelines.report.scoring import Cell


def report_figures(
    config: ReportConfig,
    test_sets: dict,
    predictions: dict[tuple[str, str, str], np.ndarray],
    cells: list[Cell],
    fig_dir: Path,
    model_from_real: str,
) -> dict[str, list[Path]]:
    """Write the figures into ``fig_dir``; → {"trajectories": [png], "matrices": [png]}.

    ``predictions``: (method, train scenario, sequence name) → its (N + 1, 4, 4) estimated poses."""
    from pairvo.pipelines.common.plots import plot_heatmap, plot_methods_top_down  # matplotlib only when drawing

    figs: dict[str, list[Path]] = {"trajectories": [], "matrices": []}
    assert config.real is not None  # ReportConfig.__post_init__ fills it
    kinds = config.real.set_kinds()
    for test, seqs in test_sets.items():
        train = test if test in config.train_scenarios else model_from_real
        for seq in seqs:
            gt = compose_relative(seq.tensors.target.astype(np.float64))
            ests = {
                m: predictions[(m, train, seq.tensors.name)]
                for m in config.methods
                if (m, train, seq.tensors.name) in predictions
            }
            stem = seq.tensors.name.replace("/", "__")
            figs["trajectories"].append(
                plot_methods_top_down(
                    gt,
                    ests,
                    Alignment.SE3,
                    fig_dir / f"traj-{stem}.png",
                    title=f"{seq.tensors.name} ({kinds.get(test, 'synthetic')}), models trained on {train}",
                )
            )
    cols = list(test_sets)
    trains = list(config.train_scenarios)
    for method in config.methods:
        mat = np.full((len(trains), len(cols)), np.nan)
        for c in cells:
            if c.method == method:
                v = c.to_dict()["ate_se3_m"]
                mat[trains.index(c.train), cols.index(c.test)] = np.nan if v is None else v
        figs["matrices"].append(
            plot_heatmap(
                mat,
                [f"train {t}" for t in trains],
                [f"{c} ({kinds.get(c, 'synthetic')})" for c in cols],
                fig_dir / f"matrix-{method}.png",
                title=f"{method}: metric ATE (SE(3)) [m]",
                label="ATE [m]",
            )
        )
    return figs
