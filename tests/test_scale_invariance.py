"""Similarity invariance (issue 8): scaling a cloud by ``s`` scales H by ``1/s`` and K by ``1/s^2``;
rotations and translations leave H and K unchanged and rotate the normals.

The clouds are random (not a lattice), so no exact ties in nearest-neighbour ranks can be broken
differently by rounding. Scaling by a power of two is exact in floating point, so there the results
must agree bit for bit; for other scales, rotations and translations they agree up to rounding,
amplified by the conditioning of the patch fits (normal equations of ``kappa_2`` up to ~2e4).
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest

SCALES = [1e-3, 1e-2, 0.1, 3.0, 10.0, 1e2, 1e3]
TARGET = 1e-10


def random_ellipsoid(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3))
    return x / np.linalg.norm(x, axis=1)[:, None] * [2.0, 1.0, 1.5]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


CLOUD = random_ellipsoid(1500, 1)
REF = lb.estimate_geometry(CLOUD)


def rel_errors(geo, h_ref, k_ref, scale=1.0):
    """Relative H error and K error relative to H^2 (K may vanish), both at scale 1."""
    h = geo.mean_curvature * scale
    k = geo.gaussian_curvature * scale**2
    return np.abs(h - h_ref) / np.abs(h_ref), np.abs(k - k_ref) / h_ref**2


def test_power_of_two_scaling_is_bit_exact():
    for e in (-10, -3, 5, 10):
        s = 2.0**e
        geo = lb.estimate_geometry(CLOUD * s)
        assert (geo.mean_curvature * s).tobytes() == REF.mean_curvature.tobytes()
        assert (geo.gaussian_curvature * s * s).tobytes() == REF.gaussian_curvature.tobytes()
        assert geo.normals.tobytes() == REF.normals.tobytes()
        assert np.array_equal(geo.quality.patch_index, REF.quality.patch_index)


@pytest.mark.parametrize("s", SCALES)
def test_scaling_scales_curvatures(s):
    geo = lb.estimate_geometry(CLOUD * s)
    assert np.array_equal(geo.quality.patch_index, REF.quality.patch_index)
    eh, ek = rel_errors(geo, REF.mean_curvature, REF.gaussian_curvature, s)
    # Measured (2026-12-14): 99th percentile <= 3e-11, max 4.3e-10 at s = 1e-3 (one ill-conditioned patch).
    assert np.percentile(eh, 99) <= TARGET and np.percentile(ek, 99) <= TARGET
    assert eh.max() <= 100 * TARGET and ek.max() <= 100 * TARGET
    dn = np.linalg.norm(geo.normals - REF.normals, axis=1)
    assert np.percentile(dn, 99) <= TARGET and dn.max() <= 100 * TARGET
    np.testing.assert_allclose(geo.quality.residual, REF.quality.residual * s, rtol=1e-6, atol=0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rigid_motions_leave_curvatures_unchanged(seed):
    rng = np.random.default_rng(100 + seed)
    q = random_rotation(rng)
    shift = rng.normal(size=3) * 10.0**seed  # up to ~100 cloud radii
    geo = lb.estimate_geometry(CLOUD @ q.T + shift)
    assert np.array_equal(geo.quality.patch_index, REF.quality.patch_index)
    eh, ek = rel_errors(geo, REF.mean_curvature, REF.gaussian_curvature)
    # Measured: 99th percentile <= 3e-11, max <= 1.5e-9 (translation by 100).
    assert np.percentile(eh, 99) <= TARGET and np.percentile(ek, 99) <= TARGET
    assert eh.max() <= 100 * TARGET and ek.max() <= 100 * TARGET
    dn = np.linalg.norm(geo.normals - REF.normals @ q.T, axis=1)
    assert np.percentile(dn, 99) <= TARGET and dn.max() <= 100 * TARGET
    d = geo.principal_directions[:, 0]
    sep = np.abs(np.diff(REF.principal_curvatures, axis=1)[:, 0]) > 0.05
    np.testing.assert_array_less(1 - np.abs(np.einsum("ij,ij->i", d, REF.principal_directions[:, 0] @ q.T))[sep], 1e-8)


def test_invariance_to_1e10_everywhere():
    """Every point, not only 99%: before the fit refined its normal-equations solution with the
    least-squares residual, 1-4 of 1500 points (patches with kappa_2 ~ 1e4) reached 4.3e-10 / 1.4e-9."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for s in (1e-3, 1e3):
        eh, ek = rel_errors(lb.estimate_geometry(CLOUD * s), REF.mean_curvature, REF.gaussian_curvature, s)
        worst = max(worst, eh.max(), ek.max())
    q = random_rotation(rng)
    eh, ek = rel_errors(lb.estimate_geometry(CLOUD @ q.T + 100.0), REF.mean_curvature, REF.gaussian_curvature)
    worst = max(worst, eh.max(), ek.max())
    assert worst <= TARGET, worst


def test_a_two_point_core_picks_the_same_center_after_a_rotation():
    """Both points of a two-point core are equally near its centroid; the tie must not be broken by
    rounding (it was: one patch's H changed by 7e-4 after a rotation, before the tie tolerance)."""
    assert np.bincount(REF.quality.patch_index).min() <= 2  # the cloud has such a core
    q = random_rotation(np.random.default_rng(3))
    geo = lb.estimate_geometry(CLOUD @ q.T)
    eh, _ = rel_errors(geo, REF.mean_curvature, REF.gaussian_curvature)
    assert eh.max() < 1e-8


@pytest.mark.parametrize("s", [1e-3, 1e3])
def test_evolver_is_scale_covariant(s):
    """The Evolver at scale s with dt * s^2 (MCF time scales with length^2) follows the same path
    (density control off: its events are checked below)."""
    ref = lb.Evolver(CLOUD, dt=1e-3, density=None)
    ev = lb.Evolver(CLOUD * s, dt=1e-3 * s * s, density=None)
    eh, _ = rel_errors(ev, ref.mean_curvature, ref.gaussian_curvature, s)
    assert np.percentile(eh, 99) <= TARGET and eh.max() <= 100 * TARGET
    ref.step(3)
    ev.step(3)
    assert ev.stats["substeps"] == ref.stats["substeps"]
    # Measured: positions agree to 4e-11 of the radius, H to 8e-10 (99th percentile), 1.2e-8 (max).
    assert np.abs(ev.points / s - ref.points).max() <= 2 * TARGET * 2.0
    eh, _ = rel_errors(ev, ref.mean_curvature, ref.gaussian_curvature, s)
    assert np.percentile(eh, 99) <= 1e-8


@pytest.mark.parametrize("s", [1e-3, 1e3])
def test_density_events_are_scale_covariant(s):
    """This random cloud has pairs below d_min, so every one of the first steps thins, relaxes
    (20 sweeps, each projected onto the patches) and re-patches; the scaled run makes the same
    events and ends at the same points up to rounding amplified by those sweeps (measured 7.1e-10
    of the radius after 3 steps at s = 1e-3)."""
    ref = lb.Evolver(CLOUD, dt=1e-3)
    ev = lb.Evolver(CLOUD * s, dt=1e-3 * s * s)
    ref.step(3)
    ev.step(3)
    assert ref.stats["repatches"] >= 1
    for key in ("repatches", "points_removed", "points_inserted", "reparameterizations", "substeps"):
        assert ev.stats[key] == ref.stats[key], key
    assert np.abs(ev.points / s - ref.points).max() <= 2e-9
