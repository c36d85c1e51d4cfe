"""Real shapes in motion (issue 19): the operators' spectrum, mean curvature flow and a Turing pattern on
the closed development shapes of Debian's CGAL data, against libigl on the meshes. One script.

Usage::

    python benchmarks/real_shapes.py                        # every part, BENCHMARKS.md updated
    python benchmarks/real_shapes.py --only spectrum,rd     # some parts (merged into the last JSON)
    python benchmarks/real_shapes.py --only mcf --shapes hand   # one shape (a quick check)
    python benchmarks/real_shapes.py --report-only          # rewrite BENCHMARKS.md from the JSON

``--data DIR`` is the ``data`` folder of Debian's ``libcgal-demo`` package (default:
``$LBSPLINE_CGAL_DATA`` or ``/tmp/cgal/data/data``; see ``benchmarks/real_clouds.py`` for how to get
it). The meshes are read by ``real_clouds.read_mesh`` (exact duplicate vertices merged, faces turned
outward). Every cloud is the mesh's vertices, centred on its bounding box and scaled to bounding-box
diagonal 2; the libigl side uses the same vertices with the mesh's faces, so both sides' fields live on
the same points in the same order.

Parts (``--only``, comma separated; default all):

``spectrum``
    The Laplace–Beltrami matrix of ``lb.surface_operators(points)`` (defaults) on every shape, on
    ``lb.shapes.ellipsoid(2964, 2, 1, 1.5)`` and on the unit sphere of 2000 points
    (``lb.shapes.sphere(2000)``) with every point moved by 25 % of the mean nearest-neighbour spacing in a
    random tangent direction (seed 0) and put back on the sphere, and once more with a tangential
    Gaussian move of standard deviation 25 % of the spacing per direction: the largest real part of its
    eigenvalues, how many have a real part above 1e-6 × the spectral radius ("positive"), the spectral
    radius and the ratio max Re / radius (issue 19's target: ≤ 1e-6, "clean"). All eigenvalues
    (``np.linalg.eigvals``, dense) up to ``--dense-max`` points (default 5000); above, ARPACK: the radius
    from ``eigs(which="LM")``, the largest real parts from shift-invert ``eigs`` at σ = 1e-3, 1e-2 and
    3e-2 × the radius (and 0.1 × while a shift finds a larger one), 24 eigenvalues nearest each: then the
    largest real part and the count are lower bounds (marked ≥). Beside it libigl's ``-M⁻¹L``
    (``cotmatrix``, ``massmatrix`` Voronoi) on the mesh: radius and largest real part from ``eigsh`` on
    the symmetric ``M^-1/2 (-L) M^-1/2``, the count of positive eigenvalues exactly, by Sylvester's
    inertia (the negative pivots of a symmetric-mode LU).
``mcf``
    Mean curvature flow of every shape to t = ``--until`` (default 0.01, diagonal 2). Ours:
    ``lb.Evolver(P, dt=dt, integrator=X)`` (the defaults: density control on) for X = the default
    integrator (``euler``, automatic substeps, stepped semi-implicitly where its explicit step is
    unsafe: ``stats["implicit_steps"]``) and ``"semi-implicit"``, at every ``--dt`` (default 1e-4 and 1e-3), run by
    ``ev.run(until=t_k)`` through 10 sample times; a ``NumericalError`` (or any error) is recorded with
    its message and the time reached. Area = ``lb.surface_operators(ev).area.sum()``, volume = the
    signed volume of the start mesh carried by our flow (``lagrangian_vertices``: every point carries its
    start position as fields, and each mesh vertex is placed where the points carrying its start position
    now are; with density control off that is exactly the mesh of the moved points), so that both sides
    measure a mesh of the same connectivity. The winding-number volume of the points with our area
    weights (``winding_volume``, 64 cells along the box's longest side) and the divergence sum ``Σ area
    (x · n) / 3`` are kept beside it (``volume_winding``, ``volume_divergence``): where parts are thin
    both misread (the hand's density-off state at t = 0.005: mesh 0.8548 V0, winding 0.8137,
    divergence 0.7648; the cow's weights run from -158 to 140 times the mean), at
    every sample and at the last good state. Wall time = the stepping only. A run is flagged as diverged where the cloud's bounding-box
    diagonal or its area grows by more than 5 % or V leaves (0, 1.5) V0 (MCF shrinks all three), and stopped by the
    benchmark where the diagonal has grown 1000-fold with no error raised. libigl: ``peers.libigl_implicit_mcf`` (matrices rebuilt every
    step, SuperLU), one step per call so that a failing step is found, at Δt = 1e-4 (the reference) and at
    every other ``--dt``; area and signed volume from the mesh at every step; a failure (an error or
    non-finite positions) is recorded with the step, the smallest triangle area and its vertices.
    Volume lost: ``(V0 - V(t*)) / (V0_ref - V_ref(t*)) - 1`` at the last sample time t* that both reached
    (each side against its own V0; the reference's volume linear between its steps). Target: our run reaches t = 0.01 (or stops with a reported pinch)
    and the volume lost is within 5 % of the reference's.
``rd``
    A Turing pattern on the bear (``--rd-shape``): Schnakenberg kinetics (``lb.fields.Schnakenberg``,
    γ = 30, a = 0.1, b = 0.9, the tumour example's) with D_u = D, D_w = 10 D, D chosen so that the
    fastest-growing wavelength of the linearised kinetics is 0.2 (diagonal 2: 14 point spacings on the
    bear), u = u0 + 0.01 N(0, 1) (seed 0), w = w0, Δt = 5e-3 to t = 6. Ours:
    ``lb.fields.ReactionDiffusion`` on the static cloud (SBDF2, implicit diffusion, explicit reactions),
    stopped when u leaves [-1e3, 1e3] or is not finite. libigl: the same SBDF2 steps with ``S = -cotmatrix``
    and the lumped Voronoi mass ``M`` (``(3M + 2Δt D S) u⁺ = M (4u - u⁻) + 2Δt M (2f - f⁻)``, the
    first step backward/forward Euler, SuperLU factors built once). Measured on the final u of both, with
    one yardstick: the energy wavelength ``2π / sqrt(u'ᵀ S u' / u'ᵀ M u')`` (libigl's S and M, u' = u
    minus its mean), the spots (connected components of ``u > (q01 + q99) / 2`` with at least 3 points;
    ours over the symmetric 8-nearest-neighbour graph, libigl's over the mesh edges) and the spot
    spacing (mean distance from each spot's peak to the nearest other peak). Targets: wavelength within
    10 %, spot count within 15 %. Then a coupled-growth attempt on the same cloud (the tumour example's
    law ``V = (-ε (k1 + k2) + δ u) n``, ε = 0.01, δ = 0.4, ``ssprk3``, Δt = 1e-3, 10 steps).
``checks``
    The issue's other targets that a few seconds measure: a noisy start (``lb.shapes.sphere(4890)`` plus
    Gaussian noise σ = 5e-3, seed 0, to t = 0.02 at Δt = 1e-3 with every integrator: radial spread before
    and after); resolution under growth (sphere of 1806 points at unit normal speed until the area is 3×,
    Δt = 5e-3, defaults) and under shrinking (MCF of the same sphere to t = 0.2, Δt = 1e-3): mean
    nearest-neighbour spacing against the initial one (target within 25 %); ``run(until=0.0105)`` at
    Δt = 1e-3 ends at 0.0105; the semi-implicit step at N = 4890, Δt = 1e-2 against libigl's implicit
    step with conjugate gradients on the convex hull mesh of the same points (target ≤ 2×, same run).

Writes ``benchmarks/results/real_shapes.json`` (parts not run now are kept from the previous file, each
with its own time stamp and commit, unless ``--fresh``), prints a pass/fail summary per target (also in
the JSON), and rewrites the generated block of the "Real shapes (issue 19)" section of BENCHMARKS.md
(``--no-markdown`` to leave it alone).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import sys
import time
import traceback
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import lbspline_rs as lb  # noqa: E402
import peers  # noqa: E402
import real_clouds as rc  # noqa: E402
from _common import RESULTS, machine, write_generated_block  # noqa: E402
from lbspline_rs import _core  # noqa: E402

PARTS = ("spectrum", "mcf", "rd", "checks")
SHAPES = ("bear", "cow", "dino", "hand", "diplodocus", "camel")
BENCH_MD = HERE.parent / "BENCHMARKS.md"
SECTION = "## Real shapes (issue 19)\n"
#: Issue 19's spectrum table (2026-12-17): max Re λ, positive, radius (None: not given).
ISSUE_SPECTRUM = {
    "ellipsoid (2, 1, 1.5)": (95.2, 7, 459.0),
    "sphere, 25 % jitter": (75.1, 4, None),
    "hand": (5354.0, 51, 7900.0),
    "cow": (1.8e5, 324, 2.1e5),
    "dino": (2.8e6, 599, 3.9e6),
}
CLEAN = 1e-6  # the target: max Re λ <= CLEAN * radius; "positive" means Re λ > CLEAN * radius
REF_DT = 1e-4
#: libigl's mesh pinches where a triangle's area falls below this fraction of the start's mean
#: triangle area (a collapsed triangle: a neck or thin part meeting itself, which the mesh flow
#: does not detect; it goes on until its factor is singular).
PINCH_AREA = 1e-6
SAMPLES = 10
#: The reaction–diffusion run (see the module doc).
RD = {"gamma": 30.0, "a": 0.1, "b": 0.9, "d": 10.0, "wavelength": 0.2, "dt": 5e-3, "until": 6.0, "noise": 0.01}


# ------------------------------------------------------------------------------------------ helpers


def versions() -> dict:
    out = {"lbspline_rs": getattr(lb, "__version__", "?")}
    if rc.CORE_LOADED:  # the build this process loaded (the file may be rebuilt in place meanwhile)
        out["core_built"] = rc.CORE_LOADED
    for mod, dist in (("igl", "libigl"), ("scipy", "scipy"), ("numpy", "numpy")):
        try:
            from importlib.metadata import version

            __import__(mod)
            out[dist] = version(dist)
        except Exception:
            pass
    return out


def err_text(exc: BaseException) -> str:
    """``Type: message`` on one line (at most 400 characters)."""
    msg = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {msg}"[:400]


def normalized(v: np.ndarray) -> np.ndarray:
    """Centred on the bounding box, scaled to bounding-box diagonal 2."""
    lo, hi = v.min(0), v.max(0)
    return np.ascontiguousarray((v - 0.5 * (lo + hi)) * (2.0 / np.linalg.norm(hi - lo)))


#: How to get the development data (Debian's libcgal-demo package), for the error of `data_folder`.
GET_DATA = (
    "apt-get download libcgal-demo && dpkg -x libcgal-demo_*.deb /tmp/cgal && mkdir -p /tmp/cgal/data && "
    "tar -xzf /tmp/cgal/usr/share/doc/libcgal-dev/data.tar.gz -C /tmp/cgal/data"
)


def data_folder(arg: Path | None) -> Path:
    """The CGAL data folder ``arg`` (or the default), or exit with how to get it (the examples' start)."""
    data = arg or rc.default_data()
    if data is None or not (data / "meshes").is_dir():
        sys.exit(
            f"no CGAL data folder ({arg or '$LBSPLINE_CGAL_DATA, /tmp/cgal/data/data'} has no meshes/). "
            f"Get Debian's libcgal-demo data:\n    {GET_DATA}\nthen pass --data /tmp/cgal/data/data."
        )
    return data


def load_shape(data: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(points, faces) of a development mesh, normalized."""
    m = rc.read_mesh(data / "meshes" / f"{name}.off")
    if not (m.closed and m.consistent):
        raise ValueError(f"{name}: the mesh is not closed and consistently oriented")
    return normalized(m.vertices), np.ascontiguousarray(m.faces, dtype=np.int64)


def mesh_measures(x: np.ndarray, f: np.ndarray) -> tuple[float, float, np.ndarray]:
    """(area, signed volume, triangle areas) of a mesh."""
    a, b, c = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
    tri = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    vol = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
    return float(tri.sum()), vol, tri


def jittered_sphere(n: int = 2000, fraction: float = 0.25, seed: int = 0, gaussian: bool = False) -> np.ndarray:
    """``lb.shapes.sphere(n)`` with every point moved by ``fraction`` of the mean nearest-neighbour
    spacing in a random tangent direction, then put back on the unit sphere; ``gaussian``: moved instead
    by a tangential Gaussian of standard deviation ``fraction`` × spacing per direction."""
    from scipy.spatial import cKDTree

    p = lb.shapes.sphere(n).points
    h = float(cKDTree(p).query(p, k=2)[0][:, 1].mean())
    rng = np.random.default_rng(seed)
    r = rng.standard_normal(p.shape)
    t = r - np.einsum("ij,ij->i", r, p)[:, None] * p
    if not gaussian:
        t /= np.linalg.norm(t, axis=1, keepdims=True)
    q = p + fraction * h * t
    return np.ascontiguousarray(q / np.linalg.norm(q, axis=1, keepdims=True))


def load_avg() -> float:
    return os.getloadavg()[0]


# --------------------------------------------------------------------------------------- 1. spectrum


def spectrum_sparse(lap, k: int = 24) -> dict:
    """Radius and largest real parts of a large non-symmetric matrix by ARPACK (see the module doc)."""
    from scipy.sparse.linalg import ArpackNoConvergence, eigs

    a = lap.tocsc()
    radius = float(np.abs(eigs(a, k=6, which="LM", return_eigenvectors=False, tol=1e-6, maxiter=5000)).max())
    found: list[np.ndarray] = []
    shifts: list[float] = []
    notes: list[str] = []
    best, improved = -np.inf, True
    for i, frac in enumerate((1e-3, 1e-2, 3e-2, 0.1, 0.3)):
        if i >= 3 and not improved:  # the larger shifts only while the last one found a larger real part
            break
        try:
            ev = eigs(a, k=k, sigma=frac * radius, which="LM", return_eigenvectors=False, tol=1e-8, maxiter=3000)
        except ArpackNoConvergence as exc:
            ev = exc.eigenvalues
            notes.append(f"σ = {frac:g} R: {len(ev)} of {k} converged")
        ev = np.asarray(ev)
        found.append(ev)
        shifts.append(frac)
        cur = float(ev.real.max()) if ev.size else -np.inf
        improved = cur > best * (1 + 1e-9) + 1e-12
        best = max(best, cur)
    al = np.concatenate(found) if found else np.zeros(0)
    # the same eigenvalue found from two shifts counts once
    uniq = np.unique(np.round(al.real, 6) + 1j * np.round(np.abs(al.imag), 6))
    pos = uniq.real[uniq.real > CLEAN * radius]
    return {
        "max_re": float(uniq.real.max()) if uniq.size else float("nan"),
        "positive": int(pos.size),
        "radius": radius,
        "exact": False,
        "method": f"ARPACK: radius from eigs LM; shift-invert at σ/R = {', '.join(f'{s:g}' for s in shifts)}, {k} each",
        "largest_re": [float(x) for x in np.sort(uniq.real)[::-1][:8]],
        "notes": notes,
    }


def spectrum_ours(points: np.ndarray, dense_max: int) -> dict:
    t0 = time.perf_counter()
    try:
        ops = lb.surface_operators(points)
    except Exception as exc:
        return {"error": err_text(exc)}
    t_ops = time.perf_counter() - t0
    lap = ops.laplacian
    n = lap.shape[0]
    t0 = time.perf_counter()
    if n <= dense_max:
        ev = np.linalg.eigvals(lap.toarray())
        radius = float(np.abs(ev).max())
        out = {
            "max_re": float(ev.real.max()),
            "positive": int(np.sum(ev.real > CLEAN * radius)),
            "radius": radius,
            "exact": True,
            "method": "dense np.linalg.eigvals (all N)",
            "largest_re": [float(x) for x in np.sort(ev.real)[::-1][:8]],
        }
    else:
        out = spectrum_sparse(lap)
    out["ratio"] = out["max_re"] / out["radius"]
    out["clean"] = bool(out["ratio"] <= CLEAN)
    out.update(operator_seconds=t_ops, eig_seconds=time.perf_counter() - t0, area=float(ops.area.sum()))
    return out


def spectrum_libigl(points: np.ndarray, faces: np.ndarray) -> dict:
    """``-M⁻¹L`` of libigl on the mesh (see the module doc)."""
    import igl
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh, splu

    t0 = time.perf_counter()
    stiff = (-igl.cotmatrix(points, faces)).tocsc()
    mass = igl.massmatrix(points, faces, igl.MassMatrixType.MASSMATRIX_TYPE_VORONOI).diagonal()
    if not np.all(mass > 0):
        return {"error": f"{int(np.sum(mass <= 0))} vertices with Voronoi mass <= 0"}
    mi = sp.diags(1.0 / np.sqrt(mass))
    a = (mi @ stiff @ mi).tocsc()
    a = (0.5 * (a + a.T)).tocsc()
    radius = float(np.abs(eigsh(a, k=1, which="LM", return_eigenvectors=False)).max())
    low = eigsh(a, k=6, sigma=-1e-3 * radius, which="LM", return_eigenvectors=False)
    tau = CLEAN * radius
    lu = splu(
        (a + tau * sp.identity(a.shape[0], format="csc")).tocsc(),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )
    exact = bool(np.array_equal(lu.perm_r, lu.perm_c))
    neg = int(np.sum(lu.U.diagonal() < 0)) if exact else int(np.sum(low < -tau))
    max_re = float(-np.min(low))
    return {
        "max_re": max_re,
        "positive": neg,
        "radius": radius,
        "ratio": max_re / radius,
        "clean": bool(max_re <= tau),
        "exact": exact,
        "method": "eigsh on M^-1/2 S M^-1/2; count by inertia" if exact else "eigsh (6 nearest 0)",
        "seconds": time.perf_counter() - t0,
    }


def part_spectrum(data: Path | None, shapes: list[str], dense_max: int) -> dict:
    rows = []
    clouds: list[tuple[str, np.ndarray, np.ndarray | None]] = [
        ("ellipsoid (2, 1, 1.5)", lb.shapes.ellipsoid(2964, 2, 1, 1.5).points, None),
        ("sphere, 25 % jitter", jittered_sphere(2000), None),
        ("sphere, Gaussian 25 % jitter", jittered_sphere(2000, gaussian=True), None),
    ]
    for name in shapes if data is not None else ():
        try:
            p, f = load_shape(data, name)
        except Exception as exc:
            rows.append({"cloud": name, "error": err_text(exc)})
            continue
        clouds.append((name, p, f))
    for name, p, f in clouds:
        row: dict = {"cloud": name, "n": int(len(p))}
        row["ours"] = spectrum_ours(p, dense_max)
        if f is not None:
            try:
                row["libigl"] = spectrum_libigl(p, f)
            except Exception as exc:
                row["libigl"] = {"error": err_text(exc)}
        rows.append(row)
        o = row["ours"]
        if "error" in o:
            print(f"  {name} ({len(p)}): ours failed: {o['error']}", flush=True)
            continue
        ge = "" if o["exact"] else "≥ "
        ig = row.get("libigl", {})
        igs = (
            ""
            if not ig
            else (
                f"; libigl {ig['error']}"
                if "error" in ig
                else f"; libigl max Re {ig['max_re']:.3g}, positive {ig['positive']}, radius {ig['radius']:.3g}"
            )
        )
        print(
            f"  {name} ({len(p)}): max Re {ge}{o['max_re']:.4g}, positive {ge}{o['positive']}, radius "
            f"{o['radius']:.4g}, ratio {o['ratio']:.2e} ({o['eig_seconds']:.0f} s){igs}",
            flush=True,
        )
    return {"rows": rows, "dense_max": dense_max}


# -------------------------------------------------------------------------------------------- 2. mcf


#: Grid cells along the longest side of the box on which our volume is counted (``winding_volume``).
VOLUME_CELLS = 64


def winding_volume(x: np.ndarray, n: np.ndarray, a: np.ndarray, cells: int = VOLUME_CELLS) -> float:
    """Volume inside an oriented cloud: the cells of a grid over its box (``cells`` along the longest
    side, 2 % of the diagonal beyond it) whose generalized winding number ``Σ a (x - q) · n / (4π |x -
    q|³)`` (the core's kernel, ``_core.winding_numbers``) exceeds 1/2, times the cell volume. Unlike the
    divergence sum ``Σ a (x · n) / 3`` it reads each area weight only near the surface: on the hand's
    vertices (whose weights run from -21 to 31 times the mean) -9.1 % of the mesh's volume by the sum,
    +0.5 % by the grid; the sphere, ellipsoid, torus and a random sphere within 0.1 % by both."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    pad = 0.02 * float(np.linalg.norm(hi - lo))
    lo, hi = lo - pad, hi + pad
    step = float((hi - lo).max()) / cells
    axes = [lo[d] + step * (np.arange(int(np.ceil((hi[d] - lo[d]) / step))) + 0.5) for d in range(3)]
    q = np.ascontiguousarray(np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3))
    w = np.asarray(
        _core.winding_numbers(
            np.ascontiguousarray(x, dtype=np.float64),
            np.ascontiguousarray(n, dtype=np.float64),
            np.ascontiguousarray(a, dtype=np.float64),
            q,
            np.zeros(len(q)),
            None,
        )
    )
    return float(np.count_nonzero(w > 0.5)) * step**3


#: The start's vertex positions, carried by the points as fields (``lagrangian_vertices``).
START_FIELDS = ("start_x", "start_y", "start_z")
#: Points whose carried start positions are nearest a vertex's, for its affine map.
LAGRANGIAN_NEIGHBOURS = 10


def carry_start(ev, x0: np.ndarray) -> None:
    """Give every point its start position as three fields, which the Evolver carries with the points
    (density control refits them at moved and inserted points); the flow does not read them (the
    positions stay bit for bit those of a run without them)."""
    for name, col in zip(START_FIELDS, x0.T):
        ev.fields[name] = np.ascontiguousarray(col)


def lagrangian_vertices(ev, x0: np.ndarray) -> np.ndarray:
    """Where the flow of ``ev`` has carried each start vertex ``x0``: the start mesh moved by our
    flow. A point that still carries a vertex's own start position (no density event yet) gives it
    exactly; otherwise a weighted (``1 / d²``) affine least-squares map from the
    ``LAGRANGIAN_NEIGHBOURS`` points whose carried start positions are nearest. With density control
    off this is the mesh of the moved points; with it the points that keep a vertex's material
    point weigh in almost alone."""
    from scipy.spatial import cKDTree

    carried = np.stack([np.asarray(ev.fields[n]) for n in START_FIELDS], axis=1)
    x = ev.points
    k = min(LAGRANGIAN_NEIGHBOURS, len(x))
    d, j = cKDTree(carried).query(x0, k=k)
    out = np.empty_like(x0)
    exact = d[:, 0] <= 1e-12 * (1.0 + float(np.abs(x0).max()))
    out[exact] = x[j[exact, 0]]
    v = np.flatnonzero(~exact)
    if len(v):
        # All the weighted affine fits at once: the minimum-norm least-squares solution, as lstsq.
        w = np.sqrt(1.0 / (d[v] ** 2 + 1e-300))[:, :, None]
        a = np.concatenate([np.ones((len(v), k, 1)), carried[j[v]] - x0[v][:, None, :]], axis=2)
        out[v] = (np.linalg.pinv(a * w) @ (x[j[v]] * w))[:, 0, :]
    return out


def ours_geometry(ev, x0: np.ndarray, faces: np.ndarray) -> tuple[float, float, float, float]:
    """(area, volume, winding-number volume, divergence-sum volume) of an Evolver's state: the area
    weights of ``lb.surface_operators``; the signed volume of the start mesh carried by our flow
    (``lagrangian_vertices``, the same connectivity as libigl's mesh); the grid volume inside by the
    winding number of the points with those weights (``winding_volume``); and ``Σ a (x · n) / 3``."""
    ops = lb.surface_operators(ev)
    a = np.asarray(ops.area)
    x, n = ev.points, ev.normals
    v = mesh_measures(lagrangian_vertices(ev, x0), faces)[1]
    return float(a.sum()), v, winding_volume(x, n, a), float(np.sum(a * np.einsum("ij,ij->i", x, n)) / 3.0)


def run_ours(
    p: np.ndarray,
    faces: np.ndarray,
    dt_: float,
    integrator: str,
    until: float,
    density: str | None = None,
    also_at: tuple[float, ...] = (),
) -> dict:
    """Our MCF of ``p`` to ``until``, measured at ``SAMPLES`` even times and at ``also_at`` (the time
    where libigl's reference stopped, so that both are compared where both ran; a time that is not
    a multiple of ``dt_`` shortens the step that ends there, as ``run(until)`` does)."""
    out: dict = {
        "tool": "ours",
        "integrator": integrator,
        "dt": dt_,
        "times": [],
        "area": [],
        "volume": [],
        "volume_winding": [],
        "volume_divergence": [],
        "diagonal": [],
    }

    def sample(ev) -> None:
        try:
            a, v, v_wind, v_sum = ours_geometry(ev, p, faces)
        except Exception as exc:  # the operators of a state may fail too
            out.setdefault("geometry_errors", []).append(f"t = {ev.time:.6g}: {err_text(exc)}")
            return
        out["times"].append(ev.time)
        out["area"].append(a)
        out["volume"].append(v)
        out["volume_winding"].append(v_wind)
        out["volume_divergence"].append(v_sum)
        out["diagonal"].append(diagonal(ev.points))

    try:
        t0 = time.perf_counter()
        ev = lb.Evolver(p, dt=dt_, integrator=integrator, density=density)
        out["setup_seconds"] = time.perf_counter() - t0
        carry_start(ev, p)
    except Exception as exc:
        out.update(error=err_text(exc), t_stop=0.0, reached=False, wall_seconds=0.0, steps=0)
        return out
    sample(ev)
    wall = 0.0
    marks = sorted({until * k / SAMPLES for k in range(1, SAMPLES + 1)} | {t for t in also_at if 0 < t < until})
    for mark in marks:
        t0 = time.perf_counter()
        try:
            ev.run(until=mark)
        except Exception as exc:
            wall += time.perf_counter() - t0
            out["error"] = err_text(exc)
            break
        wall += time.perf_counter() - t0
        sample(ev)
        if out["diagonal"] and not out["diagonal"][-1] <= 1e3 * out["diagonal"][0]:
            out["stopped_by_benchmark"] = (
                f"at t = {ev.time:.4g}: the bounding-box diagonal grew from {out['diagonal'][0]:.3g} to "
                f"{out['diagonal'][-1]:.3g} with no error raised"
            )
            break
    if "error" in out and (not out["times"] or ev.time > out["times"][-1] + 1e-12):
        sample(ev)  # the last good state
    out.update(
        t_stop=ev.time,
        reached=bool(ev.time >= until - 0.5 * dt_),
        pinch=reported_pinch(out),
        wall_seconds=wall,
        steps=int(ev.step_count),
        stats={k: float(v) for k, v in ev.stats.items()},
    )
    out["silent_divergence"] = silent_divergence(out)
    return out


def reported_pinch(r: dict) -> bool:
    """Whether our run stopped at a reported collapse (the Evolver's "a thin part collapsed" error), not
    at another error whose advice mentions one."""
    return "a thin part collapsed" in r.get("error", "")


def diagonal(x: np.ndarray) -> float:
    return float(np.linalg.norm(x.max(0) - x.min(0))) if np.all(np.isfinite(x)) else float("inf")


def silent_divergence(r: dict) -> str | None:
    """What betrays a run that diverged before any error (or without one): the cloud's bounding box grew
    or its area grew (MCF shrinks both: the area's rate is minus the integral of H^2), or the volume
    left (0, 1.5) V0. (An area that could not be measured at a sample, NaN, says nothing.)"""
    if not r["times"]:
        return None
    d0, v0 = r["diagonal"][0], r["volume"][0]
    areas = r.get("area") or [float("nan")] * len(r["times"])
    a0 = areas[0]
    for t, d, v, a in zip(r["times"], r["diagonal"], r["volume"], areas):
        grew = bool(np.isfinite(a) and np.isfinite(a0) and a > 1.05 * a0)
        if not (d <= 1.05 * d0) or not (0 < v / v0 < 1.5) or grew:
            return (
                f"from t = {t:.4g}: bounding-box diagonal {d0:.3g} -> {d:.3g}, V/V0 = {v / v0:.3g}, A/A0 = {a / a0:.3g}"
            )
    return None


def run_libigl(p: np.ndarray, f: np.ndarray, dt_: float, until: float) -> tuple[dict, np.ndarray]:
    """libigl's implicit MCF one step per call (``peers.libigl_implicit_mcf``); the volume at every step
    is returned beside the record (for the comparison at any time)."""
    steps = int(round(until / dt_))
    every = max(1, steps // SAMPLES)
    a0, v0, tri0 = mesh_measures(p, f)
    out: dict = {"tool": "libigl", "dt": dt_, "times": [0.0], "area": [a0], "volume": [v0], "diagonal": [diagonal(p)]}
    vols = [v0]
    x, wall, done = p, 0.0, 0
    pinch_t: float | None = None
    for s in range(steps):
        try:
            r = peers.libigl_implicit_mcf(x, f, dt_, dt_)
        except Exception as exc:
            out["error"] = f"step {s + 1} (t = {s * dt_:.4g} to {(s + 1) * dt_:.4g}): {err_text(exc)}"
            break
        wall += float(np.sum(r.step_seconds))
        xn = r.points[-1]
        if not np.all(np.isfinite(xn)):
            out["error"] = f"step {s + 1} (t = {s * dt_:.4g} to {(s + 1) * dt_:.4g}): non-finite positions"
            break
        x, done = xn, s + 1
        a, v, tri_now = mesh_measures(x, f)
        if pinch_t is None and tri_now.min() < PINCH_AREA * tri0.mean():
            pinch_t = done * dt_
        vols.append(v)
        if done % every == 0 or done == steps:
            out["times"].append(done * dt_)
            out["area"].append(a)
            out["volume"].append(v)
            out["diagonal"].append(diagonal(x))
    a, v, tri = mesh_measures(x, f)
    if "error" in out and out["times"][-1] < done * dt_ - 0.5 * dt_:
        out["times"].append(done * dt_)
        out["area"].append(a)
        out["volume"].append(v)
        out["diagonal"].append(diagonal(x))
    worst = int(np.argmin(tri))
    out.update(
        t_stop=done * dt_,
        reached=done == steps,
        wall_seconds=wall,
        steps=done,
        min_triangle_area=float(tri.min()),
        min_triangle_area_start=float(tri0.min()),
        degenerate_triangles=int(np.sum(tri < 1e-12 * tri0.mean())),
        pinch_t=pinch_t,
        worst_triangle_vertices=[int(q) for q in f[worst]],
        worst_triangle_at=[float(c) for c in x[f[worst]].mean(0)],
    )
    return out, np.asarray(vols)


def compare(ours: dict, ref: dict, ref_vols: np.ndarray, ref_dt: float) -> dict:
    """Volume (and area) lost by ours against the reference at the last time both reached."""
    if not ours["times"]:
        return {"t": None, "note": "no state of ours measured"}
    t_ref = ref["t_stop"]
    cand = [(i, t) for i, t in enumerate(ours["times"]) if t > 0 and t <= t_ref + 1e-12]
    if not cand:
        return {"t": 0.0, "note": "ours stopped before its first step" if ours["t_stop"] == 0 else "no common time"}
    i, t = cand[-1]
    # The reference's volume at t, linear between its steps (a collapse located within a step
    # leaves our last good state between two of them).
    vr0, vr = ref_vols[0], float(np.interp(t, ref_dt * np.arange(len(ref_vols)), ref_vols))
    lost_ours = ours["volume"][0] - ours["volume"][i]
    lost_ref = vr0 - vr
    return {
        "t": t,
        "volume_lost_ours": lost_ours / ours["volume"][0],
        "volume_lost_ref": lost_ref / vr0,
        "rel": (lost_ours / ours["volume"][0]) / (lost_ref / vr0) - 1.0 if lost_ref else float("nan"),
        "volume0_ours": ours["volume"][0],
        "volume0_ref": float(vr0),
    }


def part_mcf(data: Path, shapes: list[str], dts: list[float], until: float) -> dict:
    integrators = (lb._core.defaults()["evolver"]["integrator"], "semi-implicit")
    rows = []
    for name in shapes:
        try:
            p, f = load_shape(data, name)
        except Exception as exc:
            rows.append({"shape": name, "error": err_text(exc)})
            continue
        row: dict = {"shape": name, "n": int(len(p)), "runs": []}
        ref, ref_vols = run_libigl(p, f, REF_DT, until)
        ref["reference"] = True
        row["runs"].append(ref)
        print(_mcf_line(name, ref), flush=True)
        for d in dts:
            if abs(d - REF_DT) > 1e-15:
                r, _ = run_libigl(p, f, d, until)
                row["runs"].append(r)
                print(_mcf_line(name, r), flush=True)
        for integ in integrators:
            for d in dts:
                r = run_ours(p, f, d, integ, until, density="auto", also_at=(ref["t_stop"],))
                r["vs_reference"] = compare(r, ref, ref_vols, REF_DT)
                row["runs"].append(r)
                print(_mcf_line(name, r), flush=True)
        rows.append(row)
    return {"rows": rows, "until": until, "dts": dts, "ref_dt": REF_DT, "integrators": list(integrators)}


def pct(x: float | None) -> str:
    """A relative difference: a signed percentage, or a factor where it is beyond ±1000 %."""
    if x is None or not np.isfinite(x):
        return "–"
    return f"{x:+.1%}" if abs(x) < 10 else f"{x + 1:.3g}× the reference's"


def _mcf_line(name: str, r: dict) -> str:
    who = "libigl" if r["tool"] == "libigl" else f"ours {r['integrator']}"
    vol = f"V {r['volume'][-1] / r['volume'][0]:.4f} V0" if r["volume"] else "no volume"
    cmp_ = r.get("vs_reference", {})
    rel = f", volume lost vs ref {pct(cmp_['rel'])} at t = {cmp_['t']:.4g}" if cmp_.get("rel") is not None else ""
    stop = "reached" if r["reached"] else f"stopped: {r.get('error', r.get('stopped_by_benchmark', '?'))[:160]}"
    if r.get("silent_divergence"):
        stop += f" (diverged: {r['silent_divergence']})"
    return f"  {name} {who} dt={r['dt']:g}: t = {r['t_stop']:.4g}, {r['wall_seconds']:.1f} s, {vol}{rel}; {stop}"


# --------------------------------------------------------------------------------------------- 3. rd


def rd_parameters() -> dict:
    """D_u = D such that the fastest-growing wavelength is ``RD['wavelength']`` (k² ∝ 1 / D)."""
    kin = lb.fields.Schnakenberg(RD["gamma"], RD["a"], RD["b"])
    u0, w0 = kin.steady_state
    g = RD["gamma"]
    fu, fw, gu, gw = g * (-1 + 2 * u0 * w0), g * u0**2, g * (-2 * u0 * w0), -g * u0**2
    k2 = np.linspace(0.0, 5.0 * g, 20001)[1:]
    rate = np.array([np.linalg.eigvals([[fu - k, fw], [gu, gw - RD["d"] * k]]).real.max() for k in k2])
    k2f = float(k2[np.argmax(rate)])  # at D = 1
    du = k2f / (2 * np.pi / RD["wavelength"]) ** 2
    return {"kinetics": kin, "u0": u0, "w0": w0, "Du": du, "Dw": RD["d"] * du, "max_rate": float(rate.max())}


def knn_graph(p: np.ndarray, k: int = 8):
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    _, idx = cKDTree(p).query(p, k=k + 1)
    rows = np.repeat(np.arange(len(p)), k)
    g = sp.coo_matrix((np.ones(rows.size), (rows, idx[:, 1:].ravel())), shape=(len(p), len(p))).tocsr()
    return (g + g.T).tocsr()


def mesh_graph(f: np.ndarray, n: int):
    import scipy.sparse as sp

    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    return (g + g.T).tocsr()


def pattern(u: np.ndarray, p: np.ndarray, graph, stiff, mass: np.ndarray) -> dict:
    """Spots, spot spacing and energy wavelength of a pattern ``u`` (see the module doc)."""
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    if not np.all(np.isfinite(u)):
        return {"error": "non-finite values"}
    lo, hi = np.quantile(u, [0.01, 0.99])
    on = np.flatnonzero(u > 0.5 * (lo + hi))
    out: dict = {"u_min": float(u.min()), "u_max": float(u.max()), "u_std": float(u.std())}
    x = u - (mass @ u) / mass.sum()
    energy = float(x @ (stiff @ x))
    out["wavelength_energy"] = float(2 * np.pi / np.sqrt(energy / float(x @ (mass * x)))) if energy > 0 else None
    if on.size == 0:
        out.update(spots=0, spot_spacing=None)
        return out
    _, lab = connected_components(graph[on][:, on], directed=False)
    sizes = np.bincount(lab)
    keep = np.flatnonzero(sizes >= 3)
    peaks = []
    for c in keep:
        members = on[lab == c]
        peaks.append(members[np.argmax(u[members])])
    out["spots"] = int(keep.size)
    out["spot_sizes_median"] = float(np.median(sizes[keep])) if keep.size else 0.0
    out["area_fraction_above"] = float(mass[on].sum() / mass.sum())
    if len(peaks) >= 2:
        d, _ = cKDTree(p[peaks]).query(p[peaks], k=2)
        out["spot_spacing"] = float(d[:, 1].mean())
    else:
        out["spot_spacing"] = None
    return out


def rd_libigl(p, f, prm, noise, stiff, mass_m, snap_every: int, measure) -> dict:
    from scipy.sparse.linalg import splu

    kin, dt_, steps = prm["kinetics"], RD["dt"], int(round(RD["until"] / RD["dt"]))
    diff = {"u": prm["Du"], "w": prm["Dw"]}
    mass = mass_m.diagonal()
    t0 = time.perf_counter()
    lu1 = {k: splu((mass_m + dt_ * d * stiff).tocsc()) for k, d in diff.items()}
    lu2 = {k: splu((3 * mass_m + 2 * dt_ * d * stiff).tocsc()) for k, d in diff.items()}
    fields = {"u": prm["u0"] + noise, "w": np.full(len(p), prm["w0"])}
    prev = None
    history = []
    out: dict = {"tool": "libigl"}
    for s in range(steps):
        rates = kin(s * dt_, fields)
        if prev is None:
            new = {k: lu1[k].solve(mass * (fields[k] + dt_ * rates[k])) for k in fields}
        else:
            fm, rm = prev
            new = {k: lu2[k].solve(mass * (4 * fields[k] - fm[k] + 2 * dt_ * (2 * rates[k] - rm[k]))) for k in fields}
        prev, fields = (fields, rates), new
        u = fields["u"]
        if not np.all(np.isfinite(u)) or np.abs(u).max() > 1e3:
            out["error"] = f"u left [-1e3, 1e3] at t = {(s + 1) * dt_:.4g} (max abs u {np.nanmax(np.abs(u)):.3g})"
            break
        if (s + 1) % snap_every == 0:
            history.append({"t": (s + 1) * dt_, **measure(u, "mesh")})
    out.update(seconds=time.perf_counter() - t0, t_stop=(s + 1) * dt_ if "error" not in out else s * dt_)
    out["history"] = history
    out["final"] = measure(fields["u"], "mesh") if "error" not in out else None
    out["u"] = fields["u"]
    return out


def rd_ours(p, prm, noise, snap_every: int, measure) -> dict:
    dt_, steps = RD["dt"], int(round(RD["until"] / RD["dt"]))
    out: dict = {"tool": "ours"}
    t0 = time.perf_counter()
    try:
        rd = lb.fields.ReactionDiffusion(
            p,
            {"u": prm["Du"], "w": prm["Dw"]},
            prm["kinetics"],
            dt=dt_,
            initial={"u": prm["u0"] + noise, "w": prm["w0"]},
        )
    except Exception as exc:
        out.update(error=err_text(exc), t_stop=0.0, seconds=time.perf_counter() - t0, history=[], final=None)
        return out
    out["setup_seconds"] = time.perf_counter() - t0
    history = []
    for s in range(steps):
        try:
            rd.step()
        except Exception as exc:
            out["error"] = f"t = {rd.time:.4g}: {err_text(exc)}"
            break
        u = rd.fields["u"]
        if not np.all(np.isfinite(u)) or np.abs(u).max() > 1e3:
            out["error"] = f"u left [-1e3, 1e3] at t = {rd.time:.4g} (max abs u {np.nanmax(np.abs(u)):.3g})"
            break
        if (s + 1) % snap_every == 0:
            history.append({"t": rd.time, **measure(u, "knn")})
    out.update(seconds=time.perf_counter() - t0, t_stop=rd.time, history=history)
    out["final"] = measure(rd.fields["u"], "knn") if "error" not in out else None
    if out["final"] is not None:
        out["final_mesh_graph"] = measure(rd.fields["u"], "mesh")
    return out


def coupled_attempt(p: np.ndarray, prm: dict, noise: np.ndarray, steps: int = 10) -> dict:
    """The tumour example's coupled law on the cloud (short: does it step?)."""
    from scipy.spatial import cKDTree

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

    out: dict = {"law": "V = (-0.01 (k1 + k2) + 0.4 u) n", "integrator": "ssprk3", "dt": 1e-3, "steps_asked": steps}
    t0 = time.perf_counter()
    try:
        ev = lb.Evolver(p, dt=1e-3, integrator="ssprk3", velocity=lb.flows.CoupledFlow(0.01, 0.4, u_at))
        box["ev"] = ev
        rd = lb.fields.ReactionDiffusion(
            ev, {"u": prm["Du"], "w": prm["Dw"]}, prm["kinetics"], initial={"u": prm["u0"] + noise, "w": prm["w0"]}
        )
        rd.step(steps)
        out.update(outcome="ran", t=ev.time, n_points=ev.n_points)
    except Exception as exc:
        out.update(outcome="error", error=err_text(exc), t=box["ev"].time if "ev" in box else 0.0)
    out["seconds"] = time.perf_counter() - t0
    return out


def part_rd(data: Path, shape: str) -> dict:
    import igl

    p, f = load_shape(data, shape)
    prm = rd_parameters()
    rng = np.random.default_rng(0)
    noise = RD["noise"] * rng.standard_normal(len(p))
    stiff = (-igl.cotmatrix(p, f)).tocsr()
    mass_m = igl.massmatrix(p, f, igl.MassMatrixType.MASSMATRIX_TYPE_VORONOI)
    mass = mass_m.diagonal()
    graphs = {"mesh": mesh_graph(f, len(p)), "knn": knn_graph(p)}
    from scipy.spatial import cKDTree

    spacing = float(cKDTree(p).query(p, k=2)[0][:, 1].mean())

    def measure(u, graph):
        return pattern(u, p, graphs[graph], stiff, mass)

    snap_every = max(1, int(round(RD["until"] / RD["dt"])) // SAMPLES)
    ig = rd_libigl(p, f, prm, noise, stiff, mass_m, snap_every, measure)
    ig.pop("u")
    print(f"  {shape} libigl: {_rd_line(ig)}", flush=True)
    ours = rd_ours(p, prm, noise, snap_every, measure)
    print(f"  {shape} ours: {_rd_line(ours)}", flush=True)
    cmp_: dict = {}
    if ours.get("final") and ig.get("final"):
        o, r = ours["final"], ig["final"]
        for key in ("wavelength_energy", "spot_spacing", "spots"):
            if o.get(key) and r.get(key):
                cmp_[key] = o[key] / r[key] - 1.0
    coupled = coupled_attempt(p, prm, noise)
    print(f"  {shape} coupled growth: {coupled.get('outcome')} {coupled.get('error', '')[:200]}", flush=True)
    return {
        "shape": shape,
        "n": int(len(p)),
        "spacing": spacing,
        "parameters": {**RD, "Du": prm["Du"], "Dw": prm["Dw"], "max_rate": prm["max_rate"]},
        "libigl": ig,
        "ours": ours,
        "relative": cmp_,
        "coupled": coupled,
    }


def _rd_line(r: dict) -> str:
    fin = r.get("final")
    s = f"{r['seconds']:.1f} s, t = {r['t_stop']:.3g}"
    if fin:
        we, ss = fin.get("wavelength_energy"), fin.get("spot_spacing")
        s += (
            f"; {fin.get('spots')} spots, spacing {ss if ss is None else round(ss, 4)}, energy wavelength "
            f"{we if we is None else round(we, 4)}, u in [{fin['u_min']:.3f}, {fin['u_max']:.3f}]"
        )
    if "error" in r:
        s += f"; stopped: {r['error'][:200]}"
    return s


# ----------------------------------------------------------------------------------------- 4. checks


def mean_spacing(p: np.ndarray) -> float:
    from scipy.spatial import cKDTree

    return float(cKDTree(p).query(p, k=2)[0][:, 1].mean())


def check_noisy() -> list[dict]:
    rows = []
    base = lb.shapes.sphere(4890).points
    p = base + np.random.default_rng(0).normal(scale=5e-3, size=base.shape)

    def spread(x: np.ndarray) -> float:
        r = np.linalg.norm(x - x.mean(0), axis=1)
        return float(r.std())

    for integ in lb._core.defaults()["evolver"]["integrators"]:
        row = {"integrator": integ, "spread_start": spread(p)}
        t0 = time.perf_counter()
        ev = None
        try:
            ev = lb.Evolver(p, dt=1e-3, integrator=integ)
            ev.run(until=0.02)
        except Exception as exc:
            row["error"] = err_text(exc)
        row["t"] = ev.time if ev is not None else 0.0
        row["spread_end"] = spread(ev.points) if ev is not None else None
        row["seconds"] = time.perf_counter() - t0
        row["pass"] = bool("error" not in row and row["spread_end"] < row["spread_start"])
        rows.append(row)
        print(
            f"  noisy sphere {integ}: t = {row['t']:.3g}, spread {row['spread_start']:.2e} -> {row['spread_end']}"
            f" {row.get('error', '')[:160]}",
            flush=True,
        )
    return rows


def check_resolution() -> list[dict]:
    rows = []
    p = lb.shapes.sphere(1806).points
    h0 = mean_spacing(p)
    for case, law, dt_, until in (
        ("growth to 3x area (unit normal speed)", lambda st: np.ones(st.positions.shape[0]), 5e-3, np.sqrt(3) - 1),
        ("shrinking, MCF to t = 0.2 (area 0.2x)", "mcf", 1e-3, 0.2),
    ):
        row: dict = {"case": case, "n0": int(len(p)), "spacing0": h0}
        t0 = time.perf_counter()
        ev = None
        try:
            ev = lb.Evolver(p, dt=dt_, velocity=law)
            ev.run(until=until)
        except Exception as exc:
            row["error"] = err_text(exc)
        if ev is not None:
            x = ev.points
            r = float(np.linalg.norm(x - x.mean(0), axis=1).mean())
            row.update(
                t=ev.time,
                n=int(ev.n_points),
                radius=r,
                area_ratio=r**2,
                spacing=mean_spacing(x),
                spacing_ratio=mean_spacing(x) / h0,
                stats={k: float(v) for k, v in ev.stats.items()},
            )
        row["seconds"] = time.perf_counter() - t0
        row["pass"] = bool("error" not in row and abs(row["spacing_ratio"] - 1) <= 0.25)
        rows.append(row)
        print(
            f"  resolution, {case}: t = {row.get('t', 0):.3g}, N {row['n0']} -> {row.get('n')}, spacing x"
            f"{row.get('spacing_ratio', float('nan')):.2f} {row.get('error', '')[:160]}",
            flush=True,
        )
    return rows


def check_until() -> dict:
    ev = lb.Evolver(lb.shapes.sphere(1806).points, dt=1e-3)
    row: dict = {"until": 0.0105, "dt": 1e-3}
    try:
        ev.run(until=0.0105)
    except Exception as exc:
        row["error"] = err_text(exc)
    row["time"] = ev.time
    row["pass"] = bool(abs(ev.time - 0.0105) < 1e-12)
    print(f"  run(until=0.0105) at dt = 1e-3 ends at t = {ev.time:.6g}", flush=True)
    return row


def check_cost() -> dict:
    from scipy.spatial import ConvexHull

    p = lb.shapes.sphere(4890).points
    hull = ConvexHull(p).simplices.astype(np.int64)
    # outward faces
    c = p[hull].mean(1)
    nrm = np.cross(p[hull[:, 1]] - p[hull[:, 0]], p[hull[:, 2]] - p[hull[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, c) < 0
    hull[flip] = hull[flip][:, [0, 2, 1]]
    row: dict = {"n": 4890, "dt": 1e-2}
    try:
        ev = lb.Evolver(p, dt=1e-2, integrator="semi-implicit")
        ev.step()  # warm-up (first-step setup)
        t = []
        for _ in range(3):
            t0 = time.perf_counter()
            ev.step()
            t.append(time.perf_counter() - t0)
        row["ours_step_s"] = float(np.median(t))
    except Exception as exc:
        row["error"] = err_text(exc)
    r = peers.libigl_implicit_mcf(p, hull, 1e-2, 4e-2, solver="cg")
    row["libigl_cg_step_s"] = float(np.median(r.step_seconds[1:]))
    if "ours_step_s" in row:
        row["ratio"] = row["ours_step_s"] / row["libigl_cg_step_s"]
    row["pass"] = bool(row.get("ratio", np.inf) <= 2.0)
    print(
        f"  semi-implicit step N = 4890, dt = 1e-2: ours {row.get('ours_step_s', float('nan')):.3f} s, libigl CG "
        f"{row['libigl_cg_step_s']:.3f} s {row.get('error', '')}",
        flush=True,
    )
    return row


def part_checks() -> dict:
    return {"noisy": check_noisy(), "resolution": check_resolution(), "until": check_until(), "cost": check_cost()}


# -------------------------------------------------------------------------------------------- targets


def targets(res: dict) -> list[dict]:
    out: list[dict] = []

    def add(target: str, part: str, ok: bool, ours, ref, note: str = "") -> None:
        out.append({"target": target, "part": part, "pass": bool(ok), "ours": ours, "peer": ref, "note": note})

    for row in res.get("spectrum", {}).get("rows", []):
        o = row.get("ours", {})
        if "error" in row or "error" in o:
            add(f"clean spectrum {row['cloud']}", "spectrum", False, None, None, row.get("error") or o.get("error"))
            continue
        ig = row.get("libigl", {})
        add(
            f"clean spectrum {row['cloud']}",
            "spectrum",
            o["clean"],
            o["ratio"],
            ig.get("ratio"),
            f"max Re / radius ≤ {CLEAN:g}; {'' if o['exact'] else '≥ '}{o['positive']} positive",
        )
    for row in res.get("mcf", {}).get("rows", []):
        if "error" in row:
            continue
        for r in row["runs"]:
            if r["tool"] != "ours":
                continue
            c = r.get("vs_reference", {})
            r["silent_divergence"] = silent_divergence(r) if r.get("times") else r.get("silent_divergence")
            ok_run = r["reached"] or reported_pinch(r)
            rel = c.get("rel")
            ok = bool(
                ok_run and not r.get("silent_divergence") and rel is not None and np.isfinite(rel) and abs(rel) <= 0.05
            )
            note = (
                "reached t = 0.01"
                if r["reached"]
                else f"stopped at t = {r['t_stop']:.4g}" + (" (reported pinch)" if reported_pinch(r) else "")
            )
            if rel is not None:
                note += f"; volume lost vs libigl {pct(rel)} at t = {c['t']:.4g}"
            if r.get("silent_divergence"):
                note += f"; diverged without an error {r['silent_divergence']}"
            add(f"MCF {row['shape']} {r['integrator']} dt={r['dt']:g}", "mcf", ok, r["t_stop"], None, note)
    rd = res.get("rd", {})
    if rd:
        rel = rd.get("relative", {})
        for key, lim, label in (
            ("wavelength_energy", 0.10, "energy wavelength"),
            ("spot_spacing", 0.10, "spot spacing"),
            ("spots", 0.15, "spot count"),
        ):
            v = rel.get(key)
            note = "ours has no pattern: " + rd["ours"].get("error", "?")[:120] if v is None else f"{v:+.1%}"
            add(f"RD {rd['shape']} {label} within {lim:.0%}", "rd", v is not None and abs(v) <= lim, v, lim, note)
    ck = res.get("checks", {})
    for r in ck.get("noisy", []):
        add(
            f"noisy sphere start, {r['integrator']}",
            "checks",
            r["pass"],
            r["spread_end"],
            r["spread_start"],
            r.get("error", "")[:120],
        )
    for r in ck.get("resolution", []):
        add(
            f"resolution held: {r['case']}", "checks", r["pass"], r.get("spacing_ratio"), 1.25, r.get("error", "")[:120]
        )
    if "until" in ck:
        u = ck["until"]
        add("run(until=0.0105) ends at 0.0105", "checks", u["pass"], u["time"], u["until"])
    if "cost" in ck:
        c = ck["cost"]
        add(
            "semi-implicit step <= 2x libigl CG (N = 4890, dt = 1e-2)",
            "checks",
            c["pass"],
            c.get("ours_step_s"),
            c["libigl_cg_step_s"],
            c.get("error", ""),
        )
    return out


def print_summary(tg: list[dict]) -> None:
    print("\n# targets")
    for t in tg:
        print(f"  {'PASS' if t['pass'] else 'FAIL'}  {t['target']}: {t['note']}")
    print("  met: " + ", ".join(f"{p} {a}/{b}" for p, (a, b) in tally(tg).items()))


def tally(tg: list[dict]) -> dict[str, list[int]]:
    by: dict[str, list[int]] = {}
    for t in tg:
        by.setdefault(t["part"], [0, 0])
        by[t["part"]][0] += t["pass"]
        by[t["part"]][1] += 1
    return by


# ------------------------------------------------------------------------------------------- markdown


def _table(header: list[str], body: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" for _ in header) + "|",
        *("| " + " | ".join(c.replace("|", "/") for c in r) + " |" for r in body),
    ]


def _g(x, fmt: str = ".3g") -> str:
    return "–" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def _yes(ok: bool) -> str:
    return "yes" if ok else "**no**"


def _short(msg: str, n: int = 150) -> str:
    msg = msg.replace("NumericalError: ", "")
    return msg if len(msg) <= n else msg[: n - 1] + "…"


def markdown(res: dict, where: str = "`benchmarks/results/real_shapes.json`") -> str:
    tg = res.get("targets", [])
    passes = {t["target"]: t["pass"] for t in tg}
    commits = {res[p].get("commit") for p in PARTS if p in res}
    commit = commits.pop() if len(commits) == 1 else res.get("commit", "?")
    v = res.get("versions", {})
    out = [
        f"`{res['command']}` — {res['date']}; {res['machine']}; lbspline_rs at {commit}, core built "
        f"{v.get('core_built', '?')} (the build this run loaded), libigl {v.get('libigl', '?')}, scipy {v.get('scipy', '?')}. "
        "The parts and when they ran (UTC; 1-minute load average before–after, the 2 cores are shared):",
        "",
        "; ".join(
            f"{p} {res[p]['utc']}{'' if len(commits) <= 1 else ' at ' + res[p].get('commit', '?')} (load "
            f"{res[p]['load'][0]:.1f}–{res[p]['load'][1]:.1f}, {res[p]['seconds']:.0f} s)"
            for p in PARTS
            if p in res
        )
        + ".",
        "",
        f"**Targets met** (the full list: `targets` in {where}): "
        + ", ".join(f"{p} {a} of {b}" for p, (a, b) in tally(tg).items())
        + ".",
        "",
    ]
    sp_ = res.get("spectrum")
    if sp_:
        body = []
        for r in sp_["rows"]:
            o = r.get("ours", {})
            if "error" in r or "error" in o:
                body.append([r["cloud"], "failed: " + _short(r.get("error") or o.get("error")), *["–"] * 6])
                continue
            ge = "" if o["exact"] else "≥ "
            iss = ISSUE_SPECTRUM.get(r["cloud"])
            ig = r.get("libigl")
            body.append(
                [
                    f"{r['cloud']} ({r['n']})",
                    f"{ge}{o['max_re']:.3g}",
                    f"{ge}{o['positive']}",
                    f"{o['radius']:.3g}",
                    f"{ge}{o['ratio']:.2g}",
                    "dense" if o["exact"] else "ARPACK",
                    "–" if iss is None else f"{iss[0]:.3g} / {iss[1]} / {_g(iss[2])}",
                    "–"
                    if not ig
                    else ("failed" if "error" in ig else f"{ig['max_re']:.2g} / {ig['positive']} / {ig['radius']:.3g}"),
                    _yes(passes.get(f"clean spectrum {r['cloud']}", False)),
                ]
            )
        out += [
            f"**Spectrum of the Laplace–Beltrami matrix** of `lb.surface_operators(points)` (defaults): the largest "
            f"real part of its eigenvalues, how many have a real part above {CLEAN:g} × the spectral radius, the "
            f"radius and max Re / radius (clean: ≤ {CLEAN:g}). Dense = all eigenvalues (N ≤ {sp_['dense_max']}); "
            "ARPACK = shift-invert near the positive axis (24 eigenvalues nearest each shift), so ≥. Issue 19's "
            "figures of 2026-12-17 and libigl's `-M⁻¹L` on the mesh (cotangent, Voronoi mass; positive count "
            "exact, by inertia) beside them.",
            "",
            *_table(
                [
                    "cloud (N)",
                    "max Re λ",
                    "positive",
                    "radius",
                    "max Re / radius",
                    "eigenvalues",
                    "issue 19: max Re / positive / radius",
                    "libigl: max Re / positive / radius",
                    "clean",
                ],
                body,
            ),
            "",
        ]
    mc = res.get("mcf")
    if mc:
        body, hist = [], []
        for row in mc["rows"]:
            if "error" in row:
                body.append([row["shape"], "failed: " + _short(row["error"]), *["–"] * 7])
                continue
            for r in row["runs"]:
                who = (
                    ("libigl implicit (reference)" if r.get("reference") else "libigl implicit")
                    if r["tool"] == "libigl"
                    else f"ours {r['integrator']}"
                )
                vol = f"{r['volume'][-1] / r['volume'][0]:.4g}" if r["volume"] else "–"
                area = f"{r['area'][-1] / r['area'][0]:.4g}" if r["area"] else "–"
                c = r.get("vs_reference")
                if r["tool"] == "libigl":
                    cmpc, met = "—", "—"
                else:
                    cmpc = "–" if c is None or c.get("rel") is None else f"{pct(c['rel'])} at t = {c['t']:.3g}"
                    met = _yes(passes.get(f"MCF {row['shape']} {r['integrator']} dt={r['dt']:g}", False))
                if r["reached"] and r.get("silent_divergence"):
                    stop = "reached, but diverged without an error " + r["silent_divergence"]
                elif r["reached"]:
                    stop = "reached"
                elif "stopped_by_benchmark" in r:
                    stop = "stopped by the benchmark " + r["stopped_by_benchmark"]
                elif r.get("silent_divergence"):
                    stop = _short(r.get("error", "?")) + "; diverged before it " + r["silent_divergence"]
                elif r["tool"] == "libigl":
                    stop = _short(r.get("error", "?"), 90) + f"; smallest triangle {r['min_triangle_area']:.1e}"
                if r["tool"] == "libigl" and r.get("pinch_t") is not None:
                    stop += f"; a triangle collapsed (area < {PINCH_AREA:g} of the mean) at t = {r['pinch_t']:.4g}"
                else:
                    stop = _short(r.get("error", "?"))
                body.append(
                    [
                        f"{row['shape']} ({row['n']})",
                        who,
                        f"{r['dt']:g}",
                        f"{r['t_stop']:.4g}",
                        f"{r['wall_seconds']:.1f}",
                        f"{vol} / {area}",
                        cmpc,
                        stop,
                        met,
                    ]
                )
                if len(r["times"]) > 1:
                    ts = mc["until"] * np.arange(SAMPLES + 1) / SAMPLES
                    cells = []
                    for t in ts:
                        hit = [i for i, tt in enumerate(r["times"]) if abs(tt - t) < 0.5 * r["dt"]]
                        cells.append(_g(r["volume"][hit[0]] / r["volume"][0], ".3g") if hit else "")
                    hist.append([row["shape"], who, f"{r['dt']:g}", *cells])
        out += [
            f"**Mean curvature flow to t = {mc['until']:g}** (diagonal 2). Ours: `lb.Evolver(P, dt, integrator)` "
            "(defaults, density control on), wall time of the stepping; area from `lb.surface_operators(ev).area`, volume "
            "of the start mesh carried by our flow (each vertex where the points that carry its start position as "
            "fields now are: `lagrangian_vertices`; the winding-number and divergence-sum volumes are in the JSON). "
            "libigl: implicit cotangent MCF, matrices rebuilt every step (SuperLU), one step per call; "
            "area and volume of the mesh. V and A at the last state against the start; volume lost against the "
            f"libigl reference at Δt = {mc['ref_dt']:g} at the last time both reached (ours is measured at the "
            "reference's last time too, where that stopped early). Met: "
            f"t = {mc['until']:g} (or "
            "a reported pinch) reached and the volume lost within 5 %.",
            "",
            *_table(
                ["shape (N)", "run", "Δt", "t reached", "wall s", "V/V0 / A/A0", "volume lost vs ref", "stop", "met"],
                body,
            ),
            "",
        ]
        if hist:
            ts = mc["until"] * np.arange(SAMPLES + 1) / SAMPLES
            out += [
                "Volume histories V(t)/V0 (the runs that took a step; blank: not reached; the areas are in the JSON):",
                "",
                *_table(["shape", "run", "Δt", *(f"{t:.3g}" for t in ts)], hist),
                "",
            ]
        pinches = []
        for row in mc["rows"]:
            for r in row.get("runs", []):
                if r["tool"] == "libigl":
                    t = r.get("pinch_t")
                    how = "first collapsed triangle" if t is not None else "none seen"
                    end = "reached" if r["reached"] else f"singular or stopped at t = {r['t_stop']:.4g}"
                    who = "libigl implicit"
                else:
                    t = r["t_stop"] if reported_pinch(r) else None
                    how = "reported collapse (faces crossed)" if t is not None else "none reported"
                    end = "reached" if r["reached"] else f"stopped at t = {r['t_stop']:.4g}"
                    who = f"ours {r['integrator']}"
                pinches.append([row["shape"], who, f"{r['dt']:g}", "–" if t is None else f"{t:.4g}", how, end])
        if pinches:
            out += [
                "Pinch times (ours: the last good state before a reported collapse; libigl's mesh flow does not "
                f"detect one: its first triangle below {PINCH_AREA:g} of the start's mean area):",
                "",
                *_table(["shape", "run", "Δt", "pinch at t", "seen as", "run ended"], pinches),
                "",
            ]
    rd = res.get("rd")
    if rd:
        prm = rd["parameters"]
        body = []
        for who in ("libigl", "ours"):
            r = rd[who]
            fin = r.get("final") or {}
            body.append(
                [
                    "libigl cotangent + Voronoi mass (mesh)" if who == "libigl" else "ours `ReactionDiffusion` (cloud)",
                    f"{r['t_stop']:.3g}",
                    f"{r['seconds']:.1f}",
                    _g(fin.get("spots"), "d"),
                    _g(fin.get("spot_spacing"), ".4f"),
                    _g(fin.get("wavelength_energy"), ".4f"),
                    f"[{fin['u_min']:.3f}, {fin['u_max']:.3f}]" if fin else "–",
                    "finished" if "error" not in r else _short(r["error"], 120),
                ]
            )
        rel = rd.get("relative", {})
        c = rd.get("coupled", {})
        out += [
            f"**Turing pattern on the {rd['shape']}** ({rd['n']} points, mean spacing {rd['spacing']:.4f}): "
            f"Schnakenberg γ = {prm['gamma']:g}, a = {prm['a']:g}, b = {prm['b']:g}, D_u = {prm['Du']:.4g}, "
            f"D_w = {prm['Dw']:.4g} (fastest linear wavelength {prm['wavelength']:g}, growth rate "
            f"{prm['max_rate']:.2f}), noise {prm['noise']:g} (seed 0), SBDF2 at Δt = {prm['dt']:g} to t = "
            f"{prm['until']:g}, the same steps on both sides. Spots: components of u above the midpoint of its "
            "1st–99th percentiles with ≥ 3 points (ours over the 8-nearest-neighbour graph, libigl's over the "
            "mesh edges); spacing: mean distance from each spot's peak to the nearest other; energy wavelength "
            "2π/√(u'ᵀSu'/u'ᵀMu') with libigl's S, M for both. Targets: wavelength within 10 %, spot count within "
            "15 %.",
            "",
            *_table(["run", "t reached", "s", "spots", "spot spacing", "energy wavelength", "u", "outcome"], body),
            "",
            "Ours against libigl: "
            + (
                ", ".join(f"{k.replace('_', ' ')} {v:+.1%}" for k, v in rel.items())
                if rel
                else "no comparison (ours has no final pattern)"
            )
            + f". Coupled growth (`{c.get('law', '?')}`, {c.get('integrator', '?')}, Δt = {c.get('dt', '?')}, "
            f"{c.get('steps_asked', '?')} steps): "
            + (
                f"ran to t = {c['t']:.3g}"
                if c.get("outcome") == "ran"
                else f"stopped at t = {c.get('t', 0):.3g}: {_short(c.get('error', '?'))}"
            )
            + ".",
            "",
        ]
    ck = res.get("checks")
    if ck:
        body = []
        for r in ck.get("noisy", []):
            body.append(
                [
                    f"noisy sphere (4890, σ = 5e-3) to t = 0.02, {r['integrator']}",
                    f"radial spread {r['spread_start']:.2e} → "
                    + (_g(r["spread_end"], ".2e") if "error" not in r else f"stopped at t = {r['t']:.3g}: ")
                    + _short(r.get("error", ""), 120),
                    _yes(r["pass"]),
                ]
            )
        for r in ck.get("resolution", []):
            body.append(
                [
                    f"resolution, {r['case']}",
                    f"t = {_g(r.get('t'))}, N {r['n0']} → {r.get('n', '–')}, area × {_g(r.get('area_ratio'))}, spacing "
                    f"× {_g(r.get('spacing_ratio'))} " + _short(r.get("error", ""), 120),
                    _yes(r["pass"]),
                ]
            )
        if "until" in ck:
            u = ck["until"]
            body.append(["`run(until=0.0105)` at Δt = 1e-3", f"ends at t = {u['time']:.6g}", _yes(u["pass"])])
        if "cost" in ck:
            c = ck["cost"]
            body.append(
                [
                    "semi-implicit step, N = 4890, Δt = 1e-2 (≤ 2× libigl implicit + CG, hull mesh)",
                    f"ours {_g(c.get('ours_step_s'))} s, libigl {c['libigl_cg_step_s']:.3g} s, ratio {_g(c.get('ratio'))}"
                    + (f" ({_short(c['error'], 100)})" if "error" in c else ""),
                    _yes(c["pass"]),
                ]
            )
        out += [
            "**Other targets of the issue** (a few seconds each; the paper's figures are measured by "
            "`benchmarks/compare_peers.py --items mcf extinction` and the examples):",
            "",
            *_table(["check", "result", "met"], body),
            "",
        ]
    if res.get("notes"):
        out += ["Notes: " + "; ".join(res["notes"]) + ".", ""]
    return "\n".join(out).rstrip() + "\n"


def write_markdown(res: dict, path: Path = BENCH_MD) -> None:
    """Replace the generated block of the "Real shapes (issue 19)" section; create the section (before
    "## Scale-out (issue 20)", else at the end) when it is missing."""
    intro = (
        f"{SECTION}\n`benchmarks/real_shapes.py` (JSON: `benchmarks/results/real_shapes.json`; `--only` for some "
        "parts, `--report-only` to rewrite this block): the operators' spectrum, mean curvature flow and a "
        "Turing pattern on the closed development shapes of Debian's `libcgal-demo` data, against libigl on "
        "the meshes, and the issue's other quick targets.\n\n"
    )
    write_generated_block(path, "real_shapes.py", markdown(res), SECTION, intro, before="## Scale-out (issue 20)\n")


# ------------------------------------------------------------------------------------------------ run


def run(
    parts: list[str],
    data: Path | None,
    shapes: list[str],
    dense_max: int = 5000,
    dts: tuple[float, ...] = (1e-4, 1e-3),
    until: float = 0.01,
    rd_shape: str = "bear",
) -> dict:
    """The given parts; a dict part -> result (each with utc, commit, load and seconds), plus notes."""
    res: dict = {"notes": []}
    commit = rc.git_state()
    for p in parts:
        if p in ("mcf", "rd") and data is None:
            res["notes"].append(f"{p}: skipped (no CGAL data folder; see --data)")
            print(f"# {p}: skipped, no CGAL data", flush=True)
            continue
        print(f"# {p}", flush=True)
        load0, t0 = load_avg(), time.perf_counter()
        try:
            if p == "spectrum":
                out = part_spectrum(data, shapes, dense_max)
            elif p == "mcf":
                out = part_mcf(data, shapes, list(dts), until)
            elif p == "rd":
                out = part_rd(data, rd_shape)
            elif p == "checks":
                out = part_checks()
            else:
                raise ValueError(p)
        except Exception as exc:  # a part that fails (the core changing under it) must not end the run
            traceback.print_exc()
            res["notes"].append(f"{p}: failed ({err_text(exc)}); the previous figures are kept")
            continue
        out.update(
            utc=dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M"),
            commit=commit,
            load=[load0, load_avg()],
            seconds=time.perf_counter() - t0,
        )
        res[p] = out
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=",".join(PARTS), help=f"comma-separated parts of {', '.join(PARTS)}")
    ap.add_argument("--shapes", default=",".join(SHAPES), help="comma-separated development shapes")
    ap.add_argument("--dense-max", type=int, default=5000, help="largest N for dense eigenvalues")
    ap.add_argument("--dt", default="1e-4,1e-3", help="our time steps (libigl also runs at each)")
    ap.add_argument("--until", type=float, default=0.01)
    ap.add_argument("--rd-shape", default="bear")
    ap.add_argument("--data", type=Path, default=None, help="the data folder of libcgal-demo")
    ap.add_argument("--fresh", action="store_true", help="do not keep the parts not run now from the last JSON")
    ap.add_argument("--no-markdown", action="store_true", help="leave BENCHMARKS.md alone")
    ap.add_argument("--report-only", action="store_true", help="rewrite the summary and BENCHMARKS.md from the JSON")
    ap.add_argument("--out", type=Path, default=RESULTS / "real_shapes.json")
    ap.add_argument("--markdown", type=Path, default=BENCH_MD, help="the file whose generated block is rewritten")
    args = ap.parse_args(argv)
    old = json.loads(args.out.read_text()) if args.out.is_file() else {}
    if args.report_only:
        res = old
    else:
        parts = [p.strip() for p in args.only.split(",") if p.strip()]
        bad = [p for p in parts if p not in PARTS]
        if bad:
            ap.error(f"unknown parts {bad}; choose from {PARTS}")
        shapes = [s.strip() for s in args.shapes.split(",") if s.strip()]
        data = args.data or rc.default_data()
        print(f"# real_shapes — {machine()}, data {data}, lbspline_rs {rc.git_state()}\n", flush=True)
        dts = tuple(float(x) for x in args.dt.split(","))
        new = run(parts, data, shapes, args.dense_max, dts, args.until, args.rd_shape)
        cmd = "python benchmarks/real_shapes.py " + " ".join(argv if argv is not None else sys.argv[1:])
        keep = {} if args.fresh else old
        res = {
            **{p: keep[p] for p in PARTS if p in keep},
            **{p: new[p] for p in PARTS if p in new},
            "notes": new["notes"],
            "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": machine(),
            "commit": rc.git_state(),
            "versions": versions(),
            "command": cmd.strip(),
            "parts": [p for p in PARTS if p in new or p in keep],
        }
        if keep and set(parts) != set(PARTS) and keep.get("command"):
            res["command"] = f"{keep['command']}; then {cmd.strip()}"
    res["targets"] = targets(res)
    print_summary(res["targets"])
    args.out.parent.mkdir(exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1, default=float) + "\n")
    print(f"recorded in {args.out}")
    if not args.no_markdown:
        write_markdown(res, args.markdown)
        print(f"updated {args.markdown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
