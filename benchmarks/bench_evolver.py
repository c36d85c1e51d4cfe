"""Per-step cost of the Evolver: in-place (control nets carried along) against refit="always"
(re-patch and re-fit every step, the traditional method of section 3.7), in the same run.

Usage: ``python benchmarks/bench_evolver.py [--sizes 4890 10000 100000] [--steps 5]``

Prints a Markdown table and writes ``benchmarks/results/bench_evolver.json``. Also reports the
sphere's radius error vs the exact r(t) = sqrt(1 - 4t) for both modes at N = 4890, t = 0.05.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import lbspline_rs as lb  # noqa: E402
from _common import machine, record  # noqa: E402


def sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    s = np.sqrt(1 - z * z)
    a = np.pi * (1 + 5**0.5) * np.arange(n)
    return np.c_[s * np.cos(a), s * np.sin(a), z]


def per_step(ev: lb.Evolver, steps: int) -> float:
    ev.step()  # warm-up (first refinement of every net)
    start = time.perf_counter()
    ev.step(steps)
    return (time.perf_counter() - start) / steps


def radius_error(ev: lb.Evolver) -> float:
    r = np.linalg.norm(ev.points - ev.points.mean(axis=0), axis=1).mean()
    return float(r / np.sqrt(1 - 4 * ev.time) - 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", type=int, nargs="+", default=[4890, 10_000, 100_000])
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    rows = []
    for n in args.sizes:
        pts = sphere(n)
        t0 = time.perf_counter()
        # Cost of one explicit step (substepping off). dt = 1e-3 is beyond the explicit limit
        # (~0.4 h^2) for N > ~5000, so larger clouds use dt = 1e-3 * 4890 / N (h^2 ~ 1/N): the
        # work of a step does not depend on dt.
        dt = 1e-3 * min(1.0, 4890 / n)
        ev = lb.Evolver(pts, dt=dt, stability=0)
        build = time.perf_counter() - t0
        inplace = per_step(ev, args.steps)
        refit = per_step(lb.Evolver(pts, dt=dt, refit="always", stability=0), max(2, args.steps // 2))
        rows.append({"n": n, "build_s": build, "inplace_s": inplace, "refit_s": refit, "speedup": refit / inplace})
        print(f"N={n}: build {build:.2f} s, in-place {inplace * 1e3:.1f} ms/step, refit {refit * 1e3:.1f} ms/step", flush=True)
    sizes = np.array([r["n"] for r in rows], dtype=float)
    times = np.array([r["inplace_s"] for r in rows])
    slope = float(np.polyfit(np.log(sizes), np.log(times), 1)[0]) if len(rows) > 1 else float("nan")
    a = lb.Evolver(sphere(4890), dt=1e-3).run(0.05)
    b = lb.Evolver(sphere(4890), dt=1e-3, refit="always").run(0.05)
    ea, eb = radius_error(a), radius_error(b)
    print(f"\n# Evolver per-step cost (sphere MCF, dt = 1e-3, defaults) — {machine()}\n")
    print("Explicit Euler steps without substepping (the cost of one step of the scheme;")
    print("dt = 1e-3 * min(1, 4890 / N) keeps every size below its explicit limit).\n")
    print("| N | in-place (ms/step) | refit always (ms/step) | speed-up |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']:,} | {r['inplace_s'] * 1e3:.1f} | {r['refit_s'] * 1e3:.1f} | {r['speedup']:.1f}x |")
    print(f"\nlog-log slope of in-place time vs N: {slope:.2f}")
    print(f"radius error at t = 0.05, N = 4890: in-place {ea:+.3e}, refit always {eb:+.3e}")
    path = record("bench_evolver", {"rows": rows, "slope": slope, "radius_error_t005": {"inplace": ea, "refit": eb}})
    print(f"recorded in {path}")


if __name__ == "__main__":
    main()
