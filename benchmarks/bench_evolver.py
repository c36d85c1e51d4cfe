"""Per-step cost of the Evolver: in-place (control nets carried along) against refit="always"
(re-patch and re-fit every step, the traditional method of section 3.7), in the same run.

Usage: ``python benchmarks/bench_evolver.py [--sizes 4890 10000 100000 1000000] [--steps 5]
[--refit-max 100000]``

Per step: wall time (all threads) and CPU time (all threads, less sensitive to other load), best
of three rounds of ``--steps`` steps; ``refit="always"`` is measured up to ``--refit-max`` points.
Prints a Markdown table, the log-log slope of the in-place time from 10^4 points up, and the
sphere's radius error vs the exact r(t) = sqrt(1 - 4t) for both modes at N = 4890, t = 0.05;
writes ``benchmarks/results/bench_evolver.json``.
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


def per_step(ev: lb.Evolver, steps: int) -> tuple[float, float]:
    """Best wall and CPU seconds per step over three rounds (after one warm-up step)."""
    ev.step()  # warm-up (first refinement of every net)
    wall, cpu = [], []
    for _ in range(3):
        w, c = time.perf_counter(), time.process_time()
        ev.step(steps)
        wall.append((time.perf_counter() - w) / steps)
        cpu.append((time.process_time() - c) / steps)
    return min(wall), min(cpu)


def radius_error(ev: lb.Evolver) -> float:
    r = np.linalg.norm(ev.points - ev.points.mean(axis=0), axis=1).mean()
    return float(r / np.sqrt(1 - 4 * ev.time) - 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", type=int, nargs="+", default=[4890, 10_000, 100_000])
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--refit-max", type=int, default=100_000)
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
        row = {"n": n, "build_s": build}
        row["inplace_s"], row["inplace_cpu_s"] = per_step(ev, args.steps)
        row["inplace_radius_error"] = radius_error(ev)
        del ev
        if n <= args.refit_max:
            refit = lb.Evolver(pts, dt=dt, refit="always", stability=0)
            row["refit_s"], row["refit_cpu_s"] = per_step(refit, args.steps)
            row["refit_radius_error"] = radius_error(refit)
            row["speedup"] = row["refit_s"] / row["inplace_s"]
            row["speedup_cpu"] = row["refit_cpu_s"] / row["inplace_cpu_s"]
            del refit
        rows.append(row)
        print(
            f"N={n}: build {build:.2f} s, in-place {row['inplace_s'] * 1e3:.1f} ms/step "
            f"({row['inplace_cpu_s'] * 1e3:.1f} CPU-ms)"
            + (
                f", refit {row['refit_s'] * 1e3:.1f} ms/step ({row['refit_cpu_s'] * 1e3:.1f} CPU-ms)"
                if "refit_s" in row
                else ""
            ),
            flush=True,
        )
    big = [r for r in rows if r["n"] >= 10_000]
    slope = float("nan")
    if len(big) > 1:
        x = np.log([r["n"] for r in big])
        slope = float(np.polyfit(x, np.log([r["inplace_s"] for r in big]), 1)[0])
    a = lb.Evolver(sphere(4890), dt=1e-3).run(0.05)
    b = lb.Evolver(sphere(4890), dt=1e-3, refit="always").run(0.05)
    ea, eb = radius_error(a), radius_error(b)
    print(f"\n# Evolver per-step cost (sphere MCF, dt = 1e-3, defaults) — {machine()}\n")
    print("Explicit Euler steps without substepping (the cost of one step of the scheme;")
    print("dt = 1e-3 * min(1, 4890 / N) keeps every size below its explicit limit).\n")
    print("| N | in-place ms/step (CPU-ms) | refit always ms/step (CPU-ms) | speed-up wall (CPU) |")
    print("|---|---|---|---|")
    for r in rows:
        refit = f"{r['refit_s'] * 1e3:.1f} ({r['refit_cpu_s'] * 1e3:.1f})" if "refit_s" in r else "—"
        ratio = f"{r['speedup']:.1f}x ({r['speedup_cpu']:.1f}x)" if "refit_s" in r else "—"
        print(f"| {r['n']:,} | {r['inplace_s'] * 1e3:.1f} ({r['inplace_cpu_s'] * 1e3:.1f}) | {refit} | {ratio} |")
    print("\nRadius errors vs the exact r(t) after the timed steps (both modes at the same time):")
    for r in rows:
        if "refit_s" in r:
            print(
                f"  N = {r['n']:,}: in-place {r['inplace_radius_error']:+.3e}, refit always {r['refit_radius_error']:+.3e}"
            )
    print(f"\nlog-log slope of in-place wall time vs N from 10^4 up: {slope:.2f}")
    print(f"radius error at t = 0.05, N = 4890: in-place {ea:+.3e}, refit always {eb:+.3e}")
    path = record("bench_evolver", {"rows": rows, "slope": slope, "radius_error_t005": {"inplace": ea, "refit": eb}})
    print(f"recorded in {path}")


if __name__ == "__main__":
    main()
