"""Figures for the examples and the command line (matplotlib, imported only when a plot is made).

Every function draws on a fresh :class:`matplotlib.figure.Figure` with the Agg canvas, never through
``pyplot``, so it works on machines without a display and leaves the caller's pyplot state and backend
alone. Files are written atomically; the format follows the extension (``.png``, ``.pdf``, ``.svg``).

Install with ``pip install 'lbspline_rs[plot]'``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._validate import as_float_array, as_points
from .io import _atomic_open

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["plot_radius_vs_exact", "plot_cloud", "plot_snapshots", "plot_accuracy_study", "to_pyvista"]

PathLike = str | os.PathLike[str]
_FORMATS = (".png", ".pdf", ".svg")


def _figure(width: float, height: float) -> Figure:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("plotting needs matplotlib: pip install 'lbspline_rs[plot]'") from exc
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: PathLike, dpi: int = 150) -> Path:
    p = Path(path)
    fmt = p.suffix.lower()
    if fmt not in _FORMATS:
        raise ValueError(f"path: unknown figure extension {fmt or '(none)'!r}; expected one of {', '.join(_FORMATS)}")
    with _atomic_open(p) as handle:
        fig.savefig(handle, format=fmt[1:], dpi=dpi)
    return p


def _values(values: Any, n: int, name: str = "values") -> NDArray[np.float64]:
    arr = as_float_array(values, name, ndim=1)
    if arr.shape[0] != n:
        raise ValueError(f"{name}: expected {n} values (one per point), got {arr.shape[0]}")
    return arr


def _color_limits(values: Iterable[NDArray[np.float64]], robust: bool) -> tuple[float, float]:
    """Common colour range; with ``robust`` the 1st–99th percentiles, so a few outliers do not wash it out."""
    allv = np.concatenate([np.ravel(v) for v in values])
    lo, hi = np.percentile(allv, [1, 99]) if robust else (allv.min(), allv.max())
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        pad = 0.05 * max(abs(hi), 1e-12)  # constant field, e.g. H on a sphere: centre it
        lo, hi = lo - pad, hi + pad
    return float(lo), float(hi)


def _scatter3d(
    ax: Any,
    points: NDArray[np.float64],
    values: NDArray[np.float64],
    cmap: str,
    limits: tuple[float, float],
    box: tuple[NDArray[np.float64], NDArray[np.float64]],
    elev: float,
    azim: float,
) -> Any:
    """Points coloured by ``values``, sorted back to front so the near side is drawn last."""
    view = np.array(
        [
            math.cos(math.radians(elev)) * math.cos(math.radians(azim)),
            math.cos(math.radians(elev)) * math.sin(math.radians(azim)),
            math.sin(math.radians(elev)),
        ]
    )
    order = np.argsort(points @ view)
    size = float(np.clip(2.0e4 / max(len(points), 1), 0.5, 40.0))  # dense enough to read as a surface
    art = ax.scatter(
        *points[order].T,
        c=values[order],
        cmap=cmap,
        vmin=limits[0],
        vmax=limits[1],
        s=size,
        linewidths=0,
        depthshade=False,
    )
    lo, hi = box
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-12)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))  # equal aspect: a sphere looks round
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.tick_params(labelsize=7, pad=0)
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    return art


def plot_cloud(
    points: Any,
    values: Any,
    path: PathLike,
    title: str = "",
    cmap: str = "viridis",
    label: str = "mean curvature H",
    elev: float = 20.0,
    azim: float = -60.0,
    robust: bool = True,
) -> Path:
    """A 3-D scatter of a cloud coloured by a per-point scalar, with equal axis scales.

    Parameters
    ----------
    points : (N, 3) array_like
        Coordinates.
    values : (N,) array_like
        Scalar per point, e.g. the mean curvature.
    path : str or path-like
        Output file (``.png``, ``.pdf`` or ``.svg``).
    title : str, optional
        Figure title.
    cmap : str, optional
        Matplotlib colormap name.
    label : str, optional
        Colour-bar label.
    elev, azim : float, optional
        View angles in degrees.
    robust : bool, optional
        Clip the colour range to the 1st–99th percentiles.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    pts = as_points(points, "points")
    vals = _values(values, len(pts))
    fig = _figure(6.4, 5.4)
    ax = fig.add_subplot(projection="3d")
    art = _scatter3d(ax, pts, vals, cmap, _color_limits([vals], robust), (pts.min(0), pts.max(0)), elev, azim)
    fig.colorbar(art, ax=ax, shrink=0.7, label=label)
    if title:
        ax.set_title(title)
    return _save(fig, path)


def plot_snapshots(
    snapshots: Sequence[tuple[float, Any, Any]],
    path: PathLike,
    cmap: str = "viridis",
    label: str = "mean curvature H",
    title: str = "",
    shared_scale: bool = False,
    elev: float = 20.0,
    azim: float = -60.0,
    robust: bool = True,
) -> Path:
    """Snapshots of a moving cloud side by side, on common axes so that its motion shows.

    Parameters
    ----------
    snapshots : sequence of (time, points, values)
        ``points`` is ``(N_i, 3)``, ``values`` is ``(N_i,)``; the number of points may differ.
    path : str or path-like
        Output file.
    cmap, label, title, elev, azim, robust
        As in :func:`plot_cloud`.
    shared_scale : bool, optional
        One colour scale for all panels (right for a field such as a concentration); by default each
        panel has its own, since the curvature of a shrinking surface grows by orders of magnitude.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    if len(snapshots) == 0:
        raise ValueError("snapshots: expected at least one (time, points, values) entry")
    clean = []
    for i, item in enumerate(snapshots):
        if len(item) != 3:
            raise ValueError(f"snapshots[{i}]: expected (time, points, values), got {len(item)} items")
        pts = as_points(item[1], f"snapshots[{i}] points")
        clean.append((float(item[0]), pts, _values(item[2], len(pts), f"snapshots[{i}] values")))
    box = (np.min([p.min(0) for _, p, _ in clean], axis=0), np.max([p.max(0) for _, p, _ in clean], axis=0))
    shared = _color_limits([v for *_, v in clean], robust)
    cols = len(clean) if len(clean) <= 5 else math.ceil(len(clean) / 2)
    rows = math.ceil(len(clean) / cols)
    fig = _figure(3.3 * cols + (0.8 if shared_scale else 0.0), 3.6 * rows + (0.4 if title else 0.0))
    art: Any = None
    for k, (t, pts, vals) in enumerate(clean):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        limits = shared if shared_scale else _color_limits([vals], robust)
        art = _scatter3d(ax, pts, vals, cmap, limits, box, elev, azim)
        ax.set_title(f"t = {t:.4g}  (N = {len(pts)})", fontsize=10)
        if not shared_scale:
            fig.colorbar(art, ax=ax, shrink=0.55, location="bottom", pad=0.02, label=label).ax.tick_params(labelsize=7)
    if shared_scale:
        fig.colorbar(art, ax=fig.axes, shrink=0.6, label=label)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_radius_vs_exact(
    times: Any,
    radii: Any,
    exact_fn: Callable[[NDArray[np.float64]], Any],
    path: PathLike,
    title: str = "Sphere under mean curvature flow",
    label: str = "lbspline_rs",
    exact_label: str = r"exact $\sqrt{r_0^2 - 4t}$",
) -> Path:
    """Computed radius against the exact one, with the relative error below on a log scale.

    Parameters
    ----------
    times : (M,) array_like
        Times of the computed radii.
    radii : (M,) array_like
        Computed (mean) radius at each time.
    exact_fn : callable
        ``exact_fn(t)`` gives the exact radius for an array of times, e.g.
        ``lambda t: np.sqrt(1 - 4 * t)``.
    path : str or path-like
        Output file.
    title, label, exact_label : str, optional
        Texts of the figure.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    t = as_float_array(times, "times", ndim=1)
    r = as_float_array(radii, "radii", ndim=1)
    if t.shape != r.shape or t.size == 0:
        raise ValueError(f"radii: expected one radius per time ({t.shape[0]}), got {r.shape[0]}")
    dense = np.linspace(t.min(), t.max(), 400)
    exact_dense = np.asarray(exact_fn(dense), dtype=np.float64)
    exact = np.asarray(exact_fn(t), dtype=np.float64)
    if exact.shape != t.shape:
        raise ValueError(f"exact_fn: expected an array of shape {t.shape} for times of that shape, got {exact.shape}")
    fig = _figure(6.4, 5.6)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[2.2, 1])
    top.plot(dense, exact_dense, color="0.25", lw=1.6, label=exact_label)
    top.plot(t, r, "o", ms=5, mfc="none", mew=1.4, color="tab:orange", label=label)
    top.set_ylabel("radius")
    top.set_title(title)
    top.legend(frameon=False)
    top.grid(alpha=0.3)
    rel = np.abs(r - exact) / np.abs(exact)
    mask = rel > 0
    bottom.semilogy(t[mask], rel[mask], "o-", ms=4, color="tab:orange")
    bottom.set_xlabel("time t")
    bottom.set_ylabel("relative error")
    bottom.grid(alpha=0.3, which="both")
    return _save(fig, path)


def _slope(x: NDArray[np.float64], y: NDArray[np.float64]) -> float:
    ok = (x > 0) & (y > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def plot_accuracy_study(
    rows: Iterable[Mapping[str, Any]],
    path: PathLike,
    x: str = "n",
    y: str = "error",
    group: str = "shape",
    panel: str | None = "quantity",
    xlabel: str = "number of points N",
    ylabel: str = "error",
    title: str = "",
    ncols: int = 3,
) -> Path:
    """Log–log error against a resolution parameter, one line per shape, with fitted slopes.

    Parameters
    ----------
    rows : iterable of mapping
        Records such as ``{"shape": "sphere", "quantity": "H", "n": 4890, "error": 1e-4}``.
    path : str or path-like
        Output file.
    x, y : str, optional
        Keys of the parameter and of the error (both must be positive to show on log axes).
    group : str, optional
        Key whose values get one line each (default ``"shape"``).
    panel : str or None, optional
        Key whose values get one panel each (default ``"quantity"``); ``None`` or absent: one panel.
    xlabel, ylabel, title : str, optional
        Axis labels and figure title.
    ncols : int, optional
        Panels per row; more panels wrap onto further rows.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    records = list(rows)
    if not records:
        raise ValueError("rows: expected at least one record")
    for i, rec in enumerate(records):
        missing = [k for k in (x, y, group) if k not in rec]
        if missing:
            raise ValueError(f"rows[{i}]: missing key(s) {missing}")
    panels = list(dict.fromkeys(rec.get(panel, "") if panel else "" for rec in records))
    cols = max(1, min(ncols, len(panels)))
    nrows = math.ceil(len(panels) / cols)
    fig = _figure(4.6 * cols + 0.6, 4.0 * nrows + (0.3 if title else 0.0))
    axes = np.atleast_1d(fig.subplots(nrows, cols, squeeze=False).ravel())
    for extra in axes[len(panels) :]:
        extra.set_visible(False)
    markers = "osD^v<>p*h"
    for ax, name in zip(axes, panels):
        chosen = [r for r in records if (r.get(panel, "") if panel else "") == name]
        for k, g in enumerate(dict.fromkeys(r[group] for r in chosen)):
            pts = sorted((float(r[x]), float(r[y])) for r in chosen if r[group] == g)
            xs, ys = np.array(pts).T
            ax.loglog(xs, ys, marker=markers[k % len(markers)], ms=5, label=f"{g} (slope {_slope(xs, ys):.2f})")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        if name:
            ax.set_title(str(name), fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(frameon=False, fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def to_pyvista(points: Any, normals: Any = None, **point_data: Any) -> Any:
    """Hand a cloud to pyvista: a ``pyvista.PolyData`` of the points with per-point arrays.

    Parameters
    ----------
    points : array_like, shape (N, 3)
    normals : array_like, shape (N, 3), optional
        Stored as the active normals (``cloud.point_data["normals"]``).
    **point_data : array_like, shape (N,) or (N, k)
        Further per-point arrays, by name (e.g. ``mean_curvature=geo.mean_curvature``).

    Returns
    -------
    pyvista.PolyData
        ``cloud.plot(scalars="mean_curvature")`` shows it; pyvista is an optional extra
        (``pip install 'lbspline_rs[pyvista]'``).
    """
    try:
        import pyvista
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("to_pyvista needs pyvista: pip install 'lbspline_rs[pyvista]'") from exc
    pts = as_points(points, "points")
    cloud = pyvista.PolyData(pts)
    arrays = dict(point_data)
    if normals is not None:
        arrays = {"normals": normals, **arrays}
    for name, values in arrays.items():
        arr = as_float_array(values, name)
        if arr.shape[0] != pts.shape[0]:
            raise ValueError(f"{name}: expected {pts.shape[0]} rows (one per point), got shape {arr.shape}")
        cloud.point_data[name] = arr
    if normals is not None:
        cloud.point_data.active_normals_name = "normals"
    return cloud
