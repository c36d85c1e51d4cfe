"""Tumour growth (paper section 4.4): reaction–diffusion of an activator u and substrate w on a sphere
whose surface grows where u is high, V = (−ε (k1 + k2) + δ u) n.

Kinetics (Barreira–Elliott–Madzvamuse; Elliott–Styles): f₁ = γ (a − u + u² w), f₂ = γ (b − u² w),
D_u = 1, D_w = d, with a = 0.1, b = 0.9, d = 10, γ = 30, ε = 0.01, δ = 0.4; u₀ = a + b plus noise of
size 0.01, w₀ = b / (a + b)². The fields are solved on the moving cloud by
:class:`lbspline_rs.fields.ReactionDiffusion` (implicit diffusion, explicit reactions), the surface by
the Evolver with the coupled law (u at the patches' Greville points by inverse-distance interpolation
of the point values).

    python examples/tumor_growth.py [--out examples/results] [--n 4890] [--until 0.05]
                                    [--turing-until 6] [--skip-coupled]

Three parts:
1. checks on a static unit sphere (N = 1806): Turing patterns grow for d = 10 and not for d = 5
   (threshold d ≈ 8.57 for this kinetics), and the pattern's degree l against linear theory;
2. δ = 0: the sphere follows R(t) = sqrt(R0² − 4 ε t);
3. the paper's coupled run (N = 4890, Δt = 10⁻³, snapshots at t = 0, 0.025, 0.05).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import lbspline_rs as lb
import numpy as np
from lbspline_rs.fields import ReactionDiffusion
from scipy.spatial import cKDTree

A, B, GAMMA, EPS, DELTA = 0.1, 0.9, 30.0, 0.01, 0.4
U0, W0 = A + B, B / (A + B) ** 2


def kinetics(t, f):
    u, w = f["u"], f["w"]
    return {"u": GAMMA * (A - u + u * u * w), "w": GAMMA * (B - u * u * w)}


def dispersion(d: float, lmax: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Largest real growth rate of mode l on the unit sphere (linearised kinetics, k² = l(l+1))."""
    fu, fw = GAMMA * (-1 + 2 * U0 * W0), GAMMA * U0**2
    gu, gw = GAMMA * (-2 * U0 * W0), GAMMA * (-(U0**2))
    ls = np.arange(lmax + 1)
    rates = []
    for l in ls:
        k2 = l * (l + 1)
        jac = np.array([[fu - k2, fw], [gu, gw - d * k2]])
        rates.append(np.linalg.eigvals(jac).real.max())
    return ls, np.array(rates)


def pattern_degree(ops, u: np.ndarray) -> float:
    """l with l(l+1) = -∫u'Δu' / ∫u'², u' = u - mean (energy-weighted degree of the pattern)."""
    v = u - ops.integrate(u) / ops.area.sum()
    q = -ops.integrate(v * ops.lap(v)) / ops.integrate(v * v)
    return float((-1 + np.sqrt(1 + 4 * max(q, 0.0))) / 2)


def turing_check(until: float, rng) -> list[dict]:
    p = lb.shapes.sphere(1806).points
    rows = []
    for d in (10.0, 5.0):
        noise = 0.01 * rng.standard_normal(p.shape[0])
        rd = ReactionDiffusion(p, {"u": 1.0, "w": d}, kinetics, dt=1e-3, initial={"u": U0 + noise, "w": W0})
        amp0 = np.std(rd.fields["u"])
        rd.run(until)
        ls, rates = dispersion(d)
        rows.append({
            "d": d, "t": rd.time, "std_u_start": amp0, "std_u_end": float(np.std(rd.fields["u"])),
            "observed_l": pattern_degree(rd.operators, rd.fields["u"]),
            "linear_theory_l": int(ls[np.argmax(rates)]), "max_rate": float(rates.max()),
            "unstable_l": [int(x) for x in ls[rates > 0]],
        })
        print(f"static sphere, d = {d:g}: std(u) {amp0:.2e} -> {rows[-1]['std_u_end']:.2e} at t = {rd.time:.2f};"
              f" observed degree {rows[-1]['observed_l']:.1f}, linear theory l = {rows[-1]['linear_theory_l']}"
              f" (unstable l: {rows[-1]['unstable_l']}, max rate {rows[-1]['max_rate']:.2f})", flush=True)
    return rows


def coupled(n: int, dt: float, until: float, delta: float, rng, snaps=(0.0, 0.025, 0.05)):
    p = lb.shapes.sphere(n).points
    box: dict = {}

    def u_at(positions: np.ndarray, t: float) -> np.ndarray:
        vals = box["ev"].fields["u"]  # (the core is busy stepping: read only Python-side state)
        m = vals.shape[0]
        out = np.empty(positions.shape[0])
        out[:m] = vals
        if positions.shape[0] > m:  # Greville points: inverse-distance weights of 4 neighbours
            dist, idx = cKDTree(positions[:m]).query(positions[m:], k=4)
            w = 1.0 / np.maximum(dist, 1e-12) ** 2
            out[m:] = (w * vals[idx]).sum(axis=1) / w.sum(axis=1)
        return out

    ev = lb.Evolver(p, dt=dt, integrator="ssprk3", velocity=lb.flows.CoupledFlow(EPS, delta, u_at), density=None)
    box["ev"] = ev
    rd = ReactionDiffusion(ev, {"u": 1.0, "w": 10.0}, kinetics,
                           initial={"u": U0 + 0.01 * rng.standard_normal(n), "w": W0})
    out, radii = [], []

    def record(rd):
        x = ev.points
        radii.append((ev.time, float(np.linalg.norm(x - x.mean(axis=0), axis=1).mean())))
        if any(abs(ev.time - s) < 0.5 * dt for s in snaps):
            out.append((ev.time, x.copy(), ev.fields["u"].copy()))

    record(rd)
    rd.run(until, callback=record)
    return out, radii


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="examples/results")
    ap.add_argument("--n", type=int, default=4890)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--until", type=float, default=0.05)
    ap.add_argument("--turing-until", type=float, default=6.0)
    ap.add_argument("--skip-coupled", action="store_true")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)

    rows = turing_check(args.turing_until, rng)
    with open(out / "tumor_turing.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    if args.skip_coupled:
        return

    _, radii = coupled(min(args.n, 1806), args.dt, 0.05, 0.0, rng, snaps=())
    t, r = np.array(radii).T
    err = np.abs(r / np.sqrt(1 - 4 * EPS * t) - 1).max()
    print(f"delta = 0: max |R / sqrt(1 - 4 eps t) - 1| = {err:.2e} to t = {t[-1]:.3f}", flush=True)

    snaps, radii = coupled(args.n, args.dt, args.until, DELTA, rng)
    with open(out / "tumor_growth.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["t", "mean_radius"])
        wr.writerows(radii)
    print(f"coupled run: N = {args.n}, mean radius {radii[0][1]:.4f} -> {radii[-1][1]:.4f} at t = {radii[-1][0]:.3f}")
    try:
        from lbspline_rs import plotting

        path = plotting.plot_snapshots([(t, x, u) for t, x, u in snaps], out / "tumor_growth_snapshots.png", label="u")
        print("wrote", path)
    except ImportError:
        print("matplotlib not installed: no figure")


if __name__ == "__main__":
    main()
