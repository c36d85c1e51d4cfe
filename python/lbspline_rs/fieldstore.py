"""Named per-point fields: the :class:`Fields` mapping behind ``Evolver.fields``.

A leaf of the package (it imports only the argument checks): the Evolver owns one and updates it
through its public methods only, also after density control has resampled the points
(:meth:`Fields.replace_all`). ``lbspline_rs.fields.Fields`` is this class.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, MutableMapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validate import as_float_array

__all__ = ["Fields"]

Array = NDArray[np.float64]


class Fields(MutableMapping[str, Array]):
    """Named per-point arrays of length ``n_points`` (float64, finite), kept in insertion order.

    ``n_points`` is called at every check, so the length follows the cloud (density control changes
    it; :meth:`replace_all` then swaps in the resampled values of every field at once).
    """

    def __init__(self, n_points: Callable[[], int]) -> None:
        self._n = n_points
        self._data: dict[str, Array] = {}

    def _checked(self, name: Any, value: Any, n: int) -> Array:
        if not isinstance(name, str) or not name:
            raise ValueError(f"fields: names must be non-empty strings, got {name!r}")
        arr = as_float_array(value, f"fields[{name!r}]")
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        if arr.shape != (n,):
            raise ValueError(f"fields[{name!r}]: expected shape ({n},) (one value per point), got {arr.shape}")
        return arr.copy()

    def __getitem__(self, name: str) -> Array:
        return self._data[name]

    def __setitem__(self, name: str, value: Any) -> None:
        self._data[name] = self._checked(name, value, self._n())

    def replace_all(self, values: Mapping[str, Any]) -> None:
        """Replace the values of every field at once, e.g. after the points were resampled.

        ``values`` must name exactly the current fields (their order is kept) and hold one value per
        current point for each; nothing is changed when any of them is refused.
        """
        if set(values) != set(self._data):
            raise ValueError(f"fields: replace_all needs exactly the fields {list(self._data)}, got {list(values)}")
        n = self._n()
        checked = {name: self._checked(name, values[name], n) for name in self._data}
        self._data.update(checked)

    def __delitem__(self, name: str) -> None:
        del self._data[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"Fields({list(self._data)})"
