"""Thread counts and the meaning of ``sigma=None`` (issue 17's defects).

Every heavy call takes ``n_threads`` and gives the same bits for 1 and 2 threads; ``sigma=None``
means the same thing (no recentred weights: each point's rows from its core patch's own fit) for a
cloud and for an Evolver.
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest


def _csr_equal(a: object, b: object) -> bool:
    a, b = a.tocsr(), b.tocsr()  # type: ignore[attr-defined]
    return (
        np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices) and np.array_equal(a.data, b.data)
    )


def _ops_equal(a: lb.SurfaceOperators, b: lb.SurfaceOperators) -> bool:
    return (
        _csr_equal(a.laplacian, b.laplacian)
        and all(_csr_equal(x, y) for x, y in zip(a.gradient, b.gradient))
        and np.array_equal(a.area, b.area)
    )


def test_estimate_geometry_takes_n_threads_with_the_same_bits() -> None:
    pts = lb.shapes.ellipsoid(1500, 2.0, 1.0, 1.5).points
    one, two = lb.estimate_geometry(pts, n_threads=1), lb.estimate_geometry(pts, n_threads=2)
    default = lb.estimate_geometry(pts)
    for g in (two, default):
        assert np.array_equal(one.normals, g.normals)
        assert np.array_equal(one.mean_curvature, g.mean_curvature)
        assert np.array_equal(one.gaussian_curvature, g.gaussian_curvature)
    with pytest.raises(ValueError, match="n_threads"):
        lb.estimate_geometry(pts, n_threads=0)


def test_cloud_operators_take_n_threads_with_the_same_bits() -> None:
    pts = lb.shapes.sphere(900).points
    a = lb.surface_operators(pts, n_threads=1)
    b = lb.surface_operators(pts, n_threads=2)
    assert _ops_equal(a, b)
    with pytest.raises(ValueError, match="n_threads"):
        lb.surface_operators(pts, n_threads=0)


def test_semi_implicit_steps_and_evolver_operators_same_bits_for_1_and_2_threads() -> None:
    pts = lb.shapes.sphere(900).points
    evs = [lb.Evolver(pts, dt=5e-3, integrator="semi-implicit", density=None, n_threads=n) for n in (1, 2)]
    for ev in evs:
        ev.step(3)
    assert np.array_equal(evs[0].points, evs[1].points)
    assert _ops_equal(evs[0].surface_operators(), evs[1].surface_operators())


def test_sigma_none_means_no_recentred_weights_for_a_cloud_and_an_evolver() -> None:
    pts = lb.shapes.sphere(900).points
    ev = lb.Evolver(pts, dt=1e-3, density=None)
    # An Evolver: sigma=None is its patches' own fits, evaluate="patch" (it used to mean sigma=0.3).
    assert _ops_equal(lb.surface_operators(ev, sigma=None), lb.surface_operators(ev, evaluate="patch"))
    assert not _ops_equal(lb.surface_operators(ev, sigma=None), lb.surface_operators(ev, sigma=0.3))
    # A cloud: sigma=None is unweighted fits, and then "point" and "patch" are the same rows.
    assert _ops_equal(
        lb.surface_operators(pts, sigma=None, evaluate="point"), lb.surface_operators(pts, sigma=None, evaluate="patch")
    )
