"""Hypothesis strategies shared by the B-spline tests: random valid knot vectors and parameters."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st


@st.composite
def knot_vectors(draw, min_degree: int = 1, max_degree: int = 5, clamped: bool | None = None):
    """``(t, k)``: degree 1–5, interior multiplicities up to the degree, random (not tiny) spacing.

    Distinct knots are at least 0.02 apart relative to the domain so that derivative references stay
    well-conditioned; the ends are clamped (multiplicity k + 1) or not.
    """
    k = draw(st.integers(min_degree, max_degree))
    n_interior = draw(st.integers(0, 6))
    gaps = draw(st.lists(st.floats(0.02, 1.0), min_size=n_interior + 1, max_size=n_interior + 1))
    a = draw(st.floats(-3.0, 3.0))
    width = draw(st.floats(0.5, 4.0))
    cuts = np.cumsum([0.0] + gaps)
    values = a + width * cuts / cuts[-1]
    mults = [draw(st.integers(1, k)) for _ in range(n_interior)]
    is_clamped = draw(st.booleans()) if clamped is None else clamped
    if is_clamped:
        t = [values[0]] * (k + 1)
        for v, m in zip(values[1:-1], mults):
            t += [v] * m
        t += [values[-1]] * (k + 1)
    else:
        # Unclamped: k extra equally spaced knots outside each end of the base interval.
        h = width / (n_interior + 1)
        t = [values[0] - h * (k - i) for i in range(k)] + [values[0]]
        for v, m in zip(values[1:-1], mults):
            t += [v] * m
        t += [values[-1]] + [values[-1] + h * (i + 1) for i in range(k)]
    t = np.asarray(t, dtype=float)
    # Make sure there are at least k + 1 coefficients: pad with interior simple knots if needed.
    while len(t) - k - 1 < k + 1:
        lo, hi = t[k], t[len(t) - k - 1]
        gaps_now = np.diff(np.unique(t[(t >= lo) & (t <= hi)]))
        j = int(np.argmax(gaps_now))
        mid = np.unique(t[(t >= lo) & (t <= hi)])[j] + gaps_now[j] / 2
        t = np.sort(np.append(t, mid))
    return t, k


@st.composite
def knots_and_parameters(draw, max_degree: int = 5, size: int = 40, clamped: bool | None = None):
    """``(t, k, x)`` with ``x`` in the base interval, both ends included."""
    t, k = draw(knot_vectors(max_degree=max_degree, clamped=clamped))
    n = len(t) - k - 1
    lo, hi = t[k], t[n]
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    x = np.concatenate([[lo, hi], rng.uniform(lo, hi, size), np.unique(t[(t >= lo) & (t <= hi)])])
    return t, k, x
