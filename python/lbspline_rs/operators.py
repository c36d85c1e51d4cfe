"""Surface operators on a point cloud from its B-spline patches (issue 5).

:func:`surface_operators` returns the Laplace–Beltrami matrix, the surface gradient and
divergence as ``scipy.sparse`` CSR matrices and per-point area weights, for a cloud or for an
:class:`~lbspline_rs.Evolver`'s current state. A patch fit is linear in the data, so at each point
the derivatives of a field's fit are fixed combinations of the field's values at the patch's points;
the operators combine them with the patch metric:
``Δ_Γ f = (1/√g) ∂_i(√g g^{ij} ∂_j f)`` and ``∇_Γ f = g^{ij} ∂_j f S_i`` in patch parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._validate import as_float_array, as_points
from ._validate import integer_at_least as _int
from ._validate import positive_number as _positive
from .geometry import estimate_geometry

__all__ = ["SurfaceOperators", "surface_operators"]

Array = NDArray[np.float64]
#: The public defaults, from the Rust option structs (``Options::flow()`` and
#: ``OperatorOptions::default()``; docs/architecture.md, Defaults).
DEFAULTS: dict[str, Any] = _core.defaults()["surface_operators"]


def _sparse() -> Any:
    try:
        import scipy.sparse as sp
    except ImportError as e:  # pragma: no cover - scipy is a dependency of the operators
        raise ImportError("lbspline_rs.surface_operators needs scipy (pip install scipy)") from e
    return sp


@dataclass(frozen=True)
class SurfaceOperators:
    """Sparse surface operators of one state of a cloud of ``N`` points.

    Attributes
    ----------
    laplacian : scipy.sparse.csr_matrix, (N, N)
        Laplace–Beltrami ``Δ_Γ`` (negative semi-definite in spirit: constants are in its kernel,
        eigenvalues ``-l(l+1)`` on the unit sphere). Not symmetric.
    gradient : scipy.sparse.csr_matrix, (3N, N)
        Surface gradient, component-major: rows ``d*N + i`` hold component ``d`` at point ``i``.
        :meth:`grad` returns ``(N, 3)`` arrays.
    divergence : scipy.sparse.csr_matrix, (N, 3N)
        Surface divergence ``∇_Γ · V = Σ_d (∇_Γ V_d)_d`` acting on component-major vectors
        ``V.T.ravel()``; :meth:`div` takes ``(N, 3)`` arrays. For a normal field ``φ n`` it gives
        ``φ (k1 + k2)`` (outward ``n``).
    area : ndarray, (N,)
        Area weights: ``∫_Γ f dA ≈ area @ f`` (exact for the fitted fields; a partition of unity over
        the patches, Gauss–Legendre quadrature in each).
    n_patches : int
    """

    laplacian: Any
    gradient: Any
    divergence: Any
    area: Array
    n_patches: int

    @property
    def n_points(self) -> int:
        """Number of points the operators act on."""
        return int(self.area.shape[0])

    def grad(self, f: Any) -> Array:
        """Surface gradient of a field ``f (N,)`` as an ``(N, 3)`` array."""
        f = self._field(f, "f")
        return np.ascontiguousarray((self.gradient @ f).reshape(3, -1).T)

    def div(self, v: Any) -> Array:
        """Surface divergence of a vector field ``v (N, 3)``."""
        v = as_float_array(v, "v", ndim=2)
        if v.shape != (self.n_points, 3):
            raise ValueError(f"v: expected shape ({self.n_points}, 3), got {v.shape}")
        return np.asarray(self.divergence @ v.T.ravel())

    def lap(self, f: Any) -> Array:
        """Laplace–Beltrami of a field ``f (N,)``."""
        return np.asarray(self.laplacian @ self._field(f, "f"))

    def integrate(self, f: Any) -> float:
        """``∫_Γ f dA`` by the area weights."""
        return float(self.area @ self._field(f, "f"))

    def _field(self, f: Any, name: str) -> Array:
        f = as_float_array(f, name, ndim=1)
        if f.shape != (self.n_points,):
            raise ValueError(f"{name}: expected shape ({self.n_points},), got {f.shape}")
        return f


def evolver_options(evaluate: str, sigma: float | None, area_cells: int, stabilize: bool) -> dict[str, Any]:
    """The checked keywords of ``_core.evolver_surface_operators`` (for :meth:`Evolver.surface_operators`).

    ``sigma=None`` means no recentred weights, as for a cloud: every point's rows come from its core
    patch's own fit (``evaluate="patch"``)."""
    _check_evaluate(evaluate)
    area_cells = _int(area_cells, "area_cells", 1)
    stabilize = _flag(stabilize, "stabilize")
    if sigma is None:
        return {"evaluate": "patch", "sigma": DEFAULTS["sigma"], "area_cells": area_cells, "stabilize": stabilize}
    return {"evaluate": evaluate, "sigma": _positive(sigma, "sigma"), "area_cells": area_cells, "stabilize": stabilize}


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name}: expected True or False, got {value!r}")
    return bool(value)


def _check_evaluate(evaluate: str) -> None:
    if evaluate not in ("patch", "point"):
        raise ValueError(f"evaluate: expected 'patch' or 'point', got {evaluate!r}")


def from_core(raw: dict[str, Any], n: int) -> SurfaceOperators:
    """The :class:`SurfaceOperators` of the dict that ``_core.surface_operators`` and
    ``_core.evolver_surface_operators`` return for ``n`` points."""
    sp = _sparse()

    def csr(t: tuple[Array, Array, Array]) -> Any:
        return sp.csr_matrix(t, shape=(n, n))

    gx, gy, gz = (csr(t) for t in raw["gradient"])
    gradient = sp.vstack([gx, gy, gz], format="csr")
    divergence = sp.hstack([gx, gy, gz], format="csr")
    return SurfaceOperators(
        laplacian=csr(raw["laplacian"]),
        gradient=gradient,
        divergence=divergence,
        area=raw["area"],
        n_patches=int(raw["n_patches"]),
    )


def surface_operators(
    points_or_evolver: Any,
    *,
    core_size: int = DEFAULTS["core_size"],
    overlap: int = DEFAULTS["overlap"],
    degree: int = DEFAULTS["degree"],
    n_ctrl: int | None = None,
    sigma: float | None = DEFAULTS["sigma"],
    evaluate: str = DEFAULTS["evaluate"],
    area_cells: int = DEFAULTS["area_cells"],
    stabilize: bool = DEFAULTS["stabilize"],
    n_threads: int | None = None,
) -> SurfaceOperators:
    """Laplace–Beltrami, gradient, divergence and area weights of a cloud or an Evolver's state.

    Parameters
    ----------
    points_or_evolver : (N, 3) array_like or lbspline_rs.Evolver
        A cloud sampled from a smooth surface, or an Evolver: then this is
        :meth:`Evolver.surface_operators` (its current patches and control nets are used as they are;
        the patch options below are the Evolver's and are ignored, except ``evaluate``, ``sigma`` for
        ``evaluate="point"`` and ``area_cells``).
    core_size, overlap, degree, n_ctrl, sigma :
        Patches as :class:`~lbspline_rs.Evolver` builds them: cores of ``core_size`` points plus
        ``overlap`` neighbours, Gaussian-weighted (width ``sigma`` times the patch radius; ``None``
        for unweighted fits evaluated patch by patch, and for an Evolver no recentred weights:
        ``evaluate="patch"``) least-squares B-spline fits of degree ``degree`` with ``n_ctrl`` control
        points per direction (default ``degree + 1``). The defaults are the Evolver's, whose
        weighted fits keep the spectrum clean (no growing mode of ``Δ_Γ``).
    evaluate : {"point", "patch"}
        ``"point"`` (default): one fit per point with the Gaussian weights recentred on it
        (``sigma`` wide), on its core patch's points and parameters. ``"patch"``: each point's rows
        come from its core patch's own fit (weights around the patch centre). "point" is the more
        accurate on the unit sphere; both keep the spectrum of ``Δ_Γ`` clean on evenly sampled
        spheres, but on a jittered sphere only "point" does ("patch" has a growing mode). Figures:
        BENCHMARKS.md, "Figures behind the defaults and docstrings", "surface_operators".
    area_cells : int
        Quadrature cells per parameter direction of a patch for the area weights (6 × 6 Gauss
        points each).
    stabilize : bool
        Stabilise the Laplacian (default): an hourglass penalty on what a point's own fit cannot
        follow (``O(h^{p+1})`` for smooth fields, so the order is kept), then the rows of poor fits
        (negative off-diagonal weights outweighing the diagonal: a patch across a thin part, an
        uneven or coarse sampling) blended towards positive-weight stencils. Together they keep
        the spectrum free of growing modes on uneven and real samplings. ``False``: every row as
        fitted. Figures: BENCHMARKS.md, "Stable operators (issue 19)".
    n_threads : int, optional
        Threads of a private pool for a cloud (an Evolver uses its own ``n_threads``); results are
        identical for any value.

    Returns
    -------
    SurfaceOperators
    """
    # An Evolver (anything with this method; this module does not import the Evolver's) builds its own.
    if callable(getattr(points_or_evolver, "surface_operators", None)):
        return points_or_evolver.surface_operators(
            evaluate=evaluate, sigma=sigma, area_cells=area_cells, stabilize=stabilize
        )
    _check_evaluate(evaluate)
    area_cells = _int(area_cells, "area_cells", 1)
    stabilize = _flag(stabilize, "stabilize")
    pts = as_points(points_or_evolver, "points_or_evolver", min_points=4)
    core_size = _int(core_size, "core_size", 1)
    overlap = _int(overlap, "overlap", 0)
    degree = _int(degree, "degree", 1)
    n_ctrl = degree + 1 if n_ctrl is None else _int(n_ctrl, "n_ctrl", degree + 1)
    sig = None if sigma is None else _positive(sigma, "sigma")
    if n_threads is not None:
        n_threads = _int(n_threads, "n_threads", 1)
    # Oriented normals keep the patches on one sheet across thin parts; on smooth, well-sampled
    # clouds the patches are the same (docs/architecture.md, One-sheet patches).
    normals = estimate_geometry(pts, n_threads=n_threads).normals
    raw = _core.surface_operators(
        pts,
        core_size,
        overlap,
        degree,
        n_ctrl,
        sig,
        evaluate=evaluate,
        area_cells=area_cells,
        stabilize=stabilize,
        n_threads=n_threads,
        normals=normals,
    )
    return from_core(raw, pts.shape[0])
