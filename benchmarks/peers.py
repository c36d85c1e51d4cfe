"""Adapters to the tools people would pick instead of lbspline_rs, each returning plain numpy arrays.

One function per tool and task. Every adapter takes numpy arrays and returns numpy arrays (float64,
C-contiguous), so the comparison scripts treat all peers alike. A peer whose package is missing is
skipped with a note, never an error: :func:`available` reports which loaded (with versions) and why
the others did not, and :func:`adapters` lists only the callable ones.

Tasks and peers
---------------
normals (unoriented unit normals, k nearest neighbours)
    Open3D ``estimate_normals`` (KNN search, k = 16), CGAL ``jet_estimate_normals`` and
    ``pca_estimate_normals`` (k = 16), point-cloud-utils ``estimate_point_cloud_normals_knn`` (k = 16).
mean curvature ``H = (k1 + k2) / 2`` on a triangle mesh of the same points
    libigl ``principal_curvature`` (quadric fitting on a 5-ring, the library default) and the libigl
    cotangent mean-curvature normal ``-M^-1 L x / 2`` projected on the vertex normals. The CGAL Python
    bindings expose no jet/Monge curvature, so CGAL has no curvature row.
Laplace–Beltrami (returned as a positive semi-definite stiffness ``S`` and lumped mass ``M`` with
``Δ_Γ f ≈ -M^-1 S f``, the peers' sign conventions made uniform)
    robust-laplacian ``point_cloud_laplacian`` (no mesh) and ``mesh_laplacian``, libigl ``cotmatrix`` and
    ``massmatrix`` (Voronoi) on the mesh.
implicit mean curvature flow (libigl)
    ``(M - Δt L) x⁺ = M x`` with L and M rebuilt from the current positions at every step: the
    linearly implicit scheme of Desbrun et al., velocity ``Δ_Γ x = -(k1 + k2) n``, the sphere-exact
    convention of lbspline_rs (``r(t) = sqrt(r0² - 4t)``).
"""

from __future__ import annotations

import importlib
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

__all__ = ["available", "adapters", "NORMALS", "CURVATURE", "LAPLACIAN", "MCFResult", "libigl_implicit_mcf"]

_PACKAGES = {
    "open3d": "open3d",
    "cgal": "CGAL",
    "pcu": "point_cloud_utils",
    "libigl": "igl",
    "robust_laplacian": "robust_laplacian",
    "scipy": "scipy",
}
_loaded: dict[str, object] = {}
_notes: dict[str, str] = {}


def _load(name: str) -> object | None:
    """Import a peer once; remember the failure reason instead of raising."""
    if name in _loaded:
        return _loaded[name]
    if name in _notes:
        return None
    try:
        module = importlib.import_module(_PACKAGES[name])
        if name == "cgal":
            importlib.import_module("CGAL.CGAL_Point_set_3")
            importlib.import_module("CGAL.CGAL_Point_set_processing_3")
    except Exception as exc:  # ImportError, or OSError for a missing system library (Open3D needs libusb)
        _notes[name] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return None
    _loaded[name] = module
    return module


def _version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    dist = {"cgal": "cgal", "pcu": "point-cloud-utils", "libigl": "libigl", "robust_laplacian": "robust-laplacian"}
    try:
        return version(dist.get(name, name))
    except PackageNotFoundError:
        return str(getattr(_loaded.get(name), "__version__", "unknown"))


def available() -> dict[str, str]:
    """Which peers loaded.

    Returns
    -------
    dict of str to str
        For each peer, ``"ok <version>"`` or ``"missing: <reason>"``.
    """
    out = {}
    for name in _PACKAGES:
        out[name] = f"ok {_version(name)}" if _load(name) is not None else f"missing: {_notes[name]}"
    return out


# -------------------------------------------------------------------------------------------- normals


def normals_open3d(points: F64, k: int = 16) -> F64:
    """Open3D ``estimate_normals`` with ``KDTreeSearchParamKNN(k)`` (PCA of the k neighbours)."""
    o3d = _load("open3d")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points)))  # type: ignore[attr-defined]
    pcd.estimate_normals(search_param=o3d.geometry.KDTreeSearchParamKNN(knn=k))  # type: ignore[attr-defined]
    return np.ascontiguousarray(np.asarray(pcd.normals), dtype=np.float64)


def _cgal_normals(points: F64, k: int, method: str) -> F64:
    _load("cgal")
    from CGAL import CGAL_Point_set_processing_3 as psp
    from CGAL.CGAL_Point_set_3 import Point_set_3

    ps = Point_set_3()
    ps.insert_range(np.ascontiguousarray(points, dtype=np.float64).ravel())
    ps.add_normal_map()
    getattr(psp, f"{method}_estimate_normals")(ps, k)
    # The SWIG bindings hand out one Vector_3 per point; a binary PLY write is the vectorised way out.
    fd, tmp = tempfile.mkstemp(suffix=".ply")
    os.close(fd)
    try:
        if not ps.write(tmp):
            raise RuntimeError("CGAL could not write its point set")
        data = _read_binary_ply_doubles(tmp)
    finally:
        os.unlink(tmp)
    return np.ascontiguousarray(data[:, 3:6])


def _read_binary_ply_doubles(path: str) -> F64:
    """Vertices of a binary little-endian PLY whose vertex properties are all doubles."""
    raw = open(path, "rb").read()
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    header = raw[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in header:
        raise RuntimeError("unexpected PLY format from CGAL")
    n = next(int(h.split()[2]) for h in header if h.startswith("element vertex"))
    props = [h for h in header if h.startswith("property")]
    if not all(p.split()[1] == "double" for p in props):
        raise RuntimeError(f"unexpected PLY properties from CGAL: {props}")
    return np.frombuffer(raw, "<f8", n * len(props), end).reshape(n, len(props)).astype(np.float64)


def normals_cgal_jet(points: F64, k: int = 16) -> F64:
    """CGAL ``jet_estimate_normals`` (quadric jet over the k neighbours)."""
    return _cgal_normals(points, k, "jet")


def normals_cgal_pca(points: F64, k: int = 16) -> F64:
    """CGAL ``pca_estimate_normals`` (plane fit over the k neighbours)."""
    return _cgal_normals(points, k, "pca")


def normals_pcu(points: F64, k: int = 16) -> F64:
    """point-cloud-utils ``estimate_point_cloud_normals_knn`` (plane fit, all threads)."""
    pcu = _load("pcu")
    idx, normals = pcu.estimate_point_cloud_normals_knn(np.ascontiguousarray(points), k, num_threads=-1)  # type: ignore[attr-defined]
    out = np.full(points.shape, np.nan)
    out[np.asarray(idx).ravel()] = normals  # pcu may drop points; they stay NaN
    return out


# ------------------------------------------------------------------------------------ curvature


def mean_curvature_libigl_quadric(points: F64, faces: I64, radius: int = 5) -> F64:
    """libigl ``principal_curvature`` (quadric fit on a k-ring of ``radius``): ``H = (PV1 + PV2) / 2``.

    ``radius = 5`` is libigl's default. Positive on a sphere when ``faces`` are oriented outward.
    """
    igl = _load("libigl")
    _, _, pv1, pv2, _ = igl.principal_curvature(np.ascontiguousarray(points), np.ascontiguousarray(faces), radius)  # type: ignore[attr-defined]
    return 0.5 * (np.asarray(pv1) + np.asarray(pv2))


def mean_curvature_libigl_quadric_r2(points: F64, faces: I64) -> F64:
    """As :func:`mean_curvature_libigl_quadric` with the smaller neighbourhood ``radius = 2``."""
    return mean_curvature_libigl_quadric(points, faces, radius=2)


def mean_curvature_libigl_cotan(points: F64, faces: I64) -> F64:
    """Cotangent mean-curvature normal: ``H = -(M^-1 L x) · n / 2`` with libigl's area-weighted normals."""
    igl = _load("libigl")
    v, f = np.ascontiguousarray(points), np.ascontiguousarray(faces)
    lap = igl.cotmatrix(v, f)  # type: ignore[attr-defined]
    mass = igl.massmatrix(v, f, igl.MassMatrixType.MASSMATRIX_TYPE_VORONOI)  # type: ignore[attr-defined]
    hn = (lap @ v) / mass.diagonal()[:, None]
    n = igl.per_vertex_normals(v, f)  # type: ignore[attr-defined]
    return -0.5 * (hn * n).sum(axis=1)


# ------------------------------------------------------------------------------ Laplace–Beltrami


def laplacian_robust_cloud(points: F64, n_neighbors: int = 30) -> tuple[object, F64]:
    """robust-laplacian ``point_cloud_laplacian`` (intrinsic Delaunay of local triangulations).

    Returns
    -------
    stiffness : scipy.sparse matrix
        Positive semi-definite ``S`` with ``Δ_Γ f ≈ -M^-1 S f``.
    mass : (N,) ndarray
        Lumped mass (area per point).
    """
    rl = _load("robust_laplacian")
    lap, mass = rl.point_cloud_laplacian(np.ascontiguousarray(points), n_neighbors=n_neighbors)  # type: ignore[attr-defined]
    return lap.tocsr(), np.asarray(mass.diagonal(), dtype=np.float64)


def laplacian_robust_mesh(points: F64, faces: I64) -> tuple[object, F64]:
    """robust-laplacian ``mesh_laplacian`` (intrinsic Delaunay cotangent Laplacian, barycentric mass)."""
    rl = _load("robust_laplacian")
    lap, mass = rl.mesh_laplacian(np.ascontiguousarray(points), np.ascontiguousarray(faces))  # type: ignore[attr-defined]
    return lap.tocsr(), np.asarray(mass.diagonal(), dtype=np.float64)


def laplacian_libigl_cotan(points: F64, faces: I64) -> tuple[object, F64]:
    """libigl ``cotmatrix`` (negative semi-definite, so ``S = -L``) with the Voronoi ``massmatrix``."""
    igl = _load("libigl")
    v, f = np.ascontiguousarray(points), np.ascontiguousarray(faces)
    lap = igl.cotmatrix(v, f)  # type: ignore[attr-defined]
    mass = igl.massmatrix(v, f, igl.MassMatrixType.MASSMATRIX_TYPE_VORONOI)  # type: ignore[attr-defined]
    return (-lap).tocsr(), np.asarray(mass.diagonal(), dtype=np.float64)


# ------------------------------------------------------------------------------ mean curvature flow


@dataclass
class MCFResult:
    """A mean-curvature-flow run.

    Attributes
    ----------
    times : (S + 1,) ndarray
        Times of the saved states, starting at 0.
    points : list of (N, 3) ndarray
        Positions at those times.
    step_seconds : (S,) ndarray
        Wall time of every step (matrix assembly + factorisation + solve).
    """

    times: F64
    points: list[F64] = field(repr=False)
    step_seconds: F64 = field(repr=False)


#: Solvers of the implicit MCF system: SuperLU (scipy's ``splu``/``spsolve``, the Python tutorials'
#: choice) and conjugate gradients on the symmetric positive definite ``M - Δt L``, warm-started from
#: the current positions (relative residual ``CG_RTOL``).
MCF_SOLVERS = ("splu", "cg")
CG_RTOL = 1e-10


def libigl_implicit_mcf(points: F64, faces: I64, dt: float, until: float, solver: str = "splu") -> MCFResult:
    """Linearly implicit MCF ``(M - Δt L) x⁺ = M x`` with L, M rebuilt every step (libigl + scipy).

    Parameters
    ----------
    points : (N, 3) ndarray
        Initial vertex positions.
    faces : (F, 3) ndarray of int
        Triangles (kept fixed).
    dt : float
        Time step.
    until : float
        End time; the number of steps is ``round(until / dt)``.
    solver : {"splu", "cg"}
        A sparse LU factorisation every step, or conjugate gradients per coordinate warm-started from
        the current positions (see ``MCF_SOLVERS``).

    Returns
    -------
    MCFResult
    """
    import time as _time

    from scipy.sparse.linalg import cg, splu

    if solver not in MCF_SOLVERS:
        raise ValueError(f"solver: expected one of {MCF_SOLVERS}, got {solver!r}")

    def solve(a, b: F64, x0: F64) -> F64:
        if solver == "splu":
            return splu(a.tocsc()).solve(b)
        a = a.tocsr()
        out = np.empty_like(b)
        for d in range(b.shape[1]):
            try:
                out[:, d], info = cg(a, b[:, d], x0=x0[:, d], rtol=CG_RTOL)
            except TypeError:  # scipy < 1.12 names it tol
                out[:, d], info = cg(a, b[:, d], x0=x0[:, d], tol=CG_RTOL)
            if info != 0:
                raise RuntimeError(f"conjugate gradients did not converge (info {info}) at dt = {dt}")
        return out

    igl = _load("libigl")
    f = np.ascontiguousarray(faces, dtype=np.int64)
    v = np.ascontiguousarray(points, dtype=np.float64)
    steps = int(round(until / dt))
    states, seconds = [v], np.empty(steps)
    for s in range(steps):
        start = _time.perf_counter()
        lap = igl.cotmatrix(v, f)  # type: ignore[attr-defined]
        mass = igl.massmatrix(v, f, igl.MassMatrixType.MASSMATRIX_TYPE_VORONOI)  # type: ignore[attr-defined]
        v = np.ascontiguousarray(solve(mass - dt * lap, mass @ v, v))
        seconds[s] = _time.perf_counter() - start
        states.append(v)
    return MCFResult(dt * np.arange(steps + 1), states, seconds)


# ---------------------------------------------------------------------------------------- tables

NORMALS: dict[str, tuple[str, Callable[[F64], F64]]] = {
    "Open3D estimate_normals (KNN 16)": ("open3d", normals_open3d),
    "CGAL jet_estimate_normals (k 16)": ("cgal", normals_cgal_jet),
    "CGAL pca_estimate_normals (k 16)": ("cgal", normals_cgal_pca),
    "point-cloud-utils normals (KNN 16)": ("pcu", normals_pcu),
}
CURVATURE: dict[str, tuple[str, Callable[[F64, I64], F64]]] = {
    "libigl principal_curvature (mesh, default radius 5)": ("libigl", mean_curvature_libigl_quadric),
    "libigl principal_curvature (mesh, radius 2)": ("libigl", mean_curvature_libigl_quadric_r2),
    "libigl cotan mean-curvature normal (mesh)": ("libigl", mean_curvature_libigl_cotan),
}
LAPLACIAN: dict[str, tuple[str, Callable[..., F64], bool]] = {
    # label: (peer, function, needs a mesh)
    "robust-laplacian point cloud (k 30)": ("robust_laplacian", laplacian_robust_cloud, False),
    "robust-laplacian mesh": ("robust_laplacian", laplacian_robust_mesh, True),
    "libigl cotmatrix/massmatrix (mesh)": ("libigl", laplacian_libigl_cotan, True),
}


def adapters(table: dict[str, tuple]) -> tuple[dict[str, tuple], list[str]]:
    """Split a task table into the entries whose peer loaded and notes for the skipped ones.

    Parameters
    ----------
    table : dict
        One of :data:`NORMALS`, :data:`CURVATURE`, :data:`LAPLACIAN`.

    Returns
    -------
    usable : dict
        The entries whose peer imported.
    notes : list of str
        ``"skipped <label>: <reason>"`` for the others.
    """
    usable, notes = {}, []
    for label, entry in table.items():
        if _load(entry[0]) is None:
            notes.append(f"skipped {label}: {_notes[entry[0]]}")
        else:
            usable[label] = entry
    return usable, notes
