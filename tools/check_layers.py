#!/usr/bin/env python3
"""Check that the Rust modules form a one-way stack (docs/architecture.md, "Layers").

Every ``crate::<module>`` reference in ``src/`` (code, ``use`` lines and doc links alike) must name a
module of a lower layer than the file's own, and only ``src/python/`` may name ``pyo3`` or
``numpy``. Inside a module folder, the files' ``super::<file>`` references must not form a cycle
(test files excepted), so that each folder reads in one order too. Prints each offence and exits 1
if there is any.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

#: Lowest first. A module may name the modules of lower layers only (`lib.rs` names all).
LAYERS = [
    ("error", "simd"),
    ("linalg",),
    ("geometry",),
    ("bspline",),
    ("patch",),
    ("operators",),
    ("evolve",),
    ("python",),
]
RANK = {m: i for i, layer in enumerate(LAYERS) for m in layer}
REF = re.compile(r"\bcrate::([a-z_]+)")
FFI = re.compile(r"\b(pyo3|numpy)::")


def module_of(path: Path, src: Path) -> str | None:
    rel = path.relative_to(src)
    if rel.parts == ("lib.rs",):
        return None
    return rel.parts[0].removesuffix(".rs")


def check(src: Path) -> list[str]:
    bad: list[str] = []
    for path in sorted(src.rglob("*.rs")):
        own = module_of(path, src)
        if own is None:
            continue
        if own not in RANK:
            bad.append(f"{path}: module {own!r} is not in tools/check_layers.py's LAYERS")
            continue
        for no, line in enumerate(path.read_text().splitlines(), 1):
            for m in REF.finditer(line):
                target = m.group(1)
                if target not in RANK:
                    bad.append(f"{path}:{no}: unknown module crate::{target}")
                elif target != own and RANK[target] >= RANK[own]:
                    bad.append(f"{path}:{no}: {own} -> {target} (not below it)")
            if own != "python" and FFI.search(line):
                bad.append(f"{path}:{no}: {own} names pyo3/numpy (only src/python may)")
    return bad


SIBLING = re.compile(r"\bsuper::([a-z_]+)")


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Cycles met by a depth-first search of ``graph`` (each as its nodes, first repeated last)."""
    found: list[list[str]] = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                found.append(stack[stack.index(m) :] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    return found


def cycles(src: Path) -> list[str]:
    """Cycles among the files of each module folder (``super::file`` references)."""
    bad: list[str] = []
    for folder in sorted(p for p in src.iterdir() if p.is_dir()):
        files = {p.stem: p for p in folder.glob("*.rs") if p.stem not in ("mod", "tests")}
        graph: dict[str, set[str]] = {}
        for name, path in files.items():
            # A file's own test module (`mod tests { use super::*; ... }`) is not a dependency.
            text = path.read_text().split("#[cfg(test)]\nmod tests {")[0]
            text = text.replace("super::super::", "")
            graph[name] = {m for m in SIBLING.findall(text) if m in files and m != name}
        for cyc in find_cycles(graph):
            bad.append(f"{folder}: files in a cycle: {' -> '.join(cyc)}")
    return bad


def main() -> int:
    src = Path(__file__).resolve().parent.parent / "src"
    bad = check(src) + cycles(src)
    for line in bad:
        print(line)
    if bad:
        print(f"{len(bad)} upward or foreign references", file=sys.stderr)
        return 1
    print("layers: every crate:: reference points down the stack")
    return 0


if __name__ == "__main__":
    sys.exit(main())
