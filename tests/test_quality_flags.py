"""The quality record a user can filter on (issue 18, items 4 and 6): spacing, noise, scale,
curvature outliers at creases and spikes, and a confidence in [0, 1], on generated shapes with exact
answers."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st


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


def _numpy_flags(pc, h, noise, cond, ok, crease, one_sided, wild):
    """The definitions of ``Quality.curvature_outlier`` and ``Quality.confidence`` in numpy (the
    formulas the core's one pass replaced: src/patch/confidence.rs)."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        kmax = np.maximum(np.abs(pc[:, 0]), np.abs(pc[:, 1]))
        outlier = ~np.isfinite(kmax) | (kmax * h > 0.5)
        if wild is not None:
            outlier |= wild
        outlier |= crease & ~one_sided
        rel = noise / h
        conf = np.exp(-2.0 * rel**2) / (1.0 + np.maximum(0.0, np.log10(np.maximum(cond, 1.0)) - 6.0))
    conf = np.where(ok & ~outlier & np.isfinite(conf), conf, 0.0)
    return outlier, np.clip(conf, 0.0, 1.0)


_special = st.sampled_from([0.0, np.nan, np.inf, -np.inf, 1e-300, 1e300])


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 300), special=_special, with_wild=st.booleans())
def test_the_cores_quality_flags_follow_their_numpy_definition(seed, n, special, with_wild) -> None:
    rng = np.random.default_rng(seed)
    pc = rng.normal(scale=rng.choice([0.1, 10.0]), size=(n, 2))
    h = rng.uniform(0.0, 0.2, n)
    noise = rng.exponential(0.05, n)
    cond = 10.0 ** rng.uniform(-1, 12, n)
    for a in (pc[:, 0], pc[:, 1], h, noise, cond):  # a special value here and there
        a[rng.random(n) < 0.1] = special
    ok, crease, one_sided = (rng.random(n) < p for p in (0.9, 0.2, 0.5))
    wild = rng.random(n) < 0.1 if with_wild else None
    outlier, conf = lb._core.quality_flags(pc, h, noise, cond, ok, crease, one_sided, wild)
    want_outlier, want_conf = _numpy_flags(pc, h, noise, cond, ok, crease, one_sided, wild)
    np.testing.assert_array_equal(outlier, want_outlier)
    np.testing.assert_allclose(conf, want_conf, rtol=1e-14, atol=0)  # (exp, log10: a few ulps apart)
    assert ((conf >= 0) & (conf <= 1)).all()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(3, 20000),
    offset=st.sampled_from([0.0, 1e6, -5e8, 1e300]),
    flat=st.booleans(),
)
def test_cloud_moments_match_numpy(seed, n, offset, flat) -> None:
    """Bounds, mean and the scaled scatter of ``_core.cloud_moments`` (the collinearity test of
    every entry point and the far-offset check) against numpy's."""
    rng = np.random.default_rng(seed)
    scale = 1e290 if offset == 1e300 else 1.0
    pts = rng.normal(size=(n, 3)) * scale * np.array([3.0, 1.0, 0.0 if flat else 0.5]) + offset
    lo, hi, mean, size, scatter = (np.asarray(a) for a in lb._core.cloud_moments(pts))
    np.testing.assert_array_equal(lo, pts.min(axis=0))
    np.testing.assert_array_equal(hi, pts.max(axis=0))
    spread = np.abs(pts - pts.mean(axis=0)).max()
    np.testing.assert_allclose(mean, pts.mean(axis=0), rtol=1e-12, atol=1e-12 * spread)
    c = (pts - mean) / size
    assert size == np.abs(pts - mean).max()
    want = c.T @ c
    np.testing.assert_allclose(scatter, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
    # Strided input (a column view) gives the same moments as its contiguous copy.
    wide = np.c_[pts, pts[:, :1]][:, :3]
    assert lb._core.cloud_moments(wide) == lb._core.cloud_moments(np.ascontiguousarray(wide))
