"""No function or method in the source packages is over 100 lines (from ``def`` to its end, decorators
not counted): a longer one is split along its seams into helpers a reader can follow alone."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: the folders that install as pairvo.core, pairvo.configs, pairvo.features, pairvo.models, pairvo.pipelines
PACKAGES = ("core", "configs", "features", "models", "pipelines")
MAX_LINES = 100


def long_functions(root: Path, packages: tuple[str, ...] = PACKAGES, limit: int = MAX_LINES) -> list[str]:
    """``file:line name length`` of every function or method under ``root/<package>`` longer than ``limit``
    lines (nested functions included, each counted on its own), in file and line order."""
    found = []
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            for node in ast.walk(tree):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    assert node.end_lineno is not None
                    length = node.end_lineno - node.lineno + 1  # lineno is the `def` line, after any decorator
                    if length > limit:
                        found.append((path.relative_to(root).as_posix(), node.lineno, node.name, length))
    return [f"{file}:{line} {name} {length}" for file, line, name, length in sorted(found)]


def test_no_function_is_over_100_lines():
    offenders = long_functions(REPO)
    assert not offenders, f"functions over {MAX_LINES} lines (split them along their seams):\n" + "\n".join(offenders)


def test_a_planted_long_function_is_found(tmp_path):
    pkg = tmp_path / "core" / "sub"
    pkg.mkdir(parents=True)
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_LINES - 1))  # with the `def` line: exactly the limit
    (pkg / "ok.py").write_text(f"@decorator\n@another\ndef at_the_limit():\n{body}")
    (pkg / "long.py").write_text(
        "import os\n\n\n"
        f"class Holder:\n    @staticmethod\n    def method():\n{body.replace('    ', '        ')}        return 1\n\n"
        f"async def also_long():\n{body}    return 2\n"
    )
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_x.py").write_text(f"def test_long():\n{body}    pass\n")  # not a source package
    assert long_functions(tmp_path) == ["core/sub/long.py:6 method 101", "core/sub/long.py:108 also_long 101"]
    assert long_functions(tmp_path, limit=MAX_LINES + 1) == []
