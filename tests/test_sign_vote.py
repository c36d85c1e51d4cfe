"""The sign vote of a noisy cloud (docs/architecture.md, Orientation, step 4): clusters of a few
turned normals among right neighbours take their sign back, and the faces of a thin part, whose
normals are opposite by right, keep theirs. Exact normals of generated shapes are the reference,
under random rigid motions and scales."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from lbspline_rs import _core
from scipy.spatial import cKDTree


def rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def clusters(points: np.ndarray, rng: np.random.Generator, sizes: list[int]) -> np.ndarray:
    """A mask of clusters of the given sizes (each a random point and its nearest), apart."""
    mask = np.zeros(points.shape[0], dtype=bool)
    for m in sizes:
        c = points[rng.integers(points.shape[0])]
        near = np.argsort(np.linalg.norm(points - c, axis=1))[:m]
        mask[near] = True
    return mask


def turned_sphere(seed: int, noise: float, sizes: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, normals, turned) of ``lb.shapes.sphere(6000)`` with Gaussian noise of ``noise``
    spacings and the exact normals turned in clusters of ``sizes``."""
    rng = np.random.default_rng(seed)
    s = lb.shapes.sphere(6000)
    exact = s.points.copy()  # the unit sphere's outward normals
    spacing = np.sqrt(4 * np.pi / 6000)
    p = s.points + rng.normal(scale=noise * spacing, size=s.points.shape)
    turned = clusters(p, rng, sizes)
    return p, np.where(turned[:, None], -exact, exact), turned


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(1e-3, 1e3), noise=st.sampled_from([0.0, 0.2, 0.4]))
def test_small_turned_clusters_on_a_noisy_sphere_come_back(seed: int, scale: float, noise: float) -> None:
    # Clusters of up to seven points, whatever their shape: a member sees at most six turned
    # mates among its 16 neighbours, so at least 10 of 16 votes (more than 60 %) contradict it.
    p, n, turned = turned_sphere(seed, noise, [1, 3, 5, 7])
    rng = np.random.default_rng(seed + 1)
    q, t = rotation(rng), rng.normal(size=3)
    back = _core.vote_signs(np.ascontiguousarray(scale * p @ q.T + t), np.ascontiguousarray(n @ q.T), None)
    np.testing.assert_array_equal(back, turned)


def test_a_compact_cluster_of_eight_is_beyond_the_vote() -> None:
    # The limit of the rule above: eight turned points each of which has the seven others among
    # its 16 nearest get 9 of 16 votes against (56 %, not above 60 %) and stay turned (seed 93,
    # noise 0.4 spacings, drawn by hypothesis when the test above took clusters of eight).
    p, n, turned = turned_sphere(93, 0.4, [1, 3, 5, 8])
    back = _core.vote_signs(np.ascontiguousarray(p), np.ascontiguousarray(n), None)
    eight = turned & ~back
    assert eight.sum() == 8
    near = cKDTree(p).query(p[eight], 17)[1][:, 1:]
    assert (eight[near].sum(axis=1) == 7).all()
    np.testing.assert_array_equal(back, turned & ~eight)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(1e-3, 1e3), gap=st.floats(1.2, 3.0))
def test_the_faces_of_a_thin_plate_keep_their_opposite_signs(seed: int, scale: float, gap: float) -> None:
    rng = np.random.default_rng(seed)
    h, m = 1.0, 40
    a, b = np.meshgrid(np.arange(m) * h, np.arange(m) * h)
    face = np.column_stack([a.ravel(), b.ravel(), np.zeros(m * m)])
    p = np.vstack([face, face + [0.5 * h, 0.5 * h, gap * h]])
    p += rng.normal(scale=0.1 * h, size=p.shape) * [1, 1, 0]
    n = np.vstack([np.tile([0.0, 0, -1], (m * m, 1)), np.tile([0.0, 0, 1], (m * m, 1))])
    q, t = rotation(rng), rng.normal(size=3)
    back = _core.vote_signs(np.ascontiguousarray(scale * p @ q.T + t), np.ascontiguousarray(n @ q.T), None)
    assert not back.any()


def test_the_vote_is_the_same_on_any_thread_count() -> None:
    rng = np.random.default_rng(3)
    s = lb.shapes.sphere(20000)
    p = s.points + rng.normal(scale=0.01, size=s.points.shape)
    n = np.where(clusters(p, rng, [2, 4, 6, 9, 12])[:, None], -s.points, s.points)
    one, two = (_core.vote_signs(p, n, k) for k in (1, 2))
    np.testing.assert_array_equal(one, two)
