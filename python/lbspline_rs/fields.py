"""Scalar fields on an evolving cloud and a reaction–diffusion driver (issue 5).

:class:`Fields` (defined in :mod:`lbspline_rs.fieldstore`) is the ``ev.fields`` mapping of an
:class:`~lbspline_rs.Evolver`: named per-point arrays that travel with the (Lagrangian) points and are
saved and loaded with the state.

:class:`ReactionDiffusion` advances fields on a moving or static surface in the material-derivative
form for normally moving points, ``∂•u + u ∇_Γ·V = D_u Δ_Γ u + f(u, w, ...)``. Written with the
area weights ``a_i`` of :func:`~lbspline_rs.surface_operators` (``d a_i/dt = a_i ∇_Γ·V`` for points
moving with the surface), a step of the second-order IMEX scheme (SBDF2; backward/forward Euler on
the first step) is

    (3 a⁺u⁺ − 4 a u + a⁻u⁻) / (2Δt) = a⁺ (D L̃⁺ u⁺ + 2 f(u) − f(u⁻)),

diffusion implicit (per step one Rust call, :func:`lbspline_rs._core.shifted_solve`, solving every
diffusing field's system with Jacobi-preconditioned BiCGSTAB, one field per thread), reactions explicit. ``L̃ = L − 1 cᵀ/A``
with ``c = Lᵀ a`` and ``A = Σ a`` is the Laplace–Beltrami matrix corrected by a rank-one term so that
``aᵀ L̃ = 0`` exactly (and still ``L̃ 1 = 0``): without reactions the discrete mass ``Σ a_i u_i`` is then
conserved to the solver's round-off, and ``∫ u dA`` to the area weights' accuracy.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._validate import as_float_array, as_points
from .evolver import Evolver
from .fieldstore import Fields
from .operators import SurfaceOperators, surface_operators

__all__ = ["Fields", "ReactionDiffusion", "Schnakenberg"]

Array = NDArray[np.float64]

#: Field values (and reaction increments) beyond this are a blow-up: the solvers' residual norms
#: square them, which overflows from about 1e154.
BLOW_UP = 1e100
Reaction = Callable[[float, Mapping[str, Array]], Mapping[str, Any]]


@dataclass(frozen=True)
class Schnakenberg:
    """Activator–substrate (Schnakenberg) kinetics of the fields ``u`` and ``w``, a ``reaction`` for
    :class:`ReactionDiffusion`: ``f_u = γ (a − u + u² w)``, ``f_w = γ (b − u² w)``.

    With ``D_u = 1`` and ``D_w = d`` these are the kinetics of the paper's tumour-growth example
    (section 4.4; Barreira–Elliott–Madzvamuse: a = 0.1, b = 0.9, γ = 30, d = 10), whose Turing
    patterns grow for ``d`` above about 8.57.
    """

    gamma: float = 30.0
    a: float = 0.1
    b: float = 0.9

    @property
    def steady_state(self) -> tuple[float, float]:
        """The uniform steady state ``(u₀, w₀) = (a + b, b / (a + b)²)``."""
        return self.a + self.b, self.b / (self.a + self.b) ** 2

    def __call__(self, t: float, fields: Mapping[str, Array]) -> dict[str, Array]:
        u, w = fields["u"], fields["w"]
        gamma, a, b = self.gamma, self.a, self.b
        return {"u": gamma * (a - u + u * u * w), "w": gamma * (b - u * u * w)}

    def dispersion(self, d: float, lmax: int = 40, radius: float = 1.0) -> tuple[NDArray[np.int64], Array]:
        """Largest real growth rate of the modes ``l = 0 ... lmax`` on a sphere of ``radius``: the
        kinetics linearised at :attr:`steady_state` with diffusion ``(1, d)``, ``k² = l (l + 1) / R²``."""
        gamma = self.gamma
        u0, w0 = self.steady_state
        fu, fw = gamma * (-1 + 2 * u0 * w0), gamma * u0**2
        gu, gw = gamma * (-2 * u0 * w0), gamma * (-(u0**2))
        ls = np.arange(lmax + 1)
        rates = []
        for l in ls:
            k2 = l * (l + 1) / radius**2
            jac = np.array([[fu - k2, fw], [gu, gw - d * k2]])
            rates.append(np.linalg.eigvals(jac).real.max())
        return ls, np.array(rates)


class ReactionDiffusion:
    """Reaction–diffusion of named fields on an Evolver's moving surface or on a static cloud.

    Parameters
    ----------
    surface : lbspline_rs.Evolver or (N, 3) array_like
        An Evolver: every :meth:`step` first advances its geometry by one ``ev.dt`` (its own
        velocity law, which may read ``ev.fields``), then the fields on the new surface; the fields
        live in ``ev.fields``. A point array: a static surface (operators built once).
    diffusion : dict of str to float
        Diffusion coefficient of every field (``0`` allowed); the fields must exist (in
        ``ev.fields`` or in ``initial``).
    reaction : callable, optional
        ``reaction(t, fields) -> {name: rate (N,)}`` for any subset of the fields, evaluated
        explicitly at the old values.
    dt : float, optional
        Time step of a static surface (an Evolver's step is ``ev.dt``).
    initial : dict of str to array, optional
        Initial values (written into ``ev.fields`` for an Evolver).
    operator_options : dict, optional
        Passed to :func:`~lbspline_rs.surface_operators`.
    """

    def __init__(
        self,
        surface: Any,
        diffusion: Mapping[str, float],
        reaction: Reaction | None = None,
        *,
        dt: float | None = None,
        initial: Mapping[str, Any] | None = None,
        operator_options: Mapping[str, Any] | None = None,
    ) -> None:
        self._opts = dict(operator_options or {})
        self.evolver: Evolver | None = surface if isinstance(surface, Evolver) else None
        if self.evolver is not None:
            self.fields = self.evolver.fields
            if dt is not None and float(dt) != self.evolver.dt:
                raise ValueError(f"dt: an Evolver's fields step with ev.dt = {self.evolver.dt}, got {dt}")
            self.dt = self.evolver.dt
            self._points: Array | None = None
        else:
            self._points = as_points(surface, "surface", min_points=4)
            n = self._points.shape[0]
            self.fields = Fields(lambda: n)
            if dt is None:
                raise ValueError("dt: a static surface needs a time step")
            self.dt = float(dt)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt: must be a positive finite number, got {dt!r}")
        for name, value in (initial or {}).items():
            self.fields[name] = value
        self.diffusion: dict[str, float] = {}
        for name, d in diffusion.items():
            if name not in self.fields:
                raise ValueError(f"diffusion: no field named {name!r} (fields: {list(self.fields)})")
            d = float(d)
            if not (np.isfinite(d) and d >= 0):
                raise ValueError(f"diffusion[{name!r}]: must be a finite number >= 0, got {d!r}")
            self.diffusion[name] = d
        self.reaction = reaction
        self.time = 0.0 if self.evolver is None else self.evolver.time
        self.steps = 0
        self._repatches = self.evolver.stats["repatches"] if self.evolver is not None else 0.0
        self._ops = self._operators()
        self._prev: tuple[Array, dict[str, Array], dict[str, Array]] | None = None
        self._factors_of: Any = None  # the surface whose CSR arrays _csr holds
        self._csr: tuple[Array, NDArray[np.int64], NDArray[np.int64], tuple[Array, Array]] | None = None

    # ------------------------------------------------------------------ operators
    def _operators(self) -> SurfaceOperators:
        src = self.evolver if self.evolver is not None else self._points
        return surface_operators(src, **self._opts)

    @property
    def operators(self) -> SurfaceOperators:
        """The :class:`~lbspline_rs.operators.SurfaceOperators` of the current surface."""
        return self._ops

    def mass(self, name: str) -> float:
        """``∫ u dA`` of field ``name`` by the current area weights."""
        return float(self._ops.area @ self.fields[name])

    def _solver(self, ops: Any, alpha: float, coefs: tuple[float, ...]) -> Callable[[Array], Array]:
        """Solve ``(alpha I - coefs[k] L̃) x_k = y_k`` for the rows ``y_k`` of a ``(m, N)`` array
        (``L̃ = L - 1 cᵀ / A`` with ``c = Lᵀ a``: the mass-conserving correction of L, ``aᵀ L̃ = 0``).

        In Rust (:func:`lbspline_rs._core.shifted_solve`: Jacobi-preconditioned BiCGSTAB on the
        operators' CSR with the rank-one term applied matrix-free, one system per thread with the
        GIL released, identical for any thread count), from ``y / alpha`` to relative residual 1e-13.
        """
        if self._factors_of is not ops:  # the arrays of an older surface are dropped
            lap = ops.laplacian
            a = ops.area
            self._factors_of = ops
            self._csr = (
                np.ascontiguousarray(lap.data, dtype=np.float64),
                np.ascontiguousarray(lap.indices, dtype=np.int64),
                np.ascontiguousarray(lap.indptr, dtype=np.int64),
                (np.full(ops.n_points, -1.0 / float(a.sum())), np.ascontiguousarray(lap.T @ a, dtype=np.float64)),
            )
        assert self._csr is not None
        data, indices, indptr, rank_one = self._csr

        def solve(y: Array) -> Array:
            try:
                x, _, _ = _core.shifted_solve(
                    data,
                    indices,
                    indptr,
                    alpha,
                    list(coefs),
                    np.ascontiguousarray(y, dtype=np.float64),
                    rank_one=rank_one,
                )
            except _core.NumericalError as e:
                raise _core.NumericalError(f"the implicit diffusion solve failed at t = {self.time:.6g}: {e}") from None
            return np.asarray(x)

        return solve

    def _diffuse(self, ops: Any, alpha: float, scale: float, rhs: dict[str, Array]) -> None:
        """``fields[name] = (alpha I - scale D_name L̃)⁻¹ rhs[name]`` (one Rust call for all diffusing fields)."""
        names = [k for k in rhs if self.diffusion.get(k, 0.0) > 0]
        for k in rhs:
            if k not in names:
                self.fields[k] = rhs[k] / alpha
        if names:
            coefs = tuple(scale * self.diffusion[k] for k in names)
            out = self._solver(ops, alpha, coefs)(np.stack([rhs[k] for k in names]))
            for k, x in zip(names, out):
                self.fields[k] = x

    # ------------------------------------------------------------------ stepping
    def _rates(self, t: float) -> dict[str, Array]:
        n = self._ops.n_points
        out = {name: np.zeros(n) for name in self.fields}
        if self.reaction is not None:
            got = self.reaction(t, {k: v.copy() for k, v in self.fields.items()})
            for name, r in got.items():
                if name not in self.fields:
                    raise ValueError(f"reaction: returned a rate for unknown field {name!r}")
                r = as_float_array(r, f"reaction[{name!r}]")
                out[name] = np.broadcast_to(r, (n,)).astype(np.float64)
        return out

    def step(self, n: int = 1) -> None:
        """Advance geometry (for an Evolver) and fields by ``n`` steps.

        Raises
        ------
        NumericalError
            When the fields blow up (a value or reaction increment beyond ``BLOW_UP`` or not
            finite; the time, field and points are named): raised before the step moves
            anything, so fields, surface and time are the last good ones.
        """
        for _ in range(int(n)):
            self._step()

    def _blown_up(self, what: str, values: Mapping[str, Array]) -> None:
        """Raise :class:`NumericalError` if any of ``values`` is not finite or beyond ``BLOW_UP``,
        naming the field, the points and the time; the state is still the last good one (checked
        before anything moves)."""
        for name, v in values.items():
            bad = np.flatnonzero(~(np.abs(v) <= BLOW_UP))
            if bad.size:
                field = np.asarray(self.fields[name])
                good = np.abs(field[np.abs(field) <= BLOW_UP])
                largest = float(good.max()) if good.size else float("nan")
                raise _core.NumericalError(
                    f"reaction-diffusion blew up at t = {self.time:.6g} (step {self.steps + 1}): the "
                    f"{what} of field {name!r} is beyond {BLOW_UP:.0e} or not finite at {bad.size} point(s) (points "
                    f"{', '.join(map(str, bad[:8]))}{', ...' if bad.size > 8 else ''}; the field reaches "
                    f"{largest:.3g} elsewhere). The reaction grows faster than the step can follow: "
                    f"try a smaller dt (now {self.dt:g}) or check the kinetics. The fields and the surface "
                    f"are kept at t = {self.time:.6g}"
                )

    def _step(self) -> None:
        dt = self.dt
        self._blown_up("value", self.fields)
        rates = self._rates(self.time)
        # A rate that overflowed is a blow-up of the kinetics (explicit in the step): stop before
        # the surface or the fields move, so that the last good state is the current one.
        # (scaled as the two-step scheme uses it, `2 dt (2 r - r_old)`, so that it cannot overflow there)
        self._blown_up("reaction rate", {k: 4.0 * dt * r for k, r in rates.items()})
        old_ops = self._ops
        a0 = old_ops.area
        density = self.evolver is not None and self.evolver.density is not None
        if self.evolver is not None:
            keep = {k: v.copy() for k, v in self.fields.items()}
            # The geometry moves the same points; density control waits until the fields are
            # updated on them (then maps them onto the resampled cloud, below).
            self.evolver.step(defer_density=density)
            for k, v in keep.items():  # the Evolver's step must not touch them
                self.fields[k] = v
            self._ops = self._operators()
        ops = self._ops
        a1 = ops.area
        values = {k: v.copy() for k, v in self.fields.items()}
        if self._prev is None:
            self._diffuse(ops, 1.0, dt, {name: a0 * u / a1 + dt * rates[name] for name, u in values.items()})
        else:
            am, um, rm = self._prev
            self._diffuse(
                ops,
                3.0,
                2 * dt,
                {
                    name: (4 * a0 * u - am * um[name]) / a1 + 2 * dt * (2 * rates[name] - rm[name])
                    for name, u in values.items()
                },
            )
        self._prev = (a0, values, rates)
        if density:
            assert self.evolver is not None
            self.evolver.control_density()
            if self.evolver.stats["repatches"] != self._repatches:
                # Resampled: the fields were mapped onto the new cloud; restart the two-step
                # scheme there (its history lives on the old points).
                self._repatches = self.evolver.stats["repatches"]
                self._ops = self._operators()
                self._prev = None
        self.time = self.evolver.time if self.evolver is not None else self.time + dt
        self.steps += 1

    def run(self, until: float, callback: Callable[[ReactionDiffusion], Any] | None = None) -> ReactionDiffusion:
        """Step until ``time >= until`` (within half a step); ``callback(self)`` after each step."""
        while self.time < float(until) - 0.5 * self.dt:
            self._step()
            if callback is not None and callback(self) is False:
                break
        return self
