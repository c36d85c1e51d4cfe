"""Knot insertion (Boehm) leaves curves and surfaces unchanged; limits are enforced."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline, insert
from strategies import knot_vectors

bs = lb.bspline
SETTINGS = settings(max_examples=120, deadline=None)


@st.composite
def curve_and_new_knot(draw):
    t, k = draw(knot_vectors())
    n = len(t) - k - 1
    lo, hi = t[k], t[n]
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    c = rng.normal(size=(n, draw(st.integers(1, 3))))
    interior = np.unique(t[(t > lo) & (t < hi)])
    allowed = [x for x in interior if np.count_nonzero(t == x) < k]
    if allowed and draw(st.booleans()):
        x = float(draw(st.sampled_from(allowed)))  # raise an existing knot's multiplicity
    else:
        x = float(rng.uniform(lo, hi))
        if x in t:
            x = (x + hi) / 2
    room = k - np.count_nonzero(t == x)
    m = draw(st.integers(1, max(1, room)))
    return t, c, k, x, m


@SETTINGS
@given(curve_and_new_knot())
def test_curve_unchanged_by_insertion(case):
    t, c, k, x, m = case
    t2, c2 = bs.insert_knot(t, c, k, x, m)
    assert len(t2) == len(t) + m and c2.shape == (c.shape[0] + m, c.shape[1])
    assert np.count_nonzero(t2 == x) == np.count_nonzero(t == x) + m
    n = len(t) - k - 1
    xs = np.concatenate([[t[k], t[n]], np.random.default_rng(0).uniform(t[k], t[n], 400)])
    before = bs.evaluate(t, c, k, xs)
    after = bs.evaluate(t2, c2, k, xs)
    np.testing.assert_allclose(after, before, rtol=0, atol=1e-12 * (1 + np.abs(c).max()))


def test_curve_insertion_matches_scipy_fitpack():
    t = bs.open_uniform_knots(8, 3)
    c = np.random.default_rng(3).normal(size=8)
    t2, c2 = bs.insert_knot(t, c, 3, 0.42)
    tr, cr, _ = insert(0.42, (t, np.concatenate([c, np.zeros(4)]), 3))
    np.testing.assert_allclose(t2, tr)
    np.testing.assert_allclose(c2, cr[: len(c2)], atol=1e-14)
    assert np.allclose(BSpline(t2, c2, 3)(0.3), BSpline(t, c, 3)(0.3))


@settings(max_examples=80, deadline=None)
@given(knot_vectors(), knot_vectors(), st.sampled_from(["u", "v", "both"]), st.integers(0, 2**32 - 1))
def test_surface_unchanged_by_insertion(tup, tvq, direction, seed):
    (tu, p), (tv, q) = tup, tvq
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(len(tu) - p - 1, len(tv) - q - 1, 3))
    surf = bs.BSplineSurface(tu, tv, c, p, q)

    def new_knot(t, k):
        lo, hi = t[k], t[len(t) - k - 1]
        x = float(rng.uniform(lo, hi))
        return x if np.count_nonzero(t == x) < k else (lo + hi) / 2 + 1e-3 * (hi - lo)

    u = new_knot(tu, p) if direction in ("u", "both") else None
    v = new_knot(tv, q) if direction in ("v", "both") else None
    refined = surf.insert_knot(u=u, v=v)
    assert refined.shape == (surf.shape[0] + (u is not None), surf.shape[1] + (v is not None))
    uu = rng.uniform(tu[p], tu[len(tu) - p - 1], 300)
    vv = rng.uniform(tv[q], tv[len(tv) - q - 1], 300)
    a, b = surf.derivatives(uu, vv), refined.derivatives(uu, vv)
    for name in bs.DERIVATIVE_NAMES:
        scale = np.abs(a[name]).max() + 1
        # The surface itself is unchanged to 1e-12; derivatives lose digits when the new knot makes
        # a tiny span next to an evaluation point (round-off / span length), hence 1e-9 there.
        tol = 1e-12 if name == "S" else 1e-9
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=tol * scale, err_msg=name)


def test_paper_refined_control_point_formula():
    """Inserting along both directions equals the paper's bilinear blend of four control points."""
    p = q = 2
    tu = bs.open_uniform_knots(4, p)
    tv = bs.open_uniform_knots(4, q)
    P = np.random.default_rng(5).normal(size=(4, 4, 3))
    us, vs = 0.3, 0.7
    refined = bs.BSplineSurface(tu, tv, P, p, q).insert_knot(u=us, v=vs)
    iu = int(bs.find_span(tu, p, us))
    iv = int(bs.find_span(tv, q, vs))

    def alpha(t, k, x, i):
        return (x - t[i]) / (t[i + k] - t[i])

    for i in range(iu - p + 1, iu + 1):
        for j in range(iv - q + 1, iv + 1):
            a, b = alpha(tu, p, us, i), alpha(tv, q, vs, j)
            want = (
                (1 - a) * (1 - b) * P[i - 1, j - 1]
                + (1 - a) * b * P[i - 1, j]
                + a * (1 - b) * P[i, j - 1]
                + a * b * P[i, j]
            )
            np.testing.assert_allclose(refined.c[i, j], want, atol=1e-14)


def test_multiplicity_limit_and_domain():
    t = bs.open_uniform_knots(6, 2)
    c = np.zeros(6)
    t2, c2 = bs.insert_knot(t, c, 2, 0.5, m=1)  # 0.5 becomes double (= k): allowed
    with pytest.raises(ValueError, match="x: .*multiplicity"):
        bs.insert_knot(t2, c2, 2, 0.5)
    with pytest.raises(ValueError, match="x: .*strictly inside"):
        bs.insert_knot(t, c, 2, 0.0)
    with pytest.raises(ValueError, match="x: .*strictly inside"):
        bs.insert_knot(t, c, 2, 1.5)
    surf = bs.BSplineSurface(t, t, np.zeros((6, 6)), 2, 2)
    with pytest.raises(ValueError, match="u: "):
        surf.insert_knot(u=1.0)
    with pytest.raises(ValueError, match="u, v"):
        surf.insert_knot()
