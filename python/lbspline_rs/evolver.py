"""Lagrangian evolution of a point cloud with its B-spline patches carried along.

See :class:`Evolver`. The numerics run in Rust (``lbspline_rs._core.Evolver``) with the GIL released
and rayon across patches; this module validates arguments, turns velocity laws into what the core
expects, and provides the run loop, progress display, callbacks and checkpoints.
"""

from __future__ import annotations

import inspect
import math
import os
import sys
import time as _time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from ._validate import as_cloud, as_points, duplicate_rule, first_occurrences
from ._validate import positive_number as _positive
from .fieldstore import Fields
from .flows import MeanCurvatureFlow, RigidRotation, RigidTranslation, Stage, VelocityLaw
from .geometry import estimate_geometry
from .operators import DEFAULTS as OPERATOR_DEFAULTS
from .operators import SurfaceOperators, evolver_options, from_core

__all__ = ["Evolver"]

#: The public defaults, from the Rust option structs (their one home: ``EvolveOptions::default()``
#: in ``src/evolve/state.rs``; docs/architecture.md, Defaults).
_D = _core.defaults()["evolver"]
_INTEGRATORS = tuple(_D["integrators"])
#: The linearly implicit MCF integrators (``src/evolve/implicit.rs``), stepped by the core like the others.
_SEMI_IMPLICIT = ("semi-implicit", "semi-implicit-euler")
_SOLVERS = ("direct", "gauss-seidel")
#: Density bounds of ``density="auto"`` as multiples of the initial mean nearest-neighbour spacing.
AUTO_DENSITY: tuple[float, float] = tuple(_D["auto_density"])
#: Checkpoint array names of the fields: ``field:<name>``.
_FIELD_PREFIX = "field:"


def _count(value: Any, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name}: expected an integer >= {low}, got {value!r}")
    return int(value)


#: Relative slack (in steps) of :meth:`Evolver.run`'s end time: a remainder below it is rounding,
#: not a step to take.
_END_SLACK = 1e-9


class Evolver:
    """Evolve an ``(N, 3)`` cloud sampled from a closed surface under a velocity law.

    Data points **and** the control points of every patch move with the flow; each patch's net is
    pulled back to its data when the interpolation error grows (Gauss–Seidel or a cached direct
    solve of the same weighted normal equations), and density control removes/inserts points.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Samples of a surface (clouds on one line are refused; exact duplicates follow
        ``duplicates``); open surfaces work, their rim moves with the law like any other point.
    dt : float
        Time step.
    velocity : str, flow object or callable
        ``"mcf"`` (``V = -(k1 + k2) n``, exact on spheres: ``r(t) = sqrt(r0^2 - 4t)``), a
        :mod:`lbspline_rs.flows` object, or ``law(stage) -> speeds (M,) | velocities (M, 3)``
        called once per stage with whole arrays (see :class:`lbspline_rs.flows.Stage`).
    integrator : {"euler", "ssprk3", "semi-implicit", "semi-implicit-euler"}
        Forward Euler (the paper), three-stage SSP Runge–Kutta, or (mean curvature flow only) a
        linearly implicit step with ``L`` the Laplace–Beltrami matrix of the current surface
        (:func:`lbspline_rs.surface_operators`; Dziuk's scheme on the cloud), which has no
        ``Δt ~ h²`` limit: ``"semi-implicit-euler"`` is ``(I - Δt L) x⁺ = x`` (first order in time);
        ``"semi-implicit"`` its Richardson extrapolation (one full and two half steps, the correction
        smoothed by ``(I - Δt L)⁻¹``), second order: costlier per step than ``"semi-implicit-euler"``,
        but with a much smaller time error at large ``Δt`` (``src/evolve/implicit.rs``; figures:
        BENCHMARKS.md, "Figures behind the defaults and docstrings", "Evolver").
        Mean curvature flow with ``"euler"`` or ``"ssprk3"`` whose explicit step fails (a start whose
        patches fit too badly for any explicit step: a real mesh's vertices, noise) takes that step and
        every later one semi-implicitly (second order) instead, counted in ``stats["implicit_steps"]``;
        clean starts keep the explicit step. User laws have no implicit form and keep its error.
    core_size, overlap, degree, n_ctrl : int
        Patches: points per core, extra neighbours per patch, spline degree and control points per
        direction (``n_ctrl >= degree + 1``). The defaults are Gaussian-weighted biquartic patches like
        those of :func:`estimate_geometry`, on cores of 4 with narrower weights (``sigma=0.3``): on
        evenly sampled spheres their linearised curvature operator has no spurious growing mode (its
        largest rate is the physical one of the uniform shrink), whereas the static default
        ``sigma=0.35`` has growing modes (``tests/test_evolver_spectrum.py``). Lower degrees are
        cheaper per stage and less stiff (a longer explicit step), but not clean: single-element
        biquadratic (``degree=2, n_ctrl=3``) and bicubic (``degree=3, n_ctrl=4``) patches have
        spurious growing modes, and the biquadratic sphere MCF run without density control tears.
        Change them to study the fits; keep them for flows. Figures: BENCHMARKS.md,
        "Figures behind the defaults and docstrings", "Evolver".
    sigma : float or None
        Width of the Gaussian fit weights relative to the patch radius; ``None`` for unweighted
        fits (unstable under curvature flows, kept for comparison).
    interp_tol : float
        A net is refined when its interpolation error grows by more than ``interp_tol`` times the
        initial point spacing.
    deviation_tol : float or None
        Knot insertion (paper section 3.4): after each step, a patch whose Greville deviation
        ``max |P_ij - S(u_i^G, v_j^G)|`` exceeds ``deviation_tol`` times its current radius gets a knot
        at the Greville abscissae of the worst control point (the surface is unchanged; at most
        ``n_ctrl + 2`` control points per direction; counted in ``stats["knot_insertions"]``).
        ``None`` (the default) turns it off: the added control points are held only by the fit's
        weak far-field weights, which makes the flow unstable — refined nets give the linearised
        curvature operator growth rates far above the physical one, and with ``deviation_tol=0.25``
        the ellipsoid (2, 1, 1.5) run tears early while without insertion it runs to extinction.
        ``0.25`` refines only nets that deviate strongly. Figures: BENCHMARKS.md,
        "Figures behind the defaults and docstrings", "Evolver".
    gs_max_iter : int
        Sweeps per refinement for ``solver="gauss-seidel"``.
    solver : {"direct", "gauss-seidel"}
    density : "auto", None or (d_min, d_max)
        Density control (section 3.6) with bounds as multiples of the initial mean spacing
        (``"auto"``: ``AUTO_DENSITY``, the default). Where two points come closer than
        ``d_min`` the cloud is thinned so that no two kept points are closer than ``1.1 d_min``; a
        point farther than ``d_max`` from its nearest core neighbour gets a new point at the
        parameter midpoint. After either, points are spread evenly along the surface (tangential
        repulsion projected onto the patches, the point centroid kept; after a removal the spread
        cloud keeps the ``1.1 d_min`` margin, so that the next event waits until the surface has
        shrunk by it) and the patches are rebuilt (``stats["repatches"]``). This keeps the shrinking
        sphere's MCF run accurate until few points are left, whereas removing one point of each close
        pair (the literal rule) tears the cloud (figures: BENCHMARKS.md,
        "Figures behind the defaults and docstrings", "Evolver"). On an uneven start (a patch's mean
        spacing outside 0.75–1.33 of the cloud's: real meshes' vertices, random samples) every point is
        held to its own patch's start spacing instead of the mean, the disks never join points that face
        away from each other (the two sides of a thin part), and only the points near an event are
        spread (docs/architecture.md, Data flow of a time step).
        ``None`` disables it.
    refit : {"never", "always"}
        ``"always"`` rebuilds and refits every patch each step (the traditional method, section 3.7).
    stability : float or None
        Each step is split into substeps of at most ``stability * h^2`` (``h`` the current mean point
        spacing) — the explicit limit of the stiff curvature operator; ``None`` picks the default
        of the integrator and degree (``lbspline_rs._core.default_stability``, from the operator's spectrum
        measured on spheres), 0 disables substepping. The count is in ``stats["substeps"]``.
    n_threads : int or None
        Threads of a private pool (results are identical for any value).
    duplicates : {"merge", "error"}
        Exact duplicate points (the same rule as :func:`~lbspline_rs.estimate_geometry`'s):
        ``"merge"`` evolves each distinct point once, in the order of its first occurrence (so
        ``n_points`` is the number of distinct points); ``"error"`` refuses the cloud, naming a
        repeated row.

    Notes
    -----
    The patches start from :func:`estimate_geometry`'s outward normals and keep to one sheet where
    a thin part is thinner than their reach (docs/architecture.md, One-sheet patches). A step in
    which the two faces of a thin part cross (a neck pinching, a tube or plate vanishing: a
    singularity of the flow, past which the surface would change topology) raises
    :class:`NumericalError` beginning "a thin part collapsed", with the time and the points; so does
    a step of a cloud shrunk to fewer than twice a patch's points. In both cases, as for every failed
    step, the state before the step is kept and can be saved. With density control on, a part finer
    than the sampling (its faces nearer than ``d_min`` when they cross, on a cloud at most a quarter
    of whose points face a partner across a thin part: a mesh's claws and teeth finer than its
    vertices' spacing) is thinned instead, its crossing points removed and the step taken again,
    counted in ``stats["collapses_thinned"]`` (docs/architecture.md, Singularities of the flow).
    Mean curvature flow only shrinks the area: a state of an MCF step (after the motion, or after
    density control's resampling) whose patched surface has more than 1.5 times the least area the
    run has reached (``stats["least_area"]``) is torn, and the step raises :class:`NumericalError`
    beginning "the cloud tore", with the time and the place.
    """

    #: ``(step_count, core geometry)`` of the last :meth:`_geometry` call; reset by every state change.
    _geometry_cache: tuple[int, tuple[NDArray[np.float64], ...]] | None = None

    def __init__(
        self,
        points: Any,
        *,
        dt: float,
        velocity: VelocityLaw = "mcf",
        integrator: str = _D["integrator"],
        core_size: int = _D["core_size"],
        overlap: int = _D["overlap"],
        degree: int = _D["degree"],
        n_ctrl: int = _D["n_ctrl"],
        sigma: float | None = _D["sigma"],
        interp_tol: float = _D["interp_tol"],
        deviation_tol: float | None = _D["deviation_tol"],
        gs_max_iter: int = _D["gs_max_iter"],
        solver: str = _D["solver"],
        density: str | tuple[float, float] | None = _D["density"],
        refit: str = _D["refit"],
        stability: float | None = _D["stability"],
        n_threads: int | None = None,
        duplicates: str = "merge",
    ) -> None:
        rule = duplicate_rule(duplicates)
        threads = None if n_threads is None else _count(n_threads, "n_threads", 1)
        pts = as_cloud(points, "points", min_points=4, distinct=rule == "error", n_threads=threads)
        dup = first_occurrences(pts, threads)
        if dup is not None:  # "merge": each distinct point once, in the order of first occurrence
            pts = np.ascontiguousarray(pts[dup[0]])
        self._options = self._validate(
            dt=dt,
            integrator=integrator,
            core_size=core_size,
            overlap=overlap,
            degree=degree,
            n_ctrl=n_ctrl,
            sigma=sigma,
            interp_tol=interp_tol,
            deviation_tol=deviation_tol,
            gs_max_iter=gs_max_iter,
            solver=solver,
            density=density,
            refit=refit,
            stability=stability,
            n_threads=n_threads,
        )
        self._law_name, self._law_params, self._callback = self._law(velocity)
        self._check_integrator()
        self._velocity = velocity
        # The orientation of the full static estimate (point signs that hold across thin parts)
        # orients the patches and keeps each on one sheet (docs/architecture.md, One-sheet patches).
        normals = estimate_geometry(pts, n_threads=self._options["n_threads"]).normals
        self._core = _core.Evolver(pts, normals=normals, **self._core_kwargs())
        self._fields = Fields(lambda: self.n_points)

    # ----------------------------------------------------------------- options and laws
    @staticmethod
    def _validate(**o: Any) -> dict[str, Any]:
        out = dict(o)
        out["dt"] = _positive(o["dt"], "dt")
        if o["integrator"] not in _INTEGRATORS:
            raise ValueError(f"integrator: expected one of {_INTEGRATORS}, got {o['integrator']!r}")
        if o["solver"] not in _SOLVERS:
            raise ValueError(f"solver: expected one of {_SOLVERS}, got {o['solver']!r}")
        out["core_size"] = _count(o["core_size"], "core_size", 1)
        out["overlap"] = _count(o["overlap"], "overlap", 0)
        out["degree"] = _count(o["degree"], "degree", 1)
        if out["degree"] > 5:
            raise ValueError(f"degree: must be in 1..5, got {out['degree']}")
        out["n_ctrl"] = _count(o["n_ctrl"], "n_ctrl", out["degree"] + 1)
        out["gs_max_iter"] = _count(o["gs_max_iter"], "gs_max_iter", 1)
        out["interp_tol"] = _positive(o["interp_tol"], "interp_tol")
        out["deviation_tol"] = None if o["deviation_tol"] is None else _positive(o["deviation_tol"], "deviation_tol")
        out["sigma"] = None if o["sigma"] is None else _positive(o["sigma"], "sigma")
        if o["density"] == "auto":
            out["density"] = AUTO_DENSITY
        elif o["density"] is not None:
            try:
                lo, hi = (float(v) for v in o["density"])
            except (TypeError, ValueError):
                raise ValueError(f"density: expected 'auto', None or (d_min, d_max), got {o['density']!r}") from None
            if not (0 < lo < hi and np.isfinite(hi)):
                raise ValueError(f"density: needs 0 < d_min < d_max, got {o['density']!r}")
            out["density"] = (lo, hi)
        if o["refit"] not in ("never", "always"):
            raise ValueError(f"refit: expected 'never' or 'always', got {o['refit']!r}")
        if o["integrator"] in _SEMI_IMPLICIT:
            out["stability"] = 0.0  # no explicit stages to split
        elif o.get("stability") is None:
            out["stability"] = None  # the core's default for the integrator and degree
        else:
            try:
                out["stability"] = float(o["stability"])
            except (TypeError, ValueError):
                raise ValueError(f"stability: expected a number >= 0, got {o['stability']!r}") from None
            if not (np.isfinite(out["stability"]) and out["stability"] >= 0):
                raise ValueError(f"stability: expected a number >= 0, got {o['stability']!r}")
        if o["n_threads"] is not None:
            out["n_threads"] = _count(o["n_threads"], "n_threads", 1)
        return out

    def _core_kwargs(self) -> dict[str, Any]:
        o = self._options
        return dict(
            dt=o["dt"],
            velocity=self._law_name,
            velocity_params=np.asarray(self._law_params, dtype=np.float64),
            integrator=o["integrator"],
            core_size=o["core_size"],
            overlap=o["overlap"],
            degree=o["degree"],
            n_ctrl=o["n_ctrl"],
            sigma=o["sigma"],
            interp_tol=o["interp_tol"],
            deviation_tol=math.inf if o["deviation_tol"] is None else o["deviation_tol"],
            gs_max_iter=o["gs_max_iter"],
            solver=o["solver"],
            density=o["density"],
            refit_always=o["refit"] == "always",
            stability=o["stability"],
            n_threads=o["n_threads"],
        )

    @staticmethod
    def _law(velocity: VelocityLaw) -> tuple[str, list[float], Callable[[dict[str, Any]], Any] | None]:
        if isinstance(velocity, str):
            if velocity != "mcf":
                raise ValueError(
                    f"velocity: unknown law {velocity!r}; use 'mcf', a lbspline_rs.flows object or a callable"
                )
            velocity = MeanCurvatureFlow()
        if isinstance(velocity, (MeanCurvatureFlow, RigidTranslation, RigidRotation)):
            name, params = velocity.rust_law()
            if not all(np.isfinite(params)):
                raise ValueError(f"velocity: parameters must be finite, got {params}")
            return name, params, None
        if callable(velocity):
            law = velocity

            def bridge(stage: dict[str, Any]) -> Any:
                out = law(Stage(**stage))
                try:
                    return np.ascontiguousarray(out, dtype=np.float64)
                except (TypeError, ValueError):
                    raise ValueError(
                        f"velocity: the law must return float64 arrays of shape (M,) or (M, 3), "
                        f"got {type(out).__name__}"
                    ) from None

            return "external", [], bridge
        raise ValueError(f"velocity: expected 'mcf', a lbspline_rs.flows object or a callable, got {velocity!r}")

    def _check_integrator(self) -> None:
        if self._options["integrator"] in _SEMI_IMPLICIT and self._law_name != "mcf":
            raise ValueError(
                f"integrator: {self._options['integrator']!r} is for mean curvature flow (velocity='mcf') only"
            )

    # ----------------------------------------------------------------- stepping
    def step(self, n: int = 1, *, defer_density: bool = False, dt: float | None = None) -> None:
        """Advance ``n`` time steps.

        Parameters
        ----------
        n : int
        dt : float, optional
            Step length of these ``n`` steps only (default: the Evolver's :attr:`dt`, which stays
            as it is); :meth:`run` uses it for a shortened last step.
        defer_density : bool
            Leave density control of these steps to a later :meth:`control_density` call (with
            ``density=None`` there is none to defer). :class:`lbspline_rs.fields.ReactionDiffusion`
            does this to update the fields on the moved points before they are resampled.

        Raises
        ------
        lbspline_rs.NumericalError
            When a step diverges; the message names the step, the time and the indicator, and the
            state stays at the last good step (readable and saveable). When a thin part collapses
            within a step (a singularity of the flow), the step is halved around it, down to
            ``dt / 16`` (or ``d_min² / 16`` where that is shorter), and the state kept is the last
            good one before the collapse. Parts finer than the sampling are thinned instead (see
            the class notes).
        """
        n = _count(n, "n", 0)
        if dt is not None:
            dt = _positive(dt, "dt")
        names = list(self._fields)
        # Density control maps the fields (removed points drop theirs, moved and inserted points
        # get the patch fit of the field at their new parameters), so the core holds them meanwhile.
        carried = bool(names) and self._options["density"] is not None
        if carried:
            self._core.set_fields([self._fields[k] for k in names])
        if defer_density:
            self._core.defer_density = True
        try:
            self._core.step(n, self._callback, dt)
        finally:
            if defer_density:
                self._core.defer_density = False
            if carried:
                self._fields.replace_all(dict(zip(names, self._core.take_fields())))
            self._geometry_cache = None

    def control_density(self) -> None:
        """Density control now, after steps taken with ``defer_density=True``; the fields are mapped
        as in :meth:`step`. Counted in ``stats`` like the control inside a step."""
        names = list(self._fields)
        if names:
            self._core.set_fields([self._fields[k] for k in names])
        try:
            self._core.control_density()
        finally:
            if names:
                self._fields.replace_all(dict(zip(names, self._core.take_fields())))
            self._geometry_cache = None

    def surface_operators(
        self,
        *,
        evaluate: str = OPERATOR_DEFAULTS["evaluate"],
        sigma: float | None = OPERATOR_DEFAULTS["sigma"],
        area_cells: int = OPERATOR_DEFAULTS["area_cells"],
        stabilize: bool = OPERATOR_DEFAULTS["stabilize"],
    ) -> SurfaceOperators:
        """Laplace–Beltrami, gradient, divergence and area weights of the current state.

        The Evolver's current patches and control nets are used as they are; ``evaluate``, ``sigma``
        (for ``evaluate="point"``; ``None``: no recentred weights, as ``evaluate="patch"``) and
        ``area_cells`` and ``stabilize`` are those of :func:`lbspline_rs.surface_operators`, which calls this method
        for an Evolver. It runs on the Evolver's ``n_threads``.
        """
        raw = _core.evolver_surface_operators(self._core, **evolver_options(evaluate, sigma, area_cells, stabilize))
        return from_core(raw, self.n_points)

    def set_points(self, points: Any) -> None:
        """Move the data points to ``points`` (same count) and refit every net in place.

        Patches and the points' parameters are kept, time does not advance. Useful to linearise the
        flow operator (perturb, read the new curvature) or to apply an external deformation.
        """
        pts = as_points(points, "points")
        if pts.shape[0] != self.n_points:
            raise ValueError(f"points: expected {self.n_points} points (the current count), got {pts.shape[0]}")
        self._core.set_points(pts)
        self._geometry_cache = None

    def redistribute(self) -> None:
        """Spread the points evenly along the current surface and rebuild the patches.

        Points move only tangentially (repulsion between neighbours, each move projected back onto
        the point's patch surface) and the centroid of the cloud is kept, so the shape is unchanged
        to the accuracy of the fits; time does not advance. Density control does the same after
        each removal/insertion. Call it on an irregular initial cloud: on spheres, irregular
        samplings (such as a random Poisson-disk cloud) give the curvature operator spurious
        growing modes, evenly spread ones do not (figures: BENCHMARKS.md,
        "Figures behind the defaults and docstrings", "Evolver"). Counted in ``stats["repatches"]``.
        """
        self._core.redistribute()
        self._geometry_cache = None

    def run(
        self,
        until: float,
        callback: Callable[[Evolver], Any] | None = None,
        every: int | None = None,
        progress: bool = False,
        checkpoint: str | os.PathLike[str] | None = None,
        checkpoint_every: int | None = None,
    ) -> Evolver:
        """Step until ``time == until``: whole steps of :attr:`dt`, then one shortened last step
        where ``until - time`` is not a multiple of it.

        Parameters
        ----------
        until : float
            End time (a run whose ``time`` is already at or past it takes no step).
        callback : callable, optional
            ``callback(evolver)`` after every ``every`` steps (default every step); returning
            ``False`` stops the run.
        every : int, optional
        progress : bool
            Show a progress bar (tqdm when installed, else a line on stderr).
        checkpoint : path, optional
            Saved atomically every ``checkpoint_every`` steps, at the end, and when the run is
            interrupted (Ctrl-C, an exception in the callback, or divergence — then the last good
            state is saved); :meth:`load` resumes it bit for bit.
        checkpoint_every : int, optional
            Steps between checkpoints (default: ``every``; 0: only at the end and on interruption).
        """
        until = float(until)
        every = 1 if every is None else _count(every, "every", 1)
        if checkpoint_every is None:
            checkpoint_every = every
        checkpoint_every = _count(checkpoint_every, "checkpoint_every", 0)
        if not np.isfinite(until):
            raise ValueError(f"until: must be a finite time, got {until}")
        dt = self._options["dt"]
        total = max(0, int(np.ceil((until - self.time) / dt - _END_SLACK)))
        bar = _Progress(total, until, enabled=progress)
        try:
            done = 0
            while until - self.time > _END_SLACK * dt:
                remaining = until - self.time
                # The last step is shortened to land on `until` (a step within rounding of dt
                # is taken whole).
                self.step(dt=None if remaining >= dt * (1.0 - _END_SLACK) else remaining)
                done += 1
                bar.update(self.time)
                if checkpoint is not None and checkpoint_every and done % checkpoint_every == 0:
                    self.save(checkpoint)
                if done % every == 0 and callback is not None and callback(self) is False:
                    break
        except BaseException:
            if checkpoint is not None:
                self.save(checkpoint)
            raise
        finally:
            bar.close()
        if checkpoint is not None:
            self.save(checkpoint)
        return self

    # ----------------------------------------------------------------- state
    @property
    def time(self) -> float:
        """Simulated time."""
        return float(self._core.time)

    @property
    def step_count(self) -> int:
        """Steps taken since construction (kept across save/load)."""
        return int(self._core.step_count)

    @property
    def density(self) -> tuple[float, float] | None:
        """Density-control bounds ``(d_min, d_max)`` as multiples of the initial mean spacing, or
        ``None`` when density control is off."""
        density: tuple[float, float] | None = self._options["density"]
        return density

    @property
    def dt(self) -> float:
        """Time step of :meth:`step` (explicit stages may split it into substeps, ``stats["substeps"]``)."""
        return float(self._options["dt"])

    @property
    def points(self) -> NDArray[np.float64]:
        """Current positions, ``(N, 3)``."""
        return self._core.points

    @property
    def n_points(self) -> int:
        """Current number of points (density control changes it)."""
        return int(self._core.n_points)

    @property
    def n_patches(self) -> int:
        """Current number of patches (one per core)."""
        return int(self._core.n_patches)

    @property
    def patch_index(self) -> NDArray[np.int64]:
        """Core patch of every point, ``(N,)``."""
        return self._core.patch_index

    def _geometry(self) -> tuple[NDArray[np.float64], ...]:
        cache = self._geometry_cache
        if cache is None or cache[0] != self.step_count:
            cache = (self.step_count, self._core.geometry())
            self._geometry_cache = cache
        return cache[1]

    @property
    def normals(self) -> NDArray[np.float64]:
        """Outward unit normals of the current state, ``(N, 3)``."""
        return self._geometry()[0]

    @property
    def mean_curvature(self) -> NDArray[np.float64]:
        """``H = (k1 + k2) / 2``, ``(N,)``."""
        return self._geometry()[1]

    @property
    def gaussian_curvature(self) -> NDArray[np.float64]:
        """Gaussian curvature ``K = k1 k2`` at every point, ``(N,)``."""
        return self._geometry()[2]

    @property
    def principal_curvatures(self) -> NDArray[np.float64]:
        """``(k1, k2)`` with ``k1 >= k2``, ``(N, 2)``."""
        return self._geometry()[3]

    @property
    def fields(self) -> Fields:
        """Named per-point fields (``ev.fields["u"] = values``): they travel with the points and are
        saved and loaded with the state. Evolve them with :class:`lbspline_rs.fields.ReactionDiffusion`
        (or read them in a velocity law). Density control maps them: removed points drop their values,
        moved and inserted points get the patch fit of the field at their new parameters, points it
        does not move keep theirs exactly, so a
        smooth field stays close to that function of the new points (figures:
        BENCHMARKS.md, "Figures behind the defaults and docstrings", "Evolver")."""
        return self._fields

    @property
    def stats(self) -> dict[str, float]:
        """Counters and maxima: refinements, sweeps, interpolation error, insertions/removals, re-patches,
        substeps, re-parameterisations, ``implicit_steps`` (explicit MCF steps taken semi-implicitly),
        ``collapses_thinned`` (steps taken again after a part finer than the sampling collapsed and its
        crossing points were removed), ``least_area`` (the least area of the patched surface that mean
        curvature flow has reached: a state above 1.5 times it is torn; 0 before the first MCF step), and
        ``spacing_ratio``: the mean nearest-neighbour spacing now over the initial one (the resolution that
        density control holds)."""
        return dict(self._core.stats)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write an exact checkpoint (atomic): :meth:`load` continues bit for bit."""
        law_meta: dict[str, Any] = (
            {"kind": "callable"}
            if self._callback is not None
            else {"kind": self._law_name, "params": [float(p) for p in self._law_params]}
        )
        state = dict(self._core.get_state())
        state.update({_FIELD_PREFIX + k: v for k, v in self._fields.items()})
        meta = {
            "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self._options.items()},
            "law": law_meta,
            "fields": list(self._fields),
        }
        save_checkpoint(path, "Evolver", state, meta)

    @classmethod
    def load(cls, path: str | os.PathLike[str], velocity: VelocityLaw | None = None) -> Evolver:
        """Restore a checkpoint written by :meth:`save`.

        Built-in laws are restored from the file; a callable law must be passed again as ``velocity``.
        """
        arrays, meta = load_checkpoint(path, "Evolver")
        try:
            opts = dict(meta["options"])
            law = dict(meta["law"])
            kind = law["kind"]
        except (KeyError, TypeError, ValueError):
            raise CheckpointError(
                f"path: {path} holds no Evolver options or law (written by another version?)"
            ) from None
        if isinstance(opts.get("density"), list):
            opts["density"] = tuple(opts["density"])
        if velocity is None:
            if kind == "callable":
                raise ValueError("velocity: this checkpoint was written with a callable law; pass it again")
            if kind not in ("mcf", "translation", "rotation"):
                raise CheckpointError(f"path: {path} holds an unknown velocity law {kind!r}")
            builtin: dict[str, Callable[[Any], VelocityLaw]] = {
                "mcf": lambda p: MeanCurvatureFlow(p[0]),
                "translation": lambda p: RigidTranslation(tuple(p)),
                "rotation": lambda p: RigidRotation(tuple(p[:3]), tuple(p[3:])),
            }
            velocity = builtin[law["kind"]](law["params"])
        self = cls.__new__(cls)
        # `duplicates` concerns the input cloud only: a checkpoint's points are distinct.
        known = set(inspect.signature(cls.__init__).parameters) - {"self", "points", "velocity", "duplicates"}
        try:
            if set(opts) != known:
                raise KeyError
            self._options = cls._validate(**opts)
        except (TypeError, KeyError):
            raise CheckpointError(f"path: {path} holds options this version does not know: {sorted(opts)}") from None
        self._law_name, self._law_params, self._callback = cls._law(velocity)
        self._check_integrator()
        self._velocity = velocity
        if "points" not in arrays:
            raise CheckpointError(f"path: {path} holds no points")
        fields = {name: arrays.pop(_FIELD_PREFIX + name) for name in meta.get("fields", [])}
        self._core = _core.Evolver(arrays["points"], **self._core_kwargs(), state=arrays)
        self._fields = Fields(lambda: self.n_points)
        for name, values in fields.items():
            self._fields[name] = values
        return self

    def to_pyvista(self) -> Any:
        """The current cloud as a ``pyvista.PolyData`` with normals, H, K and the fields as point
        arrays (see :func:`lbspline_rs.plotting.to_pyvista`; pyvista is an optional extra)."""
        from .plotting import to_pyvista

        return to_pyvista(
            self.points,
            self.normals,
            mean_curvature=self.mean_curvature,
            gaussian_curvature=self.gaussian_curvature,
            **dict(self._fields),
        )

    def __repr__(self) -> str:
        return f"Evolver(n_points={self.n_points}, n_patches={self.n_patches}, time={self.time:.6g}, dt={self.dt:g})"


class _Progress:
    """tqdm when installed, else a plain stderr line; shows simulated time."""

    def __init__(self, total: int, until: float, enabled: bool) -> None:
        self.enabled = enabled
        self.until = until
        self.bar = None
        self.last = 0.0
        if not enabled:
            return
        try:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="step", desc="evolving")
        except ImportError:
            self.bar = None
        self.start = _time.perf_counter()

    def update(self, t: float) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(f"t={t:.4g}/{self.until:g}")
        elif _time.perf_counter() - self.last > 0.5:
            self.last = _time.perf_counter()
            print(f"\revolving: t = {t:.4g} / {self.until:g}", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.enabled:
            print(file=sys.stderr)
