"""Low end of the Laplace–Beltrami spectrum of ``lb.surface_operators`` on the unit sphere: how many of the
eigenvalues nearest zero are spurious (farther than 2 % from every exact -l(l+1)), and the first ones.

Spurious eigenvalues of small magnitude are grid-scale modes that the patch fits barely see; inside a
Turing band (for the tumour kinetics, k² ∈ (6, 15) at γ = 30 and (20, 50) at γ = 100) they grow into a
grid-scale pattern. Compared for the operator weight widths ``sigma`` (the default 0.3 and narrower),
with the largest real part of the spectrum on this sphere and on two more clouds (sphere N = 2964,
ellipsoid (2, 1, 1.5) N = 2964): a positive one makes implicit diffusion unstable.

Usage: ``python benchmarks/bench_spectrum_low_modes.py [--n 1806] [--k 400] [--sigmas 0.3 0.25 0.2]``
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as sla

sys.path.insert(0, str(Path(__file__).parent))
import lbspline_rs as lb  # noqa: E402
from _common import machine, record  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1806)
    ap.add_argument("--k", type=int, default=400)
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.3, 0.25, 0.2])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results_operators.md")
    args = ap.parse_args()
    when = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    p = lb.shapes.sphere(args.n).points
    exact = np.array([l * (l + 1) for l in range(60)], dtype=float)
    x, y = p[:, 0], p[:, 1]
    f5 = np.real((x + 1j * y) ** 5)
    rows = []
    for s in args.sigmas:
        lap = lb.surface_operators(p, sigma=s).laplacian
        vals = sla.eigs(lap, k=args.k, sigma=-1.0, which="LM", return_eigenvectors=False)
        lead = sla.eigs(lap, k=3, which="LR", return_eigenvectors=False, maxiter=20000)
        re = np.sort(vals.real)[::-1]
        dev = np.array([np.min(np.abs(-v - exact)) / max(-v, 1.0) for v in re])
        spur = re[dev > 0.02]
        err5 = float(np.linalg.norm(lap @ f5 + 30 * f5) / np.linalg.norm(30 * f5))
        others = {}
        for name, cloud in (
            ("sphere 2964", lb.shapes.sphere(2964).points),
            ("ellipsoid 2964", lb.shapes.ellipsoid(2964, 2.0, 1.0, 1.5).points),
        ):
            other = lb.surface_operators(cloud, sigma=s).laplacian
            others[name] = float(sla.eigs(other, k=3, which="LR", return_eigenvectors=False, maxiter=50000).real.max())
        rows.append(
            {
                "sigma": s,
                "n_spurious": int(len(spur)),
                "first_spurious": [float(v) for v in spur[:5]],
                "smallest_of_k": float(re.min()),
                "largest_real": float(lead.real.max()),
                "y5_error": err5,
                "largest_real_other": others,
            }
        )
    lines = [
        "",
        "## Low end of the Laplace–Beltrami spectrum (spurious small modes)",
        "",
        f"Measured {when} on {machine()}, by `python benchmarks/bench_spectrum_low_modes.py --n {args.n} --k {args.k}`"
        f" (1-minute load {os.getloadavg()[0]:.1f}). Unit sphere N = {args.n}; the {args.k} eigenvalues nearest −1"
        " (scipy eigs, shift-invert); spurious: farther than 2 % from every −l(l+1).",
        "",
        "| sigma | spurious among them | first spurious | most negative of them | largest real part | Δ_Γ Y₅ error |"
        " largest real part, sphere 2964 / ellipsoid 2964 |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['sigma']:g} | {r['n_spurious']} | {', '.join(f'{v:.1f}' for v in r['first_spurious'])} |"
            f" {r['smallest_of_k']:.1f} | {r['largest_real']:.1e} | {r['y5_error']:.1e} |"
            f" {' / '.join(f'{v:.1e}' for v in r['largest_real_other'].values())} |"
        )
    lines.append("")
    with open(args.out, "a") as fh:
        fh.write("\n".join(lines))
    record("bench_spectrum_low_modes", {"when": when, "n": args.n, "k": args.k, "rows": rows})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
