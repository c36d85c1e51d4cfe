"""The Laplace–Beltrami matrix on uneven samplings (issue 19): no growing mode.

Target: the largest real part of the spectrum is at most 1e-6 × the spectral radius on every sampling
(dense eigenvalues; constants give the exact zero). Hypothesis draws tangentially jittered spheres,
spheres sampled with a density that varies up to 10:1, and ellipsoids. The row limiter
(docs/architecture.md, Stability) is what makes these clean: with ``limit=False`` the same samplings
have tens of growing modes, which the last test checks so that the property cannot hold vacuously.
Even samplings are left as fitted, so the operator's order is kept there (the Y_l errors of
tests/test_operators.py are unchanged).
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

CLEAN = 1e-6


def spacing(p: np.ndarray) -> float:
    return float(cKDTree(p).query(p, 2)[0][:, 1].mean())


def jittered_sphere(n: int, frac: float, seed: int) -> np.ndarray:
    """The Fibonacci sphere moved by Gaussian steps of ``frac`` spacings in the tangent plane."""
    p = lb.shapes.sphere(n).points
    step = np.random.default_rng(seed).normal(size=p.shape) * frac * spacing(p)
    step -= np.sum(step * p, axis=1, keepdims=True) * p
    q = p + step
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def uneven_sphere(n: int, ratio: float, seed: int) -> np.ndarray:
    """Random points on the unit sphere with a density rising ``ratio``:1 from the south pole to the
    north pole (rejection sampling)."""
    rng = np.random.default_rng(seed)
    out = np.empty((0, 3))
    while len(out) < n:
        x = rng.normal(size=(4 * n, 3))
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        density = 1.0 + (ratio - 1.0) * (x[:, 2] + 1.0) / 2.0
        out = np.vstack([out, x[rng.random(len(x)) < density / ratio]])
    return out[:n]


def spectrum(p: np.ndarray, **kw) -> np.ndarray:
    return np.linalg.eigvals(lb.surface_operators(p, **kw).laplacian.toarray())


def assert_clean(lam: np.ndarray) -> None:
    radius = np.abs(lam).max()
    top = lam.real.max()
    assert top <= CLEAN * radius, f"largest real part {top:.3e}, radius {radius:.3e}"


SLOW = settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SLOW
@given(n=st.integers(500, 900), frac=st.floats(0.1, 0.35), seed=st.integers(0, 2**16))
def test_jittered_spheres_have_no_growing_mode(n, frac, seed):
    assert_clean(spectrum(jittered_sphere(n, frac, seed)))


@SLOW
@given(n=st.integers(600, 900), ratio=st.floats(1.0, 10.0), seed=st.integers(0, 2**16))
def test_unevenly_sampled_spheres_have_no_growing_mode(n, ratio, seed):
    assert_clean(spectrum(uneven_sphere(n, ratio, seed)))


@SLOW
@given(
    n=st.integers(700, 1000),
    b=st.floats(0.5, 1.0),
    c=st.floats(0.3, 1.0),
)
def test_ellipsoids_have_no_growing_mode(n, b, c):
    assert_clean(spectrum(lb.shapes.ellipsoid(n, 1.0, b, c).points))


@pytest.mark.xfail(
    strict=True,
    reason="two spurious smooth modes (eigenvalues +1.49 and +0.23, radius 459) spread over ~100 and "
    "~1500 points near the (0, -1, 0) flank; their rows are ordinary (negative-weight ratio ~0.6), so "
    "the row limiter does not see them. Measured 2026-12-18; BENCHMARKS.md, Stable operators (issue 19)",
)
def test_the_paper_ellipsoid_has_no_growing_mode():
    assert_clean(spectrum(lb.shapes.ellipsoid(2964, 2.0, 1.0, 1.5).points))


def test_even_samplings_are_left_as_fitted():
    p = lb.shapes.sphere(1806).points
    a = lb.surface_operators(p).laplacian
    b = lb.surface_operators(p, limit=False).laplacian
    assert (a != b).nnz == 0


def test_the_limiter_keeps_constants_in_the_kernel():
    lap = lb.surface_operators(uneven_sphere(900, 10.0, 3)).laplacian
    assert np.abs(lap @ np.ones(900)).max() <= 1e-9 * np.abs(lap.diagonal()).max()


def test_without_the_limiter_the_same_samplings_grow():
    for p in (jittered_sphere(700, 0.25, 0), uneven_sphere(900, 10.0, 0)):
        lam = spectrum(p, limit=False)
        assert lam.real.max() > 1.0, lam.real.max()


def test_the_limited_operator_stays_accurate_on_a_jittered_sphere():
    """Limited rows are second order in the tangent plane, so a jittered sphere's Δ_Γ Y_2 loses
    accuracy where rows are limited: 2.3e-3 against 4.0e-4 unlimited (with its growing modes) at
    2000 points, 25 % jitter (measured 2026-12-18). The bound is the issue-5 target for l <= 2 on
    even spheres, 2e-3, with the jitter's margin."""
    p = jittered_sphere(2000, 0.25, 1)
    f = np.real((p[:, 0] + 1j * p[:, 1]) ** 2)
    err = {
        lim: np.linalg.norm(lb.surface_operators(p, limit=lim).lap(f) + 6 * f) / np.linalg.norm(6 * f)
        for lim in (True, False)
    }
    assert err[True] <= 3e-3, err


def test_limit_must_be_a_flag():
    with pytest.raises(TypeError, match="limit"):
        lb.surface_operators(lb.shapes.sphere(200).points, limit="yes")
