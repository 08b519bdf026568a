"""The ``slow`` test tier (``make test-fast`` leaves it out; ``make test`` runs it): which tests
render, train, extract a dataset, build a wheel, run the notebook or start a browser.
``tests/conftest.py`` marks them; a module of its own so tests can read the lists too (each test
folder's ``conftest`` shadows the top one by name).
"""

from __future__ import annotations

#: modules whose every test renders, trains, extracts a dataset, builds a wheel, runs the notebook
#: or starts a browser (through their own module fixtures, mostly)
SLOW_MODULES = {
    "test_build_models.py",
    "test_demo.py",
    "test_frozen_frames.py",
    "test_handheld.py",
    "test_install.py",
    "test_scenario_report.py",
    "test_scenario_report_illumination.py",
    "test_scenario_report_paper.py",
    "test_train_lstm.py",
    "baselines/test_deepvo.py",
    "features/test_extract.py",
    "features/test_extract_signals.py",
    "models/test_training.py",
    "report/test_real_clips.py",
    "report/test_seeds.py",
    "report/test_shipped.py",
    "synth/test_camera_mount.py",
    "synth/test_dusk_lighting.py",
    "synth/test_paired_night.py",
    "synth/test_render_geometry.py",
    "synth/test_synthesize.py",
}
#: fixtures that render and extract: any test using one (directly or through another) is slow
SLOW_FIXTURES = {"tiny_features"}
