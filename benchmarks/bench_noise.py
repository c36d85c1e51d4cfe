"""Noise study (issue 8): normal and mean-curvature errors of estimate_geometry on a noisy sphere,
next to cubic-jet fits, in the same run.

The unit sphere (Fibonacci lattice, N points) gets isotropic Gaussian noise of standard deviation
``sigma`` (per coordinate, as a fraction of the radius). The reference at every noisy point ``p`` is
the sphere's geometry at its radial projection: normal ``p / |p|`` and ``H = 1``.

Methods:

- ``lbspline defaults``: ``estimate_geometry(points)`` (weighted least squares, mode "lsq");
- ``lbspline lsq, degree 2, overlap 150``: biquadratic fits over wider patches (more smoothing);
- ``lbspline square``: the paper's square interpolation (mode "square"), which interpolates the noise;
- ``cubic jet k``: a numpy reference — per point, the k nearest neighbours in their PCA frame, a
  least-squares cubic height ``z(x, y)`` (10 coefficients) and the Monge formulas at the point;
- ``CGAL jet k``: CGAL ``jet_estimate_normals`` (quadric jet, normals only), when ``cgal`` is installed.

Jet normals are unoriented; they are turned outward with the reference normal (so they show no
flips by construction), while estimate_geometry orients its own normals and its flips are counted.

Usage: ``python benchmarks/bench_noise.py [--n 4890] [--noise 0 1e-4 1e-3 3e-3 1e-2] [--seeds 3]``

Prints a Markdown table and writes ``benchmarks/results/bench_noise.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).parent))
import lbspline_rs as lb  # noqa: E402
from _common import machine, record  # noqa: E402
from lbspline_rs import shapes  # noqa: E402

EXPONENTS = [(a, b) for d in range(4) for a in range(d, -1, -1) for b in [d - a]]  # (0,0),(1,0),(0,1),...


def cubic_jet(points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Unoriented normals and H (sign for the returned normal) from cubic jets over k neighbours."""
    _, idx = cKDTree(points).query(points, k)
    q = points[idx] - points[:, None, :]  # neighbours relative to the point, (N, k, 3)
    c = q - q.mean(axis=1, keepdims=True)
    _, vec = np.linalg.eigh(np.einsum("nki,nkj->nij", c, c))  # ascending eigenvalues
    frame = vec[:, :, ::-1]  # columns e1, e2, e3 (e3 ~ normal)
    loc = np.einsum("nki,nij->nkj", q, frame)
    h = np.abs(loc[:, :, :2]).max(axis=(1, 2))[:, None]  # scale for conditioning
    x, y, z = loc[:, :, 0] / h, loc[:, :, 1] / h, loc[:, :, 2] / h
    a = np.stack([x**i * y**j for i, j in EXPONENTS], axis=2)  # (N, k, 10)
    coef = np.linalg.solve(np.einsum("nki,nkj->nij", a, a), np.einsum("nki,nk->ni", a, z)[..., None])[..., 0]
    col = {e: coef[:, i] for i, e in enumerate(EXPONENTS)}
    hs = h[:, 0]
    zx, zy = col[(1, 0)], col[(0, 1)]
    zxx, zxy, zyy = 2 * col[(2, 0)] / hs, col[(1, 1)] / hs, 2 * col[(0, 2)] / hs
    w = np.sqrt(1 + zx**2 + zy**2)
    n_loc = np.stack([-zx, -zy, np.ones_like(zx)], axis=1) / w[:, None]
    normals = np.einsum("nij,nj->ni", frame, n_loc)
    # Positive where the surface bends away from the normal (a sphere seen from outside).
    mean = -((1 + zy**2) * zxx - 2 * zx * zy * zxy + (1 + zx**2) * zyy) / (2 * w**3)
    return normals, mean


def cgal_jet(points: np.ndarray, k: int) -> np.ndarray | None:
    try:
        import peers

        return peers.normals_cgal_jet(points, k)
    except Exception:  # not installed or failing: the row is skipped
        return None


def errors(normals, mean, truth, oriented):
    dots = np.einsum("ij,ij->i", normals, truth)
    flips = int((dots < 0).sum()) if oriented else 0
    if not oriented:
        sign = np.sign(dots)
        normals, dots = normals * sign[:, None], np.abs(dots)
        mean = None if mean is None else mean * sign
    ang = np.arccos(np.clip(dots, -1.0, 1.0))
    out = {"n_rms": float(np.sqrt(np.mean(ang**2))), "n_max": float(ang.max()), "flips": flips}
    if mean is not None:
        e = mean - 1.0
        out.update(h_rms=float(np.sqrt(np.mean(e**2))), h_max=float(np.abs(e).max()), h_mean=float(e.mean()))
    return out


def run(n: int, noise: list[float], seeds: int, ks: list[int]) -> list[dict]:
    base = shapes.sphere(n).points
    rows = []
    for sigma in noise:
        acc: dict[str, list[dict]] = {}
        for seed in range(seeds):
            pts = base + sigma * np.random.default_rng(seed).normal(size=base.shape)
            truth = pts / np.linalg.norm(pts, axis=1)[:, None]
            methods = {
                "lbspline defaults (lsq)": lambda pts=pts: lb.estimate_geometry(pts),
                "lbspline lsq, degree 2, overlap 150": lambda pts=pts: lb.estimate_geometry(pts, degree=2, overlap=150),
                "lbspline square": lambda pts=pts: lb.estimate_geometry(pts, mode="square"),
            }
            for name, fn in methods.items():
                t0 = time.perf_counter()
                g = fn()
                e = errors(g.normals, g.mean_curvature, truth, oriented=True)
                e["s"] = time.perf_counter() - t0
                acc.setdefault(name, []).append(e)
            for k in ks:
                t0 = time.perf_counter()
                nn, hh = cubic_jet(pts, k)
                e = errors(nn, hh, truth, oriented=False)
                e["s"] = time.perf_counter() - t0
                acc.setdefault(f"cubic jet k={k} (numpy)", []).append(e)
            for k in (16, 48):
                t0 = time.perf_counter()
                cn = cgal_jet(pts, k)
                if cn is not None:
                    e = errors(cn, None, truth, oriented=False)
                    e["s"] = time.perf_counter() - t0
                    acc.setdefault(f"CGAL jet_estimate_normals k={k}", []).append(e)
        for name, es in acc.items():
            row = {"noise": sigma, "method": name, "seeds": len(es)}
            for key in es[0]:
                vals = [e[key] for e in es]
                # RMS and time: mean over seeds; maxima and flips: worst over seeds.
                row[key] = float(max(vals)) if key in ("n_max", "h_max", "flips") else float(np.mean(vals))
            rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4890)
    ap.add_argument("--noise", type=float, nargs="+", default=[0.0, 1e-4, 1e-3, 3e-3, 1e-2])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--k", type=int, nargs="+", default=[20, 60])
    a = ap.parse_args()
    load = os.getloadavg()
    rows = run(a.n, a.noise, a.seeds, a.k)
    print(f"# noisy unit sphere, N = {a.n}, {a.seeds} seeds, {machine()}, load {load[0]:.2f}\n")
    print("| noise / R | method | normal RMS (rad) | normal max | flipped | H rel. RMS | H rel. max | mean H - 1 | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        h = f"{r['h_rms']:.2e} | {r['h_max']:.2e} | {r['h_mean']:+.1e}" if "h_rms" in r else "- | - | -"
        print(
            f"| {r['noise']:g} | {r['method']} | {r['n_rms']:.2e} | {r['n_max']:.2e} | {int(r['flips'])} | {h} | {r['s']:.3f} |"
        )
    path = record(
        "bench_noise", {"n": a.n, "seeds": a.seeds, "load": load, "rows": rows, "command": " ".join(sys.argv)}
    )
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
