"""A Turing pattern on a real closed shape: Schnakenberg kinetics on the bear of Debian's CGAL data
(13826 vertices), solved by ``lb.fields.ReactionDiffusion`` on the static point cloud beside the same
scheme with libigl's cotangent Laplacian on the mesh, from the same initial noise.

    python examples/real_shape_turing.py [--out examples/results] [--shape bear] [--data DIR]
                                         [--until 6] [--seed 0]

The run is the one of ``benchmarks/real_shapes.py --only rd`` (BENCHMARKS.md, "Real shapes"): shape
normalised to bounding-box diagonal 2; γ = 30, a = 0.1, b = 0.9 (the tumour example's kinetics),
D_u = D, D_w = 10 D with D chosen so that the fastest-growing wavelength of the linearised kinetics is
0.2 (about 14 point spacings); u = u0 + 0.01 N(0, 1), w = w0; SBDF2 (implicit diffusion, explicit
reactions) at Δt = 5e-3 to t = 6 on both sides. libigl's side solves
``(3M + 2Δt D S) u⁺ = M (4u - u⁻) + 2Δt M (2f - f⁻)`` with ``S = -cotmatrix`` and the Voronoi mass M.

Both final patterns are measured with one yardstick (the benchmark's ``pattern``): the energy
wavelength ``2π / sqrt(u'ᵀ S u' / u'ᵀ M u')`` with libigl's S and M (u' = u minus its mean), the spots
(connected components of ``u > (q01 + q99) / 2`` with at least 3 points: ours over the symmetric
8-nearest-neighbour graph, libigl's over the mesh edges) and the spot spacing (mean distance from each
spot's peak to the nearest other peak). Writes ``real_shape_turing.png`` (final u on both, seen from
above and from below, one colour scale) and prints the history of the spot count and the final
figures. libigl (``import igl``) is optional: without it the peer side is skipped and our own operators
(``rd.operators``: S = -diag(area) L, M = area) stand in for the energy wavelength.

``--data`` is the ``data`` folder of Debian's ``libcgal-demo`` package (default ``$LBSPLINE_CGAL_DATA``,
else ``/tmp/cgal/data/data``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import lbspline_rs as lb
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# The mesh reader, the kinetics' parameters (rd_parameters: D from the target wavelength), libigl's SBDF2
# run (rd_libigl) and the pattern measures are the benchmark's (benchmarks/real_shapes.py): imported, not
# copied, so that the example and BENCHMARKS.md measure the same thing. benchmarks/ is no package.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import real_shapes as rs  # noqa: E402

SAMPLES = 10


def run_ours(p: np.ndarray, prm: dict, noise: np.ndarray, measure) -> dict:
    """ReactionDiffusion on the static cloud through the sample times, stopped where u blows up."""
    t0 = time.perf_counter()
    rd = lb.fields.ReactionDiffusion(
        p,
        {"u": prm["Du"], "w": prm["Dw"]},
        prm["kinetics"],
        dt=rs.RD["dt"],
        initial={"u": prm["u0"] + noise, "w": prm["w0"]},
    )
    out: dict = {"setup_s": time.perf_counter() - t0, "history": [], "error": None}
    for k in range(1, SAMPLES + 1):
        try:
            rd.run(rs.RD["until"] * k / SAMPLES)
        except lb.NumericalError as exc:
            out["error"] = f"t = {rd.time:.4g}: {exc}"
            break
        u = rd.fields["u"]
        if not np.all(np.isfinite(u)) or np.abs(u).max() > 1e3:  # the kinetics' blow-up, not a pattern
            out["error"] = f"u left [-1e3, 1e3] at t = {rd.time:.4g}"
            break
        out["history"].append({"t": rd.time, **measure(u, "knn")})
    out.update(seconds=time.perf_counter() - t0, t_stop=rd.time, u=rd.fields["u"])
    return out


def plot(p: np.ndarray, panels: list[tuple[str, np.ndarray]], path: Path) -> None:
    """Final u, one column per side, seen from above and from below (the bear lies in the xy plane)."""
    lo = min(float(u.min()) for _, u in panels)
    hi = max(float(u.max()) for _, u in panels)
    box = np.array([p.min(0), p.max(0)])
    # matplotlib draws a scatter without hidden-point removal: the far face's points would show between
    # the near face's, so each view draws only the points whose (our, outward) normal faces the viewer
    nz = lb.estimate_geometry(p).normals[:, 2]
    fig = plt.figure(figsize=(3.9 * len(panels) + 0.9, 7.6))
    art = None
    for j, (who, u) in enumerate(panels):
        # from below with the azimuth turned too, so that the head stays up (a mirror image, not upside down)
        for r, (elev, azim, side, seen) in enumerate(((90, -90, "above", nz > 0), (-90, 90, "below", nz < 0))):
            ax = fig.add_subplot(2, len(panels), r * len(panels) + j + 1, projection="3d")
            # markers that close the gaps between points; no depth shading, so that a colour is a value
            art = ax.scatter(
                *p[seen].T, c=u[seen], s=11, marker="o", linewidths=0, cmap="magma", vmin=lo, vmax=hi, depthshade=False
            )
            ax.view_init(elev=elev, azim=azim)
            ax.set_box_aspect(box[1] - box[0], zoom=1.35)
            ax.set_axis_off()
            ax.set_title(f"{who}, from {side}", fontsize=10)
    fig.subplots_adjust(left=0.0, right=0.86, bottom=0.0, top=0.96, wspace=0.0, hspace=0.05)
    fig.colorbar(art, cax=fig.add_axes((0.89, 0.25, 0.025, 0.5)), label="u (activator)")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def fmt(v, spec: str) -> str:
    return "–" if v is None else format(v, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="examples/results")
    ap.add_argument("--shape", default="bear", help="a closed mesh of the data's meshes/ folder (no .off)")
    ap.add_argument("--data", type=Path, default=None, help="the data folder of libcgal-demo")
    ap.add_argument("--until", type=float, default=rs.RD["until"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rs.RD["until"] = args.until  # rd_libigl reads its run from the benchmark's RD
    p, f = rs.load_shape(rs.data_folder(args.data), args.shape)
    prm = rs.rd_parameters()
    noise = rs.RD["noise"] * np.random.default_rng(args.seed).standard_normal(len(p))
    print(
        f"{args.shape}: {len(p)} points; Schnakenberg γ = {rs.RD['gamma']:g}, D_u = {prm['Du']:.4g}, "
        f"D_w = {prm['Dw']:.4g} (fastest wavelength {rs.RD['wavelength']:g}), Δt = {rs.RD['dt']:g} to t = {args.until:g}"
    )

    try:
        import igl
    except ImportError:
        igl = None
        print("libigl (import igl) is not installed: the peer side is skipped")
    graphs = {"knn": rs.knn_graph(p)}
    if igl is not None:
        stiff = (-igl.cotmatrix(p, f)).tocsr()
        mass_m = igl.massmatrix(p, f, igl.MassMatrixType.MASSMATRIX_TYPE_VORONOI)
        mass = mass_m.diagonal()
        graphs["mesh"] = rs.mesh_graph(f, len(p))
    else:  # our operators as the yardstick's S and M (the same quadratic form, area-weighted)
        import scipy.sparse as sp

        ops = lb.surface_operators(p)
        mass = np.asarray(ops.area)
        stiff = -(sp.diags(mass) @ ops.laplacian).tocsr()

    def measure(u: np.ndarray, graph: str) -> dict:
        return rs.pattern(u, p, graphs[graph], stiff, mass)

    ours = run_ours(p, prm, noise, measure)
    print(f"ours: {ours['seconds']:.1f} s (setup {ours['setup_s']:.1f} s), t = {ours['t_stop']:.3g}")
    if ours["error"]:
        print(f"ours stopped: {ours['error'][:300]}")
    panels = [("ours (cloud)", ours["u"])]
    ig = None
    if igl is not None:
        every = max(1, int(round(args.until / rs.RD["dt"])) // SAMPLES)
        ig = rs.rd_libigl(p, f, prm, noise, stiff, mass_m, every, measure)
        print(
            f"libigl: {ig['seconds']:.1f} s, t = {ig['t_stop']:.3g}"
            + (f", stopped: {ig['error']}" if "error" in ig else "")
        )
        panels.append(("libigl cotangent (mesh)", ig["u"]))

    # the pattern forming: the spot count and the wavelength at the sample times
    print(
        f"\n{'t':>5} {'ours spots':>10} {'wavelength':>10}"
        + (f" {'libigl spots':>12} {'wavelength':>10}" if ig else "")
    )
    for i, h in enumerate(ours["history"]):
        row = f"{h['t']:5.2f} {fmt(h.get('spots'), 'd'):>10} {fmt(h.get('wavelength_energy'), '.4f'):>10}"
        if ig and i < len(ig["history"]):
            g = ig["history"][i]
            row += f" {fmt(g.get('spots'), 'd'):>12} {fmt(g.get('wavelength_energy'), '.4f'):>10}"
        print(row)

    finals = {"ours": measure(ours["u"], "knn")}
    if ig:
        finals["libigl"] = measure(ig["u"], "mesh")
    print(f"\nfinal (t = {ours['t_stop']:.3g}):")
    for who, m in finals.items():
        print(
            f"  {who:6s}: wavelength {fmt(m.get('wavelength_energy'), '.4f')}, {m.get('spots')} spots, spot spacing "
            f"{fmt(m.get('spot_spacing'), '.4f')}, u in [{m['u_min']:.3f}, {m['u_max']:.3f}]"
        )
    if ig:
        o, g = finals["ours"], finals["libigl"]
        rel = ", ".join(
            f"{label} {o[k] / g[k] - 1:+.1%}"
            for k, label in (("wavelength_energy", "wavelength"), ("spot_spacing", "spot spacing"), ("spots", "spots"))
            if o.get(k) and g.get(k)
        )
        print(f"  ours against libigl: {rel}")
    plot(p, panels, out / "real_shape_turing.png")
    print(f"figure in {out}")


if __name__ == "__main__":
    main()
