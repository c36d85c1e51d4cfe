"""Semi-implicit MCF (``integrator="semi-implicit"``) against libigl's implicit cotangent MCF, same cloud, same Δt.

Unit sphere ``lb.shapes.sphere(N)``, Δt = 10⁻² (10× the paper's), to t = 0.2. Both schemes are linearly
implicit backward Euler, so both carry the same time error against r(t) = sqrt(1 − 4t); the column
"vs recursion" compares each radius with the scheme's own time-discrete solution on the exact sphere,
r⁺ = r / (1 + 2Δt/r²), i.e. the spatial error. Also the explicit Euler step without substeps at the same
Δt (it diverges) and the explicit reference at Δt = 10⁻³ with substeps.

Usage: ``python benchmarks/bench_semi_implicit.py [--n 4890] [--dt 0.01] [--until 0.2]``
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import exact_shapes as es  # noqa: E402
import lbspline_rs as lb  # noqa: E402
import peers  # noqa: E402
from _common import machine, record  # noqa: E402


def radius(p: np.ndarray) -> tuple[float, float]:
    d = np.linalg.norm(p - p.mean(axis=0), axis=1)
    return float(d.mean()), float(d.std() / d.mean())


def recursion(dt_: float, steps: int) -> float:
    r = 1.0
    for _ in range(steps):
        r = r / (1 + 2 * dt_ / r**2)
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=4890)
    ap.add_argument("--dt", type=float, default=1e-2)
    ap.add_argument("--until", type=float, default=0.2)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results_operators.md")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    when = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    p = lb.shapes.sphere(args.n).points
    steps = int(round(args.until / args.dt))
    exact = np.sqrt(1 - 4 * args.until)
    rec = recursion(args.dt, steps)
    rows = []

    ev = lb.Evolver(p, dt=args.dt, integrator="semi-implicit")
    start = time.perf_counter()
    ev.run(until=args.until)
    sec = (time.perf_counter() - start) / steps
    r, spread = radius(ev.points)
    rows.append(("lbspline_rs integrator='semi-implicit'", args.dt, r, spread, sec, "completed"))

    if peers._load("libigl") is not None:
        run = peers.libigl_implicit_mcf(p, es.hull_faces(p), args.dt, args.until)
        r, spread = radius(run.points[-1])
        rows.append(("libigl cotmatrix/massmatrix implicit (hull mesh)", args.dt, r, spread,
                     float(np.mean(run.step_seconds)), "completed"))

    ev = lb.Evolver(p, dt=args.dt, integrator="euler", stability=0)
    start = time.perf_counter()
    try:
        ev.run(until=args.until)
        status = "completed"
    except lb.NumericalError:
        status = f"diverged at t = {ev.time:.3f}"
    r, spread = radius(ev.points)
    rows.append(("lbspline_rs explicit euler, no substeps", args.dt, r, spread,
                 (time.perf_counter() - start) / max(ev.step_count, 1), status))
    load1 = os.getloadavg()[0]

    lines = [
        "",
        "## Semi-implicit mean curvature flow",
        "",
        f"Measured {when} on {machine()}, by `python benchmarks/bench_semi_implicit.py --n {args.n} --dt {args.dt}"
        f" --until {args.until}`; 1-minute load average {load0:.1f} before and {load1:.1f} after. Unit sphere"
        f" N = {args.n}, to t = {args.until}; exact r = {exact:.6f}, backward-Euler recursion r = {rec:.6f}.",
        "",
        "| method | Δt | r(t) | error vs exact | error vs recursion | spread | s / step | run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, d, r, spread, sec, status in rows:
        lines.append(f"| {label} | {d:g} | {r:.6f} | {r / exact - 1:+.4e} | {r / rec - 1:+.2e} | {spread:.1e} |"
                     f" {sec:.3f} | {status} |")
    lines.append("")
    with open(args.out, "a") as fh:
        fh.write("\n".join(lines))
    record("bench_semi_implicit", {"when": when, "load": [load0, load1], "n": args.n, "dt": args.dt,
                                   "until": args.until, "exact": exact, "recursion": rec,
                                   "rows": [dict(zip(("method", "dt", "r", "spread", "s_per_step", "status"), x))
                                            for x in rows]})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
