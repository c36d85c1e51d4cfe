"""``_core.shifted_solve``: the Rust solve of ``(alpha I - coef_k (L + u vᵀ)) x_k = b_k`` that
``fields.ReactionDiffusion`` uses for its implicit diffusion, against a dense numpy solve on the
surface Laplacian of a sphere; bad input raises clear exceptions."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import _core


@pytest.fixture(scope="module")
def system():
    ops = lb.surface_operators(lb.shapes.sphere(948).points)
    lap = ops.laplacian
    parts = (lap.data.astype(np.float64), lap.indices.astype(np.int64), lap.indptr.astype(np.int64))
    a = ops.area
    u, v = np.full(948, -1.0 / a.sum()), np.asarray(lap.T @ a)  # the mass-conserving correction
    return lap.toarray(), parts, (u, v)


def test_matches_a_dense_solve_for_several_systems(system):
    dense, parts, (u, v) = system
    rng = np.random.default_rng(3)
    rhs = rng.standard_normal((3, 948))
    coefs = [2e-3, 2e-2, 0.0]
    x, iters, res = _core.shifted_solve(*parts, 3.0, coefs, rhs, rank_one=(u, v), tol=1e-13)
    assert x.shape == (3, 948) and res <= 1e-13 and iters > 0
    for k, c in enumerate(coefs):
        ref = np.linalg.solve(3.0 * np.eye(948) - c * (dense + np.outer(u, v)), rhs[k])
        assert np.abs(x[k] - ref).max() <= 1e-11 * np.abs(ref).max()
    # Without the rank-one term, and from a given initial guess.
    x2, _, _ = _core.shifted_solve(*parts, 1.0, [1e-2], rhs[:1], x0=rhs[:1], tol=1e-13)
    ref = np.linalg.solve(np.eye(948) - 1e-2 * dense, rhs[0])
    assert np.abs(x2[0] - ref).max() <= 1e-11 * np.abs(ref).max()


def test_bad_input_raises_clear_errors(system):
    _, (data, indices, indptr), (u, v) = system
    b = np.ones((1, 948))
    with pytest.raises(ValueError, match="alpha"):
        _core.shifted_solve(data, indices, indptr, 0.0, [1e-2], b)
    with pytest.raises(ValueError, match="coefs"):
        _core.shifted_solve(data, indices, indptr, 1.0, [-1.0], b)
    with pytest.raises(ValueError, match="coefs"):
        _core.shifted_solve(data, indices, indptr, 1.0, [1e-2, 1e-2], b)
    with pytest.raises(ValueError, match="rhs"):
        _core.shifted_solve(data, indices, indptr, 1.0, [1e-2], np.ones((1, 947)))
    with pytest.raises(ValueError, match="rhs"):
        _core.shifted_solve(data, indices, indptr, 1.0, [1e-2], np.full((1, 948), np.nan))
    with pytest.raises(ValueError, match="rank_one"):
        _core.shifted_solve(data, indices, indptr, 1.0, [1e-2], b, rank_one=(u[1:], v))
    with pytest.raises(ValueError, match="x0"):
        _core.shifted_solve(data, indices, indptr, 1.0, [1e-2], b, x0=np.ones((2, 948)))
    with pytest.raises(ValueError, match="tol"):
        _core.shifted_solve(data, indices, indptr, 1.0, [1e-2], b, tol=0.0)
    bad = indices.copy()
    bad[5] = 948
    with pytest.raises(ValueError, match="matrix"):
        _core.shifted_solve(data, bad, indptr, 1.0, [1e-2], b)
    with pytest.raises(ValueError, match="matrix"):
        _core.shifted_solve(data[:-1], indices, indptr, 1.0, [1e-2], b)
    with pytest.raises(TypeError):
        _core.shifted_solve(data, indices.astype(np.int32), indptr, 1.0, [1e-2], b)
    with pytest.raises(lb.NumericalError, match="BiCGSTAB"):
        _core.shifted_solve(data, indices, indptr, 1.0, [10.0], b + np.arange(948), tol=1e-15, max_iter=2)
