"""The repository's layout rules that the code itself cannot state (issue 17).

- The tests depend on the library (and on modules under ``tests/``) only, never on the scripts in
  ``examples/`` and ``benchmarks/``: those are run by hand and may change with a study, so what a
  test needs of them lives in the library (``lbspline_rs.analysis``, ``lbspline_rs.shapes``,
  ``lbspline_rs.fields``) or in ``tests/``.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT_DIRS = ("examples", "benchmarks")


def script_dependencies(tests: Path) -> list[str]:
    """Every import of a module of ``examples/`` or ``benchmarks/`` and every ``sys.path`` change that
    names those folders, in the ``*.py`` files of ``tests`` (as ``"file:line: what"``)."""
    scripts = {p.stem for d in SCRIPT_DIRS for p in (ROOT / d).glob("*.py")}
    own = {p.stem for p in tests.glob("*.py")}
    found = []
    for path in sorted(tests.glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [alias.name.split(".")[0] for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module.split(".")[0]]
            for name in names:
                if name in scripts and name not in own:
                    found.append(f"{path.name}:{node.lineno}: imports {name}")
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr in ("insert", "append", "extend")
                and ast.unparse(node.func.value) == "sys.path"
                and any(d in ast.unparse(node) for d in SCRIPT_DIRS)
            ):
                found.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_tests_do_not_import_examples_or_benchmarks():
    assert script_dependencies(ROOT / "tests") == []
