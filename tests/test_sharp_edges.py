"""Sharp edges (issue 18, item 4): a patch that straddles a crease gives its core points the geometry
of a neighbouring patch on their own face (``Quality.one_sided``); points on the crease itself are
flagged (``Quality.crease``, curvatures in ``curvature_outlier``). Exact answers: a cube's and a capped
cylinder's face normals and zero curvature on the flat faces, under random rigid motions and scales;
and smooth or noisy clouds, which must flag nothing."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_hard_cases import capped_cylinder


def angles_deg(n: np.ndarray, exact: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", n, exact)), 0.0, 1.0)))


def cube(m: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cube [-1, 1]^3, an m x m cell-centred grid per face; exact normals and each point's
    distance to the nearest edge."""
    t = (np.arange(m) + 0.5) / m * 2 - 1
    u, v = (a.ravel() for a in np.meshgrid(t, t))
    pts, nrm = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = np.empty((u.size, 3))
            p[:, axis] = sign
            p[:, (axis + 1) % 3], p[:, (axis + 2) % 3] = u, v
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    edge = np.tile(1 - np.maximum(np.abs(u), np.abs(v)), 6)
    return np.vstack(pts), np.vstack(nrm), edge


def rotation(q: tuple[float, float, float, float]) -> np.ndarray:
    w, x, y, z = np.asarray(q) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


quaternions = st.tuples(*[st.floats(-1, 1) for _ in range(4)]).filter(lambda q: np.linalg.norm(q) > 0.3)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(quaternions, st.floats(0.01, 100.0), st.tuples(*[st.floats(-50, 50) for _ in range(3)]))
def test_cube_faces_are_exact_two_spacings_from_the_edges(q, scale, shift) -> None:
    """Before the one-sided fits the normals two to three spacings from an edge were 0.2° off (p95)
    and one to two spacings off by 5° (``benchmarks/real_clouds.py``, hard cases, 2026-12-22)."""
    pts, normals, edge = cube()
    rot = rotation(q)
    geo = lb.estimate_geometry(scale * pts @ rot.T + np.asarray(shift))
    exact = normals @ rot.T
    qual = geo.quality
    h = 2.0 / 40
    far = edge >= 2 * h
    a = angles_deg(geo.normals[far], exact[far])
    # The peers (a 16-point PCA plane, CGAL's jet) are exact there on this grid. A few points near
    # the corners, whose neighbours all straddle an edge, keep a smoothed normal (up to 24° under
    # a half turn about an axis, where the grid's ties shape the patches).
    assert np.percentile(a, 95) < 1e-4, np.percentile(a, [50, 95, 99, 100])
    assert np.einsum("ij,ij->i", geo.normals, exact).min() > 0  # none inward
    # Flat faces have no curvature where a one-sided fit stood in (a few near the corners, where
    # the best neighbour still bends round an edge, excepted).
    flat = np.abs(geo.mean_curvature[far & qual.one_sided]) * scale * h
    assert flat.size > 100 and np.mean(flat < 1e-6) > 0.99
    # On the edges a point has its own face's one-sided fit and exact normal, or its curvatures
    # flagged (all of them under random motions; a few rim points of a patch that fits no worse
    # than its neighbours under special ones, such as a half turn); a crease point without a one-sided fit has them flagged; the faces away from the
    # edges are not flagged.
    rim = edge < 0.5 * h
    assert (qual.curvature_outlier | qual.one_sided)[rim].mean() > 0.95
    assert angles_deg(geo.normals[rim & qual.one_sided], exact[rim & qual.one_sided]).max(initial=0.0) < 1e-3
    assert qual.curvature_outlier[qual.crease & ~qual.one_sided].all()
    assert qual.crease[edge >= 5 * h].mean() < 0.01


def bar(w: int = 6, length: int = 80, h: float = 1.0 / 40) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A square bar ``w`` spacings thick and ``length`` long: a cell-centred grid of spacing ``h`` per
    face; exact normals, each point's distance to its face's nearest edge, and ``h``."""
    a, b = w * h / 2, length * h / 2
    pts, nrm, edge = [], [], []
    # (normal axis, in-face axes, grid counts, half extents, offset of the face)
    for axis, (i1, i2), (n1, n2), (e1, e2), off in (
        (0, (1, 2), (w, length), (a, b), a),
        (1, (0, 2), (w, length), (a, b), a),
        (2, (0, 1), (w, w), (a, a), b),
    ):
        u, v = (x.ravel() for x in np.meshgrid((np.arange(n1) + 0.5) * h - e1, (np.arange(n2) + 0.5) * h - e2))
        for sign in (-1.0, 1.0):
            p = np.empty((u.size, 3))
            p[:, axis], p[:, i1], p[:, i2] = sign * off, u, v
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
            edge.append(np.minimum(e1 - np.abs(u), e2 - np.abs(v)))
    return np.vstack(pts), np.vstack(nrm), np.concatenate(edge), h


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(quaternions, st.floats(0.01, 100.0), st.tuples(*[st.floats(-50, 50) for _ in range(3)]))
@example(q=(-0.6741228268669088, 0.0, 0.23244662338417332, -0.903216749840908), scale=1.1, shift=(8.0, 32.0, 0.0))
def test_faces_narrower_than_a_patch_are_exact_two_spacings_from_their_edges(q, scale, shift) -> None:
    """A bar six spacings thick: every patch takes points of two or three faces, so no neighbouring
    patch can stand in, and small fits over a point's nearest points do. Before them the middle
    rows of the long faces were 0.21° off (median and p95, 2026-12-23)."""
    pts, normals, edge, h = bar()
    rot = rotation(q)
    geo = lb.estimate_geometry(scale * pts @ rot.T + np.asarray(shift))
    exact = normals @ rot.T
    far = edge >= 2 * h - 1e-12
    a = angles_deg(geo.normals[far], exact[far])
    assert far.sum() == 616 and np.percentile(a, 95) < 1e-4, np.percentile(a, [50, 95, 100])
    # Every such point takes a small exact plane (one-sided), except, in some poses (the @example,
    # found by CI on 2026-12-24 and failing at 8f021ed too), one whose straddling fit went wild and
    # took its exact PCA plane instead (flagged, zero curvature, 1.2e-6 degrees off).
    q_ = geo.quality
    other = far & ~q_.one_sided
    assert other.sum() <= 1 and (q_.crease & q_.curvature_outlier)[other].all()
    assert angles_deg(geo.normals[other], exact[other]).max(initial=0.0) < 1e-4
    assert np.einsum("ij,ij->i", geo.normals, exact).min() > 0  # none inward
    # Zero curvature on the flat faces (relative to the spacing).
    assert np.abs(geo.mean_curvature[far] * scale * h).max() < 1e-6


def test_capped_cylinder_two_spacings_from_its_edges() -> None:
    """Before: 3.2° at the 95th percentile of the points two or more spacings from the rims."""
    pts, normals, edge = capped_cylinder()
    geo = lb.estimate_geometry(pts)
    h = float(np.median(geo.quality.spacing))
    a = angles_deg(geo.normals[edge >= 2 * h], normals[edge >= 2 * h])
    # (One point of the 4904 has its PCA plane's normal, 4.2° off: its straddling fit was more than
    # 30° from that plane, the rule for a wild fit.)
    assert np.percentile(a, 99) < 1e-2 and np.mean(a > 1.0) < 1e-3, np.percentile(a, [50, 99, 100])
    assert geo.quality.one_sided[(edge >= 2 * h) & (edge < 4 * h)].mean() > 0.5


def test_one_sided_fits_do_not_depend_on_the_thread_count() -> None:
    pts = cube()[0]
    one, two = lb.estimate_geometry(pts, n_threads=1), lb.estimate_geometry(pts, n_threads=2)
    for f in ("normals", "mean_curvature", "principal_curvatures"):
        np.testing.assert_array_equal(getattr(one, f), getattr(two, f))
    np.testing.assert_array_equal(one.quality.one_sided, two.quality.one_sided)


def test_smooth_and_noisy_clouds_flag_no_crease() -> None:
    s = lb.shapes.ellipsoid(20000, 2, 1, 1.5)
    diag = float(np.linalg.norm(s.points.max(0) - s.points.min(0)))
    clouds = [
        lb.shapes.sphere(4890).points,
        lb.shapes.torus(948, 1.0, 0.3).points,  # coarse: the fits are thick and biased, not creased
        lb.shapes.torus(8000, 1.0, 0.03).points,  # a tube of 2-3 spacings
        lb.shapes.ellipsoid(2964, 2, 1, 1.5).points,
    ] + [s.points + np.random.default_rng(0).normal(scale=lev * diag, size=s.points.shape) for lev in (0.00125, 0.006)]
    for pts in clouds:
        q = lb.estimate_geometry(pts).quality
        assert not q.crease.any() and not q.one_sided.any()
