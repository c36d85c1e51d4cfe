"""Where the time of a shrinking-sphere run goes: steps with and without a density event.

    python benchmarks/bench_density_events.py [--n 4890] [--dt 1e-3] [--until 0.2] [--runs 3]

Mean curvature flow of the unit sphere with the Evolver's defaults (Euler, density control on). Each
run prints the wall time per step (mean, median, median of the first 10 steps), the number of steps
with a density event (removal, spreading, re-patching) and the time spent in them, the radius error
against sqrt(1 - 4t) and the points left. To compare two builds on a machine whose speed drifts,
install each into its own virtualenv and alternate the runs; the results go to
``benchmarks/results/density_events.json``.
"""

from __future__ import annotations

import argparse
import time

import lbspline_rs as lb
import numpy as np
from _common import machine, record


def run(n: int, dt: float, until: float) -> dict:
    ev = lb.Evolver(lb.shapes.sphere(n).points, dt=dt)
    walls, events = [], []
    for _ in range(int(round(until / dt))):
        before = ev.stats["repatches"]
        start = time.perf_counter()
        ev.step()
        walls.append(time.perf_counter() - start)
        events.append(ev.stats["repatches"] > before)
    ms, ev_steps = np.array(walls) * 1e3, np.array(events)
    radius = np.linalg.norm(ev.points - ev.points.mean(axis=0), axis=1).mean()
    exact = np.sqrt(1.0 - 4.0 * ev.time)
    return {
        "seconds_total": float(ms.sum() / 1e3),
        "ms_mean": float(ms.mean()),
        "ms_median": float(np.median(ms)),
        "ms_first10": float(np.median(ms[:10])),
        "event_steps": int(ev_steps.sum()),
        "seconds_in_event_steps": float(ms[ev_steps].sum() / 1e3),
        "ms_mean_other_steps": float(ms[~ev_steps].mean()),
        "radius_error": float((radius - exact) / exact),
        "n_end": ev.n_points,
        "substeps": ev.stats["substeps"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=4890)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--until", type=float, default=0.2)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    print(f"sphere MCF, N = {args.n}, dt = {args.dt:g}, to t = {args.until:g}; {machine()}")
    runs = []
    for k in range(args.runs):
        r = run(args.n, args.dt, args.until)
        runs.append(r)
        print(
            f"run {k + 1}: total {r['seconds_total']:.2f} s, ms/step mean {r['ms_mean']:.1f} median "
            f"{r['ms_median']:.1f} first 10 {r['ms_first10']:.1f}; {r['event_steps']} event steps, "
            f"{r['seconds_in_event_steps']:.2f} s in them, other steps {r['ms_mean_other_steps']:.1f} ms; "
            f"radius error {r['radius_error']:+.3e}, {r['n_end']} points left",
            flush=True,
        )
    path = record("density_events", {"n": args.n, "dt": args.dt, "until": args.until, "runs": runs})
    print("recorded in", path)


if __name__ == "__main__":
    main()
