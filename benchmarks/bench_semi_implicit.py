"""Semi-implicit MCF against libigl's implicit cotangent MCF, same cloud, same Δt, same run.

Unit sphere ``lb.shapes.sphere(N)``, Δt = 10⁻² (10× the paper's), to t = 0.2:

- ``integrator="semi-implicit"`` (second order: Richardson extrapolation of the linearly implicit
  Euler step, the correction smoothed by ``(I − Δt L)⁻¹``);
- ``integrator="semi-implicit-euler"`` (linearly implicit backward Euler, first order);
- libigl's implicit cotangent MCF on the hull mesh (backward Euler, like the second row);
- the explicit Euler step without substeps at the same Δt (it diverges).

The column "vs recursion" compares each radius with its scheme's own time-discrete solution on the
exact sphere (backward Euler: r⁺ = r / (1 + 2Δt/r²); second order: the same extrapolation of that map),
i.e. the spatial error; "vs exact" with r(t) = sqrt(1 − 4t). The ratio column divides libigl's
|error vs exact| by each row's.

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


def recursion(dt_: float, steps: int, order: int = 1) -> float:
    def euler(r: float, h: float) -> float:
        return r / (1 + 2 * h / r**2)

    r = 1.0
    for _ in range(steps):
        full = euler(r, dt_)
        if order == 1:
            r = full
        else:
            mid = euler(euler(r, dt_ / 2), dt_ / 2)
            r = full + 2 * (mid - full) / (1 + 2 * dt_ / r**2)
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
    rec = {1: recursion(args.dt, steps, 1), 2: recursion(args.dt, steps, 2)}
    rows = []

    for integrator, order in (("semi-implicit", 2), ("semi-implicit-euler", 1)):
        ev = lb.Evolver(p, dt=args.dt, integrator=integrator)
        start = time.perf_counter()
        ev.run(until=args.until)
        sec = (time.perf_counter() - start) / steps
        r, spread = radius(ev.points)
        rows.append(
            (f"lbspline_rs integrator='{integrator}' (order {order})", args.dt, r, spread, sec, "completed", rec[order])
        )

    if peers._load("libigl") is not None:
        run = peers.libigl_implicit_mcf(p, es.hull_faces(p), args.dt, args.until)
        r, spread = radius(run.points[-1])
        rows.append(
            (
                "libigl cotmatrix/massmatrix implicit (hull mesh)",
                args.dt,
                r,
                spread,
                float(np.mean(run.step_seconds)),
                "completed",
                rec[1],
            )
        )

    ev = lb.Evolver(p, dt=args.dt, integrator="euler", stability=0)
    start = time.perf_counter()
    try:
        ev.run(until=args.until)
        status = "completed"
    except lb.NumericalError:
        status = f"diverged at t = {ev.time:.3f}"
    r, spread = radius(ev.points)
    rows.append(
        (
            "lbspline_rs explicit euler, no substeps",
            args.dt,
            r,
            spread,
            (time.perf_counter() - start) / max(ev.step_count, 1),
            status,
            float("nan"),
        )
    )
    load1 = os.getloadavg()[0]

    lines = [
        "",
        "## Semi-implicit mean curvature flow",
        "",
        f"Measured {when} on {machine()}, by `python benchmarks/bench_semi_implicit.py --n {args.n} --dt {args.dt}"
        f" --until {args.until}`; 1-minute load average {load0:.1f} before and {load1:.1f} after. Unit sphere"
        f" N = {args.n}, to t = {args.until}; exact r = {exact:.6f}; recursions r = {rec[2]:.6f} (order 2),"
        f" {rec[1]:.6f} (backward Euler).",
        "",
        "| method | Δt | r(t) | error vs exact | libigl error / this error | error vs recursion | spread | s / step | run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    igl = [abs(x[2] / exact - 1) for x in rows if x[0].startswith("libigl")]
    for label, d, r, spread, sec, status, rc in rows:
        ratio = f"{igl[0] / abs(r / exact - 1):.2f}" if igl and status == "completed" else "–"
        vs_rec = f"{r / rc - 1:+.2e}" if np.isfinite(rc) else "–"
        lines.append(
            f"| {label} | {d:g} | {r:.6f} | {r / exact - 1:+.4e} | {ratio} | {vs_rec} | {spread:.1e} |"
            f" {sec:.3f} | {status} |"
        )
    lines.append("")
    with open(args.out, "a") as fh:
        fh.write("\n".join(lines))
    record(
        "bench_semi_implicit",
        {
            "when": when,
            "load": [load0, load1],
            "n": args.n,
            "dt": args.dt,
            "until": args.until,
            "exact": exact,
            "recursion_order1": rec[1],
            "recursion_order2": rec[2],
            "rows": [dict(zip(("method", "dt", "r", "spread", "s_per_step", "status", "recursion"), x)) for x in rows],
        },
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
