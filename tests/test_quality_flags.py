"""The quality record a user can filter on (issue 18, items 4 and 6): spacing, noise, scale,
curvature outliers at creases and spikes, and a confidence in [0, 1], on generated shapes with exact
answers."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np


def cube(n_side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A grid of ``n_side^2`` points on each face of [-1, 1]^3: points, exact face normals and each
    point's distance to the nearest edge of its face."""
    t = (np.arange(n_side) + 0.5) / n_side * 2 - 1
    u, v = (a.ravel() for a in np.meshgrid(t, t))
    pts, normals, edge = [], [], []
    for axis in range(3):
        for side in (-1.0, 1.0):
            p = np.zeros((u.size, 3))
            p[:, axis], p[:, (axis + 1) % 3], p[:, (axis + 2) % 3] = side, u, v
            n = np.zeros((u.size, 3))
            n[:, axis] = side
            pts.append(p)
            normals.append(n)
            edge.append(np.minimum(1 - np.abs(u), 1 - np.abs(v)))
    return np.vstack(pts), np.vstack(normals), np.concatenate(edge)


def test_cube_faces_are_exact_away_from_the_edges_and_the_edges_are_flagged() -> None:
    pts, normals, edge = cube(40)
    geo = lb.estimate_geometry(pts)
    q = geo.quality
    h = float(np.median(q.spacing))
    assert abs(h - 0.05) < 1e-9  # the grid's spacing
    cos = np.einsum("ij,ij->i", geo.normals, normals)
    assert (cos > 0).all()  # outward everywhere, edges included
    far = edge > 6 * h
    assert np.degrees(np.arccos(np.clip(cos[far], -1, 1))).max() < 1e-4
    assert np.abs(geo.mean_curvature[far]).max() < 1e-4 and not q.curvature_outlier[far].any()
    # Within one spacing of an edge a point has its own face's one-sided fit (exact normal, zero
    # curvature: 454 of the 936 here), or the fit straddles the crease and its curvature is
    # flagged, not used (docs/architecture.md, Sharp edges).
    near = edge < h
    assert (q.curvature_outlier | q.one_sided)[near].all()
    exact = near & ~q.curvature_outlier
    assert np.degrees(np.arccos(np.clip(cos[exact], -1, 1))).max() < 1e-4
    assert np.abs(geo.mean_curvature[exact]).max() < 1e-4
    assert (q.confidence[near & q.curvature_outlier] == 0).all() and (q.confidence[far] > 0.99).all()


def test_a_spike_is_smoothed_or_flagged_never_reported_as_a_large_curvature() -> None:
    """One point pushed out of the unit sphere: a small spike is noise to the adaptive scale (its
    neighbours' wider fits average it out, H stays near 1), a large one keeps the fine fit, whose
    curvature is then flagged. Far from the spike nothing changes."""
    s = lb.shapes.sphere(3000)
    for factor in (1.02, 1.05, 1.1, 1.3):
        pts = s.points.copy()
        pts[17] *= factor
        geo = lb.estimate_geometry(pts)
        q = geo.quality
        assert q.curvature_outlier[17] or abs(geo.mean_curvature[17] - 1.0) < 0.2, factor
        assert not q.curvature_outlier[17] or q.confidence[17] == 0
        far = np.linalg.norm(s.points - s.points[17], axis=1) > 10 * np.median(q.spacing)
        assert not q.curvature_outlier[far].any()
        assert np.abs(geo.mean_curvature[far] - 1.0).max() < 1e-3


def test_confidence_and_noise_follow_the_noise_level() -> None:
    e = lb.shapes.ellipsoid(12000, 2.0, 1.0, 1.5)
    diag = float(np.linalg.norm(e.points.max(0) - e.points.min(0)))
    rng = np.random.default_rng(5)
    medians = []
    for level in (0.0, 0.00125, 0.006):
        q = lb.estimate_geometry(e.points + rng.normal(scale=level * diag, size=e.points.shape)).quality
        assert ((q.confidence >= 0) & (q.confidence <= 1)).all()
        medians.append(float(np.median(q.confidence)))
        if level == 0:
            assert np.median(q.noise / q.spacing) < 1e-3 and (q.support == q.support.min()).all()
    assert medians[0] > 0.999 and medians[0] > medians[1] > medians[2]
