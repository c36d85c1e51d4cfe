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
    python examples/tumor_growth.py --long [--long-n 1806] [--long-dt 2e-3] [--long-until 2]
                                    [--long-gamma 100]

Three parts by default:
1. checks on a static unit sphere (N = 1806): Turing patterns grow for d = 10 and not for d = 5
   (threshold d ≈ 8.57 for this kinetics), and the pattern's degree l against linear theory;
2. δ = 0: the sphere follows R(t) = sqrt(R0² − 4 ε t);
3. the paper's coupled run (N = 4890, Δt = 10⁻³, snapshots at t = 0, 0.025, 0.05).

``--long`` runs instead the long coupled run in which Turing spots form while the surface grows
where u is high (d = 10, ε = 0.01, δ = 0.4; γ = 100, the literature's other value: with γ = 30 the
fastest mode grows at 1.3 on the unit sphere and spots would need t ≈ 4, by which time the radius has
grown 2.5-fold, whereas γ = 100 forms them by t ≈ 1.2). It writes snapshots of u on the surface, the
history of max/min u and of the surface area, and compares the dominant spherical-harmonic degree of
the final u (area-weighted least squares of u − mean on the directions from the centroid) with the
unstable band of the linearised kinetics, ``σ(l (l + 1) / R²) > 0`` for the area radius
``R = sqrt(A / 4π)``. The fields' operators use weights of width ``sigma = 0.2`` (``--long-sigma``): with
the default 0.3 the Laplace–Beltrami matrix of the N = 1806 sphere has spurious eigenvalues at −16.6,
−21, −25, −28, −33, ... (grid-scale modes that the patch fits barely see), inside the unstable band
(−50, −20) of γ = 100, so a grid-scale pattern grew (rms beyond l = 20: 0.10 against a pattern of 0.27
on the static sphere) and roughened the surface until the fits failed at t = 0.49; with 0.2 the first
400 eigenvalues are the exact ones up to −200 and that rms is 9e-5. sigma = 0.2 is no general remedy:
on the sphere N = 2964 and on the ellipsoid (2, 1, 1.5) it has positive eigenvalues
(``benchmarks/bench_spectrum_low_modes.py``), so the run prints the largest real part of its initial
operator (none positive at N = 1806).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import lbspline_rs as lb
import numpy as np
from lbspline_rs.analysis import energy_degree_at, harmonic_power, pattern_degree
from lbspline_rs.fields import ReactionDiffusion, Schnakenberg
from scipy.spatial import cKDTree

A, B, GAMMA, EPS, DELTA = 0.1, 0.9, 30.0, 0.01, 0.4
KINETICS = Schnakenberg(GAMMA, A, B)
U0, W0 = KINETICS.steady_state


def turing_check(until: float, rng) -> list[dict]:
    p = lb.shapes.sphere(1806).points
    rows = []
    for d in (10.0, 5.0):
        noise = 0.01 * rng.standard_normal(p.shape[0])
        rd = ReactionDiffusion(p, {"u": 1.0, "w": d}, KINETICS, dt=1e-3, initial={"u": U0 + noise, "w": W0})
        amp0 = np.std(rd.fields["u"])
        rd.run(until)
        ls, rates = KINETICS.dispersion(d)
        rows.append(
            {
                "d": d,
                "t": rd.time,
                "std_u_start": amp0,
                "std_u_end": float(np.std(rd.fields["u"])),
                "observed_l": pattern_degree(rd.operators, rd.fields["u"]),
                "linear_theory_l": int(ls[np.argmax(rates)]),
                "max_rate": float(rates.max()),
                "unstable_l": [int(x) for x in ls[rates > 0]],
            }
        )
        print(
            f"static sphere, d = {d:g}: std(u) {amp0:.2e} -> {rows[-1]['std_u_end']:.2e} at t = {rd.time:.2f};"
            f" observed degree {rows[-1]['observed_l']:.1f}, linear theory l = {rows[-1]['linear_theory_l']}"
            f" (unstable l: {rows[-1]['unstable_l']}, max rate {rows[-1]['max_rate']:.2f})",
            flush=True,
        )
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
    rd = ReactionDiffusion(
        ev, {"u": 1.0, "w": 10.0}, KINETICS, initial={"u": U0 + 0.01 * rng.standard_normal(n), "w": W0}
    )
    out, radii = [], []

    def record(rd):
        x = ev.points
        radii.append((ev.time, float(np.linalg.norm(x - x.mean(axis=0), axis=1).mean())))
        if any(abs(ev.time - s) < 0.5 * dt for s in snaps):
            out.append((ev.time, x.copy(), ev.fields["u"].copy()))

    record(rd)
    rd.run(until, callback=record)
    return out, radii


def plot_long(history: list, snaps: list, summary: dict, out: Path) -> None:
    """Snapshots of u, max/min u and area against t, and the final u's power by degree."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from lbspline_rs import plotting

    if snaps:
        print("wrote", plotting.plot_snapshots(snaps, out / "tumor_long_snapshots.png", label="u", shared_scale=True))
    h = np.array([row[:4] for row in history], dtype=float)
    band = summary["unstable_band"]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    ax[0].plot(h[:, 0], h[:, 1], label="max u")
    ax[0].plot(h[:, 0], h[:, 2], label="min u")
    ax[0].set_xlabel("t")
    ax[0].legend()
    ax[1].plot(h[:, 0], h[:, 3])
    ax[1].set_xlabel("t")
    ax[1].set_ylabel("surface area")
    frac = np.array(summary["power_by_l"])
    ax[2].bar(np.arange(1, len(frac)), frac[1:], color=["C3" if l in band else "C0" for l in range(1, len(frac))])
    ax[2].set_xlabel("degree l of the final u")
    ax[2].set_ylabel("power fraction")
    ax[2].set_title(f"red: unstable at R = {summary['area_radius_end']:.2f}", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "tumor_long_history.png", dpi=120)
    plt.close(fig)
    print("wrote", out / "tumor_long_history.png")


def long_run(n: int, dt: float, until: float, gamma: float, sigma: float, out: Path, rng) -> dict:
    """Turing spots on a growing sphere: d = 10, ε = 0.01, δ = 0.4 (see the module notes)."""
    import time

    p = lb.shapes.sphere(n).points
    box: dict = {}

    def u_at(positions: np.ndarray, t: float) -> np.ndarray:
        vals = box["ev"].fields["u"]
        m = vals.shape[0]
        res = np.empty(positions.shape[0])
        res[:m] = vals
        if positions.shape[0] > m:
            dist, idx = cKDTree(positions[:m]).query(positions[m:], k=4)
            w = 1.0 / np.maximum(dist, 1e-12) ** 2
            res[m:] = (w * vals[idx]).sum(axis=1) / w.sum(axis=1)
        return res

    ev = lb.Evolver(p, dt=dt, integrator="ssprk3", velocity=lb.flows.CoupledFlow(EPS, DELTA, u_at))
    box["ev"] = ev
    rd = ReactionDiffusion(
        ev,
        {"u": 1.0, "w": 10.0},
        Schnakenberg(gamma, A, B),
        operator_options={"sigma": sigma},
        initial={"u": U0 + 0.01 * rng.standard_normal(n), "w": W0},
    )
    from scipy.sparse.linalg import eigs

    lead = float(eigs(rd.operators.laplacian, k=3, which="LR", return_eigenvectors=False, maxiter=50000).real.max())
    print(f"long run: largest real part of the fields' Laplacian at t = 0 (sigma = {sigma}): {lead:.1e}", flush=True)
    snap_times = np.linspace(0.0, until, 4)
    history, snaps = [], []

    def record(rd) -> None:
        u, area = ev.fields["u"], rd.operators.area
        history.append((ev.time, float(u.max()), float(u.min()), float(area.sum()), ev.n_points))
        if any(abs(ev.time - s) < 0.5 * dt for s in snap_times):
            snaps.append((ev.time, ev.points.copy(), u.copy()))

    start = time.perf_counter()
    record(rd)
    every = max(1, int(round(0.25 / dt)))

    def progress(rd) -> None:
        record(rd)
        if rd.steps % every == 0:
            t, umax, umin, area, npts = history[-1]
            print(
                f"  t = {t:.3f}: u in [{umin:.3f}, {umax:.3f}], area {area:.3f}, N = {npts},"
                f" {time.perf_counter() - start:.0f} s",
                flush=True,
            )

    rd.run(until, callback=progress)
    seconds = time.perf_counter() - start
    ops = rd.operators
    area = float(ops.area.sum())
    radius = float(np.sqrt(area / (4 * np.pi)))
    power, beyond = harmonic_power(ev.points, ev.fields["u"], ops.area)
    ls, rates = Schnakenberg(gamma, A, B).dispersion(10.0, radius=radius)
    band = [int(x) for x in ls[rates > 0]]
    summary = {
        "n_start": n,
        "n_end": ev.n_points,
        "dt": dt,
        "t_end": ev.time,
        "gamma": gamma,
        "seconds": seconds,
        "area_end": area,
        "area_radius_end": radius,
        "u_max": float(ev.fields["u"].max()),
        "u_min": float(ev.fields["u"].min()),
        "dominant_l": int(np.argmax(power[1:]) + 1),
        "power_fraction_dominant": float(power[1:].max() / power[1:].sum()),
        "energy_degree": energy_degree_at(pattern_degree(ops, ev.fields["u"]), radius),
        "unstable_band": band,
        "fastest_l": int(ls[np.argmax(rates)]),
        "max_rate": float(rates.max()),
        "power_by_l": [float(x) for x in power / power[1:].sum()],
        "relative_rms_beyond_l20": beyond,
        "operator_sigma": sigma,
        "largest_real_eigenvalue_t0": lead,
    }
    with open(out / "tumor_long.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["t", "u_max", "u_min", "area", "n_points"])
        wr.writerows(history)
    import json

    (out / "tumor_long.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"long run: N = {n} -> {ev.n_points}, t = {ev.time:.3f} in {seconds:.0f} s; area {history[0][3]:.3f} -> {area:.3f}"
        f" (R = {radius:.3f}); u in [{summary['u_min']:.3f}, {summary['u_max']:.3f}]"
    )
    print(
        f"  dominant degree of the final u: l = {summary['dominant_l']} ({100 * summary['power_fraction_dominant']:.0f}%"
        f" of the power; energy-weighted degree {summary['energy_degree']:.2f}); linear theory at R = {radius:.3f}:"
        f" unstable l = {band}, fastest l = {summary['fastest_l']} (rate {summary['max_rate']:.2f});"
        f" rms of u beyond l = 20: {beyond:.1e} of the pattern's"
    )
    try:
        plot_long(history, snaps, summary, out)
    except ImportError:
        print("matplotlib not installed: no figure")
    return summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="examples/results")
    ap.add_argument("--n", type=int, default=4890)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--until", type=float, default=0.05)
    ap.add_argument("--turing-until", type=float, default=6.0)
    ap.add_argument("--skip-coupled", action="store_true")
    ap.add_argument("--long", action="store_true", help="run only the long run (Turing spots on a growing sphere)")
    ap.add_argument("--long-n", type=int, default=1806)
    ap.add_argument("--long-dt", type=float, default=2e-3)
    ap.add_argument("--long-until", type=float, default=2.0)
    ap.add_argument("--long-gamma", type=float, default=100.0)
    ap.add_argument(
        "--long-sigma",
        type=float,
        default=0.2,
        help="operator weight width of the fields' Laplacian (see the module notes)",
    )
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    if args.long:
        long_run(args.long_n, args.long_dt, args.long_until, args.long_gamma, args.long_sigma, out, rng)
        return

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
