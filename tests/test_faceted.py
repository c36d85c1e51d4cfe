"""Faceted clouds (issue 18, dense resamplings; docs/architecture.md, Faceted clouds): a mesh
resampled on its triangles stands for the smooth surface the mesh approximates, so the estimate
should recover that surface's normals, not the polyhedron's. Exact answers: a torus triangulated
by ``lb.shapes.torus_faces`` and resampled uniformly by area, against the torus' own normal at each
sample (its direction from the tube's centre circle), under random rigid motions and scales; and
clouds that are not faceted keep their fits."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_sharp_edges import angles_deg, quaternions, rotation

R, r = 1.0, 0.4
_D = lb._core.defaults()["estimate_geometry"]


def jets(geo: lb.Geometry) -> np.ndarray:
    """The points whose geometry is a jet: support below the fine patches' core + overlap."""
    return geo.quality.support < _D["core_size"] + _D["overlap"]


def resampled_torus(vertices: int, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` points uniform by area on the triangles of a torus mesh of ``vertices`` vertices;
    the torus' exact normal at each point and its triangle's normal."""
    v = lb.shapes.torus(vertices, R, r).points
    f = lb.shapes.torus_faces(v, R, r)
    rng = np.random.default_rng(seed)
    e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    cr = np.cross(e1, e2)
    area = np.linalg.norm(cr, axis=1)
    fid = rng.choice(len(f), size=count, p=area / area.sum())
    a, b = np.sqrt(rng.random(count)), rng.random(count)
    w = np.stack([1 - a, a * (1 - b), a * b], axis=1)
    p = np.einsum("ij,ijk->ik", w, v[f[fid]])
    c = p.copy()
    c[:, 2] = 0.0
    c *= R / np.linalg.norm(c, axis=1, keepdims=True)
    n = (p - c) / np.linalg.norm(p - c, axis=1, keepdims=True)
    return p, n, cr[fid] / area[fid, None]


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(quaternions, st.floats(0.01, 100.0), st.tuples(*[st.floats(-50, 50) for _ in range(3)]))
def test_a_resampled_mesh_gives_the_smooth_surface_not_its_facets(q, scale, shift) -> None:
    """1000 vertices, 20000 samples: the triangles' own normals are 4.2° / 11.7° (median / p95)
    off the torus'; the fine fits follow them (3.2° / 10.1° with ``scale="fixed"``); the jets
    gave 0.82° / 3.6° (2026-12-24)."""
    pts, exact, facet = resampled_torus(1000, 20000)
    rot = rotation(q)
    geo = lb.estimate_geometry(scale * pts @ rot.T + np.asarray(shift))
    exact, facet = exact @ rot.T, facet @ rot.T
    a, af = angles_deg(geo.normals, exact), angles_deg(facet, exact)
    assert np.median(a) < 0.25 * np.median(af) and np.percentile(a, 95) < 0.4 * np.percentile(af, 95), (
        np.percentile(a, [50, 95]),
        np.percentile(af, [50, 95]),
    )
    assert np.einsum("ij,ij->i", geo.normals, exact).min() > 0  # none inward
    # The jets are in the points' record: their support (points per jet) is below the fine patch's.
    used = jets(geo)
    assert used.mean() > 0.5
    # Mean curvature of the torus at the sample's angle round the tube, (R + 2 r cos v) / (2 r (R + r
    # cos v)): the polyhedron has none on its facets, the jets recover the torus' (relative error
    # median 0.28 against the fine fits' 0.75, 2026-12-24).
    rho = np.hypot(pts[:, 0], pts[:, 1])
    cosv = np.clip((rho - R) / r, -1, 1)
    h_exact = (R + 2 * r * cosv) / (2 * r * (R + r * cosv))
    fixed = lb.estimate_geometry(scale * pts @ rot.T + np.asarray(shift), scale="fixed")
    err = np.abs(geo.mean_curvature * scale - h_exact) / np.abs(h_exact).max()
    err_fixed = np.abs(fixed.mean_curvature * scale - h_exact) / np.abs(h_exact).max()
    assert np.median(err[used]) < 0.5 * np.median(err_fixed[used]), (np.median(err[used]), np.median(err_fixed))


def test_facet_jets_do_not_depend_on_the_thread_count() -> None:
    pts = resampled_torus(400, 6000)[0]
    one, two = lb.estimate_geometry(pts, n_threads=1), lb.estimate_geometry(pts, n_threads=2)
    for f in ("normals", "mean_curvature", "principal_curvatures", "principal_directions"):
        np.testing.assert_array_equal(getattr(one, f), getattr(two, f))
    np.testing.assert_array_equal(one.quality.support, two.quality.support)
    assert jets(one).any()


def test_clouds_without_exact_planes_keep_their_fits() -> None:
    """Noise of a thousandth of the diagonal removes the exact planes: no point takes a jet, and
    ``scale="fixed"`` never does."""
    pts = resampled_torus(1000, 20000)[0]
    noisy = pts + np.random.default_rng(3).normal(scale=1e-3 * 2 * (R + r), size=pts.shape)
    assert not jets(lb.estimate_geometry(noisy)).any()
    assert not jets(lb.estimate_geometry(pts, scale="fixed")).any()
