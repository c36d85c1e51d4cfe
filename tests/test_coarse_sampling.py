"""Coarse sampling (issue 7): patches that span a large angle are refitted point by point.

The torus (1, 0.3) at the paper's coarsest N has ~17 points round the tube; a default patch of 38
points then reaches ~75 degrees round it on either side and its quartic height fit is biased. The
refit (``refit_above``, on by default) must bring the torus to the best peer's accuracy, measured
against the exact torus geometry, and leave well-sampled clouds bit for bit unchanged.
"""

import hashlib
import os
import subprocess
import sys

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import shapes

# Best peers on these very clouds (benchmarks/results_peers.md, `compare_peers.py --items accuracy`,
# 2026-12-14): normals CGAL jet_estimate_normals (k 16), H libigl's cotan mean-curvature normal on a
# periodic Delaunay mesh of the points. (RMS, max) of the normal angle and of |H - H_exact| / |H_exact|.
BEST_PEER = {
    948: {"normals": (1.87e-2, 3.46e-2), "H": (2.73e-2, 8.26e-2)},
    2964: {"normals": (5.81e-3, 9.64e-3), "H": (7.08e-3, 2.12e-2)},
}


def _errors(s, geo):
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", geo.normals, s.normals), -1.0, 1.0))
    h = np.abs(geo.mean_curvature - s.mean_curvature) / np.abs(s.mean_curvature)
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    return {"normals": (rms(ang), float(ang.max())), "H": (rms(h), float(h.max()))}


@pytest.mark.parametrize("n", sorted(BEST_PEER))
def test_coarse_torus_at_least_as_accurate_as_the_best_peer(n):
    s = shapes.torus(n, 1.0, 0.3)
    geo = lb.estimate_geometry(s.points)
    err = _errors(s, geo)
    assert geo.quality.pointwise.mean() > 0.9  # the refit is what ran
    for what in ("normals", "H"):
        for i, stat in enumerate(("RMS", "max")):
            assert err[what][i] <= BEST_PEER[n][what][i], (what, stat, err, BEST_PEER[n])
    # ... and it is the refit that did it: without it the H error is above the peer's.
    off = _errors(s, lb.estimate_geometry(s.points, refit_above=None))
    assert off["H"][0] > BEST_PEER[n]["H"][0] or off["H"][1] > BEST_PEER[n]["H"][1]


def _libigl_cotan_mean_curvature(igl, points, faces):
    """libigl's cotangent mean-curvature normal ``H = -(M⁻¹ L x) · n / 2`` (area-weighted normals):
    the reference peer of ``BEST_PEER``'s H (``benchmarks/peers.py`` runs the same calls)."""
    v, f = np.ascontiguousarray(points), np.ascontiguousarray(faces)
    mass = igl.massmatrix(v, f, igl.MassMatrixType.MASSMATRIX_TYPE_VORONOI)
    hn = (igl.cotmatrix(v, f) @ v) / mass.diagonal()[:, None]
    return -0.5 * (hn * igl.per_vertex_normals(v, f)).sum(axis=1)


def test_coarse_torus_beats_libigl_measured_in_the_same_run():
    igl = pytest.importorskip("igl")
    s = shapes.torus(948, 1.0, 0.3)
    faces = shapes.torus_faces(s.points, 1.0, 0.3)
    h_igl = np.abs(_libigl_cotan_mean_curvature(igl, s.points, faces) - s.mean_curvature) / s.mean_curvature
    ours = _errors(s, lb.estimate_geometry(s.points))["H"]
    assert ours[0] <= np.sqrt(np.mean(h_igl**2)) and ours[1] <= h_igl.max(), (ours, h_igl.max())


@pytest.mark.parametrize(
    "make",
    [lambda: shapes.sphere(4890), lambda: shapes.sphere(948), lambda: shapes.ellipsoid(20000, 2.0, 1.0, 1.5)],
    ids=["sphere4890", "sphere948", "ellipsoid20000"],
)
def test_well_sampled_clouds_are_unchanged(make):
    pts = make().points
    on, off = lb.estimate_geometry(pts), lb.estimate_geometry(pts, refit_above=None)
    assert not on.quality.pointwise.any()
    for f in ("normals", "mean_curvature", "gaussian_curvature", "principal_curvatures", "principal_directions"):
        np.testing.assert_array_equal(getattr(on, f), getattr(off, f), err_msg=f)


@pytest.mark.parametrize("noise", [1e-4, 1e-3])
def test_noisy_clouds_keep_their_wide_fits(noise):
    """Noise of 1e-4 (1e-3) of the size on the torus at N = 2964 dominates the fit residuals (median
    ratio ~110 (~1000) against ~45 without noise): nothing is refitted, since narrow fits would
    amplify the noise (measured: H error 4.1e-2 refitted against 1.5e-2 at 1e-4)."""
    s = shapes.torus(2964, 1.0, 0.3)
    pts = s.points + noise * np.random.default_rng(1).normal(size=s.points.shape)
    on, off = lb.estimate_geometry(pts), lb.estimate_geometry(pts, refit_above=None)
    assert not on.quality.pointwise.any()
    np.testing.assert_array_equal(on.mean_curvature, off.mean_curvature)


@pytest.mark.parametrize("n,level", [(20000, 0.012), (200000, 0.006)])
def test_heavy_noise_keeps_its_wide_fits_too(n, level):
    """Noise of 1.2 % of the diagonal on the torus at N = 2·10⁴ (4.6 spacings), and of 0.6 % at
    N = 2·10⁵ (7 spacings), makes the patches thick by itself, and the bias ratio
    ``residual / (rho t^6)`` falls below the gate as ``t^6`` grows (medians 22 and 14: both clouds
    passed the gate and were refitted point by point). Their fits leave half the thickness
    unexplained (median ``residual / (rho t)`` 0.50-0.51 against at most 0.03 on exact samples),
    and the second gate keeps the wide fits. Measured (``benchmarks/real_clouds.py --only noise``,
    2026-12-23): |H| error of the default (adaptive) estimate of the 1.2 % torus 1.1 -> 0.75 (the
    best jet's 0.59); the fine pass of the 0.6 % ellipsoid at 2·10⁵ points 3.3 -> 1.0 s."""
    s = shapes.torus(n, 1.0, 0.3)
    diag = float(np.linalg.norm(s.points.max(0) - s.points.min(0)))
    pts = s.points + level * diag * np.random.default_rng(2).normal(size=s.points.shape)
    on = lb.estimate_geometry(pts, scale="fixed")
    off = lb.estimate_geometry(pts, scale="fixed", refit_above=None)
    assert not on.quality.pointwise.any()
    np.testing.assert_array_equal(on.mean_curvature, off.mean_curvature)
    np.testing.assert_array_equal(on.normals, off.normals)


def test_refit_is_oriented_and_bitwise_identical_for_1_and_2_threads():
    s = shapes.torus(948, 1.0, 0.3)
    geo = lb.estimate_geometry(s.points)
    assert (np.einsum("ij,ij->i", geo.normals, s.normals) > 0.99).all()  # outward, inner equator too
    assert (geo.mean_curvature > 0).all()
    script = (
        "import hashlib, lbspline_rs as lb; g = lb.estimate_geometry(lb.shapes.torus(948, 1.0, 0.3).points); "
        "print(hashlib.sha256(g.normals.tobytes() + g.principal_curvatures.tobytes()).hexdigest())"
    )
    out = []
    for threads in (1, 2):
        res = subprocess.run(
            [sys.executable, "-c", script],
            env={**os.environ, "RAYON_NUM_THREADS": str(threads)},
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert res.returncode == 0, res.stderr
        out.append(res.stdout.strip())
    here = hashlib.sha256(geo.normals.tobytes() + geo.principal_curvatures.tobytes()).hexdigest()
    assert out[0] == out[1] == here


@pytest.mark.parametrize(
    "kwargs,name",
    [
        (dict(refit_above=-1.0), "refit_above"),
        (dict(refit_residual=0.0), "refit_residual"),
        (dict(refit_overlap=10), "refit_overlap"),
        (dict(refit_sigma=np.nan), "refit_sigma"),
    ],
)
def test_bad_refit_options_name_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        lb.estimate_geometry(shapes.torus(948, 1.0, 0.3).points, **kwargs)
