"""The report's results object: what the grid found, as results.json holds it, and what the
renderers read (:mod:`pairvo.pipelines.report.markdown`, :mod:`pairvo.pipelines.report.html_page`)."""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pairvo.pipelines.report.config import ReportConfig
from pairvo.pipelines.report.methods import DESCRIPTIONS, ORACLES

#: the optional sections, written to results.json only when the grid produced them
_OPTIONAL = ("illumination_comparison", "seed_spread", "road_cue")


@dataclass(frozen=True)
class ReportResults:
    """Everything the report shows. The fields up to ``road_cue`` are results.json
    (:meth:`to_dict`, in this order); ``figures`` and ``stage_seconds`` are this run's own.

    ``cells``: one :meth:`pairvo.pipelines.report.scoring.Cell.to_dict` per method × train × test;
    ``test_sets``: {name: {"data": synthetic | real | derived, "sequences": [names], "pairs": n}}."""

    generated: str = ""
    wall_time_s: float = 0.0
    features_fingerprint: str | None = None
    feature_preset: str | None = None
    real_camera_height_m: float | None = None
    test_sets: dict[str, dict] = field(default_factory=dict)
    methods: dict[str, dict] = field(default_factory=dict)
    generalization_ate: dict[str, float | None] = field(default_factory=dict)
    goals: list[dict] = field(default_factory=list)
    cells: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    paper_by_sequence: dict | None = None
    motion_subsets: dict | None = None
    day_night: dict | None = None
    cost: dict | None = None
    illumination: dict | None = None
    illumination_comparison: dict | None = None
    #: the spread over training seeds (:func:`pairvo.pipelines.report.spread.seed_spread`); None: one seed
    seed_spread: dict | None = None
    #: each real clip's road-cue ratio (:func:`pairvo.pipelines.report.road_cue.road_cue_ratios`); None: no real clip
    road_cue: dict | None = None
    #: {"matrices": [png], "trajectories": [png]}: the figures the HTML page embeds
    figures: dict[str, list[Path]] = field(default_factory=lambda: {"matrices": [], "trajectories": []})
    #: seconds per stage of this run (logged; not in results.json)
    stage_seconds: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """results.json's content (plain JSON: dicts, lists, numbers, strings)."""
        out = {}
        for f in dataclasses.fields(self):
            if f.name in ("figures", "stage_seconds"):
                continue
            value = getattr(self, f.name)
            if f.name in _OPTIONAL and value is None:
                continue
            out[f.name] = value
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, default=float) + "\n"

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ReportResults:
        """A results.json mapping (or part of one) back to the object, e.g. to render it again."""
        return cls(**data)


def goals(
    config: ReportConfig, cells: list[dict], generalization_ate: dict[str, float | None], model_from_real: str
) -> list[dict]:
    """The report's goals, each {"goal": text, "met": bool, and the figures it compares}; the
    thresholds on each real clip are ``config.goals``' (those goals name their clip under ``set``)."""
    methods = config.methods

    def cell(m, tr, te):
        return next((c for c in cells if c["method"] == m and c["train"] == tr and c["test"] == te), None)

    out: list[dict] = []
    if "pairvo_lstm" not in methods:
        return out
    competitors = [m for m in methods if m != "pairvo_lstm" and m not in ORACLES]
    for sc in config.test_scenarios:
        if sc not in config.train_scenarios:
            continue
        mine = cell("pairvo_lstm", sc, sc)["ate_se3_m"]
        others = {m: cell(m, sc, sc)["ate_se3_m"] for m in competitors}
        ok = all(v is None or mine < v for v in others.values())
        out.append(
            {
                "goal": f"LSTM beats every non-oracle baseline in metric ATE on {sc} (synthetic)",
                "met": bool(ok),
                "lstm": mine,
                "baselines": others,
            }
        )
    out += _real_goals(config, cell, model_from_real)
    gen_lstm, gen_deepvo = generalization_ate.get("pairvo_lstm"), generalization_ate.get("deepvo")
    if gen_lstm is not None and gen_deepvo is not None:
        out.append(
            {
                "goal": "LSTM generalization figure lower than the CNN-LSTM's (DeepVO)",
                "met": bool(gen_lstm < gen_deepvo),
                "lstm": gen_lstm,
                "deepvo": gen_deepvo,
            }
        )
    return out


def _real_goals(config: ReportConfig, cell, model_from_real: str) -> list[dict]:
    """The goals on each real clip (``real.clips``): the LSTM's drift and speed RMSE, each against
    its threshold of ``config.goals``, a pass or fail per clip."""
    assert config.goals is not None and config.real is not None  # ReportConfig.__post_init__ fills them
    drift_max, speed_max = config.goals.real_drift_pct_max, config.goals.real_speed_rmse_mps_max
    out = []
    for name in config.real.real_sets:
        real = cell("pairvo_lstm", model_from_real, name)
        if real is None:
            continue
        out.append(
            {
                "goal": f"real KITTI clip {name} (real): drift (anchored at the first GT pose, no alignment) "
                f"<= {drift_max:g} % of distance (model trained on rendered {model_from_real} data only)",
                "met": bool(real["drift_pct"] is not None and real["drift_pct"] <= drift_max),
                "set": name,
                "value": real["drift_pct"],
            }
        )
        out.append(
            {
                "goal": f"real KITTI clip {name} (real): speed RMSE <= {speed_max:g} m/s",
                "met": bool(real["speed_rmse_mps"] is not None and real["speed_rmse_mps"] <= speed_max),
                "set": name,
                "value": real["speed_rmse_mps"],
            }
        )
    return out


def method_table(config: ReportConfig, descriptions: dict[str, str]) -> dict[str, dict]:
    """results.json's ``methods``: {name: {"oracle", "description"}}; ``descriptions`` (a method's
    own, for one :data:`~pairvo.pipelines.report.methods.DESCRIPTIONS` lacks) fill the gaps."""
    out = {m: {"oracle": m in ORACLES, "description": DESCRIPTIONS.get(m, "")} for m in config.methods}
    for m, d in descriptions.items():
        out[m]["description"] = d
    return out


def notes(config: ReportConfig) -> list[str]:
    """The report's notes: how each figure is measured and where the test data comes from."""
    assert config.real is not None  # ReportConfig.__post_init__ fills it
    return [
        "ms_per_frame is each method's own prediction time per frame pair, measured in this run; the "
        "feature extraction that pairvo_lstm, geometric_* and flow_speed's rotation share is not included.",
        "geometric_oracle takes its step length from the ground truth: a reference, not a competitor.",
        "Every model works in camera heights; metres come from the camera height: the rendered sequence's "
        f"true height (its camera_height column), {config.real.camera_height_m} m "
        "(real.camera_height_m) for the real clips. ground_plane's step is the smoothed road-plane cue "
        "(pairvo.features.road_plane) × that height.",
        "Metric ATE uses SE(3) alignment only (the method must find scale itself); Sim(3) ATE is given beside it.",
        "Drift is the final position error, in % of the ground-truth path length, of the estimate anchored at "
        "the first ground-truth pose (gt_0 · est_0⁻¹ · est_i) with no alignment; results.json also keeps the "
        "SE(3)-aligned final error as drift_se3_pct.",
        _real_note(config),
        "Illumination: the share of each test set's frames by the normalisation they got before detection "
        "(the pairs table's norm0/norm1; n/a where the dataset predates them), and the median matches and "
        "PSC inliers per pair.",
    ]


def _real_note(config: ReportConfig) -> str:
    """The note on where the real and derived test sets come from."""
    assert config.real is not None  # ReportConfig.__post_init__ fills it
    clips = config.real.clips or {}
    if not clips:
        return "No real test set (real.clips is empty): every test set is rendered (synthetic)."
    listed = ", ".join(f"{name} ({Path(folder).name})" for name, folder in clips.items())
    return (
        f"Real test sets (real): the real KITTI clips {listed}, resized by {config.real.scale:g} to the "
        f"renderer's resolution; each is scored by every method, with its road-cue ratio. Derived from the "
        f"real frames of the first, {config.real.derived_from} (real geometry and motion, simulated night "
        "photometry): kitti_derived_night_dim, darkened uniformly, gain-noised and blurred; "
        "kitti_derived_night_lit, the day image relit before the same sensor chain by a headlight cone on the "
        "road ahead, pools under street lamps placed in the world along the ground-truth path, and the lamp "
        "heads saturated with bloom (a road-plane photometric approximation, pairvo.pipelines.report.derived). All "
        "other test sets are rendered (synthetic)."
    )


def now_utc() -> str:
    """results.json's ``generated`` stamp."""
    return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
