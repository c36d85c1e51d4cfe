"""Argument checks shared by the public wrappers.

Inputs of any float/int dtype and any layout are converted to C-contiguous float64; NaN/inf and wrong
shapes are refused with a ``ValueError`` that names the argument.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["as_float_array", "as_points", "as_parameters"]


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
        raise ValueError(f"{name}: values must be finite, found {arr[where]} at index {where if len(where) > 1 else where[0]}")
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
        raise ValueError(f"{name}: need at least {min_points} points, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        row = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise ValueError(f"{name}: coordinates must be finite, row {row} is {arr[row].tolist()}")
    return arr
