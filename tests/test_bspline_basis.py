"""Basis functions and derivatives against scipy.interpolate and exact properties."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline
from strategies import knots_and_parameters

bs = lb.bspline
SETTINGS = settings(max_examples=150, deadline=None)


def scipy_derivative_matrix(x, t, k, nu):
    n = len(t) - k - 1
    return BSpline(t, np.eye(n), k, extrapolate=False)(x, nu)


@SETTINGS
@given(knots_and_parameters())
def test_partition_of_unity_nonnegative_local_support(tkx):
    t, k, x = tkx
    spans, vals = bs.basis(t, k, x)
    v = vals[:, 0, :]
    np.testing.assert_allclose(v.sum(axis=1), 1.0, rtol=0, atol=1e-13)
    assert (v >= -1e-15).all()
    # Local support: N_{span-k+j} is the only non-zero family, and it lives on [t_i, t_{i+k+1}].
    dense = bs.design_matrix(x, t, k)
    assert (np.count_nonzero(np.abs(dense) > 0, axis=1) <= k + 1).all()
    for row, xi in zip(dense, x):
        nz = np.nonzero(row)[0]
        for i in nz:
            assert t[i] <= xi <= t[i + k + 1]
    assert ((spans >= k) & (spans < len(t) - k - 1)).all()
    assert (t[spans] <= x).all()


@SETTINGS
@given(knots_and_parameters())
def test_values_match_scipy_design_matrix(tkx):
    t, k, x = tkx
    ref = BSpline.design_matrix(x, t, k).toarray()
    ours = bs.design_matrix(x, t, k)
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@SETTINGS
@given(knots_and_parameters(), st.data())
def test_derivatives_match_scipy(tkx, data):
    t, k, x = tkx
    nu = data.draw(st.integers(1, k))
    ref = scipy_derivative_matrix(x, t, k, nu)
    ours = bs.design_matrix(x, t, k, nu=nu)
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    # The compact table carries all orders at once and agrees with the dense one.
    spans, vals = bs.basis(t, k, x, nu=nu)
    for r in range(nu + 1):
        dense_r = bs.design_matrix(x, t, k, nu=r)
        for m, s in enumerate(spans):
            np.testing.assert_array_equal(dense_r[m, s - k : s + 1], vals[m, r])


@SETTINGS
@given(knots_and_parameters())
def test_derivative_sums_are_zero(tkx):
    t, k, x = tkx
    _, vals = bs.basis(t, k, x, nu=k)
    for r in range(1, k + 1):
        scale = np.abs(vals[:, r]).max() + 1.0
        np.testing.assert_allclose(vals[:, r].sum(axis=1), 0.0, atol=1e-11 * scale)


@SETTINGS
@given(knots_and_parameters(size=30))
def test_derivatives_match_central_differences(tkx):
    t, k, x = tkx
    n = len(t) - k - 1
    lo, hi = t[k], t[n]
    h = 1e-6 * (hi - lo)
    knots_in = np.unique(t)
    # Keep x and x +- h inside one span (away from knots) so the difference quotient is smooth there.
    x = x[np.min(np.abs(x[:, None] - knots_in[None, :]), axis=1) > 10 * h]
    if x.size == 0:
        return
    for nu in range(1, k + 1):
        lower = bs.design_matrix(x - h, t, k, nu=nu - 1)
        upper = bs.design_matrix(x + h, t, k, nu=nu - 1)
        fd = (upper - lower) / (2 * h)
        exact = bs.design_matrix(x, t, k, nu=nu)
        scale = np.abs(exact).max() + np.abs(lower).max() / (hi - lo)
        np.testing.assert_allclose(fd, exact, atol=2e-5 * scale)


@SETTINGS
@given(knots_and_parameters())
def test_greville_reproduces_linear_functions(tkx):
    t, k, x = tkx
    g = bs.greville(t, k)
    np.testing.assert_allclose(bs.evaluate(t, g, k, x), x, rtol=0, atol=1e-13 * (1 + np.abs(x).max()))
    n = len(t) - k - 1
    np.testing.assert_allclose(g, [t[i + 1 : i + k + 1].mean() for i in range(n)], rtol=1e-15, atol=1e-15)


@SETTINGS
@given(knots_and_parameters(), st.integers(1, 3), st.integers(0, 2**32 - 1))
def test_curve_evaluation_matches_scipy(tkx, dim, seed):
    t, k, x = tkx
    c = np.random.default_rng(seed).normal(size=(len(t) - k - 1, dim))
    for nu in range(0, k + 1):
        ref = BSpline(t, c, k, extrapolate=False)(x, nu)
        ours = bs.evaluate(t, c, k, x, nu=nu)
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * (np.abs(ref).max() + 1))


def test_find_span_matches_definition():
    t = np.array([0, 0, 0, 0.3, 0.3, 0.7, 1, 1, 1.0])
    k = 2
    x = np.array([0.0, 0.1, 0.3, 0.5, 0.7, 0.99, 1.0])
    np.testing.assert_array_equal(bs.find_span(t, k, x), [2, 2, 4, 4, 5, 5, 5])
    assert bs.find_span(t, k, 0.5).shape == ()


def test_knot_vector_builders():
    t = bs.open_uniform_knots(7, 3, 0.0, 2.0)
    np.testing.assert_allclose(t, [0, 0, 0, 0, 2 / 4, 1, 3 / 2, 2, 2, 2, 2])
    tp = bs.periodic_knots(7, 3)
    n, k = 7, 3
    np.testing.assert_allclose(np.diff(tp), 1 / (n - k))
    assert tp[k] == 0.0 and np.isclose(tp[n], 1.0)
    # The periodic relation of the paper: t_{n+j} = t_{n+j-1} + (t_j - t_{j-1}).
    for j in range(1, k + 1):
        assert np.isclose(tp[n + j], tp[n + j - 1] + tp[j] - tp[j - 1])
    x = np.linspace(0, 1, 101)
    _, vals = bs.basis(tp, k, x)
    np.testing.assert_allclose(vals[:, 0].sum(axis=1), 1, atol=1e-14)


@pytest.mark.parametrize("threads", ["1", "2"])
def test_results_do_not_depend_on_thread_count(threads, tmp_path):
    import subprocess
    import sys

    code = (
        "import numpy as np, lbspline_rs as lb, hashlib;"
        "t = lb.bspline.open_uniform_knots(40, 3); x = np.random.default_rng(1).uniform(0, 1, 200000);"
        "s, v = lb.bspline.basis(t, 3, x, nu=2);"
        "print(hashlib.sha256(v.tobytes() + s.tobytes()).hexdigest())"
    )
    env = {"RAYON_NUM_THREADS": threads, "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    ref = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"RAYON_NUM_THREADS": "3", "PATH": "/usr/bin:/bin"},
        check=True,
    )
    assert out.stdout == ref.stdout and len(out.stdout.strip()) == 64
