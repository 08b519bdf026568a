"""Render one short test sequence of each motion and street case of ``configs/synth/motion_tests.yaml``.

    python benchmarks/render_motion_cases.py /tmp/pairvo_renders [--frames 100] [--cases stop_and_go creep]

Each case goes to ``OUT/<case>/test/00`` (KITTI layout with depth, object ids and ``scene.json``; see
:mod:`pairvo.pipelines.synth.writer`), rendered at the presets' 620x188 with ``synthesize`` (a finished case with
the same fingerprint is kept). Prints one line per case: its folder and what its trajectory did (motion,
standing intervals, turn, mean speed). No timing claims: the render time it prints is this machine's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from pairvo.pipelines.synth.presets import load_cases  # noqa: E402
from pairvo.pipelines.synth.sequences import synthesize  # noqa: E402

CASES_FILE = ROOT / "configs" / "synth" / "motion_tests.yaml"


def render_cases(
    out: Path, frames: int, names: list[str] | None = None, workers: int = 1, overwrite: bool = False
) -> dict[str, Path]:
    """Render the cases ``names`` (default: all) of :data:`CASES_FILE` into ``out``; their folders by name."""
    cases = load_cases(CASES_FILE)
    unknown = sorted(set(names or []) - set(cases))
    if unknown:
        raise SystemExit(f"unknown case(s) {unknown}; the cases are {sorted(cases)}")
    folders = {}
    for name in names or list(cases):
        folders[name] = (
            synthesize(
                cases[name], out, "test", 1, frames, seed=0, workers=workers, overwrite=overwrite, progress=False
            )
            / "00"
        )
    return folders


def describe(folder: Path) -> str:
    """One line on what a rendered sequence's trajectory did (from its scene.json)."""
    traj = json.loads((folder / "scene.json").read_text(encoding="utf-8"))["trajectory"]
    parts = [f"motion {traj.get('motion', 'drive')}", f"mean speed {traj['mean_speed']:.2f} m/s"]
    if traj.get("stands"):
        parts.append("stands " + ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in traj["stands"]))
    if "turn" in traj:
        t = traj["turn"]
        parts.append(f"turn {t['angle_deg']:.0f} deg at r {t['radius_m']:.1f} m, {t['speed']:.1f} m/s")
    if "yaw_rate_deg_per_frame" in traj:
        parts.append(f"yaw up to {traj['yaw_rate_deg_per_frame']:.2f} deg/frame")
    return "; ".join(parts)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out", type=Path)
    p.add_argument("--frames", type=int, default=100)
    p.add_argument("--cases", nargs="*")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--overwrite", action="store_true", help="replace cases rendered with another config")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    for name, folder in render_cases(args.out, args.frames, args.cases, args.workers, args.overwrite).items():
        print(f"{name}: {folder}  ({describe(folder)})")
    print(f"rendered in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
