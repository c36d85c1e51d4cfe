"""Measure what the peer tools achieve on clouds with exact geometry; write ``results/peer_baselines.md``.

Run from the repository root (the peers come from ``pip install '.[bench]'``; missing ones are skipped
with a note)::

    python benchmarks/peer_baselines.py            # everything, a few minutes on 2 cores
    python benchmarks/peer_baselines.py --quick    # small sizes only, for a smoke run

Measured, with the samples of ``exact_shapes.py`` (sphere: Fibonacci; ellipsoid (2, 1, 1.5) and torus
(1, 0.3): quasi-uniform by area):

1. accuracy at N = 4890: unoriented normal angle RMS / max (degrees) and relative mean-curvature error
   RMS / max (``|H - H_exact| / |H_exact|``, H = (k1 + k2)/2); mesh-based peers use the convex hull of
   the points (sphere, ellipsoid) or the structured grid mesh (torus);
2. wall time (best of 3; one run at 10⁶) and peak resident memory (a fresh process per run) of the
   normal estimators at N = 4890, 10⁵, 10⁶ on the sphere, and of libigl's curvature where it fits;
3. libigl implicit mean curvature flow of the unit sphere, N = 4890, Δt = 10⁻³ and 10⁻², to t = 0.2:
   mean radius vs the exact ``sqrt(1 - 4t)`` and vs the scheme's own time-discrete ODE
   ``r⁺ = r / (1 + 2 Δt / r²)``, the spread of the radii, and the wall time per step;
4. Laplace–Beltrami on spherical harmonics ``f = Re (x + i y)^l``, l = 1, 2, 6, on the unit sphere,
   where ``Δ_Γ f = -l(l+1) f``: RMS and max error relative to ``l(l+1) max|f|``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import exact_shapes as es  # noqa: E402
import peers  # noqa: E402
from _common import machine  # noqa: E402

N_ACCURACY = 4890
PAPER_N = (948, 1806, 2964, 3816, 4890)  # the paper's accuracy study (section 4)
SIZES = (4890, 100_000, 1_000_000)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _shapes(n: int) -> list[es.ExactShape]:
    return [es.fibonacci_sphere(n), es.ellipsoid(n, 2.0, 1.0, 1.5), es.torus(n, 1.0, 0.3)]


def _mesh(shape: es.ExactShape) -> np.ndarray:
    return shape.faces if shape.faces is not None else es.hull_faces(shape.points)


def accuracy(n: int) -> list[dict]:
    """Item 1: normal and mean-curvature errors of every peer on the three shapes."""
    rows = []
    normal_peers, _ = peers.adapters(peers.NORMALS)
    curv_peers, _ = peers.adapters(peers.CURVATURE)
    for shape in _shapes(n):
        faces = _mesh(shape)
        for label, (_, fn) in normal_peers.items():
            ang = es.angle_errors_deg(fn(shape.points), shape.normals)
            rows.append(
                {
                    "shape": shape.name,
                    "n": shape.n,
                    "peer": label,
                    "task": "normals",
                    "rms": _rms(ang),
                    "max": float(ang.max()),
                }
            )
        for label, (_, fn) in curv_peers.items():
            rel = es.relative_errors(fn(shape.points, faces), shape.mean_curvature)
            rows.append(
                {
                    "shape": shape.name,
                    "n": shape.n,
                    "peer": label,
                    "task": "H",
                    "rms": _rms(rel),
                    "max": float(rel.max()),
                }
            )
    return rows


def accuracy_sweep(sizes: tuple[int, ...]) -> list[dict]:
    """Item 1 over the paper's five N: the same errors, for the convergence table and figure."""
    rows = []
    for n in sizes:
        for r in accuracy(n):
            rows.append({**r, "n_target": n})
    return rows


def sweep_figure(rows: list[dict], path: Path) -> Path | None:
    """Log–log RMS error against N per peer and shape, with lbspline_rs's own plotting module."""
    try:
        sys.path.insert(0, str(HERE.parent / "python"))
        from lbspline_rs.plotting import plot_accuracy_study
    except ImportError:
        return None
    short = {
        "Open3D estimate_normals (KNN 16)": "Open3D",
        "CGAL jet_estimate_normals (k 16)": "CGAL jet",
        "CGAL pca_estimate_normals (k 16)": "CGAL PCA",
        "point-cloud-utils normals (KNN 16)": "point-cloud-utils",
        "libigl principal_curvature (mesh, default radius 5)": "libigl quadric r=5",
        "libigl principal_curvature (mesh, radius 2)": "libigl quadric r=2",
        "libigl cotan mean-curvature normal (mesh)": "libigl cotan",
    }
    recs = [
        {
            "peer": short.get(r["peer"], r["peer"]),
            "n": r["n"],
            "error": r["rms"],
            "panel": f"{'normal angle (deg)' if r['task'] == 'normals' else 'relative H'}, {r['shape']}",
            "order": (r["task"] != "normals", ["sphere", "ellipsoid", "torus"].index(r["shape"])),
        }
        for r in rows
    ]
    recs.sort(key=lambda r: r["order"])  # first row normals, second row H; shapes left to right
    return plot_accuracy_study(
        recs, path, group="peer", panel="panel", ylabel="RMS error", ncols=3, title="Peers on the paper's five N"
    )


def _best_time(fn: Callable[[], object], repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return float(best)


def _peak_rss_mib(task: str, label: str, n: int) -> float | None:
    """Peak resident memory (MiB) of a fresh process that builds the cloud and runs one adapter."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--memory-probe", task, label, str(n)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=True).stdout
        return float(json.loads(out.strip().splitlines()[-1])["peak_mib"])
    except (subprocess.SubprocessError, ValueError, KeyError, IndexError):
        return None


def _status_kib(key: str) -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def _probe(task: str, label: str, n: int) -> None:
    """Child side of :func:`_peak_rss_mib`: prints the peak RSS growth caused by the adapter.

    The kernel's peak-RSS mark is reset (``/proc/self/clear_refs``) after the cloud is built, so the
    figure is the adapter's own high-water mark above the resident size before the call.
    """
    shape = es.fibonacci_sphere(n)
    faces = es.hull_faces(shape.points) if task == "H" else None
    table = peers.NORMALS if task == "normals" else peers.CURVATURE
    fn = table[label][1]
    peers._load(table[label][0])  # the import itself is not the adapter's memory
    try:
        Path("/proc/self/clear_refs").write_text("5")
        before = _status_kib("VmRSS")
    except OSError:
        before = None
    if before is None:  # no /proc: fall back to getrusage (a lower bound)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    fn(shape.points) if faces is None else fn(shape.points, faces)
    peak = _status_kib("VmHWM") or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"peak_mib": max(peak - before, 0) / 1024.0}))


def speed(sizes: tuple[int, ...], memory: bool) -> list[dict]:
    """Item 2: wall time (and peak memory) of normals, and of libigl curvature up to 10⁵ points."""
    rows = []
    normal_peers, _ = peers.adapters(peers.NORMALS)
    curv_peers, _ = peers.adapters(peers.CURVATURE)
    for n in sizes:
        shape = es.fibonacci_sphere(n)
        repeat = 1 if n >= 1_000_000 else 3
        for label, (_, fn) in normal_peers.items():
            seconds = _best_time(lambda fn=fn, pts=shape.points: fn(pts), repeat)
            rows.append(
                {
                    "task": "normals",
                    "peer": label,
                    "n": n,
                    "seconds": seconds,
                    "peak_mib": _peak_rss_mib("normals", label, n) if memory else None,
                }
            )
            print(f"  normals {label:<40s} N={n:>8d} {seconds:8.3f} s", flush=True)
        if n <= 100_000:
            faces = es.hull_faces(shape.points)
            for label, (_, fn) in curv_peers.items():
                seconds = _best_time(lambda fn=fn, pts=shape.points, faces=faces: fn(pts, faces), repeat)
                rows.append(
                    {
                        "task": "H (mesh given)",
                        "peer": label,
                        "n": n,
                        "seconds": seconds,
                        "peak_mib": _peak_rss_mib("H", label, n) if memory else None,
                    }
                )
                print(f"  H       {label:<40s} N={n:>8d} {seconds:8.3f} s", flush=True)
    return rows


def mcf(n: int, dts: tuple[float, ...], until: float) -> list[dict]:
    """Item 3: libigl implicit MCF of the unit sphere against the exact and the time-discrete radius."""
    if peers._load("libigl") is None:
        return []
    shape = es.fibonacci_sphere(n)
    faces = es.hull_faces(shape.points)
    rows = []
    exact = float(np.sqrt(1.0 - 4.0 * until))
    for step in dts:
        run = peers.libigl_implicit_mcf(shape.points, faces, step, until)
        radii = np.linalg.norm(run.points[-1], axis=1)
        r_ode = 1.0
        for _ in range(len(run.step_seconds)):
            r_ode = r_ode / (1.0 + 2.0 * step / r_ode**2)
        mean = float(radii.mean())
        rows.append(
            {
                "dt": step,
                "n": n,
                "t": until,
                "mean_radius": mean,
                "exact": exact,
                "ode": r_ode,
                "rel_err_exact": abs(mean - exact) / exact,
                "rel_err_ode": abs(mean - r_ode) / r_ode,
                "max_rel_err_exact": float(np.abs(radii - exact).max() / exact),
                "spread": float((radii.max() - radii.min()) / mean),
                "ms_per_step": 1e3 * float(np.median(run.step_seconds)),
            }
        )
    return rows


def harmonics(n: int, degrees: tuple[int, ...]) -> list[dict]:
    """Item 4: Laplace–Beltrami of Re (x + i y)^l on the unit sphere."""
    shape = es.fibonacci_sphere(n)
    faces = es.hull_faces(shape.points)
    z = shape.points[:, 0] + 1j * shape.points[:, 1]
    lap_peers, _ = peers.adapters(peers.LAPLACIAN)
    rows = []
    for label, (_, fn, needs_mesh) in lap_peers.items():
        stiffness, mass = fn(shape.points, faces) if needs_mesh else fn(shape.points)
        for l in degrees:
            f = np.real(z**l)
            lam = l * (l + 1)
            sf = stiffness @ f
            err = np.abs(-sf / mass + lam * f) / (lam * np.abs(f).max())
            rayleigh = float(f @ sf / (f @ (mass * f)))
            rows.append(
                {
                    "peer": label,
                    "l": l,
                    "n": n,
                    "rms": _rms(err),
                    "max": float(err.max()),
                    "eig_rel_err": abs(rayleigh - lam) / lam,
                }
            )
    return rows


# ------------------------------------------------------------------------------------- report


def _table(header: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in body])


def report(results: dict) -> str:
    """Markdown for ``results_peers.md``."""
    out = [
        "# Peer baselines",
        "",
        f"Measured {results['date']} on {results['machine']} (Python {results['python']}), by "
        "`benchmarks/peer_baselines.py`; 1-minute load average "
        f"{results.get('load_before', float('nan')):.1f} before and {results.get('load_after', float('nan')):.1f} after "
        "(other jobs shared the machine; wall times are upper bounds). Peers: "
        + ", ".join(f"{k} {v}" for k, v in results["available"].items())
        + ".",
        "",
        "Normal errors are unoriented angles (the peers return unoriented normals). H is (k1 + k2)/2;",
        "mesh-based peers run on the convex hull of the points (sphere, ellipsoid) or on the structured grid",
        "mesh (torus). The torus grid has " + str(results.get("torus_n", "")) + " points.",
        "",
        f"## 1. Accuracy at N = {results['n_accuracy']}",
        "",
    ]
    for task, unit, scale in (("normals", "angle (deg)", 1.0), ("H", "relative H error (%)", 100.0)):
        rows = [r for r in results["accuracy"] if r["task"] == task]
        peers_ = list(dict.fromkeys(r["peer"] for r in rows))
        shapes = list(dict.fromkeys(r["shape"] for r in rows))
        body = []
        for p in peers_:
            cells = [p]
            for s in shapes:
                r = next(x for x in rows if x["peer"] == p and x["shape"] == s)
                cells.append(f"{scale * r['rms']:.3g} / {scale * r['max']:.3g}")
            body.append(cells)
        out += [f"{task}: {unit}, RMS / max", "", _table(["peer", *shapes], body), ""]
    sweep = results.get("sweep", [])
    if sweep:
        out += ["### Over the paper's five N (RMS; normals in degrees, H relative)", ""]
        ns = sorted({r["n_target"] for r in sweep})
        body = []
        for task, shape, p in dict.fromkeys((r["task"], r["shape"], r["peer"]) for r in sweep):
            cells = [task, shape, p]
            for n in ns:
                r = next(x for x in sweep if (x["task"], x["shape"], x["peer"], x["n_target"]) == (task, shape, p, n))
                cells.append(f"{r['rms']:.3g}")
            body.append(cells)
        out += [_table(["task", "shape", "peer", *(f"N ≈ {n}" for n in ns)], body), ""]
        if results.get("sweep_figure"):
            out += [f"![peer accuracy]({results['sweep_figure']})", ""]
    out += ["## 2. Wall time (s) and peak memory growth (MiB), unit sphere (Fibonacci)", ""]
    rows = results["speed"]
    sizes = sorted({r["n"] for r in rows})
    body = []
    for task, p in dict.fromkeys((r["task"], r["peer"]) for r in rows):
        cells = [task, p]
        for n in sizes:
            r = next((x for x in rows if x["task"] == task and x["peer"] == p and x["n"] == n), None)
            mem = "" if r is None or r["peak_mib"] is None else f" ({r['peak_mib']:.1f} MiB)"
            cells.append("–" if r is None else f"{r['seconds']:.3g}{mem}")
        body.append(cells)
    out += [_table(["task", "peer", *(f"N = {n}" for n in sizes)], body), ""]
    out += [
        "## 3. libigl implicit MCF, unit sphere (convex-hull mesh), to t = 0.2",
        "",
        "Exact mean radius sqrt(1 − 4t); the scheme's time-discrete ODE r⁺ = r/(1 + 2Δt/r²).",
        "",
    ]
    body = [
        [
            f"{r['dt']:g}",
            str(r["n"]),
            f"{r['mean_radius']:.6f}",
            f"{r['exact']:.6f}",
            f"{r['ode']:.6f}",
            f"{r['rel_err_exact']:.2e}",
            f"{r['rel_err_ode']:.2e}",
            f"{r['max_rel_err_exact']:.2e}",
            f"{r['spread']:.1e}",
            f"{r['ms_per_step']:.1f}",
        ]
        for r in results["mcf"]
    ]
    out += [
        _table(
            [
                "Δt",
                "N",
                "mean r",
                "exact",
                "ODE",
                "rel. err vs exact",
                "rel. err vs ODE",
                "max rel. err (points)",
                "spread (max−min)/mean",
                "ms / step",
            ],
            body,
        ),
        "",
    ]
    out += [
        "## 4. Laplace–Beltrami on Re (x + iy)^l, unit sphere",
        "",
        "Pointwise error |Δf + l(l+1) f| / (l(l+1) max|f|), RMS / max, with Δf = −M⁻¹ S f; and the weak-form",
        "eigenvalue error |R − l(l+1)| / l(l+1) of the Rayleigh quotient R = fᵀ S f / fᵀ M f.",
        "",
    ]
    rows = results["harmonics"]
    ls = sorted({r["l"] for r in rows})
    body = []
    for p in dict.fromkeys(r["peer"] for r in rows):
        cells = [p]
        for l in ls:
            r = next(x for x in rows if x["peer"] == p and x["l"] == l)
            cells.append(f"{r['rms']:.2e} / {r['max']:.2e} / {r['eig_rel_err']:.1e}")
        body.append(cells)
    out += [_table(["peer", *(f"l = {l}: RMS / max / eigenvalue" for l in ls)], body), ""]
    out += [
        "## Notes",
        "",
        "- CGAL's Python bindings (`cgal` on PyPI) expose `jet_estimate_normals`/`pca_estimate_normals` but not",
        "  the jet/Monge curvature fitting, so CGAL has no curvature row; Open3D and point-cloud-utils offer",
        "  normals only. Curvature peers need a mesh: its construction (convex hull, grid) is not timed.",
        "- Threads as each package ships them (this script sets none; point-cloud-utils' `num_threads=-1` uses",
        "  all cores only above 10⁶ points, by its docs). With other jobs on the 2 cores, CPU/wall was ~0.67 for",
        "  every peer, so no peer got both cores: compare ratios, not absolute times. CGAL normals leave the",
        "  bindings through a binary PLY written by CGAL (included in the time).",
        "- libigl's implicit MCF follows the scheme's own time-discrete ODE to ~1e-8: its radius error is the",
        "  backward-Euler time error (first order in Δt), not a spatial error.",
        "- robust-laplacian is built for the weak form: its eigenvalues are accurate while M⁻¹S f pointwise is not.",
        "",
    ]
    if results["notes"]:
        out += ["## Skipped", "", *(f"- {n}" for n in results["notes"]), ""]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Run every measurement, print progress, write ``results_peers.md`` and ``results/peers.json``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes only (smoke run)")
    parser.add_argument("--no-memory", action="store_true", help="skip the peak-memory subprocesses")
    parser.add_argument("--memory-probe", nargs=3, metavar=("TASK", "LABEL", "N"), help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "peer_baselines.md")
    parser.add_argument("--report-only", type=Path, metavar="JSON", help="rewrite the Markdown from a results JSON")
    parser.add_argument(
        "--sweep-only", action="store_true", help="add the five-N accuracy sweep to an existing results JSON"
    )
    args = parser.parse_args(argv)
    if args.report_only:
        args.out.write_text(report(json.loads(args.report_only.read_text())))
        return 0
    if args.sweep_only:
        path = HERE / "results" / "peers.json"
        results = json.loads(path.read_text())
        results["sweep"] = accuracy_sweep(PAPER_N)
        fig = sweep_figure(results["sweep"], HERE / "results" / "peers_accuracy.png")
        results["sweep_figure"] = str(fig.relative_to(HERE)) if fig is not None else None
        path.write_text(json.dumps(results, indent=1))
        args.out.write_text(report(results))
        return 0
    if args.memory_probe:
        _probe(args.memory_probe[0], args.memory_probe[1], int(args.memory_probe[2]))
        return 0
    sizes = (4890, 20_000) if args.quick else SIZES
    notes = sorted({n for t in (peers.NORMALS, peers.CURVATURE, peers.LAPLACIAN) for n in peers.adapters(t)[1]})
    results = {
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine(),
        "python": sys.version.split()[0],
        "available": peers.available(),
        "notes": notes,
        "load_before": os.getloadavg()[0],
        "n_accuracy": N_ACCURACY,
        "torus_n": es.torus(N_ACCURACY).n,
    }
    print("peers:", results["available"], flush=True)
    results["accuracy"] = accuracy(N_ACCURACY)
    results["sweep"] = accuracy_sweep(PAPER_N if not args.quick else (948, 1806))
    fig = sweep_figure(results["sweep"], HERE / "results" / "peers_accuracy.png")
    results["sweep_figure"] = str(fig.relative_to(HERE)) if fig is not None else None
    print("accuracy done", flush=True)
    results["speed"] = speed(sizes, memory=not args.no_memory)
    results["mcf"] = mcf(N_ACCURACY, (1e-3, 1e-2), 0.2 if not args.quick else 0.02)
    print("mcf done", flush=True)
    results["harmonics"] = harmonics(N_ACCURACY, (1, 2, 6))
    results["load_after"] = os.getloadavg()[0]
    text = report(results)
    args.out.write_text(text)
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / ("peers_quick.json" if args.quick else "peers.json")).write_text(json.dumps(results, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
