#!/usr/bin/env python3
"""Check that the Rust modules form a one-way stack (docs/architecture.md, "Layers").

Every ``crate::<module>`` reference in ``src/`` (code, ``use`` lines and doc links alike) must name a
module of a lower layer than the file's own, and only ``src/python/`` may name ``pyo3`` or
``numpy``. Prints each upward reference as ``file:line: layer -> layer`` and exits 1 if there is any.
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


def main() -> int:
    src = Path(__file__).resolve().parent.parent / "src"
    bad = check(src)
    for line in bad:
        print(line)
    if bad:
        print(f"{len(bad)} upward or foreign references", file=sys.stderr)
        return 1
    print("layers: every crate:: reference points down the stack")
    return 0


if __name__ == "__main__":
    sys.exit(main())
