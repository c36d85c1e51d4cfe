"""The repository's layout rules that the code itself cannot state (issue 17).

- The tests depend on the library (and on modules under ``tests/``) only, never on the scripts in
  ``examples/`` and ``benchmarks/``: those are run by hand and may change with a study, so what a
  test needs of them lives in the library (``lbspline_rs.analysis``, ``lbspline_rs.shapes``,
  ``lbspline_rs.fields``) or in ``tests/``.
- Code, docstrings and tests cite the repository's own design document, ``docs/architecture.md``, by
  section (``docs/architecture.md, Conventions``), and no document that the repository lacks.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT_DIRS = ("examples", "benchmarks")
#: The folders whose text files the citation checks read.
CITING_DIRS = ("python", "tests", "benchmarks", "examples")
ARCHITECTURE = "docs/architecture.md"
#: ``docs/architecture.md, <Section>``: the section name runs to the next punctuation mark.
CITATION = re.compile(re.escape(ARCHITECTURE) + r",\s+([^.,;:()\n]+)")
#: The design document of an earlier layout (spelt in two parts so that this file does not cite it).
MISSING_DOC = "DESIGN" + ".md"


def citing_files() -> list[Path]:
    return sorted(p for d in CITING_DIRS for p in (ROOT / d).rglob("*") if p.suffix in (".py", ".pyi", ".md", ".toml"))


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


def test_nothing_cites_a_document_the_repository_lacks():
    assert not (ROOT / MISSING_DOC).exists()
    found = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in citing_files()
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if MISSING_DOC in line
    ]
    assert found == [], f"{MISSING_DOC} is not in this repository; cite {ARCHITECTURE} (by section) instead"


def test_architecture_citations_name_sections_of_the_document():
    cited = {
        (m.group(1).strip(), str(p.relative_to(ROOT)))
        for p in citing_files()
        if p.relative_to(ROOT) != Path("tests", Path(__file__).name)  # its docstring shows the form
        for m in CITATION.finditer(" ".join(p.read_text(encoding="utf-8").split()))
    }
    assert cited, f"nothing cites {ARCHITECTURE}"
    doc = ROOT / ARCHITECTURE
    if not doc.exists():
        pytest.skip(f"{ARCHITECTURE} is not written yet")
    lines = doc.read_text(encoding="utf-8").splitlines()
    headings = [line.lstrip("#").strip().lower() for line in lines if line.startswith("#")]
    missing = sorted((name, where) for name, where in cited if not any(name.lower() in h for h in headings))
    assert missing == [], f"sections cited but not headings of {ARCHITECTURE}: {missing}"
