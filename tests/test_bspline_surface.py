"""Tensor-product surfaces and design matrices against scipy's NdBSpline and exact polynomials."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import NdBSpline
from strategies import knot_vectors

bs = lb.bspline
SETTINGS = settings(max_examples=80, deadline=None)


def _params(t, k, rng, size):
    n = len(t) - k - 1
    lo, hi = t[k], t[n]
    return np.concatenate([[lo, hi, lo, hi], rng.uniform(lo, hi, size)])


@st.composite
def surfaces(draw):
    tu, p = draw(knot_vectors())
    tv, q = draw(knot_vectors())
    dim = draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    c = rng.normal(size=(len(tu) - p - 1, len(tv) - q - 1, dim))
    u = _params(tu, p, rng, 30)
    v = _params(tv, q, rng, 30)
    # The first four (u, v) pairs are the corners of the domain.
    v[:4] = [tv[q], tv[len(tv) - q - 1], tv[len(tv) - q - 1], tv[q]]
    return bs.BSplineSurface(tu, tv, c, p, q), u, v


@SETTINGS
@given(surfaces())
def test_surface_derivatives_match_ndbspline(surf_uv):
    surf, u, v = surf_uv
    ref = NdBSpline((surf.tu, surf.tv), surf.c, (surf.p, surf.q), extrapolate=False)
    xi = np.stack([u, v], axis=1)
    ders = surf.derivatives(u, v, order=2)
    for name, (a, b) in zip(bs.DERIVATIVE_NAMES, [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)]):
        want = ref(xi, nu=(a, b)) if (a <= surf.p and b <= surf.q) else np.zeros((len(u), surf.c.shape[2]))
        scale = np.abs(want).max() + 1.0
        np.testing.assert_allclose(ders[name], want, rtol=1e-12, atol=1e-12 * scale, err_msg=name)
        np.testing.assert_allclose(surf(u, v, du=a, dv=b), ders[name], rtol=0, atol=1e-13 * scale)


@SETTINGS
@given(surfaces())
def test_tensor_basis_sums_to_one_and_matches_scipy_design(surf_uv):
    surf, u, v = surf_uv
    dense = surf.design_matrix(u, v)
    np.testing.assert_allclose(dense.sum(axis=1), 1.0, atol=1e-13)
    assert (dense >= -1e-15).all()
    ref = NdBSpline.design_matrix(np.stack([u, v], axis=1), (surf.tu, surf.tv), (surf.p, surf.q)).toarray()
    np.testing.assert_allclose(dense, ref, rtol=1e-12, atol=1e-13)
    # Compact form: the same numbers, placed by the spans.
    spans, vals = surf.design_matrix(u, v, compact=True)
    n_v = surf.shape[1]
    rebuilt = np.zeros_like(dense)
    for r, (su, sv) in enumerate(spans):
        for e in range(vals.shape[1]):
            a, b = divmod(e, surf.q + 1)
            rebuilt[r, (su - surf.p + a) * n_v + sv - surf.q + b] = vals[r, e]
    np.testing.assert_array_equal(rebuilt, dense)
    # The design matrix times the flattened net is the surface (the paper's X = M P).
    P = surf.c.reshape(-1, surf.c.shape[2])
    np.testing.assert_allclose(dense @ P, surf(u, v).reshape(len(u), -1), atol=1e-12 * (np.abs(P).max() + 1))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4), st.integers(0, 3), st.integers(0, 3), st.integers(0, 2**32 - 1))
def test_least_squares_reproduces_polynomials(p, q, extra_u, extra_v, seed):
    rng = np.random.default_rng(seed)
    n_u, n_v = p + 1 + extra_u, q + 1 + extra_v

    def interior(count):
        # Random but separated knots (gaps >= 0.1), so that every knot span holds grid points and the
        # least-squares problem has full rank; otherwise "reproduction" is not even defined.
        slots = (np.arange(1, count + 1) + rng.uniform(-0.3, 0.3, count)) / (count + 1)
        return np.sort(slots)

    tu = np.concatenate([[0.0] * (p + 1), interior(extra_u), [1.0] * (p + 1)])
    tv = np.concatenate([[0.0] * (q + 1), interior(extra_v), [1.0] * (q + 1)])
    g = np.linspace(0, 1, 25)
    uu, vv = np.meshgrid(g, g, indexing="ij")
    u = np.concatenate([uu.ravel(), rng.uniform(0, 1, 200)])
    v = np.concatenate([vv.ravel(), rng.uniform(0, 1, 200)])
    coef = rng.normal(size=(p + 1, q + 1))

    def poly(a, b):
        return sum(coef[i, j] * a**i * b**j for i in range(p + 1) for j in range(q + 1))

    M = bs.surface_design_matrix(u, v, tu, tv, p, q)
    P, *_ = np.linalg.lstsq(M, poly(u, v), rcond=None)
    surf = bs.BSplineSurface(tu, tv, P.reshape(n_u, n_v), p, q)
    ut, vt = rng.uniform(0, 1, (2, 300))
    np.testing.assert_allclose(surf(ut, vt), poly(ut, vt), atol=1e-10 * (1 + np.abs(coef).sum()))
