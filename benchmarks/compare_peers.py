"""lbspline_rs side by side with the tools people use instead, on the same clouds in the same run (issue 7).

Run from the repository root after ``pip install '.[bench]'`` (a missing peer is skipped with a note)::

    python benchmarks/compare_peers.py                       # everything (tens of minutes on 2 cores)
    python benchmarks/compare_peers.py --items accuracy speed --sizes 4890 100000
    python benchmarks/compare_peers.py --quick               # small sizes, short flows: a smoke run

Items (``--items``, any subset, in this order):

``accuracy``
    t = 0 on ``lbspline_rs.shapes`` sphere, ellipsoid (2, 1, 1.5) and torus (1, 0.3) at the paper's five N
    (``--accuracy-n``): normal angle RMS / max (radians) and relative H error RMS / max. Peers: Open3D,
    CGAL jet / PCA and point-cloud-utils normals (k = 16, unoriented: the angle to the nearer of ±n; ours
    are oriented and compared as they come); libigl ``principal_curvature`` (radius 5 and 2) and the
    cotangent mean-curvature normal on a mesh of the same points (convex hull for the convex shapes, a
    periodic Delaunay triangulation of the torus angles, ``exact_shapes.torus_param_faces``).
``speed``
    Wall time (best of ``--repeat``) and peak resident memory (``ru_maxrss`` of a fresh child process per
    tool and size) on the unit sphere at ``--sizes``: our whole geometry against the peers' normals,
    scipy ``cKDTree.query(k=16)`` and libigl curvature (mesh given; up to 10⁵ points).
``mcf``
    Mean curvature flow of the unit sphere, N = 4890, Δt = 10⁻³ and 10⁻², to t = 0.2: ours
    (``lb.Evolver``, Euler and SSP-RK3, and a semi-implicit integrator if the Evolver accepts one) and
    libigl's implicit cotangent MCF (matrices rebuilt every step; solved by a sparse LU, the issue's
    reference, and by conjugate gradients warm-started from the positions), each run twice in alternate
    order; then libigl at ``--mcf-libigl-dt`` (default 1.5e-4, where its error reaches ours) between two of
    our Euler runs at the same step. Mean radius error against
    ``sqrt(1 - 4t)`` and against each scheme's own time-discrete radius ODE, spread, ms per step; and the
    extinction time of the ellipsoid (2, 1, 1.5) by both, extrapolated from the hull area
    (``T ≈ t + A / (16π)`` once the area is below ``--extinction-area`` of its start, default 0.5).
``extinction``
    The ellipsoid's extinction time (part of the issue's MCF item), ours with ``--extinction-integrators``.
``laplacian``
    Laplace–Beltrami of ``Re (x + i y)^l`` (l = 1, 2, 6) on the unit sphere against robust-laplacian and
    libigl (``peer_baselines.harmonics``), with ``lb.surface_operators`` when the installed build has it.
``real``
    Issue 18's real-cloud comparison, by ``benchmarks/real_clouds.py`` (its functions, same run): noisy
    ellipsoid and torus against Open3D, CGAL jets and quadratic jets at k = 16 … 256, the development
    meshes and point sets of Debian's ``libcgal-demo`` data against Open3D and CGAL oriented normals,
    CAD flat faces, dense resamplings, 10⁶-point speed; every target pass/fail. ``--real-parts`` picks
    the parts, ``--real-data`` the data folder; without the data the parts that need it are skipped
    with a note. ``--real-json benchmarks/results/real_clouds.json`` takes the figures of a
    ``real_clouds.py`` run instead (with ``--merge``, to add them to the recorded tables).
``shapes``
    Issue 19's real shapes in motion, by ``benchmarks/real_shapes.py`` (its functions, same run): the
    Laplace–Beltrami spectrum of ``surface_operators`` on the development shapes (and a jittered sphere and
    the ellipsoid) beside libigl's cotangent ``-M⁻¹L``, mean curvature flow to t = 0.01 against libigl's
    implicit MCF (volume and area histories), the bear's Turing pattern against the same kinetics on
    libigl's cotangent Laplacian, and the issue's quick checks; every target pass/fail.
    ``--shapes-parts`` picks the parts, ``--shapes-data`` the data folder (the parts that need it are
    skipped with a note without it); ``--shapes-json benchmarks/results/real_shapes.json`` takes the
    figures of a ``real_shapes.py`` run instead. ``--quick`` runs them on the hand only.

Writes ``benchmarks/results_peers.md`` (tables with ratios ours / peer, date, machine, versions) and
``benchmarks/results/compare_peers.json``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import exact_shapes as es  # noqa: E402
import lbspline_rs as lb  # noqa: E402
import peer_baselines as pb  # noqa: E402
import peers  # noqa: E402
from _common import machine  # noqa: E402

PAPER_N = (948, 1806, 2964, 3816, 4890)
SIZES = (4890, 100_000, 1_000_000)
OURS = "lbspline_rs estimate_geometry (defaults)"
SHAPES = ("sphere", "ellipsoid", "torus")


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def cloud(name: str, n: int):
    """The shared cloud with exact geometry, from ``lbspline_rs.shapes``."""
    if name == "sphere":
        return lb.shapes.sphere(n)
    if name == "ellipsoid":
        return lb.shapes.ellipsoid(n, 2.0, 1.0, 1.5)
    return lb.shapes.torus(n, 1.0, 0.3)


def mesh_of(name: str, points: np.ndarray) -> np.ndarray:
    """A triangle mesh through exactly these points, for the mesh-based peers."""
    return es.torus_param_faces(points, 1.0, 0.3) if name == "torus" else es.hull_faces(points)


def _angles(est: np.ndarray, exact: np.ndarray, oriented: bool) -> np.ndarray:
    est = est / np.linalg.norm(est, axis=1, keepdims=True)
    cos = (est * exact).sum(axis=1)
    return np.arccos(np.clip(cos if oriented else np.abs(cos), -1.0, 1.0))


# ------------------------------------------------------------------------------------------ 1. accuracy


def accuracy(sizes: tuple[int, ...]) -> list[dict]:
    """Errors of ours and of every peer on the same clouds."""
    rows = []
    normal_peers, _ = peers.adapters(peers.NORMALS)
    curv_peers, _ = peers.adapters(peers.CURVATURE)
    for name in SHAPES:
        for n in sizes:
            s = cloud(name, n)
            pts, hn = s.points, s.mean_curvature

            def add(tool: str, task: str, err: np.ndarray, name: str = name, n: int = n) -> None:
                err = np.where(np.isfinite(err), err, np.inf)  # a NaN counts as a failure
                rows.append(
                    {"shape": name, "n": n, "tool": tool, "task": task, "rms": _rms(err), "max": float(err.max())}
                )

            g = lb.estimate_geometry(pts)
            add(OURS, "normals", _angles(g.normals, s.normals, oriented=True))
            add(OURS, "H", np.abs(g.mean_curvature - hn) / np.abs(hn))
            for label, (_, fn) in normal_peers.items():
                add(label, "normals", _angles(fn(pts), s.normals, oriented=False))
            faces = mesh_of(name, pts)
            for label, (_, fn) in curv_peers.items():
                add(label, "H", np.abs(fn(pts, faces) - hn) / np.abs(hn))
            print(f"  accuracy {name:9s} N={n}", flush=True)
    return rows


# --------------------------------------------------------------------------------------------- 2. speed

CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, sys.argv[5])
import numpy as np
import lbspline_rs as lb
tool, n, repeat = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
pts = lb.shapes.sphere(n).points
if tool == "ours":
    fn = lambda: lb.estimate_geometry(pts)
elif tool == "ckdtree":
    from scipy.spatial import cKDTree
    fn = lambda: cKDTree(pts).query(pts, k=16)
else:
    import exact_shapes as es, peers
    task, label = json.loads(sys.argv[4])
    table = peers.NORMALS if task == "normals" else peers.CURVATURE
    f = table[label][1]
    if task == "normals":
        fn = lambda: f(pts)
    else:
        faces = es.hull_faces(pts)
        fn = lambda: f(pts, faces)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
best = float("inf")
for _ in range(repeat):
    t = time.perf_counter()
    fn()
    best = min(best, time.perf_counter() - t)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"seconds": best, "peak_mb": peak / 1024, "before_mb": base / 1024}))
"""


def _child(tool: str, n: int, repeat: int, spec: list | None = None) -> dict | None:
    cmd = [sys.executable, "-c", CHILD, tool, str(n), str(repeat), json.dumps(spec), str(HERE)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, check=True).stdout
        return json.loads(out.strip().splitlines()[-1])
    except (subprocess.SubprocessError, ValueError, IndexError) as exc:
        print(f"    {tool} {spec} N={n} failed: {exc}", flush=True)
        return None


def speed(sizes: tuple[int, ...], repeat: int) -> list[dict]:
    """Time and peak memory per tool and size, each in its own process; ours runs first and last."""
    normal_peers, _ = peers.adapters(peers.NORMALS)
    curv_peers, _ = peers.adapters(peers.CURVATURE)
    rows = []
    for n in sizes:
        rep = max(1, repeat - 1) if n >= 1_000_000 else repeat
        jobs = [("ours", OURS, "geometry", None), ("ckdtree", "scipy cKDTree.query (k 16)", "kNN", None)]
        jobs += [("peer", label, "normals", ["normals", label]) for label in normal_peers]
        if n <= 100_000:
            jobs += [("peer", label, "H (mesh given)", ["H", label]) for label in curv_peers]
        for tool, label, task, spec in jobs:
            r = _child(tool, n, rep, spec)
            if r is not None:
                rows.append({"n": n, "tool": label, "task": task, **r, "load": os.getloadavg()[0]})
                print(f"  speed {label:<52s} N={n:>8d} {r['seconds']:8.3f} s {r['peak_mb']:7.0f} MB", flush=True)
        r = _child("ours", n, rep)  # again at the end: the load moves during a run
        if r is not None:
            prev = next(x for x in rows if x["n"] == n and x["tool"] == OURS)
            prev["seconds_again"] = r["seconds"]
    return rows


# ----------------------------------------------------------------------------------------------- 3. MCF


def _ode_radius(scheme: str, dt_sub: float, steps: int, r: float = 1.0) -> float:
    """The scheme applied to the sphere's radius ODE r' = -2/r (what it would do exactly on a sphere)."""
    f = lambda x: -2.0 / x  # noqa: E731
    for _ in range(steps):
        if scheme == "euler":
            r = r + dt_sub * f(r)
        elif scheme == "ssprk3":
            a = r + dt_sub * f(r)
            b = 0.75 * r + 0.25 * (a + dt_sub * f(a))
            r = r / 3.0 + 2.0 / 3.0 * (b + dt_sub * f(b))
        else:  # backward Euler, linearised as libigl's scheme: r+ = r / (1 + 2 dt / r^2)
            r = r / (1.0 + 2.0 * dt_sub / r**2)
    return r


def _our_integrators() -> list[str]:
    pts = lb.shapes.sphere(300).points
    out = ["euler", "ssprk3"]
    for name in ("semi-implicit", "semi_implicit", "imex"):
        try:
            lb.Evolver(pts, dt=1e-3, integrator=name)
        except (ValueError, TypeError):
            continue
        out.append(name)
        break
    return out


def _run_ours(points: np.ndarray, dt_: float, until: float, integrator: str, stop=None) -> dict:
    ev = lb.Evolver(points, dt=dt_, integrator=integrator)
    walls, err = [], None
    while ev.time < until - 0.5 * dt_:
        t0 = time.perf_counter()
        try:
            ev.step()
        except lb.NumericalError as exc:
            err = str(exc).splitlines()[0]
            break
        walls.append(time.perf_counter() - t0)
        if stop is not None and stop(ev.points):
            break
    stats = dict(ev.stats) if hasattr(ev, "stats") else {}
    return {
        "points": ev.points,
        "time": ev.time,
        "steps": len(walls),
        **_step_times(walls),
        "substeps": stats.get("substeps"),
        "repatches": stats.get("repatches"),
        "error": err,
    }


#: The timing fields of a run (and of its repeat, ``row["again"]``).
_TIMES = ("ms_per_step", "ms_median", "ms_first", "seconds_total")

#: Steps at the start of a run whose median is the cost at the initial N (density control lowers
#: our N as the sphere shrinks; libigl keeps every vertex).
FIRST_STEPS = 10


def _step_times(walls) -> dict:
    """Per-step wall times of a run: the mean (total / steps, every density event included: the
    per-step figure the ratios use), the median, the median of the first steps, and the total."""
    w = np.asarray(walls, dtype=float)
    if w.size == 0:
        nan = float("nan")
        return {"ms_per_step": nan, "ms_median": nan, "ms_first": nan, "seconds_total": 0.0}
    return {
        "ms_per_step": 1e3 * float(w.mean()),
        "ms_median": 1e3 * float(np.median(w)),
        "ms_first": 1e3 * float(np.median(w[:FIRST_STEPS])),
        "seconds_total": float(w.sum()),
    }


def _radius_row(
    tool: str,
    scheme: str,
    dt_: float,
    n: int,
    pts: np.ndarray,
    t: float,
    steps: int,
    substeps: int | None,
    times: dict,
    error: str | None,
) -> dict:
    c = pts.mean(axis=0)
    d = np.linalg.norm(pts - c, axis=1)
    exact = float(np.sqrt(max(1.0 - 4.0 * t, 0.0)))
    sub = int(round(substeps)) if substeps else steps
    r_ode = _ode_radius(scheme, t / max(sub, 1), sub)
    mean = float(d.mean())
    return {
        "tool": tool,
        "scheme": scheme,
        "dt": dt_,
        "n": n,
        "t": t,
        "steps": steps,
        "substeps": sub,
        "mean_radius": mean,
        "exact": exact,
        "ode": r_ode,
        "rel_err_exact": abs(mean - exact) / exact,
        "rel_err_ode": abs(mean - r_ode) / r_ode,
        "spread": float(d.std() / mean),
        **times,
        "n_end": len(pts),
        "error": error,
    }


def _hull_area(points: np.ndarray) -> float:
    from scipy.spatial import ConvexHull

    return float(ConvexHull(points).area)


#: libigl's MCF rows by solver: the issue's reference (a sparse LU every step, as in the libigl Python
#: tutorial's ``spsolve``) and warm-started conjugate gradients (the same matrices; a careful user's
#: faster choice for this symmetric positive definite system).
IGL_MCF = {"splu": "libigl implicit cotan MCF", "cg": "libigl implicit cotan MCF, CG"}


def _ours_row(r: dict, integrator: str, dt_: float, n: int) -> dict:
    """The radius row of one of our runs (``_run_ours``)."""
    row = _radius_row(
        "lbspline_rs Evolver",
        integrator,
        dt_,
        n,
        r["points"],
        r["time"],
        r["steps"],
        r["substeps"],
        {k: r[k] for k in _TIMES},
        r["error"],
    )
    row["repatches"] = r["repatches"]
    return row


def _libigl_mcf_row(sphere: np.ndarray, dt_: float, until: float, solver: str = "splu") -> dict:
    run = peers.libigl_implicit_mcf(sphere, es.hull_faces(sphere), dt_, until, solver=solver)
    row = _radius_row(
        IGL_MCF[solver],
        "implicit",
        dt_,
        len(sphere),
        run.points[-1],
        float(run.times[-1]),
        len(run.step_seconds),
        None,
        _step_times(run.step_seconds),
        None,
    )
    print(
        f"  mcf libigl ({solver}) dt={dt_:g}: {row['rel_err_exact']:.2e}, {row['ms_per_step']:.1f} ms/step", flush=True
    )
    return row


def mcf(n: int, dts: tuple[float, ...], until: float, igl_dts: tuple[float, ...] = ()) -> list[dict]:
    """Sphere radius runs, ours and libigl's; ``igl_dts``: extra libigl-only time steps, small enough
    for its error to reach ours (the time-to-solution comparison at equal error)."""
    rows = []
    sphere = lb.shapes.sphere(n).points
    have_igl = peers._load("libigl") is not None
    for dt_ in dts:
        ours = []
        for integ in _our_integrators():
            r = _run_ours(sphere, dt_, until, integ)
            rows.append(_ours_row(r, integ, dt_, n))
            ours.append(rows[-1])
            print(
                f"  mcf ours {integ} dt={dt_:g}: {rows[-1]['rel_err_exact']:.2e}, {r['ms_per_step']:.1f} ms/step "
                f"(median {r['ms_median']:.1f}, first steps {r['ms_first']:.1f})",
                flush=True,
            )
        if have_igl:
            igls = [_libigl_mcf_row(sphere, dt_, until, solver) for solver in IGL_MCF]
            rows += igls
            # The machine's speed drifts: every run again in the other order, ours after libigl's.
            # The ratios take our slower and libigl's faster run (the report's `pick`).
            for row in ours:
                r = _run_ours(sphere, dt_, until, row["scheme"])
                row["again"] = {k: r[k] for k in _TIMES}
                print(f"  mcf ours {row['scheme']} dt={dt_:g} again: {r['ms_per_step']:.1f} ms/step", flush=True)
            for igl, solver in zip(igls, IGL_MCF):
                again = _libigl_mcf_row(sphere, dt_, until, solver)
                igl["again"] = {k: again[k] for k in _TIMES}
    for dt_ in igl_dts if have_igl else ():
        # libigl at a step small enough to match our error, with our Euler at the same step around
        # it: there one explicit stage per step is stable, so this is the per-step cost without
        # substeps (the run after libigl's is the row's repeat).
        first = _run_ours(sphere, dt_, until, "euler")
        igls = [_libigl_mcf_row(sphere, dt_, until, solver) for solver in IGL_MCF]
        again = _run_ours(sphere, dt_, until, "euler")
        row = _ours_row(first, "euler", dt_, n)
        row["again"] = {k: again[k] for k in _TIMES}
        rows += [row, *igls]
        print(
            f"  mcf ours euler dt={dt_:g}: {row['rel_err_exact']:.2e}, {first['ms_per_step']:.1f} / "
            f"{again['ms_per_step']:.1f} ms/step",
            flush=True,
        )
    return rows


def extinction(n: int, extinction_area: float, integrators: tuple[str, ...]) -> list[dict]:
    """Extinction time of the ellipsoid (2, 1, 1.5), ours and libigl's (see the module doc)."""
    ext = []
    have_igl = peers._load("libigl") is not None
    # Ellipsoid (2, 1, 1.5) extinction, Δt = 1e-3, until the hull area falls below the given fraction.
    ell = lb.shapes.ellipsoid(n, 2.0, 1.0, 1.5).points
    a0 = _hull_area(ell)
    stop = lambda p: _hull_area(p) < extinction_area * a0  # noqa: E731
    for integ in integrators:
        r = _run_ours(ell, 1e-3, 2.0, integ, stop=stop)
        a = _hull_area(r["points"])
        ext.append(
            {
                "tool": "lbspline_rs Evolver",
                "scheme": integ,
                "dt": 1e-3,
                "t_stop": r["time"],
                "area_ratio": a / a0,
                "T": r["time"] + a / (16 * np.pi),
                "ms_per_step": r["ms_per_step"],
                "error": r["error"],
            }
        )
        print(f"  extinction ours: T ≈ {ext[-1]['T']:.4f}", flush=True)
    if have_igl:
        from scipy.sparse.linalg import splu

        igl = peers._load("libigl")
        v, f = np.ascontiguousarray(ell), es.hull_faces(ell)
        t, walls = 0.0, []
        while _hull_area(v) >= extinction_area * a0 and t < 2.0:
            t0 = time.perf_counter()
            lap = igl.cotmatrix(v, f)
            mass = igl.massmatrix(v, f, igl.MassMatrixType.MASSMATRIX_TYPE_VORONOI)
            v = np.ascontiguousarray(splu((mass - 1e-3 * lap).tocsc()).solve(mass @ v))
            walls.append(time.perf_counter() - t0)
            t += 1e-3
        a = _hull_area(v)
        ext.append(
            {
                "tool": "libigl implicit cotan MCF",
                "scheme": "implicit",
                "dt": 1e-3,
                "t_stop": t,
                "area_ratio": a / a0,
                "T": t + a / (16 * np.pi),
                "ms_per_step": _step_times(walls)["ms_per_step"],
                "error": None,
            }
        )
        print(f"  extinction libigl: T ≈ {ext[-1]['T']:.4f}", flush=True)
    return ext


# ------------------------------------------------------------------------------------------ 4. Laplacian


def laplacian(n: int, degrees: tuple[int, ...]) -> tuple[list[dict], list[str]]:
    """Peers via ``peer_baselines.harmonics`` (same Fibonacci sphere as ``lb.shapes.sphere``), plus ours."""
    notes = []
    rows = pb.harmonics(n, degrees)
    if not hasattr(lb, "surface_operators"):
        notes.append(
            "lbspline_rs has no `surface_operators` in this build (another helper is adding it): "
            "no Laplace–Beltrami row for lbspline_rs"
        )
        return rows, notes
    pts = lb.shapes.sphere(n).points
    try:
        ops = lb.surface_operators(pts)
        matrix = ops.laplacian  # scipy.sparse CSR (N, N)
        lap = matrix.dot
    except Exception as exc:  # an API this script does not know yet
        notes.append(f"lb.surface_operators present but not usable here: {type(exc).__name__}: {exc}")
        return rows, notes
    z = pts[:, 0] + 1j * pts[:, 1]
    for l in degrees:
        f = np.real(z**l)
        lam = l * (l + 1)
        err = np.abs(np.asarray(lap(f)) + lam * f) / (lam * np.abs(f).max())
        rows.append(
            {
                "peer": "lbspline_rs surface_operators",
                "l": l,
                "n": n,
                "rms": _rms(err),
                "max": float(err.max()),
                "eig_rel_err": float("nan"),
            }
        )
    return rows, notes


# ---------------------------------------------------------------------------------------- 5. real clouds


def real(parts: str, data: Path | None, quick: bool = False) -> dict:
    """Issue 18's real-cloud rows, computed by ``real_clouds.py``'s functions in this run."""
    import real_clouds as rc

    data = data or rc.default_data()
    if data is not None and not (data / "meshes").is_dir():
        print(f"  real: {data} holds no meshes/ folder")
        data = None
    if data is None:
        print("  real: no libcgal-demo data folder (see benchmarks/real_clouds.py); only its synthetic parts run")
    names = [p.strip() for p in parts.split(",") if p.strip()]
    sizes = dict(n=4000, resample_n=10000, speed_n=100_000) if quick else {}
    out = rc.run(names, data, **sizes)
    out.update(machine=machine(), commit=rc.git_state(), versions=rc.versions(), command="compare_peers.py, item real")
    out["targets"] = rc.targets(out)
    rc.print_summary(out["targets"])
    return out


# ---------------------------------------------------------------------------------------- 6. real shapes


def shapes(parts: str, data: Path | None, quick: bool = False) -> dict:
    """Issue 19's real-shape rows, computed by ``real_shapes.py``'s functions in this run."""
    import real_clouds as rc
    import real_shapes as rs

    data = data or rc.default_data()
    if data is not None and not (data / "meshes").is_dir():
        print(f"  shapes: {data} holds no meshes/ folder")
        data = None
    if data is None:
        print("  shapes: no libcgal-demo data folder (see benchmarks/real_clouds.py); only its synthetic parts run")
    names = [p.strip() for p in parts.split(",") if p.strip()]
    kw = dict(shapes=["hand"], rd_shape="hand") if quick else dict(shapes=list(rs.SHAPES))
    out = rs.run(names, data, **kw)
    out.update(
        machine=rs.machine_line(),
        commit=rc.git_state(),
        versions=rs.versions(),
        command="compare_peers.py, item shapes",
        date=dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    )
    out["targets"] = rs.targets(out)
    rs.print_summary(out["targets"])
    return out


# --------------------------------------------------------------------------------------------- report


def _t(header: list[str], body: list[list[str]]) -> str:
    return "\n".join(
        ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
        + ["| " + " | ".join(r) + " |" for r in body]
    )


def report(res: dict) -> tuple[str, str]:
    """(full Markdown for results_peers.md, headline Markdown for BENCHMARKS.md)."""
    head = [
        f"Measured {res['date']} on {res['machine']}, Python {res['python']}, lbspline_rs {res['version']}; "
        f"command `{res['command']}`; 1-minute load average {res['load_before']:.1f} before, "
        f"{res['load_after']:.1f} after (the machine is shared: compare the same-run ratios). Peers: "
        + ", ".join(f"{k} {v}" for k, v in res["available"].items())
        + "."
    ]
    out = ["# lbspline_rs against its peers (benchmarks/compare_peers.py)", "", *head, ""]
    hl = []
    acc = res.get("accuracy", [])
    if acc:
        out += [
            "## 1. Accuracy at t = 0 (same `lbspline_rs.shapes` clouds)",
            "",
            "Normal angle in radians (peers unoriented: angle to the nearer of ±n; ours oriented), H relative "
            "error |H − H_exact| / |H_exact|, H = (k1 + k2)/2. Mesh-based peers: convex hull (sphere, ellipsoid), "
            "periodic Delaunay of the torus angles. Ratio = ours / best peer (< 1: ours better).",
            "",
        ]
        ns = sorted({r["n"] for r in acc})
        for task in ("normals", "H"):
            body = []
            for name in SHAPES:
                for n in ns:
                    rs = [r for r in acc if r["shape"] == name and r["n"] == n and r["task"] == task]
                    if not rs:
                        continue
                    ours = next(r for r in rs if r["tool"] == OURS)
                    others = [r for r in rs if r["tool"] != OURS]
                    best = min(others, key=lambda r: r["rms"]) if others else None
                    cells = [name, str(n), f"{ours['rms']:.2e} / {ours['max']:.2e}"]
                    if best:
                        cells += [
                            best["tool"],
                            f"{best['rms']:.2e} / {best['max']:.2e}",
                            f"{ours['rms'] / best['rms']:.2g}",
                            f"{ours['max'] / best['max']:.2g}",
                        ]
                    else:
                        cells += ["–"] * 4
                    body.append(cells)
                    if n == max(ns) and best:
                        hl.append(
                            [
                                f"{name} {task} (N = {n})",
                                f"{ours['rms']:.2e}",
                                f"{best['rms']:.2e} ({best['tool']})",
                                f"{ours['rms'] / best['rms']:.2g}",
                                "yes" if ours["rms"] <= best["rms"] else "no",
                            ]
                        )
            out += [
                f"### {task}",
                "",
                _t(
                    ["shape", "N", "ours RMS / max", "best peer (by RMS)", "peer RMS / max", "ratio RMS", "ratio max"],
                    body,
                ),
                "",
            ]
        n_top = max(ns)
        body = []
        for task in ("normals", "H"):
            for tool in dict.fromkeys(r["tool"] for r in acc if r["task"] == task):
                cells = [task, tool]
                for name in SHAPES:
                    r = next(
                        (
                            x
                            for x in acc
                            if x["tool"] == tool and x["task"] == task and x["shape"] == name and x["n"] == n_top
                        ),
                        None,
                    )
                    cells.append("–" if r is None else f"{r['rms']:.2e} / {r['max']:.2e}")
                body.append(cells)
        out += [f"### Every tool at N = {n_top} (RMS / max)", "", _t(["task", "tool", *SHAPES], body), ""]
    sp = res.get("speed", [])
    if sp:
        out += [
            "## 2. Speed and peak memory, unit sphere",
            "",
            "Best of the repeats (one fewer at 10⁶), each tool in a fresh process; peak = `ru_maxrss` of that "
            "process (Python, imports, input and outputs included; 'growth' = peak minus the peak before the call). Ours is the whole geometry (normals, H, K, "
            "principal curvatures and directions, quality); ours ran again after the peers (second figure) "
            "because the load moves. Ratio = ours (best of both) / tool.",
            "",
        ]
        body = []
        for n in sorted({r["n"] for r in sp}):
            rs = [r for r in sp if r["n"] == n]
            ours = next((r for r in rs if r["tool"] == OURS), None)
            ob = min(ours["seconds"], ours.get("seconds_again", np.inf)) if ours else None
            for r in rs:
                secs = f"{r['seconds']:.3f}"
                if r["tool"] == OURS and "seconds_again" in r:
                    secs += f" ({r['seconds_again']:.3f})"
                ratio = "–" if ob is None or r["tool"] == OURS else f"{ob / r['seconds']:.2f}"
                body.append(
                    [
                        str(n),
                        r["tool"],
                        r["task"],
                        secs,
                        f"{r['peak_mb']:.0f}",
                        f"{r['peak_mb'] - r['before_mb']:.0f}",
                        ratio,
                        f"{r['load']:.1f}",
                    ]
                )
                if r["tool"].startswith("Open3D") and n == max(x["n"] for x in sp) and ob is not None:
                    hl.append(
                        [
                            f"time, N = {n}: our full geometry vs Open3D normals",
                            f"{ob:.2f} s",
                            f"{r['seconds']:.2f} s",
                            f"{ob / r['seconds']:.2f}",
                            "yes" if ob <= r["seconds"] else "no",
                        ]
                    )
        out += [_t(["N", "tool", "task", "seconds", "peak MB", "growth MB", "ours / tool", "load"], body), ""]
    mc = res.get("mcf", [])
    if mc:
        out += [
            "## 3. Mean curvature flow, unit sphere",
            "",
            "Exact mean radius sqrt(1 − 4t); 'ODE' is each scheme applied to the sphere's radius ODE r' = −2/r with "
            "its own (sub)steps: explicit Euler, SSP-RK3, or libigl's linearised backward Euler r⁺ = r/(1 + 2Δt/r²). "
            "Spread = std/mean of the distance to the centroid. ms/step: mean wall time of one outer step, total / "
            "steps (our substeps and density events — point removal, redistribution, re-patching — included); "
            "median and the median of the first "
            f"{FIRST_STEPS} steps (at the initial N: our density control lowers N as the sphere shrinks, "
            "libigl keeps every vertex) beside it. Ratio = libigl ms / ours ms at the same Δt, on the means "
            "(≥ 20 against the LU solve is the issue's target), and on the first steps in brackets. libigl "
            "runs twice per Δt: a sparse LU (`splu`) every step, the reference of the issue and of libigl's "
            f"Python tutorial, and conjugate gradients warm-started from the positions (relative residual "
            f"{peers.CG_RTOL:g}; the same matrices and radii, a faster choice for this symmetric positive "
            "definite system). At the main Δt every run is "
            "repeated in the other order (ours after libigl's, 'a / b'): the ratio takes our slower and "
            "libigl's faster run.",
            "",
        ]
        # Rows written before the mean was recorded carry only the median as ms_per_step. A row with a
        # repeat ("again") counts its slower run for ours and its faster run for libigl.
        median = lambda r: r.get("ms_median", r["ms_per_step"])  # noqa: E731
        first = lambda r: r.get("ms_first", median(r))  # noqa: E731

        def pick(r: dict, key) -> float:
            runs = [key(r)] + ([key({**r, **r["again"]})] if "again" in r else [])
            return min(runs) if r["tool"].startswith("libigl") else max(runs)

        mean = lambda r: pick(r, lambda x: x["ms_per_step"])  # noqa: E731
        first_c = lambda r: pick(r, first)  # noqa: E731

        def shown(r: dict, key) -> str:
            """The run's figure, and its repeat's after a slash."""
            runs = [r] + ([{**r, **r["again"]}] if "again" in r else [])
            return " / ".join(f"{key(x):.1f}" for x in runs)

        def peer(r: dict, solver: str) -> dict | None:
            return next((x for x in mc if x["tool"] == IGL_MCF[solver] and x["dt"] == r["dt"]), None)

        body = []
        for r in mc:
            igl, cg = peer(r, "splu"), peer(r, "cg")
            mine = not r["tool"].startswith("libigl")
            ratio = "–" if igl is None or not mine else f"{mean(igl) / mean(r):.2g} ({first_c(igl) / first_c(r):.2g})"
            ratio_cg = "–" if cg is None or not mine else f"{mean(cg) / mean(r):.2g} ({first_c(cg) / first_c(r):.2g})"
            body.append(
                [
                    r["tool"],
                    r["scheme"],
                    f"{r['dt']:g}",
                    f"{r['t']:.3f}",
                    str(r["substeps"]),
                    str(r.get("n_end", "")),
                    f"{r['rel_err_exact']:.2e}",
                    f"{r['rel_err_ode']:.2e}",
                    f"{r['spread']:.1e}",
                    shown(r, lambda x: x["ms_per_step"]),
                    shown(r, median),
                    shown(r, first),
                    ratio,
                    ratio_cg,
                    r["error"] or "",
                ]
            )
            if igl is not None and mine:
                met = mean(igl) / mean(r) >= 20 and r["rel_err_exact"] <= igl["rel_err_exact"]
                versus_cg = (
                    "" if cg is None else f"; against CG {mean(cg) / mean(r):.2g}× ({first_c(cg) / first_c(r):.2g}×)"
                )
                hl.append(
                    [
                        f"MCF N = {r['n']}, Δt = {r['dt']:g}, {r['scheme']}: mean ms/step (first steps), radius error",
                        f"{mean(r):.1f} ({first_c(r):.1f}) ms, {r['rel_err_exact']:.1e}",
                        f"{mean(igl):.1f} ({first_c(igl):.1f}) ms, {igl['rel_err_exact']:.1e}"
                        + ("" if cg is None else f"; CG {mean(cg):.1f} ({first_c(cg):.1f}) ms"),
                        f"speed-up {mean(igl) / mean(r):.2g}× ({first_c(igl) / first_c(r):.2g}×){versus_cg}",
                        "yes" if met else "no",
                    ]
                )
        out += [
            _t(
                [
                    "tool",
                    "scheme",
                    "Δt",
                    "t reached",
                    "(sub)steps",
                    "N at end",
                    "rel. err vs exact",
                    "rel. err vs ODE",
                    "spread",
                    "ms/step (mean)",
                    "median",
                    "first steps",
                    "libigl LU / ours time",
                    "libigl CG / ours time",
                    "stopped",
                ],
                body,
            ),
            "",
        ]
        # Time to solution: each of our runs against the fastest libigl run that is at least as accurate.
        total = lambda r: pick(r, lambda x: x.get("seconds_total", x["ms_per_step"] * x["steps"] / 1e3))  # noqa: E731
        igls = [r for r in mc if r["tool"].startswith("libigl")]
        eq = []
        for r in mc:
            if r["tool"].startswith("libigl") or r["error"]:
                continue
            ok = [g for g in igls if g["rel_err_exact"] <= r["rel_err_exact"]]
            g = min(ok, key=total) if ok else None
            eq.append(
                [
                    r["scheme"],
                    f"{r['dt']:g}",
                    f"{r['rel_err_exact']:.2e}",
                    f"{total(r):.2f}",
                    f"{g['dt']:g}, {g['rel_err_exact']:.2e}" if g else "none measured",
                    f"{total(g):.2f}" if g else "–",
                    f"{total(g) / total(r):.2g}" if g else "–",
                ]
            )
            if g is not None:
                hl.append(
                    [
                        f"MCF N = {r['n']} to t = {r['t']:.2f}, {r['scheme']} Δt = {r['dt']:g}: time at equal or lower error",
                        f"{total(r):.2f} s, {r['rel_err_exact']:.1e}",
                        f"{total(g):.2f} s, {g['rel_err_exact']:.1e} (Δt = {g['dt']:g})",
                        f"speed-up {total(g) / total(r):.2g}×",
                        "—",
                    ]
                )
        if eq:
            out += [
                f"Time to t = {mc[0]['t']:.2g} (the sum of the step times) against the fastest libigl run whose "
                "radius error is at most ours (libigl's error is first order in Δt, so it needs small steps to "
                "match ours):",
                "",
                _t(["ours", "Δt", "error", "ours (s)", "libigl Δt, error", "libigl (s)", "libigl / ours"], eq),
                "",
            ]
        ext = res.get("extinction", [])
        if ext:
            out += [
                "Ellipsoid (2, 1, 1.5), N = 4890, Δt = 1e-3: run until the convex-hull area is below "
                f"{res['extinction_area']:.0%} of its start, then T ≈ t + A/(16π) (a shrinking round sphere). No exact "
                "reference exists; the two estimates check each other.",
                "",
                _t(
                    ["tool", "scheme", "t at stop", "area ratio", "extinction T", "ms/step", "stopped"],
                    [
                        [
                            r["tool"],
                            r["scheme"],
                            f"{r['t_stop']:.3f}",
                            f"{r['area_ratio']:.3f}",
                            f"{r['T']:.4f}",
                            f"{r['ms_per_step']:.1f}",
                            r["error"] or "",
                        ]
                        for r in ext
                    ],
                ),
                "",
            ]
    lp = res.get("laplacian", [])
    if lp:
        out += [
            "## 4. Laplace–Beltrami of Re (x + iy)^l, unit sphere (N = 4890)",
            "",
            "Pointwise |Δf + l(l+1) f| / (l(l+1) max|f|), RMS / max, Δf = −M⁻¹S f for the peers.",
            "",
        ]
        ls = sorted({r["l"] for r in lp})
        body = [
            [p]
            + [
                next((f"{r['rms']:.2e} / {r['max']:.2e}" for r in lp if r["peer"] == p and r["l"] == l), "–")
                for l in ls
            ]
            for p in dict.fromkeys(r["peer"] for r in lp)
        ]
        out += [_t(["tool", *(f"l = {l}" for l in ls)], body), ""]
    rl = res.get("real")
    if rl:
        import real_clouds as rc

        out += [
            "## 5. Real clouds (issue 18, by `benchmarks/real_clouds.py`)",
            "",
            rc.markdown(rl, "`real` in `benchmarks/results/compare_peers.json`"),
        ]
        by: dict[str, list[int]] = {}
        for t in rl.get("targets", []):
            by.setdefault(t["part"], [0, 0])
            by[t["part"]][0] += t["pass"]
            by[t["part"]][1] += 1
        for part, (met, total) in by.items():
            hl.append(
                [
                    f"issue 18 {part}",
                    f"{met} of {total} targets met",
                    "Open3D / CGAL / jets, same run",
                    "–",
                    "yes" if met == total else "no",
                ]
            )
    sh = res.get("shapes")
    if sh:
        import real_shapes as rs

        out += [
            "## 6. Real shapes in motion (issue 19, by `benchmarks/real_shapes.py`)",
            "",
            rs.markdown(sh, "`shapes` in `benchmarks/results/compare_peers.json`"),
        ]
        for part, (met, total) in rs.tally(sh.get("targets", [])).items():
            hl.append(
                [
                    f"issue 19 {part}",
                    f"{met} of {total} targets met",
                    "libigl cotangent Laplacian / implicit MCF, same run",
                    "–",
                    "yes" if met == total else "no",
                ]
            )
    if res["notes"]:
        out += ["## Notes and skipped tools", "", *(f"- {n}" for n in res["notes"]), ""]
    headline = [
        "Same-run headline from `benchmarks/compare_peers.py` ("
        + res["date"]
        + ", "
        + res["machine"]
        + f", load {res['load_before']:.1f}–{res['load_after']:.1f}); full tables in "
        "[benchmarks/results_peers.md](benchmarks/results_peers.md).",
        "",
        _t(["row", "lbspline_rs", "best / named peer", "ratio", "target met"], hl) if hl else "(no rows)",
        "",
    ]
    return "\n".join(out), "\n".join(headline)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--items",
        nargs="+",
        default=["accuracy", "speed", "mcf", "extinction", "laplacian", "real", "shapes"],
        choices=["accuracy", "speed", "mcf", "extinction", "laplacian", "real", "shapes"],
    )
    ap.add_argument(
        "--real-parts",
        default="noise,clean,meshes,cad,points,resampled,speed",
        help="comma-separated parts of benchmarks/real_clouds.py for the 'real' item",
    )
    ap.add_argument("--real-data", type=Path, default=None, help="the data folder of libcgal-demo (item 'real')")
    ap.add_argument(
        "--real-json",
        type=Path,
        default=None,
        metavar="JSON",
        help="item 'real': take the figures of a real_clouds.py run (benchmarks/results/real_clouds.json) "
        "instead of running its parts again",
    )
    ap.add_argument(
        "--shapes-parts",
        default="spectrum,mcf,rd,checks",
        help="comma-separated parts of benchmarks/real_shapes.py for the 'shapes' item",
    )
    ap.add_argument("--shapes-data", type=Path, default=None, help="the data folder of libcgal-demo (item 'shapes')")
    ap.add_argument(
        "--shapes-json",
        type=Path,
        default=None,
        metavar="JSON",
        help="item 'shapes': take the figures of a real_shapes.py run (benchmarks/results/real_shapes.json) "
        "instead of running its parts again",
    )
    ap.add_argument("--extinction-integrators", nargs="+", default=["euler", "ssprk3"])
    ap.add_argument(
        "--merge",
        type=Path,
        metavar="JSON",
        help="start from an earlier results JSON and replace only the items run now (the header then names both runs)",
    )
    ap.add_argument("--accuracy-n", type=int, nargs="+", default=list(PAPER_N))
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--mcf-n", type=int, default=4890)
    ap.add_argument("--mcf-dt", type=float, nargs="+", default=[1e-3, 1e-2])
    ap.add_argument("--mcf-until", type=float, default=0.2)
    ap.add_argument(
        "--mcf-libigl-dt",
        type=float,
        nargs="*",
        default=[1.5e-4],
        help="extra libigl time steps for the time-to-solution comparison at equal error (ours runs "
        "Euler at each as well)",
    )
    ap.add_argument("--extinction-area", type=float, default=0.5)
    ap.add_argument("--quick", action="store_true", help="N ≤ 1806, sizes 4890 and 20000, MCF to t = 0.02")
    ap.add_argument("--out", type=Path, default=HERE / "results_peers.md")
    ap.add_argument("--report-only", type=Path, metavar="JSON", help="rewrite the Markdown from a results JSON")
    args = ap.parse_args(argv)
    if args.report_only:
        full, headline = report(json.loads(args.report_only.read_text()))
        args.out.write_text(full)
        print(headline)
        return 0
    if args.quick:
        args.accuracy_n, args.sizes, args.mcf_until, args.repeat = [948, 1806], [4890, 20_000], 0.02, 1
        args.extinction_area = 0.9
    notes = sorted({n for t in (peers.NORMALS, peers.CURVATURE, peers.LAPLACIAN) for n in peers.adapters(t)[1]})
    notes.append(
        "CGAL's Python bindings expose no jet/Monge curvature fitting, so no CGAL curvature (quadratic/cubic "
        "jet) row; Open3D and point-cloud-utils estimate normals only."
    )
    res = {
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine(),
        "python": sys.version.split()[0],
        "version": getattr(lb, "__version__", "0.1.0"),
        "available": peers.available(),
        "notes": notes,
        "load_before": os.getloadavg()[0],
        "command": "python benchmarks/compare_peers.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "extinction_area": args.extinction_area,
    }
    if args.merge:
        old = json.loads(args.merge.read_text())
        res = {
            **old,
            "notes": old["notes"],
            "load_before": old["load_before"],
            # A rerun on another machine says so: its rows compare only with each other.
            "date": f"{old['date']} (items {', '.join(args.items)} rerun {res['date']}"
            + ("" if res["machine"] == old["machine"] else f" on {res['machine']}")
            + ")",
            "command": f"{old['command']}; then {res['command']}",
            "extinction_area": args.extinction_area,
        }
    print("peers:", res["available"], flush=True)
    if "accuracy" in args.items:
        res["accuracy"] = accuracy(tuple(args.accuracy_n))
    if "speed" in args.items:
        res["speed"] = speed(tuple(args.sizes), args.repeat)
    if "mcf" in args.items:
        res["mcf"] = mcf(args.mcf_n, tuple(args.mcf_dt), args.mcf_until, tuple(args.mcf_libigl_dt))
    if "extinction" in args.items:
        res["extinction"] = extinction(args.mcf_n, args.extinction_area, tuple(args.extinction_integrators))
    if "laplacian" in args.items:
        res["laplacian"], more = laplacian(4890, (1, 2, 6))
        res["notes"] = [n for n in res["notes"] if "surface_operators" not in n] + more
    if "real" in args.items:
        if args.real_json:
            res["real"] = json.loads(args.real_json.read_text())
            res["real"]["command"] = res["real"].get("command", "?") + f" (read from {args.real_json.name})"
        else:
            res["real"] = real(args.real_parts, args.real_data, quick=args.quick)
        res["notes"] = [n for n in res["notes"] if not n.startswith("real:")] + [
            f"real: {n}" for n in res["real"].get("notes", [])
        ]
    if "shapes" in args.items:
        if args.shapes_json:
            res["shapes"] = json.loads(args.shapes_json.read_text())
            res["shapes"]["command"] = res["shapes"].get("command", "?") + f" (read from {args.shapes_json.name})"
        else:
            res["shapes"] = shapes(args.shapes_parts, args.shapes_data, quick=args.quick)
        res["notes"] = [n for n in res["notes"] if not n.startswith("shapes:")] + [
            f"shapes: {n}" for n in res["shapes"].get("notes", [])
        ]
    res["load_after"] = os.getloadavg()[0]
    full, headline = report(res)
    # A smoke run (--quick) must not replace the recorded tables.
    out = args.out.with_name(args.out.stem + "_quick" + args.out.suffix) if args.quick else args.out
    out.write_text(full)
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / ("compare_peers_quick.json" if args.quick else "compare_peers.json")).write_text(
        json.dumps(res, indent=1, default=float)
    )
    print(full)
    print(headline)
    return 0


if __name__ == "__main__":
    sys.exit(main())
