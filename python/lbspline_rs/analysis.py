"""Measures of an evolving cloud and of a pattern on it, for studying runs.

Shape of a shrinking cloud (the ellipsoid under mean curvature flow, paper section 4.1):
:func:`extents` (extents along the principal axes) and :func:`extinction_time` (``t*`` from the
straight line that ``r²(t)`` follows once the cloud is nearly round, ``r² = 4 (t* - t)`` for the speed
``-(k1 + k2)``).

Patterns of a field (Turing patterns of :class:`lbspline_rs.fields.ReactionDiffusion`, paper section
4.4): :func:`harmonic_power` (power per spherical-harmonic degree, needs scipy),
:func:`pattern_degree` (the energy-weighted degree from the surface operators) and
:func:`energy_degree_at` (that degree on a sphere of another radius).

A baseline for static geometry: :func:`osculating_jet` (the quadratic jet on the k nearest
neighbours that CGAL's ``jet_estimate_normals`` fits, needs scipy), against which the real-cloud
tests and benchmarks measure ``estimate_geometry``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["extents", "extinction_time", "harmonic_power", "pattern_degree", "energy_degree_at", "osculating_jet"]

Array = NDArray[np.float64]


def extents(points: Array) -> Array:
    """Extents of the cloud along its principal axes, largest first."""
    q = points - points.mean(axis=0)
    axes = np.linalg.svd(q, full_matrices=False)[2]
    return np.ptp(q @ axes.T, axis=0)


def extinction_time(times: Array, r2: Array, ratio: Array, round_below: float = 1.3) -> float:
    """``t*`` from a straight-line fit of ``r²(t)`` over the stretch where max/min extent < ``round_below``.

    Parameters
    ----------
    times, r2, ratio : (T,) arrays
        Times, mean squared distances of the points to their centroid, and the ratio of the largest to
        the smallest of :func:`extents`. When fewer than three samples are round enough, the last fifth
        of the samples (at least three) is fitted.
    """
    late = ratio < round_below
    if late.sum() < 3:
        late = np.arange(len(times)) >= len(times) - max(3, len(times) // 5)
    slope, intercept = np.polyfit(times[late], r2[late], 1)
    return float(-intercept / slope)


def harmonic_power(points: Array, u: Array, area: Array, lmax: int = 20) -> tuple[Array, float]:
    """Power ``Σ_m c_lm²`` per degree l of ``u − mean`` in real spherical harmonics of the directions
    from the area centroid (area-weighted least squares).

    Returns
    -------
    power : (lmax + 1,) array
        Power of every degree ``0 ... lmax``.
    beyond : float
        Relative area-weighted rms of the part of ``u − mean`` beyond ``lmax`` (grid-scale noise if any).
    """
    try:
        from scipy.special import sph_harm_y
    except ImportError as e:  # pragma: no cover - scipy is an optional dependency
        raise ImportError("lbspline_rs.analysis.harmonic_power needs scipy >= 1.15 (pip install scipy)") from e

    c = (area[:, None] * points).sum(axis=0) / area.sum()
    d = points - c
    d /= np.linalg.norm(d, axis=1)[:, None]
    theta, phi = np.arccos(np.clip(d[:, 2], -1, 1)), np.arctan2(d[:, 1], d[:, 0])
    cols, deg = [], []
    for l in range(lmax + 1):
        for m in range(-l, l + 1):
            y = sph_harm_y(l, abs(m), theta, phi)
            cols.append(y.real if m == 0 else np.sqrt(2) * (y.real if m > 0 else y.imag))
            deg.append(l)
    w = np.sqrt(area)
    v = u - (area * u).sum() / area.sum()
    basis = np.array(cols).T
    coef, *_ = np.linalg.lstsq(basis * w[:, None], v * w, rcond=None)
    deg_arr = np.array(deg)
    rest = v - basis @ coef  # the part beyond lmax (grid-scale noise if any)
    power = np.array([float(np.sum(coef[deg_arr == l] ** 2)) for l in range(lmax + 1)])
    return power, float(np.sqrt((area * rest**2).sum() / (area * v**2).sum()))


def pattern_degree(ops: Any, u: Array) -> float:
    """l with ``l (l + 1) = -∫u'Δu' / ∫u'²``, ``u' = u - mean`` (energy-weighted degree of the pattern).

    ``ops`` is the :class:`~lbspline_rs.SurfaceOperators` of the surface that ``u`` lives on.
    """
    v = u - ops.integrate(u) / ops.area.sum()
    q = -ops.integrate(v * ops.lap(v)) / ops.integrate(v * v)
    return float((-1 + np.sqrt(1 + 4 * max(q, 0.0))) / 2)


def energy_degree_at(l_unit: float, radius: float) -> float:
    """The degree l with ``l (l + 1) = q R²``, from :func:`pattern_degree`'s l (which solves ``l (l + 1) = q``)."""
    q = l_unit * (l_unit + 1) * radius**2
    return float((-1 + np.sqrt(1 + 4 * q)) / 2)


def osculating_jet(points: Array, k: int) -> tuple[Array, Array]:
    """Unit normals (unoriented) and mean curvature of the quadratic osculating jet of every point:
    the PCA frame of its ``k`` nearest neighbours and the least-squares height quadric over it, as
    CGAL's ``jet_estimate_normals`` (degree 2) computes them. Needs scipy."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(points).query(points, k=k)
    nb = points[idx]
    d = nb - nb.mean(axis=1, keepdims=True)
    _, v = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))
    e1, e2, e3 = v[:, :, 2], v[:, :, 1], v[:, :, 0]
    rel = nb - points[:, None, :]
    x, y, z = (np.einsum("nki,ni->nk", rel, e) for e in (e1, e2, e3))
    a = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)
    c = np.linalg.solve(np.einsum("nki,nkj->nij", a, a), np.einsum("nki,nk->ni", a, z)[..., None])[..., 0]
    zx, zy, zxx, zxy, zyy = c[:, 1], c[:, 2], 2 * c[:, 3], c[:, 4], 2 * c[:, 5]
    n = e3 - zx[:, None] * e1 - zy[:, None] * e2
    g = 1 + zx**2 + zy**2
    h = ((1 + zy**2) * zxx - 2 * zx * zy * zxy + (1 + zx**2) * zyy) / (2 * g**1.5)
    return n / np.linalg.norm(n, axis=1, keepdims=True), h
