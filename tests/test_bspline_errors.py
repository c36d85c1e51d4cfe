"""Bad input raises ValueError naming the argument — never a crash or a PanicException."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

bs = lb.bspline
T = bs.open_uniform_knots(6, 3)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: bs.validate_knots([0, 0, 1, 0.5, 1, 1], 1), "t"),  # decreasing
        (lambda: bs.validate_knots([0, 0, 0, 1, 1, 1], 3), "t"),  # degree >= number of coefficients
        (lambda: bs.validate_knots([0, 0, np.nan, 1, 1], 1), "t"),
        (lambda: bs.validate_knots([0, 0, 0, 0, 1, 1, 1], 2), "t"),  # multiplicity > k + 1
        (lambda: bs.validate_knots([0, 0, 1, 1], -1), "k"),
        (lambda: bs.validate_knots([0, 0, 1, 1], 1.5), "k"),
        (lambda: bs.validate_knots([[0, 0, 1, 1]], 1), "t"),  # 2-D
        (lambda: bs.basis(T, 3, [0.2, 1.2]), "x"),  # outside the domain
        (lambda: bs.basis(T, 3, [0.2, np.inf]), "x"),
        (lambda: bs.basis(T, 3, [0.2, np.nan]), "x"),
        (lambda: bs.basis(T, 3, [[0.2]]), "x"),  # wrong shape
        (lambda: bs.basis(T, 3, [0.2], nu=4), "nu"),
        (lambda: bs.basis(T, 3, [0.2], nu=-1), "nu"),
        (lambda: bs.design_matrix([-0.1], T, 3), "x"),
        (lambda: bs.evaluate(T, np.zeros(5), 3, [0.5]), "c"),  # wrong number of coefficients
        (lambda: bs.evaluate(T, np.zeros((6, 2, 2)), 3, [0.5]), "c"),
        (lambda: bs.evaluate(T, [np.nan] * 6, 3, [0.5]), "c"),
        (lambda: bs.open_uniform_knots(3, 3), "n"),
        (lambda: bs.open_uniform_knots(5, 3, 1.0, 0.0), "interval"),
        (lambda: bs.insert_knot(T, np.zeros(6), 3, np.nan), "x"),
        (lambda: bs.BSplineSurface(T, T, np.zeros((6, 5, 3)), 3, 3), "c"),
        (lambda: bs.BSplineSurface(T, T[::-1], np.zeros((6, 6, 3)), 3, 3), "tv"),
        (lambda: bs.BSplineSurface(T, T, np.zeros((6, 6, 3)), 3, 11), "q"),
        (lambda: bs.BSplineSurface(T, T, np.zeros((6, 6)), 3, 3)([0.5], [0.5, 0.2]), "v"),
        (lambda: bs.BSplineSurface(T, T, np.zeros((6, 6)), 3, 3)([1.5], [0.5]), "u"),
        (lambda: bs.surface_design_matrix([0.5], [2.0], T, T, 3, 3), "v"),
        (lambda: bs.surface_design_matrix([0.5], [0.5], T, [0, 1], 3, 3), "tv"),
        (lambda: bs.basis(T, 3, np.array(["a"])), "x"),
    ],
)
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(ValueError) as info:
        call()
    assert str(info.value).startswith(f"{name}:"), str(info.value)


def test_other_layouts_and_dtypes_are_converted():
    x32 = np.linspace(0, 1, 11, dtype=np.float32)
    xs = np.linspace(0, 1, 21)[::2]  # non-contiguous
    ro = np.linspace(0, 1, 11)
    ro.setflags(write=False)
    ref = bs.design_matrix(np.linspace(0, 1, 11), T, 3)
    for x in (xs, ro, np.linspace(0, 1, 11).tolist()):
        np.testing.assert_allclose(bs.design_matrix(x, T, 3), ref, atol=1e-15)
    assert np.allclose(bs.design_matrix(x32, T, 3), ref, atol=1e-6)
    ints = bs.design_matrix(np.array([0, 1]), np.array([0, 0, 0, 1, 1, 1]), 2)
    np.testing.assert_allclose(ints, [[1, 0, 0], [0, 0, 1]])


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=12),
    st.integers(-2, 12),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=5),
    st.integers(-1, 6),
)
def test_fuzzed_input_never_panics(t, k, x, nu):
    """Arbitrary knots, degrees and parameters give a result or a ValueError, never a PanicException."""
    for fn in (
        lambda: bs.basis(t, k, x, nu=nu),
        lambda: bs.design_matrix(x, t, k, nu=nu),
        lambda: bs.greville(t, k),
        lambda: bs.find_span(t, k, x),
        lambda: bs.evaluate(t, np.ones(max(len(t) - k - 1, 0)), k, x, nu=nu),
        lambda: bs.insert_knot(t, np.ones(max(len(t) - k - 1, 0)), k, x[0] if x else 0.5),
    ):
        try:
            out = fn()
        except ValueError:
            continue
        except BaseException as exc:  # PanicException derives from BaseException
            pytest.fail(f"unexpected {type(exc).__name__}: {exc}")
        for arr in out if isinstance(out, tuple) else (out,):
            assert np.all(np.isfinite(arr))
