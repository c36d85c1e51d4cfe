"""Exact-geometry sample shapes: the points lie on the surface and the geometry is right."""

import numpy as np
import pytest
from lbspline_rs import shapes
from scipy.spatial import cKDTree


def _check_common(s, n):
    assert s.points.shape == (n, 3) and s.normals.shape == (n, 3)
    assert s.mean_curvature.shape == (n,) and s.gaussian_curvature.shape == (n,)
    assert s.principal_curvatures.shape == (n, 2) and s.principal_directions.shape == (n, 2, 3)
    np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1.0, atol=1e-12)
    k1, k2 = s.principal_curvatures.T
    assert np.all(k1 >= k2 - 1e-12)
    np.testing.assert_allclose(s.mean_curvature, 0.5 * (k1 + k2), atol=1e-12)
    np.testing.assert_allclose(s.gaussian_curvature, k1 * k2, atol=1e-12)
    d = s.principal_directions
    np.testing.assert_allclose(np.linalg.norm(d, axis=2), 1.0, atol=1e-10)
    assert np.abs(np.einsum("ni,ni->n", d[:, 0], d[:, 1])).max() < 1e-8
    assert np.abs(np.einsum("nki,ni->nk", d, s.normals)).max() < 1e-8


def _spacing_ratio(p):
    d, _ = cKDTree(p).query(p, 2)
    nn = d[:, 1]
    return np.percentile(nn, 99) / np.percentile(nn, 1)


def test_sphere():
    c = np.array([1.0, -2.0, 0.5])
    s = shapes.sphere(1000, r=2.0, center=c)
    _check_common(s, 1000)
    np.testing.assert_allclose(np.linalg.norm(s.points - c, axis=1), 2.0)
    np.testing.assert_allclose(s.normals, (s.points - c) / 2.0, atol=1e-12)
    np.testing.assert_allclose(s.mean_curvature, 0.5)
    assert _spacing_ratio(s.points) < 1.6


def test_ellipsoid():
    a, b, c = 2.0, 1.0, 1.5
    s = shapes.ellipsoid(3000, a, b, c)
    _check_common(s, 3000)
    x, y, z = s.points.T
    np.testing.assert_allclose(x**2 / a**2 + y**2 / b**2 + z**2 / c**2, 1.0, atol=1e-12)
    g = s.points / np.array([a * a, b * b, c * c])
    np.testing.assert_allclose(s.normals, g / np.linalg.norm(g, axis=1, keepdims=True), atol=1e-12)
    # Known closed form: K = 1 / (a b c)^2 / (x^2/a^4 + y^2/b^4 + z^2/c^4)^2.
    q = x**2 / a**4 + y**2 / b**4 + z**2 / c**4
    np.testing.assert_allclose(s.gaussian_curvature, 1.0 / ((a * b * c) ** 2 * q**2), rtol=1e-10)
    # Roughly uniform by area.
    assert _spacing_ratio(s.points) < 3.0


def test_torus():
    R, r = 1.0, 0.3
    s = shapes.torus(3000, R, r)
    _check_common(s, 3000)
    rho = np.hypot(s.points[:, 0], s.points[:, 1])
    np.testing.assert_allclose((rho - R) ** 2 + s.points[:, 2] ** 2, r * r, atol=1e-12)
    inner = rho < R - 0.9 * r
    assert inner.any() and np.all(s.gaussian_curvature[inner] < 0)
    assert np.all(s.gaussian_curvature[rho > R + 0.1 * r] > 0)
    assert _spacing_ratio(s.points) < 3.0


@pytest.mark.parametrize("bad", [0, -3, 2.5, "x"])
def test_invalid_counts(bad):
    with pytest.raises(ValueError, match="n"):
        shapes.sphere(bad)
    with pytest.raises(ValueError, match="r"):
        shapes.torus(10, 1.0, 2.0)


def test_torus_faces_mesh_the_given_points_closed_and_outward():
    pytest.importorskip("scipy")
    s = shapes.torus(948, 1.0, 0.3)
    faces = shapes.torus_faces(s.points, 1.0, 0.3)
    assert faces.dtype == np.int64 and faces.shape[1] == 3
    assert np.array_equal(np.unique(faces), np.arange(948))  # every point is a vertex
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    assert np.all(count == 2)  # closed: every edge between two triangles
    assert 948 - len(count) + len(faces) == 0  # Euler characteristic of the torus
    v0, v1, v2 = (s.points[faces[:, k]] for k in range(3))
    assert np.all((np.cross(v1 - v0, v2 - v0) * s.normals[faces].sum(axis=1)).sum(axis=1) > 0)
