"""Hard cases of real clouds with exact answers (issue 18, item 8): a thin torus, a capped cylinder
with sharp edges, a 10:1 density gradient and a plate 1.5 spacings thick. Each asserts outward
normals (none inward) and accuracy against the exact normals. A flat ellipsoid (a lens with knife
rims, four spacings thick) is kept at the same target as an expected failure."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest


def angles_deg(n: np.ndarray, exact: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", n, exact)), 0.0, 1.0)))


def inward(n: np.ndarray, exact: np.ndarray) -> float:
    return float(np.mean(np.einsum("ij,ij->i", n, exact) < 0))


def test_thin_torus_of_under_three_spacings() -> None:
    s = lb.shapes.torus(8000, 1.0, 0.03)
    geo = lb.estimate_geometry(s.points)
    tube = 0.03 / float(np.mean(geo.quality.spacing))
    assert 2.0 < tube < 3.0  # the tube's radius in spacings
    assert inward(geo.normals, s.normals) == 0.0
    a = angles_deg(geo.normals, s.normals)
    assert np.median(a) < 0.5 and a.max() < 2.0


def capped_cylinder() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radius 1, height 2: a grid on the side and sunflower discs on the caps; exact normals and
    each point's distance to the nearest sharp edge."""
    t = np.arange(80) / 80 * 2 * np.pi
    z = (np.arange(40) + 0.5) / 40 * 2 - 1
    tt, zz = (a.ravel() for a in np.meshgrid(t, z))
    side = np.c_[np.cos(tt), np.sin(tt), zz]
    m = 1200
    i = np.arange(m) + 0.5
    r, a = np.sqrt(i / m) * 0.98, i * np.pi * (3 - np.sqrt(5))
    disc = np.c_[r * np.cos(a), r * np.sin(a)]
    points = np.vstack([side, np.c_[disc, np.ones(m)], np.c_[disc, -np.ones(m)]])
    normals = np.vstack(
        [np.c_[np.cos(tt), np.sin(tt), 0 * zz], np.tile([0, 0, 1.0], (m, 1)), np.tile([0, 0, -1.0], (m, 1))]
    )
    edge = np.concatenate([1 - np.abs(zz), 1 - r, 1 - r])
    return points, normals, edge


def test_capped_cylinder_is_exact_away_from_its_edges_and_flagged_on_them() -> None:
    points, normals, edge = capped_cylinder()
    geo = lb.estimate_geometry(points)
    q = geo.quality
    h = float(np.median(q.spacing))
    assert inward(geo.normals, normals) == 0.0
    far = edge > 6 * h
    assert angles_deg(geo.normals[far], normals[far]).max() < 1e-3
    assert not q.curvature_outlier[far].any()
    # On the rims (within half a spacing of the edge) a point has its own face's one-sided fit,
    # with that face's exact normal, or its curvature flagged.
    rim = edge < 0.5 * h
    assert (q.curvature_outlier | q.one_sided)[rim].all()
    assert angles_deg(geo.normals[rim & q.one_sided], normals[rim & q.one_sided]).max(initial=0.0) < 1e-3


def graded_sphere(n: int, ratio: float) -> np.ndarray:
    """A Fibonacci sphere whose area parameter ``s = (1 - z) / 2`` is mapped smoothly by
    ``g(s) = (s + c s^2) / (1 + c)``: the density varies as ``1 / g'(s)``, ``ratio`` times denser
    at the north pole than at the south pole, and the sampling stays locally even."""
    c = (ratio - 1) / 2
    s = (np.arange(n) + 0.5) / n
    z = 1 - 2 * (s + c * s * s) / (1 + c)
    r = np.sqrt(1 - z * z)
    a = np.pi * (1 + 5**0.5) * np.arange(n)
    return np.c_[r * np.cos(a), r * np.sin(a), z]


def test_a_ten_to_one_density_gradient() -> None:
    pts = graded_sphere(20000, 10.0)
    geo = lb.estimate_geometry(pts)
    spacing = geo.quality.spacing
    dense, sparse = np.median(spacing[pts[:, 2] > 0.9]), np.median(spacing[pts[:, 2] < -0.9])
    # The bands z > 0.9 and z < -0.9 differ by 8x in density (10x at the poles): spacing about 2.8x.
    assert 2.0 < sparse / dense < 3.5
    assert inward(geo.normals, pts) == 0.0  # the unit sphere's normals are its points
    assert np.quantile(angles_deg(geo.normals, pts), 0.99) < 1e-3
    assert np.abs(geo.mean_curvature - 1.0).max() < 1e-2


def plate() -> tuple[np.ndarray, np.ndarray]:
    """A 2 x 2 plate of 50 x 50 points per face, its faces 1.5 spacings apart, closed by a rim: the
    points (faces first) and the faces' exact outward normals."""
    n = 50
    h = 2.0 / n
    t = (np.arange(n) + 0.5) / n * 2 - 1
    u, v = (a.ravel() for a in np.meshgrid(t, t))
    faces = np.vstack([np.c_[u, v, np.full_like(u, 0.75 * h)], np.c_[u, v, np.full_like(u, -0.75 * h)]])
    s = (np.arange(4 * n) + 0.5) / (4 * n) * 8
    side, f = (s // 2).astype(int), s % 2 - 1
    rim_xy = np.select(
        [side[:, None] == 0, side[:, None] == 1, side[:, None] == 2],
        [np.c_[np.ones_like(f), f], np.c_[-f, np.ones_like(f)], np.c_[-np.ones_like(f), -f]],
        np.c_[f, -np.ones_like(f)],
    )
    points = np.vstack([faces, np.c_[rim_xy, np.zeros_like(f)]])
    exact = np.vstack([np.tile([0, 0, 1.0], (u.size, 1)), np.tile([0, 0, -1.0], (u.size, 1))])
    return points, exact


def test_a_plate_one_and_a_half_spacings_thick() -> None:
    # Issue 18 item 2: the fits across both faces are split into one per face (src/patch/layers.rs),
    # so their residuals no longer read the plate's thickness as noise and the point signs see the
    # other face. (Before: half the face normals inward, the residual 0.75 spacings.)
    points, exact = plate()
    m = exact.shape[0]
    geo = lb.estimate_geometry(points)
    assert inward(geo.normals[:m], exact) == 0.0
    cos = np.abs(np.einsum("ij,ij->i", geo.normals[:m], exact))
    interior = np.max(np.abs(points[:m, :2]), axis=1) < 0.7  # beyond the reach of the rim (a sharp edge)
    assert np.degrees(np.arccos(np.clip(cos[interior], 0, 1))).max() < 0.1
    assert np.median(geo.quality.noise[:m] / geo.quality.spacing[:m]) < 1e-3


@pytest.mark.xfail(
    strict=True,
    reason="a lens thinner than a patch's reach, with knife rims: the fine fits straddle both faces "
    "without two clean layers (layers.rs splits 11 % of them), their residual (1.2 spacings) reads as "
    "noise, the wide scales take the signs and give both faces one normal: 49 % inward "
    "(scale='fixed' 3 %, Open3D k=16 with its better sign 0.7 %; 0 from 1000 points on)",
)
def test_a_flat_ellipsoid_four_spacings_thick() -> None:
    # lb.shapes.ellipsoid(600, 3, 1, 0.3): 4.4 spacings thick at its centre, thinning to a rim of
    # curvature radius 0.03 (a fifth of the spacing). Target (issue 18): no inward normal.
    s = lb.shapes.ellipsoid(600, 3.0, 1.0, 0.3)
    geo = lb.estimate_geometry(s.points)
    assert inward(geo.normals, s.normals) == 0.0
