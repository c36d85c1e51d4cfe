"""Scale that adapts to noise (issue 18, item 1): ``estimate_geometry(scale="auto")``.

Exact answers: noisy samples of the ellipsoid (2, 1, 1.5) and the torus (1, 0.3) at the PCPNet
benchmark's noise levels (0.125 %, 0.6 %, 1.2 % of the bounding-box diagonal), against their exact
normals and mean curvatures; the baseline to beat is a quadratic osculating jet (the PCA frame and a
least-squares height quadric on the k nearest neighbours: CGAL's ``jet_estimate_normals``, written here
in numpy and scipy) at the best of k in {32, 64, 112, 256}.
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lbspline_rs.analysis import osculating_jet
from scipy.spatial.transform import Rotation

LEVELS = (0.00125, 0.006, 0.012)
SHAPES = {
    "ellipsoid": lambda: lb.shapes.ellipsoid(12000, 2.0, 1.0, 1.5),
    "torus": lambda: lb.shapes.torus(12000, 1.0, 0.3),
}


def normal_rms_deg(n: np.ndarray, exact: np.ndarray) -> float:
    c = np.clip(np.abs(np.einsum("ij,ij->i", n, exact)), 0.0, 1.0)
    return float(np.degrees(np.sqrt(np.mean(np.arccos(c) ** 2))))


def h_rel(h: np.ndarray, exact: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.abs(h) - np.abs(exact)) ** 2) / np.mean(exact**2)))


def noisy(name: str, level: float, seed: int = 0) -> tuple[lb.shapes.Shape, np.ndarray, float]:
    s = SHAPES[name]()
    diag = float(np.linalg.norm(s.points.max(0) - s.points.min(0)))
    rng = np.random.default_rng(seed)
    return s, s.points + rng.normal(scale=level * diag, size=s.points.shape), level * diag


def test_clean_clouds_keep_the_fine_fits_bit_for_bit() -> None:
    for make in (lambda: lb.shapes.sphere(3000), SHAPES["ellipsoid"], SHAPES["torus"]):
        pts = make().points
        auto, fixed = lb.estimate_geometry(pts), lb.estimate_geometry(pts, scale="fixed")
        assert auto.normals.tobytes() == fixed.normals.tobytes()
        assert auto.mean_curvature.tobytes() == fixed.mean_curvature.tobytes()
        assert (auto.quality.support == 38).all()


@pytest.mark.parametrize("name", sorted(SHAPES))
@pytest.mark.parametrize("level", LEVELS)
def test_noisy_clouds_take_a_wider_scale_with_outward_normals(name: str, level: float) -> None:
    s, pts, sigma = noisy(name, level)
    auto = lb.estimate_geometry(pts)
    fixed = lb.estimate_geometry(pts, scale="fixed")
    a, f = normal_rms_deg(auto.normals, s.normals), normal_rms_deg(fixed.normals, s.normals)
    assert a < 0.2 * f, (a, f)  # the fine fits amplify noise (10-60 degrees); the wider ones average it
    assert (np.einsum("ij,ij->i", auto.normals, s.normals) < 0).sum() == 0  # none inward
    assert (auto.quality.support > 38).mean() > 0.99
    # The noise estimate tracks the noise that was added.
    assert 0.7 < np.median(auto.quality.noise) / sigma < 1.7


@pytest.mark.parametrize("name", sorted(SHAPES))
@pytest.mark.parametrize("level", LEVELS)
def test_noisy_clouds_match_the_best_fixed_k_jet(name: str, level: float) -> None:
    """Issue 18's noise target: RMS normal angle <= 1.1x and |H| error <= 1.5x the best fixed-k
    quadratic jet. Measured at N = 12000 (2026-12-23): normals 0.87-1.08x, H 0.20-1.02x, the
    0.125 % torus closest (1.08x / 1.02x); before the blending of the wide scales' fits
    (blend.rs) the torus missed both at 0.125 % (1.55x / 1.58x) and at 0.6 % (1.16x / 1.84x;
    1.08x / 1.14x now),
    and this test was an expected failure."""
    s, pts, _ = noisy(name, level)
    auto = lb.estimate_geometry(pts)
    jets = [osculating_jet(pts, k) for k in (32, 64, 112, 256)]
    best_n = min(normal_rms_deg(n, s.normals) for n, _ in jets)
    best_h = min(h_rel(h, s.mean_curvature) for _, h in jets)
    assert normal_rms_deg(auto.normals, s.normals) <= 1.1 * best_n
    assert h_rel(auto.mean_curvature, s.mean_curvature) <= 1.5 * best_h


@settings(max_examples=4, deadline=None)
@given(
    angles=st.tuples(*[st.floats(-np.pi, np.pi) for _ in range(3)]),
    scale=st.floats(0.01, 100.0),
    shift=st.tuples(*[st.floats(-1e3, 1e3) for _ in range(3)]),
)
def test_the_chosen_scale_follows_rigid_motions_and_scalings(angles, scale, shift) -> None:
    s, pts, _ = noisy("ellipsoid", 0.006, seed=3)
    rot = Rotation.from_euler("xyz", angles).as_matrix()
    moved = scale * pts @ rot.T + np.asarray(shift)
    ref = lb.estimate_geometry(pts)
    geo = lb.estimate_geometry(moved)
    assert (geo.quality.support == ref.quality.support).mean() > 0.99
    exact = s.normals @ rot.T
    assert normal_rms_deg(geo.normals, exact) < 1.05 * normal_rms_deg(ref.normals, s.normals) + 1e-3
    assert (np.einsum("ij,ij->i", geo.normals, exact) > 0).mean() > 0.999
