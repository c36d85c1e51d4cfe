"""Orientation point by point (issue 18, item 3; docs/architecture.md, Orientation): the kNN
spanning tree, its segments and the ray-parity outward vote. Exact normals of generated shapes are
the reference: coarse thin tori (tubes of about two spacings, where one patch reaches across the
tube and the patch signs used to put half the normals inward), scrambled signs of exact normals,
open surfaces and thread counts."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lbspline_rs import _core


def nosub(points: np.ndarray) -> np.ndarray:
    """No point's sign is carried by its PCA normal (the given normals are exact)."""
    return np.zeros(points.shape[0], dtype=bool)


def inward(n: np.ndarray, exact: np.ndarray) -> float:
    return float(np.mean(np.einsum("ij,ij->i", n, exact) < 0))


def rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


# (points, R, r): tubes of 2.1 spacings; with the patch signs alone 50 %, 64 % and 53 % of these
# normals pointed inward (measured 2026-12-18).
COARSE_TORI = [(1500, 1.0, 0.1), (3000, 1.0, 0.05), (2000, 1.0, 0.08)]


@pytest.mark.parametrize("n,big,small", COARSE_TORI)
def test_coarse_thin_tori_point_outward(n: int, big: float, small: float) -> None:
    s = lb.shapes.torus(n, big, small)
    geo = lb.estimate_geometry(s.points)
    assert 1.8 < small / np.mean(geo.quality.spacing) < 2.4  # the tube's radius in spacings
    assert inward(geo.normals, s.normals) == 0.0
    assert inward(lb.estimate_geometry(s.points, orient="inward").normals, -s.normals) == 0.0


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), log_scale=st.floats(-3.0, 3.0))
def test_a_coarse_thin_torus_points_outward_under_rigid_motions_and_scales(seed: int, log_scale: float) -> None:
    rng = np.random.default_rng(seed)
    s = lb.shapes.torus(2000, 1.0, 0.08)
    rot = rotation(rng)
    scale = 10.0**log_scale
    pts = scale * s.points @ rot.T + scale * rng.uniform(-5, 5, 3)
    geo = lb.estimate_geometry(pts)
    assert inward(geo.normals, s.normals @ rot.T) == 0.0


def scrambled(normals: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    flip = np.random.default_rng(seed).random(normals.shape[0]) < 0.4
    return np.where(flip[:, None], -normals, normals), flip


def test_reorient_restores_the_exact_signs_of_scrambled_normals() -> None:
    s = lb.shapes.ellipsoid(3000, 2.0, 1.0, 1.5)
    given_normals, flip = scrambled(s.normals, 1)
    noise = np.zeros(s.points.shape[0])
    out, _, _, _ = _core.reorient(s.points, given_normals, noise, nosub(s.points), "outward", None)
    assert out.dtype == np.bool_ and np.array_equal(out, flip)
    assert np.array_equal(_core.reorient(s.points, given_normals, noise, nosub(s.points), "inward", None)[0], ~flip)
    # Consistent: each component keeps the majority of the given signs (60 % were right).
    assert np.array_equal(_core.reorient(s.points, given_normals, noise, nosub(s.points), "consistent", None)[0], flip)


def test_reorient_does_not_depend_on_the_thread_count() -> None:
    s = lb.shapes.torus(4000, 1.0, 0.1)
    rng = np.random.default_rng(3)
    pts = s.points + rng.normal(0, 0.01, s.points.shape)
    given_normals, _ = scrambled(s.normals, 2)
    noise = np.full(pts.shape[0], 0.01)
    one = _core.reorient(pts, given_normals, noise, nosub(pts), "outward", 1)[0]
    two = _core.reorient(pts, given_normals, noise, nosub(pts), "outward", 2)[0]
    assert np.array_equal(one, two)


def test_an_open_cap_comes_out_consistent_and_outward_by_its_volume() -> None:
    # No ray pair of an open cap crosses it an odd number of times, so the rays cast no vote and
    # the component's signed volume about its centroid decides, as for the patch signs.
    s = lb.shapes.sphere(4000)
    cap = s.points[:, 2] > 0.2
    pts, exact = s.points[cap], s.normals[cap]
    given_normals, flip = scrambled(exact, 4)
    out = _core.reorient(pts, given_normals, np.zeros(pts.shape[0]), nosub(pts), "outward", None)[0]
    assert np.array_equal(out, flip)


def test_reorient_refuses_mismatched_shapes() -> None:
    pts = lb.shapes.sphere(200).points
    with pytest.raises(ValueError, match="reorient"):
        _core.reorient(pts, pts[:-1], np.zeros(200), nosub(pts), "outward", None)
    with pytest.raises(ValueError, match="substitute"):
        _core.reorient(pts, pts, np.zeros(200), nosub(pts)[:-1], "outward", None)
    with pytest.raises(ValueError, match="orient"):
        _core.reorient(pts, pts, np.zeros(200), nosub(pts), "sideways", None)
    ones = np.ones(200)
    with pytest.raises(ValueError, match="rays"):
        _core.reorient(pts, pts, np.zeros(200), nosub(pts), "outward", None, rays=(pts, pts[:-1], ones, ones))
    with pytest.raises(ValueError, match="rays"):
        _core.reorient(pts, pts, np.zeros(200), nosub(pts), "outward", None, rays=(pts, pts, ones[:-1], ones))


def test_the_faces_of_a_thin_plate_point_apart_when_the_noise_is_known() -> None:
    # The estimate gets the faces' directions right but one sign for both (the fits read the gap
    # as noise: tests/test_hard_cases.py). With the true noise, 0, the rays see the other face 1.5
    # spacings away and the point signs orient both faces outward.
    from test_hard_cases import plate

    points, exact = plate()
    m = exact.shape[0]
    geo = lb.estimate_geometry(points)
    flip = _core.reorient(points, geo.normals, np.zeros(points.shape[0]), nosub(points), "outward", None)[0]
    normals = np.where(flip[:, None], -geo.normals, geo.normals)
    assert inward(normals[:m], exact) == 0.0


def test_a_normal_replaced_by_its_pca_plane_keeps_an_orthonormal_frame_of_the_same_hand() -> None:
    # `_planar` swaps the normals of wild fits for their PCA planes' (see docs/architecture.md, Orientation):
    # the principal directions are projected onto the new tangent plane and keep their handedness.
    from lbspline_rs.geometry import _planar

    s = lb.shapes.ellipsoid(2000, 2.0, 1.0, 1.5)
    geo = lb.estimate_geometry(s.points)
    rng = np.random.default_rng(5)
    wild = rng.random(2000) < 0.3
    tilt = geo.normals + rng.normal(scale=0.4, size=geo.normals.shape)
    plane = tilt / np.linalg.norm(tilt, axis=1, keepdims=True)
    out = _planar(geo, wild, np.where(wild[:, None], plane, np.nan))
    frame = np.stack([out.principal_directions[:, 0], out.principal_directions[:, 1], out.normals], axis=1)
    assert np.allclose(np.einsum("nij,nkj->nik", frame, frame), np.eye(3), atol=1e-12)
    assert np.array_equal(out.normals[wild], plane[wild])
    assert np.array_equal(out.normals[~wild], geo.normals[~wild])
    before = np.linalg.det(
        np.stack([geo.principal_directions[:, 0], geo.principal_directions[:, 1], geo.normals], axis=1)
    )
    assert np.array_equal(np.sign(np.linalg.det(frame)), np.sign(before))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 300), st.integers(0, 2**32 - 1), st.booleans())
def test_turning_a_point_reverses_its_normal_h_and_principal_frame(n: int, seed: int, as_index: bool) -> None:
    # `_flipped` (masked ufuncs in place since 2026-12-25) against the definition written out row by
    # row: the normal and H change sign, the principal curvatures change sign and swap places, the
    # directions swap places; K, the quality and the other rows are untouched, and so is the input.
    from lbspline_rs.geometry import Geometry, _flipped

    rng = np.random.default_rng(seed)
    k12 = np.sort(rng.normal(size=(n, 2)), axis=1)[:, ::-1]
    geo = Geometry(
        normals=rng.normal(size=(n, 3)),
        mean_curvature=rng.normal(size=n),
        gaussian_curvature=rng.normal(size=n),
        principal_curvatures=np.ascontiguousarray(k12),
        principal_directions=rng.normal(size=(n, 2, 3)),
        quality=None,  # type: ignore[arg-type]
        n_patches=1,
        n_components=1,
    )
    copies = [np.array(a, copy=True) for a in (geo.normals, geo.mean_curvature, geo.principal_curvatures)]
    mask = rng.random(n) < 0.5
    out = _flipped(geo, np.flatnonzero(mask) if as_index else mask)
    for i in range(n):
        s = -1.0 if mask[i] else 1.0
        assert np.array_equal(out.normals[i], s * geo.normals[i])
        assert out.mean_curvature[i] == s * geo.mean_curvature[i]
        want_k = -geo.principal_curvatures[i, ::-1] if mask[i] else geo.principal_curvatures[i]
        assert np.array_equal(out.principal_curvatures[i], want_k)
        want_d = geo.principal_directions[i, ::-1] if mask[i] else geo.principal_directions[i]
        assert np.array_equal(out.principal_directions[i], want_d)
    assert out.gaussian_curvature is geo.gaussian_curvature and out.quality is geo.quality
    for a, b in zip(copies, (geo.normals, geo.mean_curvature, geo.principal_curvatures)):
        assert np.array_equal(a, b)


def grid_torus(n_ring: int, n_tube: int, big: float, small: float) -> tuple[np.ndarray, np.ndarray]:
    """A torus sampled on a regular (ring, tube) grid with few points around the tube, like the
    thin parts of a coarse mesh: the points and their exact outward normals."""
    u, v = np.meshgrid(np.arange(n_ring) / n_ring * 2 * np.pi, (np.arange(n_tube) + 0.5) / n_tube * 2 * np.pi)
    u, v = u.ravel(), v.ravel()
    ring = big + small * np.cos(v)
    points = np.c_[ring * np.cos(u), ring * np.sin(u), small * np.sin(v)]
    return points, np.c_[np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)]


# Clean fits (residuals under 1 % of the spacing) whose patch signs were wrong on 59 %, 52 % and
# 50 % of the points before the clean clouds' sign check (measured 2026-12-18).
GRID_TORI = [(200, 8, 1.0, 0.1), (400, 8, 1.0, 0.05), (200, 6, 1.0, 0.1)]


@pytest.mark.parametrize("n_ring,n_tube,big,small", GRID_TORI)
def test_a_torus_with_eight_points_round_its_tube_points_outward(
    n_ring: int, n_tube: int, big: float, small: float
) -> None:
    points, exact = grid_torus(n_ring, n_tube, big, small)
    geo = lb.estimate_geometry(points)
    assert inward(geo.normals, exact) == 0.0


def test_a_torus_with_six_points_round_a_very_thin_tube_points_outward() -> None:
    # A tube of 1.1 spacings' radius: the scale test takes half its points for noise, and their
    # signs are carried by their PCA planes (15.7 % inward before that, measured 2026-12-18).
    points, exact = grid_torus(300, 6, 1.0, 0.05)
    assert inward(lb.estimate_geometry(points).normals, exact) == 0.0


def test_the_sign_check_of_clean_clouds_sees_the_side_and_disagreements() -> None:
    s = lb.shapes.ellipsoid(6000, 2.0, 1.0, 1.5)
    h = lb.estimate_geometry(s.points).quality.spacing
    disagree, side, rays, voted = _core.check_signs(s.points, s.normals, h, 4096, None)
    # (The areas per point are hexagonal cells of the nearest-neighbour distance: the winding
    # number inside comes out at about 0.7, not 1.)
    assert not disagree and side > 0.5 and voted > 0.9 * 5 * 4096 and rays == voted
    disagree, side, rays, voted = _core.check_signs(s.points, -s.normals, h, 4096, None)
    assert not disagree and side < -0.5 and rays == -voted
    side = -side
    # An open cap: most ray pairs leak through its opening and cast no vote, and the winding
    # number under it is the solid angle it subtends, well short of a closed surface's.
    cap = s.points[:, 2] > 0.5
    _, side_cap, _, voted = _core.check_signs(s.points[cap], s.normals[cap], h[cap], 4096, None)
    assert voted < 0.2 * 5 * cap.sum() and side_cap < 0.6 * side
    # Signs flipped on a band: neighbours on one sheet disagree.
    band = np.abs(s.points[:, 2]) < 0.2
    mixed = np.where(band[:, None], -s.normals, s.normals)
    assert _core.check_signs(s.points, mixed, h, 4096, None)[0]


def _raw_fine_pass(points: np.ndarray, orient: str, sign_check: tuple[int, float] | None) -> dict:
    """The core's fine pass with the public defaults (as lbspline_rs.estimate_geometry calls it)."""
    d = _core.defaults()["estimate_geometry"]
    return _core.estimate_geometry(
        np.ascontiguousarray(points, dtype=np.float64),
        d["core_size"],
        d["overlap"],
        d["degree"],
        d["degree"] + 1,
        d["mode"],
        d["weights"],
        d["sigma"],
        d["evaluate"],
        d["refine_tol"],
        d["max_refine"],
        orient,
        None,
        None,
        d["sweep_above"],
        d["sweep_steps"],
        d["sigma_min_tol"],
        d["kappa_max"],
        d["refit_above"],
        d["refit_residual"],
        d["refit_overlap"],
        d["refit_sigma"],
        sign_check=sign_check,
    )


@pytest.mark.parametrize("orient", ["outward", "inward", "consistent"])
def test_the_fine_pass_checks_its_own_signs_as_check_signs_does(orient: str) -> None:
    """The sign check that the fine pass runs with its own kd-tree (on clean clouds only) equals
    _core.check_signs on its normals; a consistent orientation gets the disagreement alone."""
    s = lb.shapes.torus(5000, 1.0, 0.3)
    raw = _raw_fine_pass(s.points, orient, (4096, 0.01))
    spacing = np.nan_to_num(raw["spacing"], nan=0.0)
    ref = _core.check_signs(s.points, raw["normals"], spacing, 4096, None)
    if orient == "consistent":
        assert raw["sign_check"] == (ref[0], 0.0, 0, 0)
    else:
        assert raw["sign_check"] == ref and abs(ref[1]) > 0.5 and ref[3] > 0
    assert _raw_fine_pass(s.points, orient, None)["sign_check"] is None
    # Not clean (residuals above a hundredth of the spacing somewhere): no check.
    noisy = s.points + np.random.default_rng(0).normal(scale=1e-3, size=s.points.shape)
    assert np.nanmax(_raw_fine_pass(noisy, orient, None)["residual"] / spacing) > 0.01
    assert _raw_fine_pass(noisy, orient, (4096, 0.01))["sign_check"] is None


def hollow_ball(
    n_outer: int, inner: float, axes: tuple[float, float, float], seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """A shell: the surface of a solid ellipsoid with an ellipsoidal cavity (the outer surface
    scaled by ``inner``), points uniform in direction; the exact outward normals of the solid,
    which point into the cavity on its wall."""
    rng = np.random.default_rng(seed)
    a = np.asarray(axes)
    parts, normals = [], []
    for n, r, side in ((n_outer, 1.0, 1.0), (int(n_outer * inner**2), inner, -1.0)):
        u = rng.normal(size=(n, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        parts.append(r * u * a)
        g = u / a
        normals.append(side * g / np.linalg.norm(g, axis=1)[:, None])
    return np.vstack(parts), np.vstack(normals)


@pytest.mark.parametrize("inner,axes", [(0.6, (1.0, 1.0, 1.0)), (0.5, (1.5, 1.0, 0.8)), (0.7, (1.3, 1.0, 1.0))])
def test_the_wall_of_a_cavity_points_into_the_cavity(inner: float, axes: tuple[float, float, float]) -> None:
    # A clean cloud's patch signs gave the cavity's wall the side of its own signed volume, away
    # from the cavity: the whole wall inward, 26 % and 33 % of the first and last cloud's normals
    # (the second came out right; at 16 000 outer points it had 20 % inward; measured 2026-12-25).
    # The winding number of the outer surface at the wall's points says the wall lies inside it,
    # so the wall is turned to face inward of itself (docs/architecture.md, Orientation, stage 5).
    pts, exact = hollow_ball(6000, inner, axes, 0)
    geo = lb.estimate_geometry(pts)
    assert geo.n_components == 2
    assert inward(geo.normals, exact) == 0.0
    assert inward(lb.estimate_geometry(pts, orient="inward").normals, -exact) == 0.0


def test_neighbour_distances_are_scipys() -> None:
    spatial = pytest.importorskip("scipy.spatial")
    pts = np.random.default_rng(3).normal(size=(3000, 3))
    for k in (1, 6):
        want = spatial.cKDTree(pts).query(pts, k=k + 1)[0][:, k]
        assert np.allclose(_core.neighbour_distances(pts, k, None), want, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="neighbour_distances"):
        _core.neighbour_distances(pts[:, :2].copy(), 6, None)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), log_scale=st.floats(-3.0, 3.0))
def test_the_wall_of_a_cavity_points_into_it_under_rigid_motions_and_scales(seed: int, log_scale: float) -> None:
    rng = np.random.default_rng(seed)
    pts, exact = hollow_ball(4000, 0.6, (1.3, 1.0, 0.9), seed)
    rot, scale = rotation(rng), 10.0**log_scale
    moved = scale * pts @ rot.T + scale * rng.normal(size=3)
    geo = lb.estimate_geometry(moved)
    assert inward(geo.normals, exact @ rot.T) == 0.0


def test_nested_shells_alternate_their_sides() -> None:
    # Four concentric spheres bound two solid shells (2.0-2.5 and 1.0-1.5) with voids between
    # and inside: the solid's outward normals point away from the centre on the first and third
    # spheres and towards it on the second and fourth, which the others enclose an odd number of
    # times. The scale of each enclosing sphere's winding number is its own outwardness (these
    # even samplings' areas per point come out about half the true ones).
    radii = (2.5, 2.0, 1.5, 1.0)
    pts, exact = [], []
    for depth, r in enumerate(radii):
        s = lb.shapes.sphere(int(3000 * r * r), r)
        pts.append(s.points)
        exact.append(s.normals * (1.0 if depth % 2 == 0 else -1.0))
    geo = lb.estimate_geometry(np.vstack(pts))
    assert geo.n_components == 4
    assert inward(geo.normals, np.vstack(exact)) == 0.0
