"""The paper's ellipsoid example (section 4.1, example 2): mean curvature flow of the ellipsoid
(2, 1, 1.5), N = 2842, dt = 1e-3, until it collapses.

    python examples/ellipsoid_mcf.py [--out examples/results] [--integrator ssprk3] [--scale 1.0]

With the library's speed -(k1 + k2) (``--scale 1``) the ellipsoid rounds off and vanishes near
t* = 0.504 (libigl implicit MCF refined in N and dt, measured for issue 4); the paper's figure runs to
t = 0.8 with the speed -H (``--scale 0.5``, twice the times). The run ends when the cloud is too
coarse for its patches (the Evolver raises NumericalError) or at ``--until``; the extinction time is
extrapolated from the last, nearly spherical stretch, where the mean squared distance to the
centroid falls linearly, r^2(t) = 4 scale (t* - t).

Writes ``ellipsoid_mcf_snapshots.png`` (the cloud coloured by H at the paper's times, scaled),
``ellipsoid_mcf_shape.png`` (max/min extent and r^2 with the extinction fit) and
``ellipsoid_mcf.csv``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import lbspline_rs as lb
import numpy as np
from lbspline_rs import plotting
from lbspline_rs.analysis import extents, extinction_time

#: Reference extinction time for speed -(k1 + k2) (issue 4; the benchmark recomputes its own).
T_STAR_REFERENCE = 0.504


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="examples/results")
    ap.add_argument("--n", type=int, default=2842)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--scale", type=float, default=1.0, help="speed -scale (k1 + k2); 0.5 is the paper's -H")
    ap.add_argument("--until", type=float, default=None, help="end time (default: until it collapses)")
    ap.add_argument("--integrator", default="ssprk3", choices=["euler", "ssprk3"])
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    until = args.until if args.until is not None else 0.6 / args.scale

    ev = lb.Evolver(
        lb.shapes.ellipsoid(args.n, 2.0, 1.0, 1.5).points,
        dt=args.dt,
        integrator=args.integrator,
        velocity=lb.flows.MeanCurvatureFlow(scale=args.scale),
    )
    rows: list[tuple[float, float, float, int]] = []
    # The paper's snapshot times 0, 0.2, ..., 0.8 are for the speed -H; rescale to this speed.
    snap_times = [t * 0.5 / args.scale for t in (0.2, 0.4, 0.6, 0.8)]
    snaps = [(0.0, ev.points, ev.mean_curvature)]

    def record(e: lb.Evolver) -> None:
        ext = extents(e.points)
        r2 = float((np.linalg.norm(e.points - e.points.mean(axis=0), axis=1) ** 2).mean())
        rows.append((e.time, float(ext[0] / ext[-1]), r2, e.n_points))
        if snap_times and e.time >= snap_times[0] - 0.5 * e.dt:
            snap_times.pop(0)
            snaps.append((e.time, e.points, e.mean_curvature))

    record(ev)
    stopped = None
    try:
        ev.run(until=until, callback=record, every=5, progress=True)
    except lb.NumericalError as exc:
        stopped = str(exc)
    t, ratio, r2, n = (np.array(c) for c in zip(*rows))
    t_star = extinction_time(t, r2, ratio)
    monotone = bool(np.all(np.diff(ratio) <= 1e-12))

    with open(out / "ellipsoid_mcf.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "extent_ratio", "mean_r2", "n_points"])
        for row in rows:
            w.writerow([f"{row[0]:.6f}", f"{row[1]:.8f}", f"{row[2]:.10f}", row[3]])

    fig = plotting._figure(10, 4)
    a1, a2 = fig.subplots(1, 2)
    a1.plot(t, ratio, "-", lw=1.5)
    a1.axhline(1.0, color="0.6", lw=0.8)
    a1.set(xlabel="t", ylabel="max / min extent", title="rounder as it shrinks")
    a2.plot(t, r2, "-", lw=1.5, label="mean squared distance to centroid")
    late = ratio < 1.3
    if late.any():
        tt = np.linspace(t[late][0], t_star, 20)
        slope, intercept = np.polyfit(t[late], r2[late], 1)
        a2.plot(tt, slope * tt + intercept, "--", label=f"linear fit → t* = {t_star:.4f}")
    a2.axvline(T_STAR_REFERENCE * (1.0 / args.scale), color="0.6", lw=0.8, label="reference t*")
    a2.set(xlabel="t", ylabel="r²", title="extinction")
    a2.legend(fontsize=8)
    plotting._save(fig, out / "ellipsoid_mcf_shape.png")
    plotting.plot_snapshots(snaps, out / "ellipsoid_mcf_snapshots.png")

    print(f"{'t':>6} {'max/min':>8} {'r^2':>8} {'N':>5}")
    for row in rows[:: max(1, len(rows) // 12)]:
        print(f"{row[0]:6.3f} {row[1]:8.4f} {row[2]:8.4f} {row[3]:5d}")
    ref = T_STAR_REFERENCE / args.scale
    print(f"extent ratio decreases monotonically: {monotone}")
    print(f"extinction time t* = {t_star:.4f} (reference {ref:.3f}, {100 * (t_star / ref - 1):+.2f}%)")
    if stopped:
        print(f"run ended at t = {ev.time:.3f} with {ev.n_points} points: {stopped}")
    print(f"figures and CSV in {out}")


if __name__ == "__main__":
    main()
