"""Quasi-uniform samples of closed surfaces with their exact geometry (tests, examples, users).

Every function returns a :class:`Shape` with ``points (n, 3)``, outward unit ``normals (n, 3)``,
``mean_curvature (n,)`` (``H = (k1 + k2) / 2``, positive on a sphere), ``gaussian_curvature (n,)``,
``principal_curvatures (n, 2)`` (``k1 >= k2``) and ``principal_directions (n, 2, 3)``.

Sampling: a Fibonacci lattice ``((i + 1/2)/n, frac(i * golden))`` in the unit square, carried onto
the surface by the inverse CDF of its area element, so the points are equally spaced by area to
within the lattice's regularity (exactly the classic Fibonacci sphere for the sphere).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._validate import as_float_array, as_points

__all__ = ["Shape", "sphere", "ellipsoid", "torus", "torus_faces"]

Array = NDArray[np.float64]
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


class Shape(NamedTuple):
    points: Array
    normals: Array
    mean_curvature: Array
    gaussian_curvature: Array
    principal_curvatures: Array
    principal_directions: Array


def _count(n: object) -> int:
    try:
        out = int(n)  # type: ignore[call-overload]
    except (TypeError, ValueError):
        raise ValueError(f"n: expected an integer, got {n!r}") from None
    if out != n or out < 1:
        raise ValueError(f"n: must be a positive integer, got {n!r}")
    return out


def _positive(x: object, name: str) -> float:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a real number, got {x!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{name}: must be positive and finite, got {x!r}")
    return v


def _lattice(n: int) -> tuple[Array, Array]:
    i = np.arange(n, dtype=np.float64)
    return (i + 0.5) / n, np.mod(i * _GOLDEN, 1.0)


def _tangent_pair(normals: Array) -> Array:
    """Any orthonormal tangent pair (directions at umbilics)."""
    a = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(normals, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(normals, t1)
    return np.ascontiguousarray(np.stack([t1, t2], axis=1))


def sphere(n: int, r: float = 1.0, center: object = (0.0, 0.0, 0.0)) -> Shape:
    """Fibonacci sphere of ``n`` points, radius ``r`` around ``center``: ``H = 1/r``, ``K = 1/r^2``."""
    n = _count(n)
    r = _positive(r, "r")
    c = as_float_array(center, "center", ndim=1)
    if c.shape != (3,):
        raise ValueError(f"center: expected 3 coordinates, got shape {c.shape}")
    s, t = _lattice(n)
    z = 1.0 - 2.0 * s
    rho = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = 2.0 * np.pi * t
    normals = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
    points = c + r * normals
    k = np.full(n, 1.0 / r)
    return Shape(
        np.ascontiguousarray(points),
        np.ascontiguousarray(normals),
        k.copy(),
        k * k,
        np.stack([k, k], axis=1),
        _tangent_pair(normals),
    )


def _inverse_cdf(grid: Array, density: Array, q: Array) -> Array:
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(grid))])
    cdf /= cdf[-1]
    return np.interp(q, cdf, grid)


def _implicit_geometry(points: Array, grad: Array, hess: Array) -> tuple[Array, ...]:
    """Outward normal and curvatures of ``F = 0`` from ``grad F`` (outward) and ``Hess F``."""
    g = np.linalg.norm(grad, axis=1)
    normals = grad / g[:, None]
    proj = np.eye(3)[None] - normals[:, :, None] * normals[:, None, :]
    shape_op = proj @ hess @ proj / g[:, None, None]
    w, v = np.linalg.eigh(shape_op)  # ascending; the normal's eigenvalue is 0
    # Drop the eigenvector closest to the normal.
    along = np.abs(np.einsum("nij,ni->nj", v, normals))
    drop = np.argmax(along, axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[drop]
    kk = np.take_along_axis(w, keep, axis=1)
    dirs = np.take_along_axis(v, keep[:, None, :], axis=2)  # (n, 3, 2)
    order = np.argsort(-kk, axis=1)
    kk = np.take_along_axis(kk, order, axis=1)
    dirs = np.take_along_axis(dirs, order[:, None, :], axis=2).transpose(0, 2, 1)
    mean = 0.5 * (kk[:, 0] + kk[:, 1])
    gauss = kk[:, 0] * kk[:, 1]
    return normals, mean, gauss, kk, np.ascontiguousarray(dirs)


#: The trapezoidal rule: ``numpy.trapezoid`` (numpy >= 2.0), ``numpy.trapz`` before (removed in 2.4),
#: looked up by name so that neither numpy's stubs nor its deprecation warning see the other one.
_trapezoid: Callable[..., NDArray[np.float64]] = next(
    getattr(np, name) for name in ("trapezoid", "trapz") if hasattr(np, name)
)


def ellipsoid(n: int, a: float, b: float, c: float) -> Shape:
    """``x^2/a^2 + y^2/b^2 + z^2/c^2 = 1``, sampled roughly uniformly by area."""
    n = _count(n)
    a, b, c = _positive(a, "a"), _positive(b, "b"), _positive(c, "c")
    s, t = _lattice(n)
    # X(z, phi) = (a rho cos phi, b rho sin phi, c z), rho = sqrt(1 - z^2): tabulated area element.
    zg = np.linspace(-1.0, 1.0, 1025)
    pg = np.linspace(0.0, 2.0 * np.pi, 1025)
    Z, P = np.meshgrid(zg, pg, indexing="ij")
    # |X_z x X_phi| = sqrt(c^2 rho^2 (b^2 cos^2 phi + a^2 sin^2 phi) + a^2 b^2 z^2)
    rho2 = 1.0 - Z * Z
    dA = np.sqrt(c * c * rho2 * ((b * np.cos(P)) ** 2 + (a * np.sin(P)) ** 2) + (a * b * Z) ** 2)
    marg = _trapezoid(dA, pg, axis=1)
    z = _inverse_cdf(zg, marg, s)
    # Conditional in phi at the nearest tabulated row pair (linear blend of the two CDFs).
    pos = np.clip(np.searchsorted(zg, z) - 1, 0, len(zg) - 2)
    phi = np.empty(n)
    for row in np.unique(pos):
        sel = pos == row
        dens = 0.5 * (dA[row] + dA[row + 1])
        phi[sel] = _inverse_cdf(pg, dens, t[sel])
    rho = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    points = np.stack([a * rho * np.cos(phi), b * rho * np.sin(phi), c * z], axis=1)
    h = np.array([2.0 / a**2, 2.0 / b**2, 2.0 / c**2])
    grad = points * h
    hess = np.broadcast_to(np.diag(h), (n, 3, 3))
    normals, mean, gauss, kk, dirs = _implicit_geometry(points, grad, hess)
    return Shape(np.ascontiguousarray(points), normals, mean, gauss, kk, dirs)


def torus(n: int, R: float, r: float) -> Shape:
    """Torus with tube radius ``r < R`` around the z axis, sampled uniformly by area."""
    n = _count(n)
    R, r = _positive(R, "R"), _positive(r, "r")
    if not r < R:
        raise ValueError(f"r: the tube radius must be below R = {R}, got {r}")
    s, t = _lattice(n)
    # dA = r (R + r cos v) du dv: v by inverse CDF of (R v + r sin v) / (2 pi R), u uniform.
    q = 2.0 * np.pi * R * s
    v = q / R
    for _ in range(50):
        v -= (R * v + r * np.sin(v) - q) / (R + r * np.cos(v))
    u = 2.0 * np.pi * t
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    points = np.stack([(R + r * cv) * cu, (R + r * cv) * su, r * sv], axis=1)
    normals = np.stack([cv * cu, cv * su, sv], axis=1)
    k_mer = np.full(n, 1.0 / r)  # along the meridian (around the tube)
    k_par = cv / (R + r * cv)  # along the parallel
    d_mer = np.stack([-sv * cu, -sv * su, cv], axis=1)
    d_par = np.stack([-su, cu, np.zeros(n)], axis=1)
    kk = np.stack([k_mer, k_par], axis=1)  # 1/r >= cos v / (R + r cos v) always
    dirs = np.stack([d_mer, d_par], axis=1)
    return Shape(
        np.ascontiguousarray(points),
        np.ascontiguousarray(normals),
        0.5 * (k_mer + k_par),
        k_mer * k_par,
        kk,
        np.ascontiguousarray(dirs),
    )


def torus_faces(points: Any, R: float, r: float) -> NDArray[np.int64]:
    """Triangles through *given* points of the torus ``(sqrt(x² + y²) - R)² + z² = r²``, oriented outward.

    A periodic Delaunay triangulation of the points' angles: ``(phi, theta)`` (around the axis, around
    the tube) are scaled by the radii ``(R, r)`` so that the parameter plane is roughly isometric,
    tiled 3 × 3 for periodicity and triangulated (scipy/Qhull); a triangle is kept once, by the copy
    whose centroid lies in the central tile. It gives mesh-based methods a mesh of exactly the cloud
    that the point-based ones get (the peer comparisons, ``benchmarks/compare_peers.py``). Needs scipy.

    Returns
    -------
    (F, 3) ndarray of int64
    """
    try:
        from scipy.spatial import Delaunay
    except ImportError as e:  # pragma: no cover - scipy is an optional dependency
        raise ImportError("lbspline_rs.shapes.torus_faces needs scipy (pip install scipy)") from e

    points = as_points(points, "points", min_points=3)
    R, r = _positive(R, "R"), _positive(r, "r")
    phi = np.arctan2(points[:, 1], points[:, 0]) % (2 * np.pi)
    theta = np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1]) - R) % (2 * np.pi)
    n = len(points)
    lu, lv = 2 * np.pi * R, 2 * np.pi * r
    uv = np.column_stack([phi * R, theta * r])
    tiles = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
    tiled = np.concatenate([uv + [a * lu, b * lv] for a, b in tiles])
    simp = Delaunay(tiled).simplices
    # Keep a triangle when its centroid lies in the central tile (each periodic triangle once).
    c = tiled[simp].mean(axis=1)
    keep = (c[:, 0] >= 0) & (c[:, 0] < lu) & (c[:, 1] >= 0) & (c[:, 1] < lv)
    faces = (simp[keep] % n).astype(np.int64)
    # Outward: flip every face whose geometric normal disagrees with the torus normals at its vertices.
    ring = np.hypot(points[:, 0], points[:, 1])
    normals = np.column_stack(
        [(ring - R) / r * points[:, 0] / ring, (ring - R) / r * points[:, 1] / ring, points[:, 2] / r]
    )
    v0, v1, v2 = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    flip = (np.cross(v1 - v0, v2 - v0) * normals[faces].sum(axis=1)).sum(axis=1) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return faces
