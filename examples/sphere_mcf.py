"""The paper's sphere example (section 4.1): mean curvature flow of the unit sphere, N = 4890,
dt = 1e-3, against the exact r(t) = sqrt(1 - 4t).

    python examples/sphere_mcf.py [--out examples/results] [--integrator ssprk3] [--until 0.2]

Writes ``sphere_mcf_radius.png`` (radius vs exact, relative error), ``sphere_mcf_snapshots.png``
(the cloud coloured by mean curvature at the paper's times) and ``sphere_mcf.csv``. If the flow stops
(the Evolver raises NumericalError; see BENCHMARKS.md for where and why), the figures show the run
up to the last good step and the script says so.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import lbspline_rs as lb
import numpy as np
from lbspline_rs import plotting


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="examples/results")
    ap.add_argument("--n", type=int, default=4890)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--until", type=float, default=0.2)
    ap.add_argument("--integrator", default="ssprk3", choices=["euler", "ssprk3"])
    ap.add_argument("--density", default="auto", choices=["off", "auto"])
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    ev = lb.Evolver(
        lb.shapes.sphere(args.n).points,
        dt=args.dt,
        integrator=args.integrator,
        density=None if args.density == "off" else "auto",
    )
    times, radii, spreads, snaps = [0.0], [1.0], [0.0], [(0.0, ev.points, ev.mean_curvature)]
    snap_times = [0.05, 0.10, 0.15, 0.20]
    stopped = None

    def record(e: lb.Evolver) -> None:
        d = np.linalg.norm(e.points - e.points.mean(axis=0), axis=1)
        times.append(e.time)
        radii.append(float(d.mean()))
        spreads.append(float(d.std() / d.mean()))
        if snap_times and e.time >= snap_times[0] - 0.5 * e.dt:
            snap_times.pop(0)
            snaps.append((e.time, e.points, e.mean_curvature))

    try:
        ev.run(until=args.until, callback=record, every=5, progress=True)
    except lb.NumericalError as exc:
        stopped = str(exc)

    exact = lambda t: np.sqrt(np.maximum(1.0 - 4.0 * np.asarray(t), 0.0))  # noqa: E731
    with open(out / "sphere_mcf.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "mean_radius", "exact", "relative_error", "spread"])
        for t, r, s in zip(times, radii, spreads):
            w.writerow([f"{t:.6f}", f"{r:.10f}", f"{exact(t):.10f}", f"{r / exact(t) - 1:.3e}", f"{s:.3e}"])
    plotting.plot_radius_vs_exact(
        times,
        radii,
        exact,
        out / "sphere_mcf_radius.png",
        label=f"lbspline_rs ({args.integrator}, dt={args.dt:g}, N={args.n})",
    )
    plotting.plot_snapshots(snaps, out / "sphere_mcf_snapshots.png")
    print(f"{'t':>6} {'r':>10} {'exact':>10} {'rel. error':>11} {'spread':>9}")
    for t, r, s in zip(times, radii, spreads):
        if abs(t * 20 - round(t * 20)) < 1e-9:
            print(f"{t:6.3f} {r:10.6f} {exact(t):10.6f} {r / exact(t) - 1:+11.2e} {s:9.2e}")
    if stopped:
        print(f"stopped early: {stopped}")
    print(f"figures and CSV in {out}")


if __name__ == "__main__":
    main()
