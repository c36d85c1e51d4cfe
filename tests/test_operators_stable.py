"""The Laplace–Beltrami matrix on uneven samplings (issue 19): no growing mode.

Target: the largest real part of the spectrum is at most 1e-6 × the spectral radius on every sampling
(dense eigenvalues; constants give the exact zero). Hypothesis draws tangentially jittered spheres,
spheres sampled with a density that varies up to 10:1, and ellipsoids. The hourglass penalty and
the row limiter (docs/architecture.md, Stability) are what make these clean: with ``stabilize=False``
the same samplings have growing modes, which a test checks so that the property cannot hold
vacuously. On even samplings the stabilised operator keeps the fitted one's order (the sphere's
Y_l errors within the issue's 2x of the fitted operator's).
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


def test_the_paper_ellipsoid_has_no_growing_mode():
    """Before the hourglass penalty it kept two collective modes (+1.49, +0.23; radius 459) on
    ordinary rows, which the row limiter alone does not see."""
    assert_clean(spectrum(lb.shapes.ellipsoid(2964, 2.0, 1.0, 1.5).points))


def test_even_samplings_keep_their_order():
    """Issue 19: the sphere's Y_l errors at 4890 points stay within 2x of the fitted operator's
    (1.4e-5 ... 2.1e-3 for l = 1 ... 6); measured 0.91-0.93x on 2026-12-18."""
    p = lb.shapes.sphere(4890).points
    ops = {s: lb.surface_operators(p, stabilize=s) for s in (True, False)}
    for l in range(1, 7):
        f = np.real((p[:, 0] + 1j * p[:, 1]) ** l)
        err = {s: np.linalg.norm(o.lap(f) + l * (l + 1) * f) / np.linalg.norm(l * (l + 1) * f) for s, o in ops.items()}
        assert err[True] <= 2.0 * err[False], (l, err)


def test_stabilising_keeps_constants_in_the_kernel():
    lap = lb.surface_operators(uneven_sphere(900, 10.0, 3)).laplacian
    assert np.abs(lap @ np.ones(900)).max() <= 1e-9 * np.abs(lap.diagonal()).max()


def test_without_stabilising_the_same_samplings_grow():
    for p in (jittered_sphere(700, 0.25, 0), uneven_sphere(900, 10.0, 0)):
        lam = spectrum(p, stabilize=False)
        assert lam.real.max() > 1.0, lam.real.max()


def test_the_stabilised_operator_stays_accurate_on_a_jittered_sphere():
    """On a jittered sphere (2000 points, 25 % jitter) Δ_Γ Y_2 = -6 Y_2 to 4.4e-4 stabilised against
    4.0e-4 fitted, with its growing modes (measured 2026-12-18); the bound is the issue-5 target
    for l <= 2, and at most a quarter worse than the fitted operator."""
    p = jittered_sphere(2000, 0.25, 1)
    f = np.real((p[:, 0] + 1j * p[:, 1]) ** 2)
    err = {
        s: np.linalg.norm(lb.surface_operators(p, stabilize=s).lap(f) + 6 * f) / np.linalg.norm(6 * f)
        for s in (True, False)
    }
    assert err[True] <= 2e-3, err
    assert err[True] <= 1.25 * err[False], err


def seamed_sphere(n_coarse: int, fine: float, split: float, axis: int) -> np.ndarray:
    """The unit sphere sampled by a ``n_coarse``-point Fibonacci sphere below the plane ``x[axis] =
    split`` and one ``fine`` times finer (``fine^2`` the density) above it: a density jump, as a
    mesh's vertices have where its detail changes."""
    coarse, dense = lb.shapes.sphere(n_coarse).points, lb.shapes.sphere(int(n_coarse * fine * fine)).points
    return np.vstack([coarse[coarse[:, axis] < split], dense[dense[:, axis] >= split]])


def pointwise_error_of_laplacian_of_x(p: np.ndarray) -> np.ndarray:
    """|Δ_Γ x + 2 x| / 2 at every point (Δ_Γ x = -2 x on the unit sphere)."""
    lap = lb.surface_operators(p).laplacian
    lx = np.column_stack([lap @ p[:, k] for k in range(3)])
    return np.linalg.norm(lx + 2 * p, axis=1) / 2


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fine=st.floats(1.6, 3.0), split=st.floats(-0.5, 0.5), axis=st.integers(0, 2))
def test_a_density_seam_keeps_every_row_accurate(fine, split, axis):
    """Property: on a sphere with a density jump of up to 3:1 in spacing, the stabilised Laplacian
    of the coordinates is within 15 % of -2 x at every point. The limiter's positive stencils over
    the nearest members of the point's own patch were one-sided there: 700 / 6300 points split at
    z = 0 missed by up to 6.6 times |Δx| (median 2.6 on the coarse side); measured 2026-12-24 after
    the balanced stencils: at most 0.062."""
    err = pointwise_error_of_laplacian_of_x(seamed_sphere(700, fine, split, axis))
    assert err.max() <= 0.15, (err.max(), int(err.argmax()))


def test_a_density_seam_has_no_growing_mode():
    assert_clean(spectrum(seamed_sphere(500, 3.0, 0.0, 2)))


def test_stabilize_must_be_a_flag():
    with pytest.raises(TypeError, match="stabilize"):
        lb.surface_operators(lb.shapes.sphere(200).points, stabilize="yes")
