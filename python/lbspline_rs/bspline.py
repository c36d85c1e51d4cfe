"""B-spline layer: knot vectors, Cox–de Boor basis and derivatives, Greville abscissae, curves,
tensor-product surfaces, design matrices and knot insertion (paper sections 2.2 and 3.4).

Names follow :mod:`scipy.interpolate`: knots ``t``, coefficients ``c``, degree ``k``. A knot vector
of length ``n + k + 1`` carries ``n`` basis functions on the base interval ``[t[k], t[n]]``. All heavy
work runs in Rust with the GIL released and rayon across parameters.
"""

from __future__ import annotations

import operator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._validate import as_float_array, as_parameters

__all__ = [
    "open_uniform_knots",
    "periodic_knots",
    "validate_knots",
    "find_span",
    "basis",
    "design_matrix",
    "greville",
    "evaluate",
    "insert_knot",
    "surface_design_matrix",
    "BSplineSurface",
    "DERIVATIVE_NAMES",
]

#: Names of the terms returned by :meth:`BSplineSurface.derivatives` for ``order=2``, in order.
DERIVATIVE_NAMES = ("S", "S_u", "S_v", "S_uu", "S_uv", "S_vv")

Array = NDArray[np.float64]


def _int(value: Any, name: str, low: int = 0, high: int | None = None) -> int:
    try:
        out = operator.index(value)
    except TypeError:
        raise ValueError(f"{name}: expected an integer, got {value!r}") from None
    if out < low or (high is not None and out > high):
        rng = f"{low}..{high}" if high is not None else f">= {low}"
        raise ValueError(f"{name}: must be {rng}, got {out}")
    return out


def _degree(k: Any, name: str = "k") -> int:
    return _int(k, name, 0, 10)


def _knots(t: Any, name: str = "t") -> Array:
    return as_float_array(t, name, ndim=1)


def _scalar(value: Any, name: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a real number, got {value!r}") from None
    if not np.isfinite(out):
        raise ValueError(f"{name}: must be finite, got {out}")
    return out


def open_uniform_knots(n: int, k: int, a: float = 0.0, b: float = 1.0) -> Array:
    """Open uniform (clamped) knot vector.

    Parameters
    ----------
    n : int
        Number of coefficients (basis functions), ``n >= k + 1``.
    k : int
        Degree, 0–10.
    a, b : float
        Base interval, ``a < b``.

    Returns
    -------
    t : ndarray, shape (n + k + 1,)
        ``k + 1`` copies of ``a``, ``n - k - 1`` equally spaced interior knots, ``k + 1`` copies of ``b``.
    """
    return _core.open_uniform_knots(_int(n, "n", 1), _degree(k), _scalar(a, "a"), _scalar(b, "b"))


def periodic_knots(n: int, k: int, a: float = 0.0, b: float = 1.0) -> Array:
    """Uniform periodic knot vector with base interval ``[a, b]``.

    Equally spaced knots ``t_i = a + (i - k) h``, ``h = (b - a) / (n - k)``; they satisfy the paper's
    periodicity relation ``t_{n+j} = t_{n+j-1} + (t_j - t_{j-1})``.

    Returns
    -------
    t : ndarray, shape (n + k + 1,)
    """
    return _core.periodic_knots(_int(n, "n", 1), _degree(k), _scalar(a, "a"), _scalar(b, "b"))


def validate_knots(t: Any, k: int) -> None:
    """Raise ``ValueError`` unless ``t`` is a valid knot vector of degree ``k``.

    Valid means: finite, non-decreasing, every multiplicity ``<= k + 1``, ``len(t) >= 2 (k + 1)`` (the
    degree is below the number of coefficients) and a base interval ``[t[k], t[n]]`` of positive length.
    """
    _core.validate_knots(_knots(t), _degree(k))


def find_span(t: Any, k: int, x: Any) -> NDArray[np.int64]:
    """Knot span index ``i`` with ``t[i] <= x < t[i+1]`` (the last non-empty span at ``x = t[n]``).

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
    k : int
    x : array_like
        Parameters in ``[t[k], t[n]]``, any shape.

    Returns
    -------
    spans : ndarray of int64, same shape as ``x``
    """
    xf, shape = as_parameters(x, "x")
    return _core.find_span(_knots(t), _degree(k), xf).reshape(shape)


def basis(t: Any, k: int, x: Any, nu: int = 0) -> tuple[NDArray[np.int64], Array]:
    """The ``k + 1`` non-zero basis functions and their derivatives at every parameter.

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
    k : int
    x : array_like, shape (M,)
        Parameters in ``[t[k], t[n]]``.
    nu : int
        Highest derivative order, ``0 <= nu <= k``.

    Returns
    -------
    spans : ndarray of int64, shape (M,)
        Knot span ``i`` of each parameter; the non-zero functions are ``N_{i-k}, ..., N_i``.
    values : ndarray, shape (M, nu + 1, k + 1)
        ``values[m, r, j] = d^r/dx^r N_{spans[m] - k + j}(x[m])``.
    """
    xf = as_float_array(x, "x", ndim=1)
    return _core.basis(_knots(t), _degree(k), xf, _int(nu, "nu", 0))


def design_matrix(x: Any, t: Any, k: int, nu: int = 0) -> Array:
    """Dense design (collocation) matrix, as scipy's ``BSpline.design_matrix(x, t, k).toarray()``.

    Parameters
    ----------
    x : array_like, shape (M,)
    t : array_like, shape (n + k + 1,)
    k : int
    nu : int
        Derivative order of the basis, ``0 <= nu <= k``.

    Returns
    -------
    A : ndarray, shape (M, n)
        ``A[m, i] = d^nu N_i(x[m])``.
    """
    xf = as_float_array(x, "x", ndim=1)
    return _core.design_matrix(xf, _knots(t), _degree(k), _int(nu, "nu", 0))


def greville(t: Any, k: int) -> Array:
    """Greville abscissae ``g_i = (t_{i+1} + ... + t_{i+k}) / k``, shape ``(n,)``.

    They satisfy ``sum_i g_i N_i(x) = x`` (reproduction of linear functions); for ``k = 0`` the span
    midpoints are returned.
    """
    return _core.greville(_knots(t), _degree(k))


def _coefficients(c: Any, name: str = "c") -> tuple[Array, bool]:
    arr = as_float_array(c, name)
    if arr.ndim == 1:
        return arr.reshape(-1, 1), True
    if arr.ndim != 2:
        raise ValueError(f"{name}: expected shape (n,) or (n, d), got {arr.shape}")
    return arr, False


def evaluate(t: Any, c: Any, k: int, x: Any, nu: int = 0) -> Array:
    """Evaluate the curve ``sum_i c_i N_i(x)`` (or its derivative of order ``nu``).

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
    c : array_like, shape (n,) or (n, d)
    k : int
    x : array_like
        Parameters in ``[t[k], t[n]]``, any shape.
    nu : int
        Derivative order (orders above ``k`` give zeros).

    Returns
    -------
    y : ndarray, shape ``x.shape`` (scalar ``c``) or ``x.shape + (d,)``
    """
    cc, scalar = _coefficients(c)
    xf, shape = as_parameters(x, "x")
    y = _core.curve_evaluate(_knots(t), cc, _degree(k), xf, _int(nu, "nu", 0))
    return y.reshape(shape) if scalar else y.reshape(shape + (cc.shape[1],))


def insert_knot(t: Any, c: Any, k: int, x: float, m: int = 1) -> tuple[Array, Array]:
    """Insert the knot ``x`` ``m`` times into a curve (Boehm's algorithm); the curve is unchanged.

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
    c : array_like, shape (n,) or (n, d)
    k : int
    x : float
        Strictly inside the base interval ``(t[k], t[n])``; its multiplicity after insertion must not
        exceed ``k``.
    m : int
        Number of insertions.

    Returns
    -------
    t_new : ndarray, shape (n + m + k + 1,)
    c_new : ndarray, shape (n + m,) or (n + m, d)
    """
    cc, scalar = _coefficients(c)
    t_new, c_new = _core.insert_knot(_knots(t), cc, _degree(k), _scalar(x, "x"), _int(m, "m", 0))
    return t_new, (c_new[:, 0] if scalar else c_new)


def surface_design_matrix(
    u: Any, v: Any, tu: Any, tv: Any, p: int, q: int, du: int = 0, dv: int = 0, compact: bool = False
) -> Array | tuple[NDArray[np.int64], Array]:
    """Design matrix ``M[r, i * n_v + j] = d^du N_i^p(u_r) d^dv M_j^q(v_r)`` of the tensor-product basis.

    This is the matrix ``M`` of the paper's interpolation system ``X = M P`` (control points flattened
    row-major, ``P = c.reshape(n_u * n_v, d)``).

    Parameters
    ----------
    u, v : array_like, shape (R,)
        Scattered parameters.
    tu, tv : array_like
        Knot vectors of degrees ``p`` (along u) and ``q`` (along v).
    du, dv : int
        Derivative orders.
    compact : bool
        Return ``(spans (R, 2), values (R, (p+1)(q+1)))`` instead of the dense matrix; entry
        ``a * (q+1) + b`` of row ``r`` sits in column ``(spans[r,0] - p + a) * n_v + spans[r,1] - q + b``.

    Returns
    -------
    M : ndarray, shape (R, n_u * n_v), or the compact pair
    """
    uf = as_float_array(u, "u", ndim=1)
    vf = as_float_array(v, "v", ndim=1)
    args = (
        uf,
        vf,
        _knots(tu, "tu"),
        _knots(tv, "tv"),
        _degree(p, "p"),
        _degree(q, "q"),
        _int(du, "du"),
        _int(dv, "dv"),
    )
    if compact:
        return _core.surface_design_compact(*args)
    return _core.surface_design_matrix(*args)


class BSplineSurface:
    """Tensor-product B-spline surface ``S(u, v) = sum_ij c[i, j] N_i^p(u) M_j^q(v)``.

    Parameters
    ----------
    tu, tv : array_like
        Knot vectors along u (degree ``p``) and v (degree ``q``).
    c : array_like, shape (n_u, n_v) or (n_u, n_v, d)
        Control points, ``n_u = len(tu) - p - 1``, ``n_v = len(tv) - q - 1``.
    p, q : int
        Degrees.
    """

    def __init__(self, tu: Any, tv: Any, c: Any, p: int, q: int) -> None:
        self.p = _degree(p, "p")
        self.q = _degree(q, "q")
        self.tu = _knots(tu, "tu")
        self.tv = _knots(tv, "tv")
        arr = as_float_array(c, "c")
        self._scalar = arr.ndim == 2
        if self._scalar:
            arr = arr[:, :, None]
        if arr.ndim != 3:
            raise ValueError(f"c: expected shape (n_u, n_v) or (n_u, n_v, d), got {arr.shape}")
        self.c = np.ascontiguousarray(arr)
        # Validate knots and shapes once, in Rust.
        _core.surface_evaluate(self.tu, self.tv, self.c, self.p, self.q, np.empty(0), np.empty(0), 0, 0)

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_u, n_v)``, the size of the control net."""
        return int(self.c.shape[0]), int(self.c.shape[1])

    def _out(self, y: Array, shape: tuple[int, ...]) -> Array:
        return y[..., 0].reshape(shape + y.shape[1:-1]) if self._scalar else y.reshape(shape + y.shape[1:])

    def __call__(self, u: Any, v: Any, du: int = 0, dv: int = 0) -> Array:
        """Evaluate ``d^(du+dv) S / du^du dv^dv`` at parameters ``u``, ``v`` of equal shape.

        Returns an array of shape ``u.shape + (d,)`` (``u.shape`` for scalar surfaces).
        """
        uf, shape = as_parameters(u, "u")
        vf, vshape = as_parameters(v, "v")
        if vshape != shape:
            raise ValueError(f"v: must have the shape of u {shape}, got {vshape}")
        y = _core.surface_evaluate(self.tu, self.tv, self.c, self.p, self.q, uf, vf, _int(du, "du"), _int(dv, "dv"))
        return self._out(y, shape)

    def derivatives(self, u: Any, v: Any, order: int = 2) -> dict[str, Array]:
        """All partial derivatives up to total ``order`` at once (one basis evaluation per point).

        Returns a dict keyed ``"S", "S_u", "S_v", "S_uu", "S_uv", "S_vv", ...`` (names of the form
        ``S_`` + ``u`` * a + ``v`` * b), each of shape ``u.shape + (d,)``.
        """
        order = _int(order, "order", 0, 10)
        uf, shape = as_parameters(u, "u")
        vf, vshape = as_parameters(v, "v")
        if vshape != shape:
            raise ValueError(f"v: must have the shape of u {shape}, got {vshape}")
        y = _core.surface_derivatives(self.tu, self.tv, self.c, self.p, self.q, uf, vf, order)
        names = []
        for total in range(order + 1):
            for a in range(total, -1, -1):
                names.append("S" if total == 0 else "S_" + "u" * a + "v" * (total - a))
        return {name: self._out(y[:, i, :], shape) for i, name in enumerate(names)}

    def design_matrix(
        self, u: Any, v: Any, du: int = 0, dv: int = 0, compact: bool = False
    ) -> Array | tuple[NDArray[np.int64], Array]:
        """Design matrix of this surface's basis at ``(u, v)``; see :func:`surface_design_matrix`."""
        return surface_design_matrix(u, v, self.tu, self.tv, self.p, self.q, du, dv, compact)

    def insert_knot(self, u: float | None = None, v: float | None = None) -> BSplineSurface:
        """A new surface with a knot inserted along u, v or both (paper eq. refined_control_point).

        The surface is unchanged; the control net grows by one row and/or column.
        """
        uu = None if u is None else _scalar(u, "u")
        vv = None if v is None else _scalar(v, "v")
        tu, tv, c = _core.surface_insert_knot(self.tu, self.tv, self.c, self.p, self.q, uu, vv)
        return BSplineSurface(tu, tv, c[:, :, 0] if self._scalar else c, self.p, self.q)

    def greville(self) -> tuple[Array, Array]:
        """Greville abscissae ``(u_G (n_u,), v_G (n_v,))`` of the control points."""
        return greville(self.tu, self.p), greville(self.tv, self.q)

    def __repr__(self) -> str:
        return f"BSplineSurface(shape={self.shape}, p={self.p}, q={self.q}, dim={self.c.shape[2]})"
