"""The direction of dependency, checked on the source (ast), below the one import name ``pairvo``:
core ← configs ← features ← models ← pipelines.

core imports only the standard library, numpy and scipy (its rotations); configs (the YAML loader and the packaged
presets) imports core; features imports core and configs; models imports those and features; the
jobs (files directly in pipelines/) sit on top, and the libraries under pipelines/ (readers, synth,
extraction, training, baselines, report, common) never import a job.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LAYERS = {"core": 0, "configs": 1, "features": 2, "models": 3, "pipelines": 4}
CORE_THIRD_PARTY = {"numpy", "scipy"}


def module_name(path: Path, root: Path) -> str:
    """The module's name below ``pairvo`` (``features/pair.py`` → ``features.pair``)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def below_pairvo(target: str) -> str:
    """``pairvo.features.pair`` → ``features.pair``; a bare ``features.pair`` (the old top-level names,
    which an install no longer has) → ``<bare>.features.pair``, reported as such."""
    if target == "pairvo" or target.startswith("pairvo."):
        return target[len("pairvo.") :]
    return f"<bare>.{target}" if target.split(".")[0] in LAYERS else target


def imported_modules(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, absolute module) for every import in ``path``, relative ones resolved; function-level too."""
    me = module_name(path, root).split(".")
    package = me if path.name == "__init__.py" else me[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, below_pairvo(a.name)) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package[: len(package) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = below_pairvo(node.module or "")
            found.append((node.lineno, base))
            # ``from pipelines import train_lstm`` imports the submodule
            found += [(node.lineno, f"{base}.{a.name}") for a in node.names]
    return found


def job_modules(root: Path) -> set[str]:
    return {f"pipelines.{p.stem}" for p in (root / "pipelines").glob("*.py") if p.stem != "__init__"}


def import_violations(root: Path) -> list[str]:
    """Every import that runs against the layers, as ``file:line: a -> b (why)``."""
    jobs = job_modules(root)
    bad = []
    for package, rank in LAYERS.items():
        for path in sorted((root / package).rglob("*.py")):
            me = module_name(path, root)
            seen: set[int] = set()  # one finding per import statement
            for line, target in imported_modules(path, root):
                if line in seen:
                    continue
                top = target.split(".")[0]
                where = f"{path.relative_to(root)}:{line}: {me} -> {target}"
                if top == "<bare>":
                    why = "the old top-level name: import it as pairvo." + target.split(".", 1)[1]
                elif top in LAYERS and LAYERS[top] > rank:
                    why = f"upward: {package} may not import {top}"
                elif (
                    package == "core"
                    and top not in LAYERS
                    and top not in sys.stdlib_module_names
                    and top not in CORE_THIRD_PARTY
                ):
                    why = "core imports only the standard library, numpy and scipy"
                elif target in jobs and me not in jobs:
                    why = "a library imports a job"
                else:
                    continue
                seen.add(line)
                bad.append(f"{where} ({why})")
    return bad


def test_no_import_runs_against_the_layers():
    bad = import_violations(REPO)
    assert not bad, "\n".join(bad)


def test_every_file_directly_in_pipelines_is_a_job():
    for path in sorted((REPO / "pipelines").glob("*.py")):
        if path.stem == "__init__":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert "cli" in names, f"{path.relative_to(REPO)} has no cli(): library code belongs in a subpackage"


@pytest.mark.parametrize(
    "planted, why",
    [
        ("features/bad.py", "upward"),
        ("core/bad.py", "upward"),
        ("models/readers_user.py", "upward"),
        ("pipelines/readers/bad.py", "a library imports a job"),
        ("core/third.py", "standard library, numpy and scipy"),
        ("models/bare.py", "the old top-level name"),
    ],
)
def test_a_planted_import_against_the_layers_is_found(tmp_path, planted, why):
    for package in LAYERS:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "pipelines" / "readers").mkdir()
    (tmp_path / "pipelines" / "readers" / "__init__.py").write_text("")
    (tmp_path / "pipelines" / "a_job.py").write_text("def cli():\n    pass\n")
    body = {
        "features/bad.py": "def f():\n    from pairvo.models.net import MotionNet\n",
        "core/bad.py": "from pairvo.features import pair\n",
        "models/readers_user.py": "from pairvo.pipelines.readers import open_sequence\n",
        "pipelines/readers/bad.py": "from pairvo.pipelines import a_job\n",
        "core/third.py": "import yaml\n",
        "models/bare.py": "from features.pair import PairStream\n",
    }[planted]
    (tmp_path / planted).write_text(body)
    bad = import_violations(tmp_path)
    assert len(bad) == 1 and why in bad[0] and planted in bad[0], bad
