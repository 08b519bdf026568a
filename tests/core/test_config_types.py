"""Every config kind checks its values' types and declared ranges when it is read, through one
mechanism (:func:`pairvo.core.config.build`: annotations, ``Literal``/enum choices and
:class:`~pairvo.core.config.Range` declarations), and the error names the file and the line of the
offending key. Each case edits a shipped config (one key) and loads it with the loader its command uses."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import pytest

from pairvo import configs
from pairvo.core.config import Range, build, check_ranges
from pairvo.core.errors import ConfigError, FieldError

CONFIGS = configs.checkout_root() / "configs"


def _extract(path: Path, tmp: Path):
    from pairvo.features.preset import load_feature_preset

    return load_feature_preset(path)


def _synth(path: Path, tmp: Path):
    from pairvo.pipelines.synth.presets import load_synth_preset

    return load_synth_preset(path.stem, preset_dir=path.parent)


def _cases(path: Path, tmp: Path):
    from pairvo.pipelines.synth.presets import load_cases

    return load_cases(path)


def _scenario(path: Path, tmp: Path):
    from pairvo.pipelines.training.scenario import load_scenario_config

    return load_scenario_config(path)


def _baselines(path: Path, tmp: Path):
    from pairvo.pipelines.baselines import load_baselines_config

    return load_baselines_config(path)


def _report(path: Path, tmp: Path):
    from pairvo.pipelines.report.config import load_report_config

    return load_report_config(path, base=tmp)


def _chain(path: Path, tmp: Path):
    from pairvo.pipelines.corpus.chain import load_chain_config

    return load_chain_config(path)


#: the loader each config kind's command reads it with
LOADERS = {
    "extract": _extract,
    "synth": _synth,
    "cases": _cases,
    "scenario": _scenario,
    "baselines": _baselines,
    "report": _report,
    "demo": _chain,
    "corpus": _chain,
}
#: (config kind, shipped file, text replaced, its replacement, what the error says); the offending
#: key is on the first line of the replacement that differs from the shipped file
CASES = [
    # extraction presets: features.preset (job:) and features.pair.FeatureConfig (detect, match, psc, road)
    (
        "extract",
        "extract/sift.yaml",
        "normalise: auto}",
        "normalise: auto, auto_dark_level: forty}",
        "detect.auto_dark_level must be a finite number, got 'forty'",
    ),
    ("extract", "extract/sift.yaml", "detector: sift,", "detector: sieve,", "detect.detector is 'sieve'"),
    ("extract", "extract/sift.yaml", "n_features: 2000", "n_features: 4", "detect.n_features must be >= 8, got 4"),
    ("extract", "extract/sift.yaml", "mutual: false", "mutual: 'no'", "match.mutual must be true or false"),
    ("extract", "extract/sift.yaml", "ratio: 0.8", "ratio: 1.5", "match.ratio must be in (0, 1], got 1.5"),
    ("extract", "extract/sift.yaml", "enabled: true,", "enabled: 1,", "psc.enabled must be true or false, got 1"),
    (
        "extract",
        "extract/sift.yaml",
        "min_cluster: 15}",
        "min_cluster: 15, dc_quantile: 0.7}",
        "psc.dc_quantile must be in (0, 0.5), got 0.7",
    ),
    ("extract", "extract/sift.yaml", "job:", "road: {iters: many}\njob:", "road.iters must be an integer"),
    ("extract", "extract/sift.yaml", "job:", "road: {tol_px: -1}\njob:", "road.tol_px must be > 0, got -1"),
    (
        "extract",
        "extract/sift.yaml",
        "chunk_frames: 200",
        "chunk_frames: lots",
        "job.chunk_frames must be an integer, got 'lots'",
    ),
    ("extract", "extract/sift.yaml", "chunk_frames: 200", "chunk_frames: 0", "job.chunk_frames must be >= 1, got 0"),
    # synth presets: pipelines.synth.config (camera, trajectory, scene, photometry)
    ("synth", "synth/park.yaml", "  fps: 10.0", "  fps: fast", "camera.fps must be a finite number, got 'fast'"),
    (
        "synth",
        "synth/park.yaml",
        "  layout: park",
        "  layout: park\n  moving_objects: 'no'",
        "scene.moving_objects must be true or false, got 'no'",
    ),
    (
        "synth",
        "synth/park.yaml",
        "  building_size: [8.0, 20.0]",
        "  building_size: [8.0, big]",
        "scene.building_size[1] must be a finite number, got 'big'",
    ),
    ("synth", "synth/park.yaml", "  msaa: 1", "  msaa: 3", "camera.msaa must be one of [1, 2, 4, 8], got 3"),
    (
        "synth",
        "synth/park.yaml",
        "  ground_macro: 0.7",
        "  ground_macro: 1.7",
        "scene.ground_macro must be 0–1, got 1.7",
    ),
    (
        "synth",
        "synth/park.yaml",
        "  height_m: 1.65",
        "  height_m: 100",
        "camera.height_m must be 0.05–50 m above the road",
    ),
    ("synth", "synth/park.yaml", "  speed_min: 2.0", "  speed_min: -2.0", "trajectory.speed_min must be > 0, got -2.0"),
    # a check across fields (SynthConfig.validate) is at the line of the key it names
    (
        "synth",
        "synth/park.yaml",
        "  speed_max: 6.0",
        "  speed_max: 1.0",
        "trajectory.speed_max must be at least speed_min (2.0), got 1.0",
    ),
    # the render cases overlay: a case's section overrides are checked at their own lines
    (
        "cases",
        "synth/motion_tests.yaml",
        "pan_yaw_rate_deg: [1.0, 1.5]",
        "pan_yaw_rate_deg: [1.0, fast]",
        "trajectory.pan_yaw_rate_deg[1] must be a finite number, got 'fast'",
    ),
    (
        "cases",
        "synth/motion_tests.yaml",
        "    stop_decel: [2.0, 2.5]",
        "    stop_decel: [-2.0, 2.5]",
        "trajectory.stop_decel[0] must be > 0, got -2.0",
    ),
    # scenario configs: pipelines.training.scenario, models.train_config (train:), models.net_config (net:)
    ("scenario", "scenarios/park.yaml", "  lr: 0.003", "  lr: fast", "train.lr must be a finite number, got 'fast'"),
    (
        "scenario",
        "scenarios/park.yaml",
        "tokens_per_pair: 128",
        "tokens_per_pair: lots",
        "tokens_per_pair must be an integer, got 'lots'",
    ),
    (
        "scenario",
        "scenarios/park.yaml",
        "  monitor: val_loss",
        "  monitor: val_loss\n  threshold_scale: relative",
        "train.threshold_scale must be one of ['absolute', 'initial', 'first_epoch'], got 'relative'",
    ),
    ("scenario", "scenarios/park.yaml", "  window: 16", "  window: 0", "train.window must be >= 1, got 0"),
    ("scenario", "scenarios/park.yaml", "net: {}", "net: {dropout: 1.5}", "net.dropout must be in [0, 1), got 1.5"),
    (
        "scenario",
        "scenarios/park.yaml",
        "camera_height_m: 1.65",
        "camera_height_m: 100",
        "camera_height_m must be 0.05–50 m above the road (KITTI's car: 1.65 m), got 100",
    ),
    # baselines: pipelines.baselines (each baseline's config dataclass)
    (
        "baselines",
        "baselines.yaml",
        "  road_window: 5",
        "  road_window: five",
        "ground_plane.road_window must be an integer, got 'five'",
    ),
    ("baselines", "baselines.yaml", "  optimizer: adam", "  optimizer: sgd", "deepvo.optimizer is 'sgd'"),
    (
        "baselines",
        "baselines.yaml",
        "  smooth_window: 5",
        "  smooth_window: 0",
        "flow_speed.smooth_window must be >= 1, got 0",
    ),
    ("baselines", "baselines.yaml", "channels: [8, 16,", "channels: [0, 16,", "deepvo.channels[0] must be >= 1, got 0"),
    # the scenario report: pipelines.report.config
    (
        "report",
        "report.yaml",
        "turn_threshold_deg_s: 2.0",
        "turn_threshold_deg_s: steep",
        "turn_threshold_deg_s must be a finite number, got 'steep'",
    ),
    (
        "report",
        "report.yaml",
        "  real_drift_pct_max: 3.0",
        "  real_drift_pct_max: low",
        "goals.real_drift_pct_max must be a finite number, got 'low'",
    ),
    ("report", "report.yaml", "  scale: 0.5", "  scale: -1", "real.scale must be in (0, 4], got -1"),
    ("report", "report.yaml", "seeds: [0]", "seeds: [0, -1]", "seeds[1] must be >= 0, got -1"),
    ("report", "report.yaml", "seeds: [0]", "seeds: [0, 0]", "seeds must be distinct, got [0, 0]"),
    (
        "report",
        "report.yaml",
        "  derived_night: true",
        "  derived_night: [foggy]",
        "real.derived_night names unknown variant(s) ['foggy']",
    ),
    # its lstm: overrides of the scenario configs' train: section, checked as train-lstm checks them
    (
        "report",
        "report.yaml",
        "  max_epochs: 40",
        "  max_epochs: forty",
        "lstm.max_epochs must be an integer, got 'forty'",
    ),
    # the chain configs: pipelines.corpus.chain (configs/demo.yaml, configs/corpus.yaml)
    ("demo", "demo.yaml", "workers: 2", "workers: two", "workers must be an integer, got 'two'"),
    ("demo", "demo.yaml", "seed: 0", "seed: -1", "seed must be >= 0, got -1"),
    (
        "demo",
        "demo.yaml",
        "split: val,   sequences: 1, frames: 60}",
        "split: val,   sequences: 1, frames: sixty}",
        "synth[1].frames must be an integer, got 'sixty'",
    ),
    (
        "demo",
        "demo.yaml",
        "split: val,   sequences: 1, frames: 60}",
        "split: value, sequences: 1, frames: 60}",
        "synth[1].split must be one of ['train', 'val', 'test'], got 'value'",
    ),
    # a synth entry's preset overrides, checked when the chain config is read (not when that render starts)
    (
        "demo",
        "demo.yaml",
        "crossing_cars_per_stop: 2.0",
        "crossing_cars_per_stop: -2.0",
        "scene.crossing_cars_per_stop must be >= 0, got -2.0",
    ),
    (
        "corpus",
        "corpus.yaml",
        "  real_scales: [1.0, 0.5]",
        "  real_scales: [1.0, big]",
        "ship.real_scales[1] must be a finite number, got 'big'",
    ),
    (
        "corpus",
        "corpus.yaml",
        "  seed: 0                         # whose",
        "  seed: -1                        # whose",
        "ship.seed must be >= 0, got -1",
    ),
    # the report config's keys a chain config replaces (report_overrides), at the chain config's lines
    ("corpus", "corpus.yaml", "  seeds: [0, 1, 2]", "  seeds: [0, 1, -2]", "seeds[2] must be >= 0, got -2"),
    ("corpus", "corpus.yaml", "    stride: 16 ", "    stride: 0  ", "lstm.stride must be >= 1, got 0"),
]


@pytest.mark.parametrize(("kind", "shipped", "old", "new", "needle"), CASES, ids=[f"{c[0]}:{c[4][:40]}" for c in CASES])
def test_a_wrong_type_or_range_is_refused_at_the_keys_file_and_line(tmp_path, kind, shipped, old, new, needle):
    text = (CONFIGS / shipped).read_text(encoding="utf-8")
    assert old in text, f"{shipped} no longer has {old!r}"
    edited = text.replace(old, new, 1)
    path = tmp_path / Path(shipped).name
    path.write_text(edited, encoding="utf-8")
    before, after = text.splitlines(), edited.splitlines()
    line = next(i for i, (a, b) in enumerate(zip(before, after), 1) if a != b)  # the edited key's line
    with pytest.raises(ConfigError) as err:
        LOADERS[kind](path, tmp_path)
    message = str(err.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert needle in message and "\n" not in message, message


def test_the_shipped_configs_load():
    assert set(LOADERS) == {c[0] for c in CASES}  # every kind has its cases
    for kind, shipped in {c[0]: c[1] for c in CASES}.items():
        LOADERS[kind](CONFIGS / shipped, CONFIGS)  # the same loaders take them as they are


@dataclass(frozen=True)
class Options:
    size: Annotated[int, Range(ge=1)] = 4
    rate: Annotated[float, Range(gt=0, le=1)] = 0.5
    spans: tuple[Annotated[float, Range(ge=0)], ...] = ()
    mode: Literal["fast", "slow"] = "fast"
    note: str | None = None

    def __post_init__(self):
        check_ranges(self)
        if self.size > 100 and self.mode == "fast":
            raise FieldError("size", f"must be at most 100 in fast mode, got {self.size}")


@pytest.mark.parametrize(
    ("yaml", "message"),
    [
        ("size: 2.5\n", "c.yaml:1: opt.size must be an integer, got 2.5"),
        ("size: true\n", "c.yaml:1: opt.size must be an integer, got True"),
        ("size: 0\n", "c.yaml:1: opt.size must be >= 1, got 0"),
        ("rate: .nan\n", "c.yaml:1: opt.rate must be a finite number, got nan"),
        ("rate: 0\n", "c.yaml:1: opt.rate must be in (0, 1], got 0"),
        ("spans: [1, x]\n", "c.yaml:1: opt.spans[1] must be a finite number, got 'x'"),
        ("spans: [1, -1]\n", "c.yaml:1: opt.spans[1] must be >= 0, got -1"),
        ("spans: {a: 1}\n", "c.yaml:1: opt.spans must be a list, got {'a': 1}"),
        ("mode: quick\n", "c.yaml:1: opt.mode must be one of ['fast', 'slow'], got 'quick'"),
        ("note: [a]\n", "c.yaml:1: opt.note must be a string, got ['a']"),
        ("mode: fast\nsize: 200\n", "c.yaml:2: opt.size must be at most 100 in fast mode, got 200"),  # across fields
    ],
)
def test_build_checks_annotations_ranges_and_the_dataclass_own_checks_at_the_line(yaml, message):
    with pytest.raises(ConfigError) as err:
        build(Options, configs.parse_yaml(yaml, "c.yaml"), what="opt")
    assert str(err.value) == message


def test_a_config_made_in_code_is_checked_by_the_same_declarations():
    assert Options(size=3, spans=(0.0, 2.0)).spans == (0.0, 2.0)
    with pytest.raises(FieldError, match=r"^size must be >= 1, got 0$"):
        Options(size=0)
    with pytest.raises(ValueError, match=r"^spans\[0\] must be >= 0, got -1.0$"):  # a FieldError is a ValueError too
        Options(spans=(-1.0,))
    with pytest.raises(ConfigError, match=r"^mode must be one of \['fast', 'slow'\], got 'quick'$"):
        Options(mode="quick")  # type: ignore[arg-type]
