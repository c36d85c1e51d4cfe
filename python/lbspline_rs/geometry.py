"""Static differential geometry of a point cloud from localized B-spline patches (paper 3.1–3.4).

:func:`estimate_geometry` partitions the cloud into compact core patches, extends each by its
overlap, fits a (Gaussian-weighted) tensor-product B-spline height patch in the local PCA frame and
evaluates the fundamental forms at every core point. Everything runs in Rust, rayon across
patches, with the GIL released; results do not depend on the number of threads.
"""

from __future__ import annotations

import contextvars
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._validate import as_cloud, as_float_array, duplicate_rule, far_offset, first_occurrences
from ._validate import integer_at_least as _int

__all__ = ["estimate_geometry", "Geometry", "Quality"]

Array = NDArray[np.float64]
#: The public defaults, from the Rust option structs (``Options::default()`` in ``src/patch/mod.rs``;
#: docs/architecture.md, Defaults).
_D: dict[str, Any] = _core.defaults()["estimate_geometry"]

_MODES = ("lsq", "square", "auto")
_WEIGHTS = ("gaussian", "uniform")
_EVALUATE = ("patch", "point")
_ORIENT = ("outward", "inward", "consistent")


@dataclass(frozen=True)
class Quality:
    """Per-point record of the fit behind each point's geometry (all arrays of length N)."""

    patch_index: NDArray[np.int64]
    condition_number: Array
    """``kappa_2`` of the (weighted) collocation matrix of the patch (estimated for least squares)."""
    residual: Array
    """RMS height residual of the patch fit, in the cloud's length units."""
    least_squares: NDArray[np.bool_]
    """The patch was fitted by least squares (always in mode 'lsq'; the fallback in 'square'/'auto')."""
    swept: NDArray[np.bool_]
    """A rotation sweep was run (kappa at omega = 0 exceeded ``sweep_above``)."""
    refinements: NDArray[np.int64]
    """Knot insertions of the Greville refinement of the patch (0: not needed)."""
    ok: NDArray[np.bool_]
    """False where the patch was degenerate; the geometry there is NaN."""
    pointwise: NDArray[np.bool_]
    """The patch spanned a large angle (PCA thickness above ``refit_above``) and its core points
    were refitted one by one, each on its own patch."""
    noise: Array
    """Estimated noise (standard deviation, length units) around the point: the residual of the
    widest fit whose residual stayed at the level of the small one (``scale="auto"``; see
    :func:`estimate_geometry`), else the residual of the point's fit."""
    support: NDArray[np.int64]
    """Points in the support of the fit that gave the point's geometry (core + overlap): the chosen
    scale; on a faceted cloud (a mesh resampled on its triangles), the points of the point's jet
    where it took one (see :func:`estimate_geometry`)."""
    spacing: Array
    """Distance to the point's nearest neighbour among its fine patch's points (the cloud's nearest
    neighbour wherever that lies in the patch): the local sampling scale of the other fields."""
    curvature_outlier: NDArray[np.bool_]
    """The curvature is beyond what the sampling resolves: a principal radius of curvature below
    two spacings (``max |k| * spacing > 0.5``: creases, corners, spikes of noise), or not finite.
    Treat such curvatures as flagged, not as large numbers."""
    confidence: Array
    """In ``[0, 1]``: ``exp(-2 (noise / spacing)^2)``, times ``1 / (1 + max(0, log10(kappa) - 6))``
    for ill-conditioned fits, and 0 where the fit failed or the curvature is an outlier. 1 on clean
    smooth samples; about 0.9 at noise of a quarter of the spacing, 0.1 at noise of the spacing."""
    crease: NDArray[np.bool_]
    """The point's patch straddles a sharp edge (a crease or corner of a CAD part): its residual
    exceeded a fiftieth of the spacing where its neighbours' fits were much better (see
    ``one_sided``). Points at a crease with no one-sided fit have their curvatures flagged
    (``curvature_outlier``): their normals average the two faces."""
    one_sided: NDArray[np.bool_]
    """The point's geometry comes from a neighbouring patch on its own face of a sharp edge, one
    that fits at least 4 times better and passes through the point (docs/architecture.md, Sharp
    edges), instead of the patch that straddles the edge."""
    two_sheets: NDArray[np.bool_]
    """The point's patch took both faces of a thin part (a plate or tube a few spacings across) and
    was fitted once per face; the point has its own face's fit."""
    component: NDArray[np.int64]
    """The connected component of the point in the graph over which its normal's sign was
    propagated, in ``0 .. n_components - 1``: the points whose signs were decided together (each
    component is turned outward, or kept consistent, as one)."""


@dataclass(frozen=True)
class Geometry:
    """Per-point geometry; ``H = (k1 + k2) / 2`` is positive on a sphere with outward normals."""

    normals: Array
    mean_curvature: Array
    gaussian_curvature: Array
    principal_curvatures: Array
    principal_directions: Array
    quality: Quality
    n_patches: int
    n_components: int

    def __len__(self) -> int:
        return int(self.normals.shape[0])

    def to_pyvista(self, points: Any) -> Any:
        """``points`` as a ``pyvista.PolyData`` carrying this geometry (normals, H, K, k1, k2) as point
        arrays (see :func:`lbspline_rs.plotting.to_pyvista`; pyvista is an optional extra)."""
        from .plotting import to_pyvista

        return to_pyvista(
            points,
            self.normals,
            mean_curvature=self.mean_curvature,
            gaussian_curvature=self.gaussian_curvature,
            principal_curvatures=self.principal_curvatures,
        )


def _float(value: Any, name: str, positive: bool = True) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a real number, got {value!r}") from None
    if not np.isfinite(out) or (positive and out <= 0):
        raise ValueError(f"{name}: must be a {'positive ' if positive else ''}finite number, got {value!r}")
    return out


def _choice(value: Any, name: str, options: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name}: expected one of {options}, got {value!r}")
    return value


def estimate_geometry(
    points: Any,
    *,
    core_size: int = _D["core_size"],
    overlap: int = _D["overlap"],
    degree: int = _D["degree"],
    n_ctrl: int | None = None,
    mode: str = _D["mode"],
    weights: str | None = _D["weights"],
    sigma: float = _D["sigma"],
    evaluate: str = _D["evaluate"],
    refine_tol: float = _D["refine_tol"],
    max_refine: int = _D["max_refine"],
    orient: Any = _D["orient"],
    sweep_above: float | None = _D["sweep_above"],
    sweep_steps: int = _D["sweep_steps"],
    sigma_min_tol: float = _D["sigma_min_tol"],
    kappa_max: float = _D["kappa_max"],
    refit_above: float | None = _D["refit_above"],
    refit_residual: float = _D["refit_residual"],
    refit_overlap: int = _D["refit_overlap"],
    refit_sigma: float = _D["refit_sigma"],
    n_threads: int | None = None,
    duplicates: str = "merge",
    scale: str = "auto",
) -> Geometry:
    """Normals, mean/Gaussian/principal curvatures and principal directions of a point cloud.

    Parameters
    ----------
    points : (N, 3) array_like
        Samples of a smooth surface, closed or open (patches at a boundary are one-sided); any
        numeric dtype or layout; NaN/inf and clouds on one line are refused. Exact duplicates
        follow ``duplicates``. A cloud far from the origin (its bounding box's centre farther from it
        than the box's diagonal: georeferenced scans) is moved to its own centre internally, which
        changes no normal or curvature but keeps the rounding of the coordinates small.
    core_size : int
        Target number of points per core patch (paper ``m_c``). Cores are the Voronoi cells of seeds
        placed along an advancing front, so they are compact and their sizes vary around this.
    overlap : int
        Points added to each core from around its center (paper ``m_b``); a patch must hold at least
        the ``n_ctrl**2`` unknowns of the fit, so ``overlap >= n_ctrl**2 - 1``.
    degree : int
        B-spline degree in u and v. The default 4 reproduces quartic height terms; with degree 3 the
        mean-curvature error on the sphere misses the 1.5e-3 target of BENCHMARKS.md,
        "Static geometry (issue 3)" (figures: BENCHMARKS.md,
        "Figures behind the defaults and docstrings", "estimate_geometry").
    n_ctrl : int, optional
        Control points per direction (default ``degree + 1``: one Bézier element per patch).
    mode : {'lsq', 'square', 'auto'}
        'lsq': weighted least squares over the whole patch. 'square': the paper's square
        interpolation on ``n_ctrl**2`` points with the rotation sweep (section 3.3), falling back
        to least squares when ``sigma_min < sigma_min_tol``. 'auto': square where its best
        condition number is at most ``kappa_max``, least squares elsewhere.
    weights : {'gaussian', 'uniform'} or None
        Gaussian weights ``exp(-d^2 / (2 (sigma rho)^2))`` of the distance ``d`` to the evaluation
        point (``rho``: patch radius) — the default, needed for stable curvature flows — or none.
    sigma : float
        Width of the Gaussian relative to the patch radius.
    evaluate : {'patch', 'point'}
        'patch': one fit per patch weighted around its center, evaluated at every core point (the
        paper). 'point': one Gaussian-weighted fit per core point, centred on it.
    refine_tol, max_refine :
        Greville-deviation refinement (section 3.4): knots are inserted while the deviation exceeds
        ``refine_tol`` times the patch diameter (at most ``max_refine`` times). Knot insertion does
        not change the surface, so it does not change the static geometry.
    orient : 'outward' | 'inward' | 'consistent' | (3,) viewpoint | (N, 3) reference normals
        Normals are made consistent across the patch graph and then outward (or inward) by the
        signed volume of each connected component; a viewpoint turns every normal towards it;
        reference normals choose each normal's side. With 'outward', 'inward' or 'consistent'
        (docs/architecture.md, Orientation), a clean cloud's signs are checked on its sheets and
        by the winding number. Where the fine fits are rough (thin parts, coarse samplings) the
        signs are redone point by point over a neighbour tree, outward by ray parity and the
        winding number. Where noise took most points to the wide fits, a last vote of each
        point's own-sheet neighbours turns back small clusters of wrong signs.
    sweep_above, sweep_steps : rotations ``omega in [0, pi/2)`` (``sweep_steps`` of them) are tried
        only where the condition number at ``omega = 0`` exceeds ``sweep_above`` (a quarter turn
        leaves it unchanged). Default: 1e3 for 'square'/'auto' (where it lowers the normal error
        on the ellipsoid many times), never for 'lsq' (where it changes little); figures:
        BENCHMARKS.md, "Figures behind the defaults and docstrings", "estimate_geometry".
    refit_above, refit_residual, refit_overlap, refit_sigma :
        Coarse sampling. A patch that spans a large angle of the surface biases its height fit:
        where its PCA thickness ``t = sqrt(lambda_3 / (lambda_1 + lambda_2))`` exceeds
        ``refit_above`` (a spherical cap of angular radius ``theta`` has ``t ~ theta / 4.9``, a
        cylinder ``theta / 11.3``), its core points are refitted one by one, each on its own patch
        of its ``refit_overlap`` nearest neighbours, fitted by least squares with Gaussian weights
        of width ``refit_sigma`` whatever ``mode`` and ``weights`` say (core size 1; the Evolver
        does not use it). On coarse samplings of the torus (1, 0.3) this cuts the H error several
        times. Narrow fits amplify noise, so this runs only where the median over the thick patches
        of ``residual / (rho t**6)`` (``rho``: patch radius) is at most ``refit_residual`` and the
        median of ``residual / (rho t)`` at most 0.25 (a thickness that noise makes leaves about half
        of it unexplained, whereas exact samples leave at most 0.03): the
        default lets exact samples of the torus and of the finer ellipsoids (2, 1, 1.5) through
        (the coarsest ellipsoids keep their wide fits) and stops clouds with noise of 1e-4 of the
        size from moderate N up; it is calibrated for degree 4 (a cubic's residual grows faster and
        stays above it). On the unit sphere it does not trigger at the sizes measured, on the
        ellipsoid it refits only a small part; ``Quality.pointwise`` shows where it ran and
        ``refit_above=None`` turns it off. Where the bias still dominates the noise (coarse tori
        with noise of 1e-4 to 1e-3 of the size) it gives better normals but somewhat larger H
        errors. Figures:
        BENCHMARKS.md, "Figures behind the defaults and docstrings", "estimate_geometry", and
        ``benchmarks/results_coarse.md``.
    n_threads : int, optional
        Threads of a private pool (default: rayon's global pool, ``RAYON_NUM_THREADS`` or one per
        core); results are identical for any value.
    duplicates : {"merge", "error"}
        Exact duplicate points (the same rule as :class:`~lbspline_rs.Evolver`'s): ``"merge"`` fits
        each distinct point once (duplicates would shrink the patches below the fit's unknowns) and
        gives every copy the geometry of its point; ``"error"`` refuses the cloud, naming a repeated
        row.
    scale : {"auto", "fixed"}
        ``"fixed"``: every point's geometry comes from the patches described by the options above.
        ``"auto"`` (default): those patches are the finest scale, used wherever the cloud is clean.
        Where their residual is noise rather than the shape (measured noise above a hundredth of
        the spacing), the points are also fitted by quadratic patches of about 166, 332 and 664 points
        (Mitra & Nguyen's adaptive scale: wider supports average the noise out, low degrees keep
        the bias of the wider support small). A point climbs to a wider scale while the residual
        of the wider fit stays close to that of the finer one (within 3 times for the first, 1.5
        for the next ones), which is what noise does (a residual of noise does not grow with the
        support), whereas the residual of a fit that cannot follow the shape grows as a power of
        the support's radius; the two widest scales are taken only where the noise exceeds 0.15
        and 0.5 of the spacing. The decision is made per patch of the wider fit, so neighbours
        share it. A point of a wider scale then takes the mean of its neighbours' fits carried to
        it to first order (normal and shape operator, over about one core of its scale), which
        averages out the patch-to-patch scatter of the noisy fits. ``Quality.noise`` and
        ``Quality.support`` report the estimate and the chosen scale per point. Clean clouds cost
        one nearest-neighbour query.

        A cloud sampled on flat facets (a mesh resampled on its triangles: many points lie exactly
        on a plane with their neighbours) stands for the smooth surface of its polyhedron, which
        the fine fits would follow kink by kink. There each fine-scale point takes a second-order
        jet (a total-degree-2 height) over its 24 nearest points whose normals turn by less than
        60 degrees, refitted without the points far off it, and put on its normal's side; a
        point whose neighbours all lie exactly on its plane keeps its fit. ``Quality.support`` is
        the jet's point count there (docs/architecture.md, Faceted clouds).

    Sharp edges (CAD parts, a cube's edges) need no option: a patch whose fit leaves more than a
    fiftieth of the spacing where a neighbouring patch on one face fits at least 4 times better
    straddles an edge, and its points take the geometry of such a neighbour that passes through
    them (``Quality.one_sided``); points on the edge itself keep the straddling fit, with
    ``Quality.crease`` set and their curvatures flagged (docs/architecture.md, Sharp edges).

    Returns
    -------
    Geometry
    """
    options = dict(
        core_size=core_size,
        overlap=overlap,
        degree=degree,
        n_ctrl=n_ctrl,
        mode=mode,
        weights=weights,
        sigma=sigma,
        evaluate=evaluate,
        refine_tol=refine_tol,
        max_refine=max_refine,
        orient=orient,
        sweep_above=sweep_above,
        sweep_steps=sweep_steps,
        sigma_min_tol=sigma_min_tol,
        kappa_max=kappa_max,
        refit_above=refit_above,
        refit_residual=refit_residual,
        refit_overlap=refit_overlap,
        refit_sigma=refit_sigma,
        n_threads=n_threads,
        duplicates=duplicates,
        scale=scale,
    )
    duplicates = duplicate_rule(duplicates)
    if scale not in ("auto", "fixed"):
        raise ValueError(f"scale: expected 'auto' or 'fixed', got {scale!r}")
    if n_threads is not None:
        n_threads = _int(n_threads, "n_threads", 1)
    pts = as_cloud(points, "points", distinct=duplicates == "error", n_threads=n_threads)
    degree = _int(degree, "degree", 1)
    if degree > 5:  # as for the Evolver; higher degrees need >= 49 points per patch and gain nothing
        raise ValueError(f"degree: must be in 1..5, got {degree}")
    n_ctrl = degree + 1 if n_ctrl is None else _int(n_ctrl, "n_ctrl", 1)
    core_size = _int(core_size, "core_size", 1)
    overlap = _int(overlap, "overlap", 0)
    mode = _choice(mode, "mode", _MODES)
    weights = _choice("uniform" if weights is None else weights, "weights", _WEIGHTS)
    evaluate = _choice(evaluate, "evaluate", _EVALUATE)
    sigma = _float(sigma, "sigma")
    refine_tol = _float(refine_tol, "refine_tol")
    max_refine = _int(max_refine, "max_refine", 0)
    sweep_steps = _int(sweep_steps, "sweep_steps", 1)
    # None: the core's default for the mode (``FitOptions::default_sweep_above``).
    if sweep_above is not None:
        try:
            sweep_above = float(sweep_above)
        except (TypeError, ValueError):
            raise ValueError(f"sweep_above: expected a real number or None, got {sweep_above!r}") from None
        if np.isnan(sweep_above):
            raise ValueError("sweep_above: must not be NaN")
    sigma_min_tol = _float(sigma_min_tol, "sigma_min_tol", positive=False)
    if sigma_min_tol < 0:
        raise ValueError(f"sigma_min_tol: must be >= 0, got {sigma_min_tol!r}")
    if mode != "lsq" and core_size > n_ctrl * n_ctrl:
        raise ValueError(
            f"core_size: mode {mode!r} interpolates n_ctrl**2 = {n_ctrl * n_ctrl} points per patch, so cores of "
            f"core_size = {core_size} points cannot be interpolated (every patch would fall back to least squares); "
            f"use core_size <= {n_ctrl * n_ctrl} or mode='lsq'"
        )
    kappa_max = _float(kappa_max, "kappa_max")
    if refit_above is not None:
        refit_above = _float(refit_above, "refit_above", positive=False)
        if refit_above < 0:
            raise ValueError(f"refit_above: must be >= 0 or None, got {refit_above!r}")
    refit_residual = _float(refit_residual, "refit_residual")
    refit_overlap = _int(refit_overlap, "refit_overlap", n_ctrl * n_ctrl - 1)
    refit_sigma = _float(refit_sigma, "refit_sigma")
    viewpoint = None
    reference = None
    if isinstance(orient, str):
        orient_kind = _choice(orient, "orient", _ORIENT)
    elif orient is None:
        orient_kind = "consistent"
    else:
        arr = as_float_array(orient, "orient")
        if arr.shape == (3,):
            orient_kind, viewpoint = "viewpoint", arr
        elif arr.shape == pts.shape:
            orient_kind, reference = "reference", arr
        else:
            raise ValueError(
                f"orient: expected 'outward', 'inward', 'consistent', a (3,) viewpoint or ({pts.shape[0]}, 3) "
                f"reference normals, got an array of shape {arr.shape}"
            )
    dup = first_occurrences(pts, n_threads)
    if dup is not None:
        keep, where = dup
        ref = None if reference is None else np.ascontiguousarray(reference[keep])
        tile = _TILE.get()
        if tile is not None:  # a tile's own points among the merged ones (lbspline_rs.dask)
            tile["own"] = np.asarray(tile["own"])[keep]
        return _expand(estimate_geometry(pts[keep], **{**options, "orient": orient if ref is None else ref}), where)
    offset = far_offset(pts, n_threads)
    if offset is not None:
        pts = pts - offset
        if viewpoint is not None:
            viewpoint = viewpoint - offset

    # The fine pass's straddling normals at its one-sided points (crease_pass), for the signs.
    smoothed: list[tuple[NDArray[np.bool_], NDArray[np.float64]]] = []

    # The fine pass's check of its own signs (its kd-tree reused), which the core runs only on a
    # clean cloud (every residual within _CLEAN_BELOW spacings): the clean branch below.
    checks: list[tuple[bool, float, int, int]] = []

    def fit(core: int, over: int, deg: int, nc: int, sig: float, refit: float | None, mode_: str) -> Geometry:
        raw = _core.estimate_geometry(
            pts,
            core,
            over,
            deg,
            nc,
            mode_,
            weights,
            sig,
            evaluate,
            refine_tol,
            max_refine,
            orient_kind,
            viewpoint=viewpoint,
            reference=reference,
            sweep_above=sweep_above,
            sweep_steps=sweep_steps,
            sigma_min_tol=sigma_min_tol,
            kappa_max=kappa_max,
            refit_above=refit,
            refit_residual=refit_residual,
            refit_overlap=refit_overlap,
            refit_sigma=refit_sigma,
            n_threads=n_threads,
            sign_check=(_SIGN_CHECK_POINTS, _CLEAN_BELOW) if not smoothed and orient_kind in _ORIENT else None,
        )
        n = pts.shape[0]
        if not smoothed:
            smoothed.append((np.asarray(raw["one_sided"]), np.asarray(raw["smoothed_normals"])))
            if raw["sign_check"] is not None:
                checks.append(raw["sign_check"])
        quality = Quality(
            patch_index=raw["patch_index"],
            condition_number=raw["condition_number"],
            residual=raw["residual"],
            least_squares=raw["least_squares"],
            swept=raw["swept"],
            refinements=raw["refinements"],
            ok=raw["ok"],
            pointwise=raw["pointwise"],
            noise=np.array(raw["residual"], dtype=np.float64),
            support=np.full(n, core + over, dtype=np.int64),
            spacing=np.asarray(raw["spacing"]),
            # Filled in by `_flagged` from the final geometry.
            curvature_outlier=np.zeros(n, dtype=bool),
            confidence=np.zeros(n),
            crease=np.asarray(raw["crease"]),
            one_sided=np.asarray(raw["one_sided"]),
            two_sheets=np.asarray(raw["two_sheets"]),
            component=np.asarray(raw["component"], dtype=np.int64),
        )
        return Geometry(
            normals=raw["normals"],
            mean_curvature=raw["mean_curvature"],
            gaussian_curvature=raw["gaussian_curvature"],
            principal_curvatures=raw["principal_curvatures"],
            principal_directions=raw["principal_directions"],
            quality=quality,
            n_patches=int(raw["n_patches"]),
            n_components=int(raw["n_components"]),
        )

    fine = fit(core_size, overlap, degree, n_ctrl, sigma, refit_above, mode)
    h = fine.quality.spacing
    with np.errstate(invalid="ignore", divide="ignore"):
        rough = bool(np.nanmax(fine.quality.residual / h, initial=0.0) > _CLEAN_BELOW)
    if scale == "auto":
        fine, unblended = _adaptive_scale(
            pts, fine, lambda core, over: fit(core, over, 2, 3, _D["sigma"], None, "lsq"), h, n_threads
        )
    else:
        unblended = fine.normals
    at_fine_scale = np.ascontiguousarray(fine.quality.support == core_size + overlap)
    mostly_fine = at_fine_scale.mean() >= _POINT_SIGNS_ABOVE
    redo = orient_kind in _ORIENT and (mostly_fine or not _noise_depth(fine, h) > _POINT_SIGNS_NOISE)
    # Wild fits given their PCA planes (wild_), and every point whose curvature is flagged with them.
    outliers = wild_ = np.zeros(pts.shape[0], dtype=bool)
    if checks:  # the core checked the signs: orient outward, inward or consistent, and a clean cloud
        # Clean: the patch signs stand unless they disagree on a sheet somewhere, but their signed
        # volume can mislead (a gear's bore and teeth), so a clear winding number has the last
        # word on the side.
        # (_core.check_signs on the fine normals, run by the fine pass with its own kd-tree.)
        disagree, side, rays, voted = checks[0]
        redo = disagree
        # +1 / -1: the test says outward / inward; 0: unclear. Either may flip the cloud if the
        # other does not say the opposite (a CAD mesh's uneven vertices leave the winding number
        # weak; a holey scan misleads the rays).
        wind = np.sign(side) if abs(side) >= _CLEAR_SIDE else 0.0
        ray = np.sign(rays) if voted >= _SIGN_CHECK_VOTES and abs(rays) >= 0.5 * voted else 0.0
        verdict = wind if ray == 0 else (ray if wind in (0.0, ray) else 0.0)
        want = {"outward": 1.0, "inward": -1.0}.get(orient_kind, 0.0)
        if not disagree and verdict * want < 0:
            fine = _flipped(fine, np.ones(pts.shape[0], dtype=bool))
    tile = _TILE.get()
    if tile is not None and not checks and orient_kind in _ORIENT:
        # A tile of lbspline_rs.dask: its counts for the cloud-wide rule, and the rule's verdict
        # over the whole cloud where the client gives it (docs/architecture.md, Scale-out, step 4).
        own = np.asarray(tile["own"], dtype=bool)
        with np.errstate(invalid="ignore", divide="ignore"):
            depth = fine.quality.noise[own] / h[own]
        tile["stats"] = {
            "n_own": int(own.sum()),
            "n_fine": int(at_fine_scale[own].sum()),
            "n_valid": int((~np.isnan(depth)).sum()),
            "n_above": int((depth > _POINT_SIGNS_NOISE).sum()),
            "redo": bool(redo),
        }
        if tile.get("point_signs") is not None:
            redo = bool(tile["point_signs"])
    if tile is not None:  # (the tile splits the units of signs redone point by point: lbspline_rs.dask)
        tile["redone"] = bool(redo)
        tile["mostly_fine"] = bool(mostly_fine)
    if redo:
        # The patch signs hold on clean, smooth clouds whose signs agree on every sheet, and on
        # clouds whose noise took most points to wider fits; elsewhere (thin parts, coarse
        # samplings) the signs are redone point by point: docs/architecture.md, Orientation.
        noise = np.nan_to_num(fine.quality.noise, nan=0.0, posinf=0.0)
        # Wild fits give way to their PCA planes with scale="auto" (with scale="fixed" nothing
        # tells a wild fit from a noisy one). Where most points kept the fine scale the wide ones
        # count too: on the coarse meshes they are coarse parts the scale test took for noise
        # (dino: 25 % inward without them, 2.5 % with). In a noisy cloud a 16-point PCA is no
        # guide at the wide points (the 1.2 %-noise torus: 5 % inward with them, 0 without).
        substitute = (np.ones_like(at_fine_scale) if mostly_fine else at_fine_scale) & (scale == "auto")
        # The signs propagate over the straddling fits' normals where one-sided fits stand in at a
        # sharp edge (the face normals turn by 90 degrees there and would cut the tree of signs:
        # the couplingdown resampling came out 18 % inward), on the side of the point's normal.
        # The signs are decided on the normals as the fits gave them, before the blending of the
        # wide scales (whose normals lie within a few degrees, on the same side): the sign tree and
        # the rays were tuned on those, and the elk's noisy resampling came out 8 % inward on them,
        # 39 % on the blended ones.
        sign_normals = unblended
        sided, straddling = smoothed[0]
        m = at_fine_scale & fine.quality.one_sided
        if m.any():
            own = np.empty_like(sign_normals)
            own[sided] = straddling
            own = own[m]
            sign_normals = np.array(sign_normals, copy=True)
            sign_normals[m] = own * np.where(np.einsum("ij,ij->i", own, sign_normals[m]) < 0, -1.0, 1.0)[:, None]
        # A tile of a small cloud cut into tiles casts its rays among the whole cloud's discs and
        # orients to the side asked for (lbspline_rs.dask, WHOLE_RAYS_BELOW).
        tile_rays = tile.get("rays") if tile is not None else None
        kind = orient_kind
        if tile is not None and tile_rays is not None:
            centres, disc_normals, radius, gap = tile_rays
            if offset is not None:
                centres = centres - offset
            tile_rays, kind = (np.ascontiguousarray(centres), disc_normals, radius, gap), tile["rays_orient"]
        flip, wild, plane, labels = _core.reorient(
            pts, sign_normals, noise, substitute, kind, n_threads, rays=tile_rays
        )
        fine = _flipped(fine, flip)
        # The signs were decided over the point graph now: its components are the ones that count.
        comp = labels.astype(np.int64)
        fine = dataclasses.replace(
            fine,
            quality=dataclasses.replace(fine.quality, component=comp),
            n_components=int(comp.max(initial=-1)) + 1,
        )
        if wild.any():
            fine = _planar(fine, wild, plane)
            outliers = wild_ = wild
    if orient_kind in _ORIENT and scale == "auto" and not checks and not mostly_fine:
        # Noise took most points to the wide fits. Whichever way their signs were decided, a few
        # clusters of points come out turned among right neighbours, and they take the sign of
        # the neighbours on their own sheet: docs/architecture.md, Orientation, step 4. (Not where
        # most points kept the fine scale: on the clean resamplings of coarse meshes the vote
        # turned as many right points as wrong ones.)
        turned = _core.vote_signs(pts, fine.normals, n_threads)
        if turned.any():
            fine = _flipped(fine, turned)
    if orient_kind in ("outward", "inward") and tile is None:
        # Components inside others (a cavity's wall): docs/architecture.md, Orientation, stage 5.
        nested = _nested_flips(
            pts, fine.normals, fine.quality.spacing, fine.quality.component, orient_kind == "outward", n_threads
        )
        if nested is not None:
            fine = _flipped(fine, nested[fine.quality.component])
    if scale == "auto" and rough:
        # A cloud sampled on flat facets (a resampled mesh) stands for the smooth surface of its
        # polyhedron: second-order jets there (docs/architecture.md, Faceted clouds). A clean
        # cloud (every fine residual within _CLEAN_BELOW spacings) has no kinks to smooth.
        # A fit exact to rounding (a grid on a cylinder beside a CAD part's flat caps) is kept. One
        # that bends by more than half a radian per spacing (a coarse mesh's sharper kinks, a
        # cube's corner) takes the jet's normal, but its curvature stays flagged: no one smooth
        # sheet need pass there.
        q = fine.quality
        with np.errstate(invalid="ignore", divide="ignore"):
            exact = ~(q.residual / h > _EXACT_BELOW)
            pc = fine.principal_curvatures
            kmax = np.maximum(np.abs(pc[:, 0]), np.abs(pc[:, 1]))
            outliers = outliers | ~np.isfinite(kmax) | (kmax * h > 0.5)  # (as `_flagged` flags them)
        fine = _faceted(pts, fine, at_fine_scale & ~wild_ & ~exact, q.crease & ~q.one_sided, n_threads)
    return _flagged(fine, h, outliers if outliers.any() else None, n_threads)


def _faceted(
    pts: NDArray[np.float64],
    geo: Geometry,
    eligible: NDArray[np.bool_],
    straddling: NDArray[np.bool_],
    n_threads: int | None,
) -> Geometry:
    """``geo`` with the ``eligible`` points' geometry from second-order jets if the cloud is
    faceted (``_core.facet_geometry``; ``straddling``: the points whose fit straddles a crease),
    their ``quality.support`` the points per jet."""
    got = _core.facet_geometry(
        pts,
        geo.normals,
        geo.mean_curvature,
        geo.gaussian_curvature,
        geo.principal_curvatures,
        geo.principal_directions,
        np.ascontiguousarray(geo.quality.spacing),
        np.ascontiguousarray(eligible),
        np.ascontiguousarray(straddling),
        n_threads,
    )
    if got is None:
        return geo
    (normals, mean, gauss, k12, dirs), support = got
    used = support > 0
    if not used.any():
        return geo
    return dataclasses.replace(
        geo,
        normals=normals,
        mean_curvature=mean,
        gaussian_curvature=gauss,
        principal_curvatures=k12,
        principal_directions=dirs,
        quality=dataclasses.replace(geo.quality, support=np.where(used, support.astype(np.int64), geo.quality.support)),
    )


def _noise_depth(geo: Geometry, h: NDArray[np.float64]) -> float:
    """The median noise estimate in spacings (0 for an empty cloud)."""
    if not h.size:
        return 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        return float(np.nanmedian(geo.quality.noise / h))


def _flagged(
    geo: Geometry, h: NDArray[np.float64], wild: NDArray[np.bool_] | None = None, n_threads: int | None = None
) -> Geometry:
    """``geo`` with the quality fields that need the spacing: spacing, curvature outliers, confidence
    (``wild``: points whose normal is their PCA plane's, whose fit's curvatures are outliers)."""
    q = geo.quality
    # (src/patch/confidence.rs: the definitions, in one pass of the core.)
    c = np.ascontiguousarray
    outlier, conf = _core.quality_flags(
        c(geo.principal_curvatures, dtype=np.float64),
        c(h, dtype=np.float64),
        c(q.noise, dtype=np.float64),
        c(q.condition_number, dtype=np.float64),
        c(q.ok, dtype=bool),
        c(q.crease, dtype=bool),
        c(q.one_sided, dtype=bool),
        None if wild is None else c(wild, dtype=bool),
        n_threads,
    )
    return dataclasses.replace(
        geo,
        quality=dataclasses.replace(q, curvature_outlier=outlier, confidence=conf),
    )


#: The wider scales of ``scale="auto"``: (core_size, overlap) of quadratic, Gaussian-weighted
#: least-squares patches, and the noise (a fraction of the spacing) above which each pays off (noise
#: of a quarter of the spacing needs about 300 points per fit, noise of the spacing about 600:
#: BENCHMARKS.md, "Real clouds").
_WIDER_SCALES = ((16, 150, 0.0), (32, 300, 0.15), (64, 600, 0.5))
#: A cloud whose fine residuals are all below this fraction of the spacing is clean: no wider fit.
_CLEAN_BELOW = 0.01
#: Components of at least this many points are tested for lying inside others (`_nested_flips`);
#: a smaller one is a stray cluster, whose side its own signs decide well enough.
_OTHER_COMPONENT_POINTS = 64
#: Test points of a component for the winding number of the others (`_nested_flips`), and how
#: near an integer their median must be to count as a depth.
_NESTED_SAMPLES = 32
_NESTED_CLEAR = 0.25
#: A fine fit whose residual is below this fraction of the spacing is exact and takes no facet jet
#: (smooth parts of a CAD cloud: a capped cylinder's grid-sampled side leaves 5e-6; the resampled
#: meshes' fits leave above it at 97-99 % of their points).
_EXACT_BELOW = 1e-3
#: The point signs run where at least this fraction of the points kept the fine scale (the coarse
#: development meshes keep 44-100 %), or where the median noise is at most this many spacings:
#: beyond, the rays start inside the point's own noisy shell (10^6 points at 6.5 spacings of noise
#: came out 99.7 % inward) and the wide fits' patch signs are right (BENCHMARKS.md, "Orientation
#: point by point").
_POINT_SIGNS_ABOVE, _POINT_SIGNS_NOISE = 0.25, 3.0


def _point_signs_rule(n_own: int, n_fine: int, n_valid: int, n_above: int) -> bool:
    """Whether a rough cloud's signs are redone point by point, from its counts: the points, those
    that kept the fine scale, those with a noise estimate, and those whose noise exceeds
    ``_POINT_SIGNS_NOISE`` spacings (the median above it when more than half of them do). The
    rule of ``estimate_geometry``, summed over a tiled cloud's tiles by lbspline_rs.dask."""
    return n_fine >= _POINT_SIGNS_ABOVE * n_own or not 2 * n_above > n_valid


#: Set by lbspline_rs.dask around a tile's fit: ``{"own": mask of the tile's own points,
#: "point_signs": the whole cloud's verdict or None}``; the fit writes its counts into ``"stats"``.
#: A cloud-wide rule evaluated on a tile alone can go the other way near its threshold (a torus with
#: noise of 3.0 spacings: 3.007 over the cloud, 2.975 in one tile, whose signs then came out 24 %
#: inconsistent: BENCHMARKS.md, "Cloud-wide rules over tiles").
_TILE: contextvars.ContextVar[dict[str, Any] | None] = contextvars.ContextVar("lbspline_tile", default=None)
#: Points of a clean cloud at which the patch signs are checked against their neighbours' (one in
#: every N / 4096), and the mean winding-number outwardness (1 for outward normals of a closed
#: surface, -1 for inward ones) beyond which it decides the side of the whole cloud.
_SIGN_CHECK_POINTS, _CLEAR_SIDE = 4096, 0.3
#: Ray pairs needed before the rays' verdict counts (half of them net one way).
_SIGN_CHECK_VOTES = 32
#: A wider fit sees noise, not shape, while its residual stays within these factors of the finer
#: fit's: the first quadratic scale against the (nearly interpolating) fine fits, each next one
#: against the scale below it.
_NOISE_RATIO, _LEVEL_RATIO = 3.0, 1.5
#: ... and a point takes the second or third quadratic scale only where its normal there turns by
#: less than this (degrees) from the scale below: widening averages noise and keeps the plane, so a
#: larger turn means the wider patch reaches across a thin part (a leg or a tail under noise: the
#: 0.2 %-noisy dino resampling's inward normals 1.52 -> 1.26 %, 609 of its 759 at the widest scale).
_WIDER_TURN = 20.0


def _planar(g: Geometry, wild: NDArray[np.bool_], plane: NDArray[np.float64]) -> Geometry:
    """``g`` with the normals of the ``wild`` points replaced by their PCA planes' (oriented), and
    their principal directions projected onto the new tangent planes (same handedness). A fine fit
    whose normal is more than 30 degrees from the plane of its 16 nearest points went wild on a
    coarse, thin part (docs/architecture.md, Orientation): the plane is rough but not wild."""
    n, d = np.array(g.normals, copy=True), np.array(g.principal_directions, copy=True)
    new = plane[wild]
    d1 = d[wild, 0]
    hand = np.sign(np.einsum("ij,ij->i", np.cross(d1, d[wild, 1]), n[wild]))
    d1 = d1 - np.einsum("ij,ij->i", d1, new)[:, None] * new
    with np.errstate(invalid="ignore", divide="ignore"):
        d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d[wild, 0] = d1
    d[wild, 1] = np.where(hand[:, None] < 0, -1.0, 1.0) * np.cross(new, d1)
    n[wild] = new
    # (A one-sided fit that went this way sat on the edge itself, where the plane is a bevel across
    # it: the point no longer has its face's geometry.)
    q = dataclasses.replace(g.quality, one_sided=g.quality.one_sided & ~wild)
    return dataclasses.replace(g, normals=n, principal_directions=d, quality=q)


def _nested_flips(
    pts: NDArray[np.float64],
    normals: NDArray[np.float64],
    spacing: NDArray[np.float64],
    component: NDArray[np.int64],
    outward: bool,
    n_threads: int | None,
    r6: NDArray[np.float64] | None = None,
) -> NDArray[np.bool_] | None:
    """Which components to turn because they lie inside others (docs/architecture.md,
    Orientation, stage 5); None where fewer than two have ``_OTHER_COMPONENT_POINTS`` points.

    Every orientation stage gives a component the side of its own enclosed region, which is wrong
    for the wall of a cavity: the solid's outward normals there point into the cavity, which is the
    inside of the wall itself. The winding number of the *other* components (their normals as
    oriented, the core's areas) at a component's points counts how many of them enclose it
    (within ``_NESTED_CLEAR`` of a whole number): an odd depth makes its wanted side inward of
    itself. A component is turned where its own outwardness (``w(x - e n) + w(x + e n)`` of its
    points alone, ``e`` twice the spacing) is clear (the core's margin) and says the other side;
    an open one is left alone. Only components whose bounding box lies within another's are
    tested, against those others. The rule is idempotent: a wall that the rays turned into the
    cavity already stays."""
    comp = np.asarray(component, dtype=np.int64)
    sizes = np.bincount(comp[comp >= 0]) if comp.size else np.zeros(0, dtype=np.int64)
    big = np.flatnonzero(sizes >= _OTHER_COMPONENT_POINTS)
    if len(big) < 2:
        return None
    # Only a component whose bounding box lies inside another's can be enclosed by it, and only
    # those others can enclose it: a scene of objects side by side costs a few box tests.
    valid = np.flatnonzero(comp >= 0)
    order = valid[np.argsort(comp[valid], kind="stable")]
    present = np.flatnonzero(sizes > 0)
    first = np.searchsorted(comp[order], present)
    p_sorted = np.asarray(pts, dtype=np.float64)[order]
    at_big = np.searchsorted(present, big)
    lo = np.minimum.reduceat(p_sorted, first, axis=0)[at_big]
    hi = np.maximum.reduceat(p_sorted, first, axis=0)[at_big]
    inside = np.all(lo[None, :, :] <= lo[:, None, :], axis=2) & np.all(hi[None, :, :] >= hi[:, None, :], axis=2)
    np.fill_diagonal(inside, False)  # inside[i, j]: big[i]'s box lies within big[j]'s
    if not inside.any():
        return None
    margin = float(_core.defaults()["winding"]["margin"])
    nrm = np.nan_to_num(np.asarray(normals, dtype=np.float64))
    h = np.nan_to_num(np.asarray(spacing, dtype=np.float64), nan=0.0, posinf=0.0)
    # The core's areas (src/patch/reorient.rs): hexagons of the nearest-neighbour distance leave a
    # random sampling's winding numbers at a quarter (a hollow ball's cavity read 0.27, not 1).
    if r6 is None:  # (every point's distance to its 6th nearest, where the caller has none)
        r6 = _core.neighbour_distances(np.ascontiguousarray(pts, dtype=np.float64), 6, n_threads)
    area = np.pi * r6 * r6 / 7.0
    members = [np.flatnonzero(comp == c) for c in big]
    at = [
        m[(np.arange(_NESTED_SAMPLES) * len(m)) // _NESTED_SAMPLES] if len(m) > _NESTED_SAMPLES else m for m in members
    ]

    def winding_of(i: int, q: NDArray[np.float64], skip: NDArray[np.float64]) -> NDArray[np.float64]:
        m = members[i]
        return np.asarray(
            _core.winding_numbers(
                np.ascontiguousarray(pts[m]),
                np.ascontiguousarray(nrm[m]),
                area[m],
                np.ascontiguousarray(q),
                skip,
                n_threads,
            )
        )

    # Each component's own outwardness; its magnitude is also the scale of its winding number
    # (the areas per point are estimates: an even sampling's come out about half its true ones),
    # by which the depth below divides each enclosing component's.
    involved = np.flatnonzero(inside.any(axis=0) | inside.any(axis=1))
    own = np.zeros(len(big))
    for k in involved.tolist():
        e = 2.0 * h[at[k]][:, None]
        tests = np.stack([pts[at[k]] - e * nrm[at[k]], pts[at[k]] + e * nrm[at[k]]], axis=1).reshape(-1, 3)
        w = winding_of(k, tests, np.repeat(e[:, 0], 2))
        own[k] = float(np.mean(w[0::2] + w[1::2]))
    flips = np.zeros(len(sizes), dtype=bool)
    for i, c in enumerate(big):
        if not inside[i].any() or abs(own[i]) < margin:
            continue
        depth_w = np.zeros(len(at[i]))
        for j in np.flatnonzero(inside[i]).tolist():
            if abs(own[j]) >= margin:  # (an open or weak component encloses nothing)
                depth_w += winding_of(j, pts[at[i]], np.zeros(len(at[i]))) / abs(own[j])
        # A piece of a surface cut off by creases lies on the rim of the others' hole, at a
        # winding number of about 1/2: no clear depth, and it is left alone.
        w_med = abs(float(np.median(depth_w)))
        depth = int(round(w_med))
        if abs(w_med - depth) > _NESTED_CLEAR:
            continue
        want = (1.0 if depth % 2 == 0 else -1.0) * (1.0 if outward else -1.0)
        flips[c] = np.sign(own[i]) != want
    return flips if flips.any() else None


def _flip_rows(
    n: NDArray[np.float64],
    h: NDArray[np.float64],
    k: NDArray[np.float64],
    d: NDArray[np.float64],
    where: NDArray[np.bool_],
) -> None:
    """`_flipped` in place on the arrays of normals, H, principal curvatures and directions."""
    w = np.zeros(n.shape[0], dtype=bool)
    w[where] = True
    # (Masked ufuncs in place, not fancy indexing: on 10^6 points the gathers and scatters of
    # the masked rows cost several times more.)
    np.negative(n, out=n, where=w[:, None])
    np.negative(h, out=h, where=w)
    np.copyto(k, -k[:, ::-1], where=w[:, None])
    np.copyto(d, d[:, ::-1].copy(), where=w[:, None, None])


def _flipped(g: Geometry, where: NDArray[np.bool_]) -> Geometry:
    """The same geometry with the normals of the points ``where`` reversed (their H and principal
    curvatures change sign, and the principal curvatures and directions swap places)."""
    n, h, k, d = (
        np.array(a, copy=True) for a in (g.normals, g.mean_curvature, g.principal_curvatures, g.principal_directions)
    )
    _flip_rows(n, h, k, d, where)
    return Geometry(
        normals=n,
        mean_curvature=h,
        gaussian_curvature=g.gaussian_curvature,
        principal_curvatures=k,
        principal_directions=d,
        quality=g.quality,
        n_patches=g.n_patches,
        n_components=g.n_components,
    )


def _patch_mean(values: NDArray[np.float64], patch: NDArray[np.int64]) -> NDArray[np.float64]:
    """Mean of ``values`` over the points of each point's patch (its core), per point."""
    ok = np.isfinite(values)
    total = np.bincount(patch[ok], weights=values[ok], minlength=patch.max() + 1)
    count = np.bincount(patch[ok], minlength=patch.max() + 1)
    mean = np.full(total.shape, np.nan)
    np.divide(total, count, out=mean, where=count > 0)
    return mean[patch]


def _adaptive_scale(
    pts: NDArray[np.float64],
    fine: Geometry,
    wider: Callable[[int, int], Geometry],
    h: NDArray[np.float64],
    n_threads: int | None = None,
) -> tuple[Geometry, NDArray[np.float64]]:
    """``scale="auto"``: each point's geometry from the widest scale whose residual is still noise
    (``h``: the distance of every point to its nearest neighbour), blended over its neighbours of
    the wide scales (``_core.blend_geometry``); and the normals before the blending (on the same
    side as the blended ones)."""
    r_fine = fine.quality.residual
    ratio = r_fine / h
    if not np.nanmax(ratio, initial=0.0) > _CLEAN_BELOW:
        return fine, fine.normals
    tiny = 1e-12 * max(float(np.abs(pts).max()), 1.0)
    passes = [fine]
    chosen = np.zeros(pts.shape[0], dtype=np.int64)
    previous = fine
    for level, (core, over, above) in enumerate(_WIDER_SCALES, start=1):
        candidates = chosen == level - 1  # a scale only where the one below it was taken
        if not candidates.any() or core + over + 1 > pts.shape[0]:
            break  # (a cloud smaller than the wider patch keeps the scales it can fill)
        try:
            g = wider(core, over)
        except (ValueError, _core.NumericalError):
            break  # a cloud the wider patches cannot fit (degenerate at that scale)
        patch = g.quality.patch_index
        growth = _patch_mean(
            np.log(np.maximum(g.quality.residual, tiny) / np.maximum(previous.quality.residual, tiny)), patch
        )
        take = candidates & g.quality.ok & (growth < np.log(_NOISE_RATIO if level == 1 else _LEVEL_RATIO))
        if level > 1:
            take &= _patch_mean(g.quality.residual / h, patch) > above
            cos = np.abs(np.einsum("ij,ij->i", g.normals, previous.normals))
            take &= ~(cos < np.cos(np.radians(_WIDER_TURN)))  # (a NaN normal does not stop it)
        if not take.any():
            break
        passes.append(g)
        chosen[take] = level
        previous = g
    if len(passes) == 1:
        return fine, fine.normals
    # Each pass is oriented on its own, and the propagation of signs over large cores can fail on
    # thin parts (the torus' tube). The signs come from one pass, point by point (every pass's
    # normal at a point lies within a few tens of degrees of the others'): the fine pass where most
    # points keep it (clean and real clouds, whose orientation it has always given), else the first
    # wider scale, whose patches are the smallest that average the noise.
    authority = 0 if (chosen == 0).mean() >= 0.5 else 1
    offsets = np.cumsum([0] + [g.n_patches for g in passes[:-1]])
    taken = [chosen == k for k in range(len(passes))]

    def pick(get: Callable[[Geometry], NDArray[Any]], shift: bool = False) -> NDArray[Any]:
        out = np.array(get(passes[0]), copy=True)
        for k in range(1, len(passes)):
            src = get(passes[k])
            m = taken[k].reshape((-1,) + (1,) * (src.ndim - 1))
            np.copyto(out, src + offsets[k] if shift else src, where=m)
        return np.ascontiguousarray(out)

    # Each point's geometry from its pass, on the side of the authority pass's normal there (the
    # picked arrays are new: turned in place).
    normals = pick(lambda g: g.normals)
    mean = pick(lambda g: g.mean_curvature)
    k12 = pick(lambda g: g.principal_curvatures)
    dirs = pick(lambda g: g.principal_directions)
    turn = ~taken[authority] & (np.einsum("ij,ij->i", normals, passes[authority].normals) < 0)
    _flip_rows(normals, mean, k12, dirs, turn)

    noise = pick(lambda g: g.quality.residual)
    q = Quality(
        patch_index=pick(lambda g: g.quality.patch_index, shift=True),
        condition_number=pick(lambda g: g.quality.condition_number),
        residual=noise,
        least_squares=pick(lambda g: g.quality.least_squares),
        swept=pick(lambda g: g.quality.swept),
        refinements=pick(lambda g: g.quality.refinements),
        ok=pick(lambda g: g.quality.ok),
        pointwise=pick(lambda g: g.quality.pointwise),
        noise=noise,
        support=pick(lambda g: g.quality.support),
        spacing=fine.quality.spacing,
        curvature_outlier=fine.quality.curvature_outlier,
        confidence=fine.quality.confidence,
        crease=pick(lambda g: g.quality.crease),
        one_sided=pick(lambda g: g.quality.one_sided),
        two_sheets=pick(lambda g: g.quality.two_sheets),
        # The signs come from the authority pass, and with them its components.
        component=passes[authority].quality.component,
    )
    # A wide patch's fit serves its whole core, off its centre: each wide point takes the mean of
    # its neighbours' first-order predictions (normal and shape operator transported to it)
    # (docs/architecture.md, Data flow of a static estimate; BENCHMARKS.md, "Blending the wide
    # scales"), over about a core of its scale.
    cores = np.array([0] + [c for c, _, _ in _WIDER_SCALES], dtype=np.uint32)
    n_b, h_b, k_b, k12_b, d_b = _core.blend_geometry(
        pts,
        normals,
        mean,
        pick(lambda g: g.gaussian_curvature),
        k12,
        dirs,
        np.ascontiguousarray(cores[chosen]),
        n_threads,
    )
    return Geometry(
        normals=n_b,
        mean_curvature=h_b,
        gaussian_curvature=k_b,
        principal_curvatures=k12_b,
        principal_directions=d_b,
        quality=q,
        n_patches=int(sum(g.n_patches for g in passes)),
        n_components=passes[authority].n_components,
    ), normals


def _expand(geo: Geometry, where: NDArray[np.int64]) -> Geometry:
    """Per-point arrays of the merged cloud repeated for every copy of a point."""
    q = geo.quality
    quality = Quality(**{f: getattr(q, f)[where] for f in q.__dataclass_fields__})
    return Geometry(
        normals=geo.normals[where],
        mean_curvature=geo.mean_curvature[where],
        gaussian_curvature=geo.gaussian_curvature[where],
        principal_curvatures=geo.principal_curvatures[where],
        principal_directions=geo.principal_directions[where],
        quality=quality,
        n_patches=geo.n_patches,
        n_components=geo.n_components,
    )
