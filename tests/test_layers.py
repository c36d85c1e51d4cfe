"""The Rust modules form a one-way stack (tools/check_layers.py; docs/architecture.md, Layers)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("check_layers", ROOT / "tools" / "check_layers.py")
assert _spec is not None and _spec.loader is not None
check_layers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check_layers)


def test_the_source_tree_has_no_upward_reference_or_cycle() -> None:
    src = ROOT / "src"
    assert check_layers.check(src) == []
    assert check_layers.cycles(src) == []


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = tmp_path / "src" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path / "src"


def test_an_upward_reference_is_reported(tmp_path: Path) -> None:
    src = _tree(
        tmp_path,
        {
            "linalg/csr.rs": "use crate::error::LbError;\n",
            "bspline/knots.rs": "use crate::linalg::CsrMatrix;\n/// See [`crate::evolve::Evolver`].\n",
            "patch/fit.rs": "use pyo3::prelude::*;\n",
        },
    )
    bad = check_layers.check(src)
    assert len(bad) == 2
    assert "bspline -> evolve" in bad[0] and "knots.rs:2" in bad[0]
    assert "pyo3" in bad[1]


def test_a_cycle_inside_a_folder_is_reported(tmp_path: Path) -> None:
    src = _tree(
        tmp_path,
        {
            "evolve/a.rs": "use super::b::f;\n",
            "evolve/b.rs": "use super::c::g;\n#[cfg(test)]\nmod tests {\n    use super::super::a::x;\n}\n",
            "evolve/c.rs": "fn g() { super::a::h() }\n",
            "evolve/d.rs": "use super::a::f;\n",
        },
    )
    assert check_layers.cycles(src) == [f"{src / 'evolve'}: files in a cycle: a -> b -> c -> a"]
    (src / "evolve" / "c.rs").write_text("fn g() {}\n")
    assert check_layers.cycles(src) == []
