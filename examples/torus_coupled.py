"""Strongly coupled evolution on a torus (paper section 4.3): R = 1, r = 0.3, V = (−ε (k1 + k2) + δ u) n,
with a field u of large gradients solved on the moving surface by diffusion,
∂•u + u ∇_Γ·V = D Δ_Γ u (:class:`lbspline_rs.fields.ReactionDiffusion`).

The paper gives no ε, δ or u; here ε = 0.01, δ = 0.1, D = 1 and u₀ = tanh(10 sin θ) (θ the angle
around the z axis): one half of the torus swells, the other thins, and diffusion smooths the fronts.
Snapshots at t = 0, 0.25, 0.5 like the paper's figure. (Measured 2026-12-14: with δ = 0.2 the run
stops at t = 0.391, when a patch's fit error exceeds a quarter of the point spacing on the thinning
side; the patches are never rebuilt with density control off.)

    python examples/torus_coupled.py [--out examples/results] [--n 4890] [--dt 1e-3] [--until 0.5] [--delta 0.1]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import lbspline_rs as lb
import numpy as np
from lbspline_rs.fields import ReactionDiffusion
from scipy.spatial import cKDTree

EPS, D = 0.01, 1.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="examples/results")
    ap.add_argument("--n", type=int, default=4890)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--until", type=float, default=0.5)
    ap.add_argument("--delta", type=float, default=0.1)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    p = lb.shapes.torus(args.n, 1.0, 0.3).points
    box: dict = {}

    def u_at(positions: np.ndarray, t: float) -> np.ndarray:
        vals = box["ev"].fields["u"]  # the core is busy stepping: read only Python-side state
        m = vals.shape[0]
        res = np.empty(positions.shape[0])
        res[:m] = vals
        if positions.shape[0] > m:  # Greville points: inverse-distance weights of 4 neighbours
            dist, idx = cKDTree(positions[:m]).query(positions[m:], k=4)
            w = 1.0 / np.maximum(dist, 1e-12) ** 2
            res[m:] = (w * vals[idx]).sum(axis=1) / w.sum(axis=1)
        return res

    ev = lb.Evolver(
        p, dt=args.dt, integrator="ssprk3", velocity=lb.flows.CoupledFlow(EPS, args.delta, u_at), density=None
    )
    box["ev"] = ev
    theta = np.arctan2(p[:, 1], p[:, 0])
    rd = ReactionDiffusion(ev, {"u": D}, initial={"u": np.tanh(10 * np.sin(theta))})
    m0 = rd.mass("u")
    snaps = [(0.0, ev.points.copy(), ev.fields["u"].copy())]
    rows = []
    marks = [t for t in (0.25, 0.5) if t <= args.until + 0.5 * args.dt]

    def record(rd):
        rows.append((ev.time, rd.mass("u"), float(np.ptp(ev.fields["u"]))))
        if any(abs(ev.time - s) < 0.5 * args.dt for s in marks):
            snaps.append((ev.time, ev.points.copy(), ev.fields["u"].copy()))
            print(
                f"t = {ev.time:.3f}: range of u {rows[-1][2]:.3f}, mass drift {rows[-1][1] / m0 - 1:+.2e}", flush=True
            )

    try:
        rd.run(args.until, callback=record)
    except lb.NumericalError as e:
        print(f"stopped at t = {ev.time:.3f}: {e}")
    with open(out / "torus_coupled.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["t", "mass_u", "range_u"])
        wr.writerows(rows)
    try:
        from lbspline_rs import plotting

        path = plotting.plot_snapshots(snaps, out / "torus_coupled_snapshots.png", label="u", shared_scale=True)
        print("wrote", path)
    except ImportError:
        print("matplotlib not installed: no figure")


if __name__ == "__main__":
    main()
