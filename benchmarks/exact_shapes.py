"""Sample clouds with exact geometry for the peer benchmarks: sphere, ellipsoid (2, 1, 1.5), torus (1, 0.3).

Every sampler returns an :class:`ExactShape` with the points, the exact outward unit normals, the mean
curvature ``H = (k1 + k2) / 2`` (positive on a sphere with outward normals), the Gaussian curvature and,
where a natural one exists, a triangle mesh on exactly those points (outward-oriented faces).

The samples are quasi-uniform by area and deterministic (no random numbers):

- sphere: the Fibonacci lattice (``z`` uniform, longitude advanced by the golden angle);
- ellipsoid: an oversampled Fibonacci sphere mapped onto the ellipsoid and thinned with a
  low-discrepancy sequence so that the kept density is uniform by area (the map from the unit sphere
  ``u -> (a u_x, b u_y, c u_z)`` stretches area by ``J(u) = a b c |(u_x/a, u_y/b, u_z/c)|``), then
  evened out by a few steps of neighbour repulsion projected back onto the surface;
- torus: a structured grid, longitude uniform and tube angle spaced by the area distribution
  ``(R theta + r sin theta) / (2 pi R)``, so every point carries the same area; the grid also gives the
  structured mesh used by mesh-based peers.
"""

from __future__ import annotations

from dataclasses import dataclass

import lbspline_rs as lb
import numpy as np
from numpy.typing import NDArray

__all__ = ["ExactShape", "fibonacci_sphere", "ellipsoid", "torus", "hull_faces", "angle_errors_deg", "relative_errors"]

GOLDEN = (1.0 + 5.0**0.5) / 2.0
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ExactShape:
    """A sampled surface with its exact geometry.

    Attributes
    ----------
    name : str
        Short label, e.g. ``"sphere"``.
    points, normals : (N, 3) ndarray
        Samples and exact outward unit normals.
    mean_curvature, gaussian_curvature : (N,) ndarray
        Exact ``H = (k1 + k2) / 2`` and ``K = k1 k2``.
    faces : (F, 3) ndarray of int64 or None
        An outward-oriented triangle mesh on the points when the shape provides one (torus grid).
    """

    name: str
    points: F64
    normals: F64
    mean_curvature: F64
    gaussian_curvature: F64
    faces: NDArray[np.int64] | None = None

    @property
    def n(self) -> int:
        """Number of points."""
        return int(self.points.shape[0])


def _fibonacci_directions(n: int) -> F64:
    i = np.arange(n, dtype=np.float64)
    z = 1.0 - (2.0 * i + 1.0) / n
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = 2.0 * np.pi * i / GOLDEN**2  # golden angle
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def fibonacci_sphere(n: int, radius: float = 1.0) -> ExactShape:
    """``n`` points of the Fibonacci lattice on the sphere of the given radius.

    Parameters
    ----------
    n : int
        Number of points.
    radius : float, optional
        Sphere radius; ``H = 1 / radius``, ``K = 1 / radius**2``.

    Returns
    -------
    ExactShape
    """
    u = _fibonacci_directions(n)
    return ExactShape("sphere", radius * u, u.copy(), np.full(n, 1.0 / radius), np.full(n, radius**-2.0))


def _ellipsoid_geometry(p: F64, a: float, b: float, c: float) -> tuple[F64, F64, F64]:
    """Outward normal, H = (k1 + k2)/2 and K at points on x²/a² + y²/b² + z²/c² = 1."""
    axes2 = np.array([a * a, b * b, c * c])
    grad = p / axes2
    h = np.linalg.norm(grad, axis=1)
    normals = grad / h[:, None]
    abc2 = (a * b * c) ** 2
    gauss = 1.0 / (abc2 * h**4)
    mean = (axes2.sum() - (p * p).sum(axis=1)) / (2.0 * abc2 * h**3)
    return normals, mean, gauss


def _relax_on_ellipsoid(p: F64, axes: F64, iterations: int = 40, k: int = 6) -> F64:
    """Even out the spacing by short-range repulsion between neighbours, projecting back each time."""
    from scipy.spatial import cKDTree

    for _ in range(iterations):
        dist, idx = cKDTree(p).query(p, k + 1)
        h = dist[:, 1:].mean()
        diff = p[:, None, :] - p[idx[:, 1:]]
        d = np.maximum(dist[:, 1:, None], 1e-12 * h)
        push = (diff / d * np.clip(1.0 - d / (1.2 * h), 0.0, None)).sum(axis=1)
        p = p + 0.15 * h * push
        q = p / axes
        p = q / np.linalg.norm(q, axis=1, keepdims=True) * axes  # back onto the ellipsoid
    return p


def ellipsoid(n: int, a: float = 2.0, b: float = 1.0, c: float = 1.5) -> ExactShape:
    """``n`` points quasi-uniform by area on the ellipsoid with semi-axes ``a, b, c``.

    Parameters
    ----------
    n : int
        Number of points (exactly).
    a, b, c : float, optional
        Semi-axes along x, y, z.

    Returns
    -------
    ExactShape
    """
    axes = np.array([a, b, c], dtype=np.float64)
    m = int(np.ceil(n * max(axes) ** 2 / min(axes) ** 2 * 1.5)) + 16
    u = _fibonacci_directions(m)
    stretch = np.prod(axes) * np.linalg.norm(u / axes, axis=1)
    accept = stretch / stretch.max()  # keep probability proportional to the area stretch
    threshold = np.modf(np.arange(m) * (GOLDEN - 1.0) * np.sqrt(2.0))[0]  # low-discrepancy in [0, 1)
    order = np.argsort(threshold / accept, kind="stable")[:n]
    p = _relax_on_ellipsoid(u[np.sort(order)] * axes, axes)
    normals, mean, gauss = _ellipsoid_geometry(p, a, b, c)
    return ExactShape("ellipsoid", p, normals, mean, gauss)


def _torus_theta(s: F64, R: float, r: float) -> F64:
    """Invert the tube-angle area distribution (R θ + r sin θ) / (2π R) = s by Newton's method."""
    target = 2.0 * np.pi * R * s
    theta = 2.0 * np.pi * s
    for _ in range(50):
        step = (R * theta + r * np.sin(theta) - target) / (R + r * np.cos(theta))
        theta -= step
        if np.abs(step).max() < 1e-15:
            break
    return theta


def torus(n: int, R: float = 1.0, r: float = 0.3) -> ExactShape:
    """About ``n`` points on a structured, equal-area grid of the torus, with its triangle mesh.

    Parameters
    ----------
    n : int
        Target number of points; the grid has ``n_theta * n_phi`` points with ``n_phi / n_theta`` close
        to ``R / r``, so the count is within a few per cent of ``n``.
    R, r : float, optional
        Centre-line radius and tube radius (``R > r > 0``).

    Returns
    -------
    ExactShape
        ``faces`` holds the periodic grid split into outward-oriented triangles.
    """
    n_theta = max(3, int(round(np.sqrt(n * r / R))))
    n_phi = max(3, int(round(n / n_theta)))
    theta = _torus_theta((np.arange(n_theta) + 0.5) / n_theta, R, r)
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    th, ph = th.ravel(), ph.ravel()
    ring = R + r * np.cos(th)
    points = np.column_stack([ring * np.cos(ph), ring * np.sin(ph), r * np.sin(th)])
    normals = np.column_stack([np.cos(th) * np.cos(ph), np.cos(th) * np.sin(ph), np.sin(th)])
    k1, k2 = np.full(th.shape, 1.0 / r), np.cos(th) / ring
    i, j = np.meshgrid(np.arange(n_theta), np.arange(n_phi), indexing="ij")
    a, b = i * n_phi + j, i * n_phi + (j + 1) % n_phi
    c, d = ((i + 1) % n_theta) * n_phi + (j + 1) % n_phi, ((i + 1) % n_theta) * n_phi + j
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    faces = _orient_outward(points, normals, faces.astype(np.int64))
    return ExactShape("torus", points, normals, 0.5 * (k1 + k2), k1 * k2, faces)


def _orient_outward(points: F64, normals: F64, faces: NDArray[np.int64]) -> NDArray[np.int64]:
    """Flip every face whose geometric normal disagrees with the given vertex normals."""
    v0, v1, v2 = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    face_normal = np.cross(v1 - v0, v2 - v0)
    flip = (face_normal * normals[faces].sum(axis=1)).sum(axis=1) < 0
    faces = faces.copy()
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return faces


def hull_faces(points: F64) -> NDArray[np.int64]:
    """Triangles of the convex hull of ``points`` (scipy/Qhull), oriented outward.

    Every input point must be a hull vertex (true for samples of a strictly convex surface).

    Parameters
    ----------
    points : (N, 3) ndarray

    Returns
    -------
    (F, 3) ndarray of int64
    """
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    if len(hull.vertices) != len(points):
        raise ValueError(f"points: {len(points) - len(hull.vertices)} points are not on the convex hull")
    faces = hull.simplices.astype(np.int64)
    outward = hull.equations[:, :3]  # Qhull's outward facet normals
    v0, v1, v2 = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    flip = (np.cross(v1 - v0, v2 - v0) * outward).sum(axis=1) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return faces


def angle_errors_deg(estimated: F64, exact: F64) -> F64:
    """Unoriented angle in degrees between estimated and exact normals, per point."""
    est = estimated / np.linalg.norm(estimated, axis=1, keepdims=True)
    cos = np.abs((est * exact).sum(axis=1))
    return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))


def relative_errors(estimated: F64, exact: F64) -> F64:
    """``|estimated - exact| / |exact|`` per point (H is bounded away from zero on all three shapes)."""
    return np.abs(estimated - exact) / np.abs(exact)


def torus_param_faces(points: F64, R: float = 1.0, r: float = 0.3) -> NDArray[np.int64]:
    """Triangles of the torus through *given* points (outward): :func:`lbspline_rs.shapes.torus_faces`.

    Used to give mesh-based peers a mesh of exactly the cloud the others get.
    """
    return lb.shapes.torus_faces(points, R, r)
