"""A quick self-check of the installed extension: exact properties of the B-spline layer.

Each check compares against an independent fact (partition of unity, Greville reproduction of
linear functions, derivatives against finite differences, knot insertion leaving a surface unchanged)
and prints its worst deviation.
"""

from __future__ import annotations

import time

import numpy as np

from . import bspline
from ._core import __version__


def _checks(rng: np.random.Generator) -> list[tuple[str, float, float]]:
    k = 3
    t = np.concatenate([[0.0] * (k + 1), np.sort(rng.uniform(0, 1, 8)), [1.0] * (k + 1)])
    x = np.concatenate([[0.0, 1.0], rng.uniform(0, 1, 20_000)])
    _, vals = bspline.basis(t, k, x, nu=2)
    out = [("partition of unity", float(abs(vals[:, 0].sum(axis=1) - 1).max()), 1e-13)]
    out.append(("derivative sums", float(abs(vals[:, 1:].sum(axis=2)).max()), 1e-8))
    g = bspline.greville(t, k)
    out.append(("Greville reproduces x", float(abs(bspline.evaluate(t, g, k, x) - x).max()), 1e-13))
    c = rng.normal(size=(len(t) - k - 1, 3))
    h = 1e-6
    xi = rng.uniform(0.01, 0.99, 200)
    fd = (bspline.evaluate(t, c, k, xi + h) - bspline.evaluate(t, c, k, xi - h)) / (2 * h)
    d1 = bspline.evaluate(t, c, k, xi, nu=1)
    out.append(("derivative vs finite difference", float(abs(fd - d1).max() / (1 + abs(d1).max())), 1e-6))
    tu, tv = bspline.open_uniform_knots(6, 3), bspline.open_uniform_knots(5, 2)
    surf = bspline.BSplineSurface(tu, tv, rng.normal(size=(6, 5, 3)), 3, 2)
    refined = surf.insert_knot(u=0.37, v=0.61)
    u, v = rng.uniform(0, 1, (2, 500))
    out.append(("surface knot insertion", float(abs(surf(u, v) - refined(u, v)).max()), 1e-12))
    return out


def main() -> int:
    """Run the checks, print a table and return 0 when all pass."""
    print(f"lbspline_rs {__version__}")
    start = time.perf_counter()
    results = _checks(np.random.default_rng(0))
    ok = True
    for name, err, tol in results:
        passed = err <= tol
        ok &= passed
        print(f"  {'ok  ' if passed else 'FAIL'} {name:<34s} max error {err:.2e} (tolerance {tol:.0e})")
    print(f"self-check {'passed' if ok else 'FAILED'} in {time.perf_counter() - start:.2f} s")
    return 0 if ok else 1
