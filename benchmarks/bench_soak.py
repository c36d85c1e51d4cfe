"""Soak test of the Evolver (issue 8): many steps on N = 2000, watching memory, finiteness and the
per-step time.

Two runs, each ``--steps`` long:

- ``rotation``: a rigid rotation (built-in law, forward Euler) of an ellipsoid about z, omega = 1;
  Euler's exact discrete solution is known (a rotation with growth ``sqrt(1 + dt^2)`` per step), so
  the position drift against it is reported;
- ``vpmcf``: volume-preserving mean-curvature flow as a user callable (normal speed
  ``-2H + mean(2H)`` over the data points), which exercises the Python callback path every stage;
  the ellipsoid relaxes to a sphere of the same volume and then stays put.

Both report the largest difference between H of the carried nets at the end and H of nets fitted
afresh to the final points (the nets must not degrade over the run).

Memory: resident set size from ``/proc/self/statm`` and Python's traced heap (``tracemalloc``)
sampled every ``--sample`` steps; growth is measured from the end of the first 1000 steps (after
the caches are warm) to the end, and must stay within 5%. Per-step time: median of the first and of
the last 1000 steps.

Usage: ``python benchmarks/bench_soak.py [--steps 20000] [--n 2000] [--runs rotation vpmcf]``

Prints a Markdown table and writes ``benchmarks/results/bench_soak.json``.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import lbspline_rs as lb  # noqa: E402
from _common import machine, record  # noqa: E402
from lbspline_rs import shapes  # noqa: E402
from lbspline_rs.flows import RigidRotation  # noqa: E402

PAGE = os.sysconf("SC_PAGE_SIZE")
WARM = 1000  # steps after which memory is taken as the baseline


def rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * PAGE


def volume(points: np.ndarray, normals: np.ndarray) -> float:
    """Enclosed volume from the divergence theorem with equal areas per point (for the drift only)."""
    c = points.mean(axis=0)
    return float(np.mean(np.einsum("ij,ij->i", points - c, normals)))


def vpmcf(stage):
    h = stage.mean_curvature
    return -2.0 * h + np.mean(2.0 * h[: stage.n_points])


def soak(kind: str, n: int, steps: int, sample: int, dt: float) -> dict:
    cloud = shapes.ellipsoid(n, 1.0, 0.8, 0.6).points
    law = RigidRotation((0.0, 0.0, 1.0)) if kind == "rotation" else vpmcf
    ev = lb.Evolver(cloud, dt=dt, velocity=law)
    times = np.empty(steps)
    samples = []
    nonfinite = 0
    first_bad = None
    tracemalloc.start()
    start = time.perf_counter()
    for k in range(steps):
        t0 = time.perf_counter()
        ev.step()
        times[k] = time.perf_counter() - t0
        if (k + 1) % sample == 0 or k + 1 == steps:
            ok = bool(
                np.isfinite(ev.points).all() and np.isfinite(ev.mean_curvature).all() and np.isfinite(ev.normals).all()
            )
            if not ok:
                nonfinite += 1
                first_bad = first_bad if first_bad is not None else k + 1
            samples.append((k + 1, rss_bytes(), tracemalloc.get_traced_memory()[0]))
    wall = time.perf_counter() - start
    tracemalloc.stop()
    s = np.array(samples, dtype=float)
    base = s[np.searchsorted(s[:, 0], WARM)] if steps > WARM else s[0]
    end = s[-1]
    out = {
        "law": kind,
        "n": n,
        "steps": steps,
        "dt": dt,
        "t_end": ev.time,
        "wall_s": wall,
        "nonfinite_samples": nonfinite,
        "first_nonfinite_step": first_bad,
        "rss_mb_after_warmup": base[1] / 2**20,
        "rss_mb_end": end[1] / 2**20,
        "rss_mb_max_sampled": s[:, 1].max() / 2**20,
        "rss_growth": end[1] / base[1] - 1,
        "ru_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "py_heap_kb_after_warmup": base[2] / 1024,
        "py_heap_kb_end": end[2] / 1024,
        "step_ms_first_1000_median": 1e3 * float(np.median(times[: min(1000, steps)])),
        "step_ms_last_1000_median": 1e3 * float(np.median(times[-min(1000, steps) :])),
        "step_ms_first_1000_mean": 1e3 * float(np.mean(times[: min(1000, steps)])),
        "step_ms_last_1000_mean": 1e3 * float(np.mean(times[-min(1000, steps) :])),
        "step_ms_max": 1e3 * float(times.max()),
        "n_points_end": ev.n_points,
        "stats": ev.stats,
        "rss_trace_mb": [[int(a), b / 2**20] for a, b, _ in samples[:: max(1, len(samples) // 50)]],
    }
    # The carried nets against nets fitted afresh to the final points (no degradation over the run).
    fresh = lb.Evolver(ev.points, dt=dt).mean_curvature
    out["h_vs_fresh_fit_rel_max"] = float(np.abs(ev.mean_curvature - fresh).max() / np.abs(fresh).max())
    out["step_time_ratio_last_first"] = out["step_ms_last_1000_median"] / out["step_ms_first_1000_median"]
    if kind == "rotation":
        # Forward Euler on x' = omega x x is the linear map x <- (I + dt W) x: its exact discrete
        # solution is a rotation by steps * atan(dt) with a growth sqrt(1 + dt^2) per step.
        w = np.array([[1.0, -dt, 0.0], [dt, 1.0, 0.0], [0.0, 0.0, 1.0]])
        m = np.linalg.matrix_power(w, steps)
        out["position_drift_vs_discrete_exact"] = float(np.abs(ev.points - cloud @ m.T).max())
        out["euler_growth_xy"] = float(np.hypot(1.0, dt) ** steps)
    else:
        from scipy.spatial import ConvexHull

        r = np.linalg.norm(ev.points - ev.points.mean(axis=0), axis=1)
        out["radius_spread"] = float(r.std() / r.mean())
        out["volume_rel_change"] = float(ConvexHull(ev.points).volume / ConvexHull(cloud).volume - 1)
        out["h_spread_end"] = float(ev.mean_curvature.std() / ev.mean_curvature.mean())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--runs", nargs="+", default=["rotation", "vpmcf"], choices=["rotation", "vpmcf"])
    ap.add_argument("--sample", type=int, default=100)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--name", default="bench_soak")
    a = ap.parse_args()
    load = os.getloadavg()
    results = [soak(kind, a.n, a.steps, a.sample, a.dt) for kind in a.runs]
    print(f"# soak, {machine()}, load before {load[0]:.2f}, after {os.getloadavg()[0]:.2f}\n")
    print(
        "| law | steps | N end | t end | wall s | non-finite | RSS after 1000 -> end (MB) | growth | "
        "Python heap (kB) | step ms first/last 1000 (median) | ratio | check |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        check = (
            f"drift {r['position_drift_vs_discrete_exact']:.1e}"
            if r["law"] == "rotation"
            else f"r spread {r['radius_spread']:.1e}, dV {r['volume_rel_change']:+.1e}"
        )
        check += f", H vs fresh fit {r['h_vs_fresh_fit_rel_max']:.1e}"
        print(
            f"| {r['law']} | {r['steps']} | {r['n_points_end']} | {r['t_end']:.3g} | {r['wall_s']:.0f} | "
            f"{r['nonfinite_samples']} | {r['rss_mb_after_warmup']:.1f} -> {r['rss_mb_end']:.1f} | "
            f"{100 * r['rss_growth']:+.2f}% | {r['py_heap_kb_after_warmup']:.0f} -> {r['py_heap_kb_end']:.0f} | "
            f"{r['step_ms_first_1000_median']:.1f} / {r['step_ms_last_1000_median']:.1f} | "
            f"{r['step_time_ratio_last_first']:.2f} | {check} |"
        )
    path = record(
        a.name, {"load_before": load, "load_after": os.getloadavg(), "runs": results, "command": " ".join(sys.argv)}
    )
    print(f"\nwrote {path}")
    bad = [r["law"] for r in results if r["rss_growth"] > 0.05 or r["nonfinite_samples"]]
    if bad:
        print(f"FAILED: {bad}")
        sys.exit(1)


if __name__ == "__main__":
    main()
