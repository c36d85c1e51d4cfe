"""Laplace–Beltrami accuracy and build time of ``lb.surface_operators`` against mesh and point-cloud peers.

Same clouds, same run: the Fibonacci unit spheres of ``lb.shapes.sphere`` at the paper's five N. For
``Y_l = Re (x + i y)^l`` (an eigenfunction with eigenvalue ``-l(l+1)``) every method's relative ℓ²
error ``|Δf + l(l+1) f|_2 / |l(l+1) f|_2`` with

- lbspline_rs: ``lb.surface_operators(points).laplacian`` (no mesh);
- libigl: ``M⁻¹ L`` from ``cotmatrix`` and the Voronoi ``massmatrix`` on the convex-hull mesh
  (scipy.spatial.ConvexHull; every sphere sample is a hull vertex);
- robust-laplacian: ``-M⁻¹ S`` from ``point_cloud_laplacian`` (k = 30, no mesh).

Also the torus (1, 0.3) for lbspline_rs alone (its convex hull is not the surface), and build times.

Usage: ``python benchmarks/bench_operators.py [--sizes 948 1806 ...] [--out benchmarks/results_operators.md]``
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

LS = (1, 2, 6)


def harmonic(p: np.ndarray, l: int) -> np.ndarray:
    return np.real((p[:, 0] + 1j * p[:, 1]) ** l)


def rel_err(apply, p: np.ndarray, l: int) -> float:
    f = harmonic(p, l)
    return float(np.linalg.norm(apply(f) + l * (l + 1) * f) / np.linalg.norm(l * (l + 1) * f))


def timed(fn):
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def methods(p: np.ndarray) -> dict[str, tuple[object, float]]:
    """label -> (apply(f) = Δf, build seconds)."""
    out: dict[str, tuple[object, float]] = {}
    ops, t = timed(lambda: lb.surface_operators(p))
    out["lbspline_rs surface_operators"] = (ops.lap, t)
    if peers._load("libigl") is not None:

        def igl_build():
            faces = es.hull_faces(p)
            s, m = peers.laplacian_libigl_cotan(p, faces)
            return s, m

        (s, m), t = timed(igl_build)
        out["libigl cotmatrix/massmatrix (hull mesh)"] = ((lambda f, s=s, m=m: -(s @ f) / m), t)
    if peers._load("robust_laplacian") is not None:
        (s, m), t = timed(lambda: peers.laplacian_robust_cloud(p, 30))
        out["robust-laplacian point cloud (k 30)"] = ((lambda f, s=s, m=m: -(s @ f) / m), t)
    return out


def torus_errors(sizes):
    R, r = 1.0, 0.3
    out = []
    for n in sizes:
        p = lb.shapes.torus(n, R, r).points
        th = np.arctan2(p[:, 1], p[:, 0])
        ph = np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]) - R)
        rho = R + r * np.cos(ph)
        f = np.cos(2 * th) * np.sin(ph) + np.cos(ph)
        lap = (
            (-4 * np.cos(2 * th) * np.sin(ph)) / rho**2
            + (-np.cos(2 * th) * np.sin(ph) - np.cos(ph)) / r**2
            - np.sin(ph) / (r * rho) * (np.cos(2 * th) * np.cos(ph) - np.sin(ph))
        )
        ops = lb.surface_operators(p)
        out.append(float(np.linalg.norm(ops.lap(f) - lap) / np.linalg.norm(lap)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[948, 1806, 2964, 3816, 4890])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results_operators.md")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    when = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    rows: dict[str, dict[int, dict[str, float]]] = {}
    for n in args.sizes:
        p = lb.shapes.sphere(n).points
        for label, (apply, t) in methods(p).items():
            rows.setdefault(label, {})[n] = {"build_s": t, **{f"l{l}": rel_err(apply, p, l) for l in LS}}
            print(
                f"N={n:6d} {label:45s} "
                + " ".join(f"l{l}={rows[label][n][f'l{l}']:.2e}" for l in LS)
                + f" build {t:.3f}s",
                flush=True,
            )
    torus = torus_errors(args.sizes)
    load1 = os.getloadavg()[0]
    hs = np.array(args.sizes, dtype=float) ** -0.5
    orders = (
        {
            label: {
                f"l{l}": float(np.polyfit(np.log(hs), np.log([r[n][f"l{l}"] for n in args.sizes]), 1)[0]) for l in LS
            }
            for label, r in rows.items()
        }
        if len(args.sizes) > 1
        else {}
    )
    ours = "lbspline_rs surface_operators"
    n_top = max(args.sizes)
    lines = [
        "# Surface operators: Laplace–Beltrami accuracy against peers",
        "",
        f"Measured {when} on {machine()}, by `python benchmarks/bench_operators.py"
        f" --sizes {' '.join(map(str, args.sizes))}`; 1-minute load average {load0:.1f} before and {load1:.1f}"
        " after (other jobs shared the machine: build times are upper bounds). Peers: "
        + ", ".join(f"{k} {v}" for k, v in peers.available().items() if k in ("libigl", "robust_laplacian"))
        + ".",
        "",
        "Unit sphere (`lb.shapes.sphere(N)`, the same clouds for every method), f = Re (x + iy)^l,",
        "relative ℓ² error |Δf + l(l+1) f|₂ / |l(l+1) f|₂. libigl: M⁻¹L (cotangent, Voronoi mass) on the",
        "convex-hull mesh; robust-laplacian: −M⁻¹S of `point_cloud_laplacian` (k 30). lbspline_rs needs no mesh.",
        "",
        "| method | N | l = 1 | l = 2 | l = 6 | build (s) |",
        "|---|---|---|---|---|---|",
    ]
    for label, r in rows.items():
        for n in args.sizes:
            e = r[n]
            lines.append(f"| {label} | {n} | {e['l1']:.2e} | {e['l2']:.2e} | {e['l6']:.2e} | {e['build_s']:.3f} |")
    if orders:
        lines += [
            "",
            "Observed order in h = N^(-1/2) (least-squares slope over the sizes above):",
            "",
            "| method | l = 1 | l = 2 | l = 6 |",
            "|---|---|---|---|",
        ]
        for label, o in orders.items():
            lines.append(f"| {label} | {o['l1']:.2f} | {o['l2']:.2f} | {o['l6']:.2f} |")
    lines += [
        "",
        f"Error ratios peer / lbspline_rs at N = {n_top} (above 1: lbspline_rs is more accurate):",
        "",
        "| peer | l = 1 | l = 2 | l = 6 |",
        "|---|---|---|---|",
    ]
    for label, r in rows.items():
        if label == ours:
            continue
        lines.append(
            f"| {label} | " + " | ".join(f"{r[n_top][f'l{l}'] / rows[ours][n_top][f'l{l}']:.1f}×" for l in LS) + " |"
        )
    lines += [
        "",
        "Torus (R, r) = (1, 0.3), `lb.shapes.torus(N, 1, 0.3)`, f = cos 2θ sin φ + cos φ against its exact",
        "Δf = f_θθ/ρ² + f_φφ/r² − sin φ f_φ/(r ρ), ρ = R + r cos φ (lbspline_rs only: the hull is not a torus):",
        "",
        "| N | " + " | ".join(map(str, args.sizes)) + " |",
        "|---|" + "---|" * len(args.sizes),
        "| relative ℓ² error | " + " | ".join(f"{e:.2e}" for e in torus) + " |",
        "",
    ]
    args.out.write_text("\n".join(lines))
    record(
        "bench_operators",
        {
            "when": when,
            "load": [load0, load1],
            "sizes": args.sizes,
            "sphere": rows,
            "orders": orders,
            "torus": dict(zip(map(str, args.sizes), torus)),
        },
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
