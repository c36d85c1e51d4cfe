"""Cubic B-spline basis at 10^6 parameters: lbspline_rs against scipy in the same run.

Usage: ``python benchmarks/bench_basis.py [--n 1000000] [--coefs 50]``

Prints a Markdown table and writes ``benchmarks/results/bench_basis.json``. The ratio is
scipy time / lbspline_rs time (higher is better for us).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import scipy
from scipy.interpolate import BSpline

sys.path.insert(0, str(Path(__file__).parent))
import lbspline_rs as lb  # noqa: E402
from _common import best_of, machine, record  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1_000_000, help="number of parameters")
    ap.add_argument("--coefs", type=int, default=50, help="number of basis functions")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()

    k = 3
    t = lb.bspline.open_uniform_knots(args.coefs, k)
    x = np.random.default_rng(0).uniform(0.0, 1.0, args.n)

    # Same answers first: the comparison is only meaningful if both compute the same numbers.
    ref = BSpline.design_matrix(x[:1000], t, k).toarray()
    assert np.allclose(lb.bspline.design_matrix(x[:1000], t, k), ref, rtol=1e-12, atol=1e-14)

    rows = []
    t_scipy = best_of(lambda: BSpline.design_matrix(x, t, k), args.repeat)
    t_vals = best_of(lambda: lb.bspline.basis(t, k, x, nu=0), args.repeat)
    t_d2 = best_of(lambda: lb.bspline.basis(t, k, x, nu=2), args.repeat)
    rows.append(("scipy BSpline.design_matrix (values, CSR)", t_scipy, 1.0))
    rows.append(("lbspline_rs basis, values", t_vals, t_scipy / t_vals))
    rows.append(("lbspline_rs basis, values + 1st + 2nd derivatives", t_d2, t_scipy / t_d2))

    print(f"# Cubic basis at {args.n:,} parameters ({args.coefs} functions) — {machine()}")
    print(f"numpy {np.__version__}, scipy {scipy.__version__}, lbspline_rs {lb.__version__}\n")
    print("| method | time (ms) | speed-up vs scipy |")
    print("|---|---|---|")
    for name, sec, ratio in rows:
        print(f"| {name} | {sec * 1e3:.1f} | {ratio:.1f}x |")
    path = record(
        "bench_basis",
        {
            "n": args.n,
            "coefs": args.coefs,
            "scipy_design_matrix_s": t_scipy,
            "values_s": t_vals,
            "values_d2_s": t_d2,
            "speedup_values": t_scipy / t_vals,
            "speedup_values_d2": t_scipy / t_d2,
            "versions": {"numpy": np.__version__, "scipy": scipy.__version__, "lbspline_rs": lb.__version__},
        },
    )
    print(f"\nrecorded in {path}")


if __name__ == "__main__":
    main()
