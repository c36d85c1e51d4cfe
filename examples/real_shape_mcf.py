"""Mean curvature flow of a real closed shape: the bear of Debian's CGAL data (13826 vertices), our
Evolver on the mesh's vertices (no faces) beside libigl's implicit cotangent flow on the mesh.

    python examples/real_shape_mcf.py [--out examples/results] [--shape bear] [--data DIR]
                                      [--dt 5e-4] [--until 0.01]

The shape is normalised to bounding-box diagonal 2. Ours: ``lb.Evolver(points, dt, integrator=
"semi-implicit")`` with density control on (the default), run with ``ev.run(until=...)`` through ten
sample times; area = the sum of ``lb.surface_operators(ev).area``, volume = Σ a (x · n) / 3 (the
divergence theorem). libigl: ``(M - Δt L) x⁺ = M x`` with L, M rebuilt every step, at the same Δt and,
as the reference, at Δt = 1e-4; area and volume of the mesh. Both sides start from the same points.

Where the two faces of a thin part cross in a step (a neck pinching or a thin part vanishing: a
singularity of the flow, past which the surface would change topology), the Evolver raises
``lb.NumericalError`` ("a thin part collapsed") and keeps the state before the failed step; the script
catches it, reports the time and message and measures and draws that last good state. On the bear at
Δt = 1e-3 this happens at t ≈ 0.006, at the tip of the right arm; at the default Δt = 5e-4 (and at 2e-4
and 1e-4) the arms retract smoothly and the run reaches t = 0.01, as libigl's does at every Δt, so there
the report comes from the step's length rather than from the flow.

Writes ``real_shape_mcf_snapshots.png`` (ours above, libigl's vertices below, at four times, coloured
by mean curvature, one colour scale per time) and ``real_shape_mcf_history.png`` (V/V0 and A/A0 against
t), and prints the volume and area lost on both sides and their ratio. libigl (``import igl``) is
optional: without it the peer side is skipped with a note.

``--data`` is the ``data`` folder of Debian's ``libcgal-demo`` package (default ``$LBSPLINE_CGAL_DATA``,
else ``/tmp/cgal/data/data``).
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
from pathlib import Path

import lbspline_rs as lb
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# The mesh reader (duplicate vertices merged, faces turned outward), the normalisation, the measures and
# libigl's flow are the benchmark's (benchmarks/real_shapes.py, peers.py): imported, not copied, so that
# the example and BENCHMARKS.md measure the same thing. benchmarks/ is no package, hence the path.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import real_shapes as rs  # noqa: E402

SAMPLES = 10
SNAPSHOTS = (0, 3, 6, 10)  # sample indices drawn: t = 0, 0.3, 0.6 and 1 × until
REF_DT = 1e-4


def run_ours(p: np.ndarray, dt: float, until: float) -> dict:
    """Our flow through the sample times; on a NumericalError the last good state is measured too."""
    t0 = time.perf_counter()
    ev = lb.Evolver(p, dt=dt, integrator="semi-implicit")
    out: dict = {"setup_s": time.perf_counter() - t0, "t": [], "area": [], "volume": [], "n": [], "snaps": {}}

    def record(k: int | None) -> None:
        a, v = rs.ours_geometry(ev)
        out["t"].append(ev.time)
        out["area"].append(a)
        out["volume"].append(v)
        out["n"].append(ev.n_points)
        if k is None or k in SNAPSHOTS:
            out["snaps"][ev.time] = (ev.points, ev.normals, ev.mean_curvature)

    record(0)
    wall, out["stopped"] = 0.0, None
    for k in range(1, SAMPLES + 1):
        t0 = time.perf_counter()
        try:
            ev.run(until=until * k / SAMPLES)
        except lb.NumericalError as exc:
            # documented: the state before the failed step is kept, so it can still be measured and drawn
            out["stopped"] = (ev.time, " ".join(str(exc).split()))
            wall += time.perf_counter() - t0
            if ev.time > out["t"][-1] + 0.5 * dt:
                record(None)
            break
        wall += time.perf_counter() - t0
        record(k)
    out.update(wall_s=wall, steps=ev.step_count, stats=ev.stats)
    return out


def run_libigl(p: np.ndarray, f: np.ndarray, dt: float, until: float) -> dict:
    """libigl's implicit flow in chunks of one sample interval (so a failing step keeps what came before);
    every state kept (13826 × 3 × 100 floats is small)."""
    steps = int(round(until / dt))
    per = max(1, steps // SAMPLES)
    x, states, wall, err = p, [p], 0.0, None
    while len(states) <= steps:
        n = min(per, steps + 1 - len(states))
        try:
            r = rs.peers.libigl_implicit_mcf(x, f, dt, n * dt)
        except Exception as exc:  # a singular matrix (a collapsed triangle) is libigl's way to fail
            err = rs.err_text(exc)
            break
        wall += float(np.sum(r.step_seconds))
        ok = [s for s in r.points[1:] if np.all(np.isfinite(s))]
        states += ok
        if len(ok) < n:
            err = "non-finite positions"
            break
        x = states[-1]
    meas = np.array([rs.mesh_measures(s, f)[:2] for s in states])
    return {
        "dt": dt,
        "states": states,
        "t": dt * np.arange(len(states)),
        "area": meas[:, 0],
        "volume": meas[:, 1],
        "wall_s": wall,
        "error": err,
    }


def cotangent_mean_curvature(x: np.ndarray, f: np.ndarray) -> np.ndarray:
    """H = -½ (M⁻¹ L x) · n on the mesh (L x = -2 H n M for the cotangent L); H = 1 on the unit sphere, as
    ours."""
    import igl

    lap = igl.cotmatrix(x, f)
    mass = igl.massmatrix(x, f, igl.MassMatrixType.MASSMATRIX_TYPE_VORONOI).diagonal()
    n = igl.per_vertex_normals(x, f)
    return -0.5 * np.einsum("ij,ij->i", (lap @ x) / mass[:, None], n)


def lost(t: list[float] | np.ndarray, y: list[float] | np.ndarray, at: float) -> float:
    """The fraction of y(0) lost by time ``at`` (the sample nearest it)."""
    i = int(np.argmin(np.abs(np.asarray(t) - at)))
    return 1.0 - y[i] / y[0]


def plot_snapshots(ours: dict, igl_run: dict | None, f: np.ndarray, box: np.ndarray, path: Path) -> None:
    elev, azim = 65.0, -90.0  # the bear lies in the xy plane: from above, a little tilted
    e, a = np.radians(elev), np.radians(azim)
    eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    times = sorted(ours["snaps"])
    rows = 2 if igl_run else 1
    fig = plt.figure(figsize=(3.0 * len(times), 2.9 * rows + 0.5))
    fig.subplots_adjust(left=0.0, right=1.0, top=0.94, bottom=0.12, wspace=0.0, hspace=0.1)
    for j, t in enumerate(times):
        pts, nrm, h = ours["snaps"][t]
        panels = [(f"ours, t = {t:.4g}, N = {len(pts)}", pts, nrm, h)]
        if igl_run:
            import igl

            i = min(int(round(t / igl_run["dt"])), len(igl_run["states"]) - 1)
            x = igl_run["states"][i]
            hm = cotangent_mean_curvature(x, f)
            panels.append((f"libigl, t = {i * igl_run['dt']:.4g}", x, igl.per_vertex_normals(x, f), hm))
        # one colour scale per time, ours' 2nd–98th percentiles (the ears' and paws' tips curve far more
        # than the rest); libigl's values are clipped to it: its cotangent H runs to ±1e3 where the mesh's
        # triangles degenerate at the rim (t ≥ 0.006), which would wash the picture out
        lo, hi = np.percentile(h, [2, 98])
        for r, (title, x, n, v) in enumerate(panels):
            ax = fig.add_subplot(rows, len(times), r * len(times) + j + 1, projection="3d")
            # matplotlib has no hidden-point removal: only the points whose outward normal faces the eye
            seen = n @ eye > 0
            art = ax.scatter(*x[seen].T, c=v[seen], s=2, marker="o", linewidths=0, cmap="viridis", vmin=lo, vmax=hi)
            ax.view_init(elev=elev, azim=azim)
            ax.set_xlim(box[0, 0], box[1, 0])
            ax.set_ylim(box[0, 1], box[1, 1])
            ax.set_zlim(box[0, 2], box[1, 2])
            ax.set_box_aspect(box[1] - box[0], zoom=1.3)
            ax.set_axis_off()
            ax.set_title(title, fontsize=9)
        cax = fig.add_axes(((j + 0.15) / len(times), 0.07, 0.7 / len(times), 0.02))
        cb = fig.colorbar(art, cax=cax, orientation="horizontal", extend="both")
        cb.set_label("mean curvature H", fontsize=8)
        cb.ax.tick_params(labelsize=7)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_history(ours: dict, igl_runs: list[dict], path: Path, dt: float) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, key, label in zip(axes, ("volume", "area"), ("V / V0", "A / A0")):
        y = np.asarray(ours[key])
        ax.plot(ours["t"], y / y[0], "o-", label=f"ours, semi-implicit, Δt = {dt:g}")
        if ours["stopped"]:
            ax.plot(ours["t"][-1], y[-1] / y[0], "rx", ms=10, label=f"ours stopped (t = {ours['t'][-1]:.4g})")
        for r, style in zip(igl_runs, ("-", "--")):
            ax.plot(r["t"], r[key] / r[key][0], style, label=f"libigl implicit, Δt = {r['dt']:g}")
        ax.set_xlabel("t")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="examples/results")
    ap.add_argument("--shape", default="bear", help="a closed mesh of the data's meshes/ folder (no .off)")
    ap.add_argument("--data", type=Path, default=None, help="the data folder of libcgal-demo")
    ap.add_argument("--dt", type=float, default=5e-4)
    ap.add_argument("--until", type=float, default=0.01)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    p, f = rs.load_shape(rs.data_folder(args.data), args.shape)
    print(f"{args.shape}: {len(p)} vertices, {len(f)} triangles, diagonal 2")

    ours = run_ours(p, args.dt, args.until)
    print(
        f"ours: {ours['steps']} steps in {ours['wall_s']:.1f} s (setup {ours['setup_s']:.1f} s), t = {ours['t'][-1]:.4g}"
    )
    if ours["stopped"]:
        msg = textwrap.fill(ours["stopped"][1], 100, initial_indent="    ", subsequent_indent="    ")
        print(f"ours stopped at t = {ours['stopped'][0]:.4g} (the last good state is drawn):\n{msg}")

    try:
        import igl  # noqa: F401
    except ImportError:
        igl_runs = []
        print("libigl (import igl) is not installed: the peer side is skipped")
    else:
        dts = [args.dt] + ([REF_DT] if abs(args.dt - REF_DT) > 1e-15 else [])
        igl_runs = [run_libigl(p, f, d, args.until) for d in dts]
        for r in igl_runs:
            print(
                f"libigl, dt = {r['dt']:g}: {len(r['states']) - 1} steps in {r['wall_s']:.1f} s"
                + (f", stopped: {r['error']}" if r["error"] else "")
            )

    print(
        f"\n{'t':>7} {'N':>6} {'ours V/V0':>10} {'A/A0':>7}"
        + "".join(f" {'libigl ' + format(r['dt'], 'g') + ' V/V0':>19} {'A/A0':>7}" for r in igl_runs)
    )
    for t, n, v, a in zip(ours["t"], ours["n"], ours["volume"], ours["area"]):
        row = f"{t:7.4f} {n:6d} {v / ours['volume'][0]:10.4f} {a / ours['area'][0]:7.4f}"
        for r in igl_runs:
            i = min(int(round(t / r["dt"])), len(r["t"]) - 1)
            row += f" {r['volume'][i] / r['volume'][0]:19.4f} {r['area'][i] / r['area'][0]:7.4f}"
        print(row)

    t_end = ours["t"][-1]
    vo, ao = lost(ours["t"], ours["volume"], t_end), lost(ours["t"], ours["area"], t_end)
    print(f"\nlost by t = {t_end:.4g}: ours volume {vo:.2%}, area {ao:.2%}")
    for r in igl_runs:
        if r["t"][-1] < t_end - 0.5 * r["dt"]:
            print(f"libigl dt = {r['dt']:g} stopped at t = {r['t'][-1]:.4g}, before ours: no ratio")
            continue
        vi, ai = lost(r["t"], r["volume"], t_end), lost(r["t"], r["area"], t_end)
        print(
            f"libigl dt = {r['dt']:g}: volume {vi:.2%}, area {ai:.2%}; ours / libigl: volume lost "
            f"{vo / vi:.4f} ({vo / vi - 1:+.2%}), area lost {ao / ai:.4f} ({ao / ai - 1:+.2%})"
        )

    box = np.array([p.min(0), p.max(0)])
    plot_snapshots(ours, igl_runs[0] if igl_runs else None, f, box, out / "real_shape_mcf_snapshots.png")
    plot_history(ours, igl_runs, out / "real_shape_mcf_history.png", args.dt)
    print(f"figures in {out}")


if __name__ == "__main__":
    main()
