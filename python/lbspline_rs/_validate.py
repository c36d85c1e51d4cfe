"""Argument checks shared by the public wrappers.

Inputs of any float/int dtype and any layout are converted to C-contiguous float64; NaN/inf and wrong
shapes are refused with a ``ValueError`` that names the argument.
"""

from __future__ import annotations

import operator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core

__all__ = ["as_float_array", "as_points", "as_parameters", "as_cloud", "first_occurrences"]


def as_float_array(value: Any, name: str, ndim: int | None = None, finite: bool = True) -> NDArray[np.float64]:
    """Convert ``value`` to a C-contiguous float64 array, checking ``ndim`` and finiteness."""
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and other unconvertible objects
        raise ValueError(f"{name}: could not convert to a float array ({exc})") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise ValueError(f"{name}: expected a numeric array, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"{name}: expected real numbers, got dtype {arr.dtype}")
    arr = np.asarray(arr, dtype=np.float64, order="C")
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-D array, got shape {arr.shape}")
    if finite and arr.size and not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        where = tuple(int(i) for i in bad)
        raise ValueError(
            f"{name}: values must be finite, found {arr[where]} at index {where if len(where) > 1 else where[0]}"
        )
    return arr


def as_parameters(value: Any, name: str) -> tuple[NDArray[np.float64], tuple[int, ...]]:
    """Flatten parameters to 1-D float64; returns them with the original shape (``()`` for scalars)."""
    arr = as_float_array(value, name)
    return arr.reshape(-1), arr.shape


def as_points(value: Any, name: str = "points", min_points: int = 1) -> NDArray[np.float64]:
    """An ``(N, 3)`` float64 point array, with a hint when the transpose was passed."""
    arr = as_float_array(value, name, finite=False)
    if arr.ndim != 2 or arr.shape[1] != 3:
        hint = " (did you mean .T?)" if arr.ndim == 2 and arr.shape[0] == 3 else ""
        raise ValueError(f"{name}: expected an (N, 3) array of points, got shape {arr.shape}{hint}")
    if arr.shape[0] < min_points:
        raise ValueError(
            f"{name}: need at least {min_points} point{'s' if min_points != 1 else ''}, got {arr.shape[0]}"
        )
    if not np.isfinite(arr).all():
        row = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise ValueError(f"{name}: coordinates must be finite, row {row} is {arr[row].tolist()}")
    return arr


def first_occurrences(
    pts: NDArray[np.float64], n_threads: int | None = None
) -> tuple[NDArray[np.int64], NDArray[np.int64]] | None:
    """Exact duplicate rows of ``pts``: ``(keep, where)`` or ``None`` when all rows are distinct.

    ``keep`` lists the first occurrence of every distinct row in the original order and
    ``pts[keep][where] == pts`` row by row. The common no-duplicate case costs one sort of an
    exact (element-wise, so bitwise reproducible) linear key: equal rows give equal keys. The keys
    are computed in the core, in the pool of ``n_threads`` (rayon's global pool for ``None``).
    """
    ks = _core.row_keys(pts, n_threads)  # pts[:, 0] + 1.618.. pts[:, 1] + 2.414.. pts[:, 2], row by row
    ks.sort()
    if not (ks[1:] == ks[:-1]).any():
        return None
    _, first, inverse = np.unique(pts, axis=0, return_index=True, return_inverse=True)
    if first.size == pts.shape[0]:
        return None
    order = np.argsort(first, kind="stable")  # unique rows in order of first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return first[order].astype(np.int64), rank[inverse.reshape(-1)].astype(np.int64)


def as_cloud(
    value: Any, name: str = "points", min_points: int = 1, distinct: bool = False, n_threads: int | None = None
) -> NDArray[np.float64]:
    """:func:`as_points` for a cloud that must sample a surface: refuses clouds whose points all lie
    on one line (or coincide) and, with ``distinct``, clouds with exact duplicate rows. The pass
    over the points runs in the core, in the pool of ``n_threads`` (the caller's ``n_threads``)."""
    arr = as_points(value, name, min_points)
    if arr.shape[0] >= 3:
        # The scatter of the centred points scaled by their largest coordinate (no overflow for
        # coordinates near the float64 limit), in one pass of the core (numpy's centred copies
        # cost ~40 ms on 10^6 points).
        scatter = np.array(_core.cloud_moments(arr, n_threads)[4])
        lam = np.linalg.eigvalsh(scatter)  # ascending; rounding leaves ~1e-16 lam[2]
        if not lam[1] > 1e-14 * lam[2]:
            what = "coincide" if not lam[2] > 0 else "lie on one line (width < 1e-7 of the length)"
            raise ValueError(f"{name}: all {arr.shape[0]} points {what}; they do not sample a surface")
    if distinct:
        dup = first_occurrences(arr, n_threads)
        if dup is not None:
            keep, where = dup
            i = int(np.flatnonzero(keep[where] != np.arange(arr.shape[0]))[0])
            raise ValueError(
                f"{name}: {arr.shape[0] - keep.size} exact duplicate points (row {i} repeats row {int(keep[where[i]])}); "
                "remove them first, e.g. points[np.sort(np.unique(points, axis=0, return_index=True)[1])]"
            )
    return arr


def positive_number(value: Any, name: str) -> float:
    """``value`` as a positive finite float, or a ``ValueError`` naming ``name``."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a positive number, got {value!r}") from None
    if not (np.isfinite(out) and out > 0):
        raise ValueError(f"{name}: must be a positive finite number, got {value!r}")
    return out


def integer_at_least(value: Any, name: str, low: int) -> int:
    """``value`` as an integer ``>= low`` (bools refused), or a ``ValueError`` naming ``name``."""
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    try:
        out = operator.index(value)
    except TypeError:
        raise ValueError(f"{name}: expected an integer, got {value!r}") from None
    if out < low:
        raise ValueError(f"{name}: must be >= {low}, got {out}")
    return int(out)


#: What ``duplicates=`` may say (one rule for ``estimate_geometry`` and the ``Evolver``).
DUPLICATES = ("merge", "error")


def duplicate_rule(value: Any) -> str:
    if value not in DUPLICATES:
        raise ValueError(f"duplicates: expected one of {DUPLICATES}, got {value!r}")
    return str(value)


def far_offset(pts: NDArray[np.float64], n_threads: int | None = None) -> NDArray[np.float64] | None:
    """The centre of the bounding box when it lies farther from the origin than the box's diagonal
    (georeferenced scans: coordinates of 10^5–10^6 with details of 10^-2), else ``None``.

    The fits work in coordinates relative to each patch, but the kd-tree, the frames and the cores'
    centroids see the absolute ones, whose rounding at such offsets is a large part of a spacing.
    Normals and curvatures do not depend on the origin, so a cloud far from it is moved to its own
    centre first; clouds near the origin (every built-in shape) are used as they are. The bounds
    come from the core, in the pool of ``n_threads``.
    """
    if pts.shape[0] == 0:
        return None
    lo, hi = (np.array(b) for b in _core.cloud_moments(pts, n_threads, scatter=False)[:2])
    centre = 0.5 * (lo + hi)
    if np.linalg.norm(centre) > np.linalg.norm(hi - lo):
        return centre
    return None
