"""estimate_geometry against exact geometry (issue 3): exact shapes, invariances, orientation,
accuracy targets at N = 4890 and convergence orders."""

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import shapes

N_STUDY = (948, 1806, 2964, 3816, 4890)


def angle(a, b):
    return np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0))


def errors(shape, geo):
    ang = angle(geo.normals, shape.normals)
    h_rel = (geo.mean_curvature - shape.mean_curvature) / np.abs(shape.mean_curvature)
    # K relative to H^2 (K vanishes on the torus' top and bottom circles).
    k_rel = (geo.gaussian_curvature - shape.gaussian_curvature) / shape.mean_curvature**2
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    return {
        "n_rms": rms(ang),
        "n_max": float(ang.max()),
        "h_rms": rms(h_rel),
        "h_max": float(np.abs(h_rel).max()),
        "k_rms": rms(k_rel),
        "k_max": float(np.abs(k_rel).max()),
    }


def order(ns, errs):
    h = 1.0 / np.sqrt(np.asarray(ns, float))
    return float(np.polyfit(np.log(h), np.log(errs), 1)[0])


# --- exact shapes -----------------------------------------------------------------------------


@pytest.mark.parametrize("r,center", [(1.0, (0, 0, 0)), (0.25, (3, -1, 2)), (40.0, (100, 0, -50))])
def test_sphere_mean_curvature_is_one_over_r(r, center):
    s = shapes.sphere(2000, r=r, center=center)
    geo = lb.estimate_geometry(s.points)
    np.testing.assert_allclose(geo.mean_curvature * r, 1.0, atol=5e-4)
    np.testing.assert_allclose(geo.gaussian_curvature * r * r, 1.0, atol=1e-3)
    assert np.all(np.einsum("ij,ij->i", geo.normals, s.normals) > 1 - 1e-8)


def _sunflower(n, radius):
    i = np.arange(n) + 0.5
    rho = radius * np.sqrt(i / n)
    phi = i * np.pi * (3 - np.sqrt(5))
    return rho * np.cos(phi), rho * np.sin(phi)


def test_cylinder_patch():
    R = 2.0
    u, z = _sunflower(3000, 1.0)  # a disc in (arc length, height)
    th = u / R
    pts = np.stack([R * np.cos(th), R * np.sin(th), z], axis=1)
    outward = np.stack([np.cos(th), np.sin(th), 0 * th], axis=1)
    geo = lb.estimate_geometry(pts, orient=outward)
    inner = np.hypot(u, z) < 0.7  # away from the patch's boundary
    np.testing.assert_allclose(geo.mean_curvature[inner], 1.0 / (2 * R), rtol=1e-4)
    np.testing.assert_allclose(geo.gaussian_curvature[inner], 0.0, atol=1e-4)
    np.testing.assert_allclose(geo.principal_curvatures[inner, 0], 1.0 / R, rtol=1e-4)
    assert angle(geo.normals[inner], outward[inner]).max() < 1e-5
    # k1 runs around the cylinder (perpendicular to its axis).
    assert np.abs(geo.principal_directions[inner, 0, 2]).max() < 1e-3


def test_paraboloid_apex():
    a, b = 3.0, 1.0
    x, y = _sunflower(3001, 0.6)
    x[0] = y[0] = 0.0  # the apex is a data point
    pts = np.stack([x, y, 0.5 * (a * x**2 + b * y**2)], axis=1)
    down = np.tile([0.0, 0.0, -1.0], (len(x), 1))  # the paraboloid bends away from -z
    geo = lb.estimate_geometry(pts, orient=down)
    np.testing.assert_allclose(geo.principal_curvatures[0], [a, b], rtol=1e-3)
    np.testing.assert_allclose(geo.normals[0], [0, 0, -1], atol=1e-5)
    assert abs(abs(geo.principal_directions[0, 0, 0]) - 1) < 1e-4  # k1 = a along x


def test_rotation_and_translation_invariance():
    s = shapes.ellipsoid(3000, 2.0, 1.0, 1.5)
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    moved = s.points @ q.T + np.array([5.0, -3.0, 12.0])
    g0 = lb.estimate_geometry(s.points)
    g1 = lb.estimate_geometry(moved)
    dh = np.abs(g1.mean_curvature - g0.mean_curvature)
    dk = np.abs(g1.gaussian_curvature - g0.gaussian_curvature)
    # Identical up to rounding, except where rounding flips a near-tie in the kNN ranks.
    assert np.median(dh) < 1e-9 and np.median(dk) < 1e-9
    assert dh.max() < 1e-3 and dk.max() < 1e-3
    assert angle(g1.normals, g0.normals @ q.T).max() < 1e-4


def test_orientation_flips_signs():
    s = shapes.ellipsoid(1500, 2.0, 1.0, 1.5)
    out = lb.estimate_geometry(s.points)
    inw = lb.estimate_geometry(s.points, orient="inward")
    np.testing.assert_allclose(inw.mean_curvature, -out.mean_curvature)
    np.testing.assert_allclose(inw.normals, -out.normals)
    np.testing.assert_allclose(inw.principal_curvatures, -out.principal_curvatures[:, ::-1])
    np.testing.assert_allclose(inw.gaussian_curvature, out.gaussian_curvature)
    assert np.all(out.mean_curvature > 0)
    # A viewpoint inside turns every normal inward; reference normals choose each side.
    view = lb.estimate_geometry(s.points, orient=np.zeros(3))
    np.testing.assert_allclose(view.normals, inw.normals)
    ref = -s.normals.copy()
    ref[::2] *= -1
    g = lb.estimate_geometry(s.points, orient=ref)
    assert np.all(np.einsum("ij,ij->i", g.normals, ref) > 0)


def test_two_components_are_each_outward():
    a = shapes.sphere(1500, r=1.0)
    b = shapes.sphere(1500, r=0.5, center=(5.0, 0.0, 0.0))
    geo = lb.estimate_geometry(np.vstack([a.points, b.points]))
    assert geo.n_components == 2
    assert np.all(np.einsum("ij,ij->i", geo.normals, np.vstack([a.normals, b.normals])) > 0.999)
    # Quality.component: each sphere's points are one component, numbered by their lowest point.
    comp = geo.quality.component
    assert comp.dtype == np.int64 and np.all(comp[:1500] == 0) and np.all(comp[1500:] == 1)


def test_components_follow_the_point_signs_when_they_are_redone():
    """A noisy pair of spheres has its signs redone point by point (the point graph's components
    count then), a clean one keeps the patch graph's: both give one label per sphere."""
    a = shapes.sphere(1500, r=1.0)
    b = shapes.sphere(1500, r=0.5, center=(5.0, 0.0, 0.0))
    pts = np.vstack([b.points, a.points])  # the small sphere first: component 0
    noisy = pts + np.random.default_rng(3).normal(scale=0.01, size=pts.shape)
    for cloud in (pts, noisy):
        geo = lb.estimate_geometry(cloud)
        assert geo.n_components == 2
        assert np.array_equal(geo.quality.component, np.repeat([0, 1], 1500))
    # Duplicates take their first copy's component.
    dup = np.vstack([pts, pts[:10]])
    assert np.array_equal(lb.estimate_geometry(dup).quality.component[-10:], np.zeros(10))


# --- options, quality record and validation ----------------------------------------------------


def test_quality_record_and_patches():
    s = shapes.sphere(3000)
    geo = lb.estimate_geometry(s.points)
    q = geo.quality
    assert q.patch_index.shape == (3000,) and q.patch_index.max() + 1 == geo.n_patches
    sizes = np.bincount(q.patch_index)
    # Every point in exactly one core; cores hold core_size points on average.
    assert sizes.min() >= 1 and 0.8 * 8 <= sizes.mean() <= 1.2 * 8, sizes.mean()
    assert np.all(q.ok) and np.all(q.least_squares) and np.all(np.isfinite(q.condition_number))
    assert np.all(q.residual >= 0) and np.all(q.residual < 1e-5)


@pytest.mark.parametrize("mode", ["lsq", "square", "auto"])
@pytest.mark.parametrize("weights", ["gaussian", None])
def test_modes_and_weights_run(mode, weights):
    s = shapes.ellipsoid(2000, 2.0, 1.0, 1.5)
    geo = lb.estimate_geometry(s.points, mode=mode, weights=weights)
    e = errors(s, geo)
    # The paper's square interpolation is far less accurate than least squares (measured at this N:
    # normals 1.2e-3, H 1.1e-2 with the sweep); the bounds only guard against broken fits.
    assert e["n_rms"] < 1e-2 and e["h_rms"] < 5e-2, e
    if mode == "square":
        assert not geo.quality.least_squares.all()


def test_square_rotation_sweep_lowers_condition_numbers():
    s = shapes.sphere(3000)
    kw = dict(mode="square", degree=3)
    plain = lb.estimate_geometry(s.points, sweep_above=np.inf, **kw)
    swept = lb.estimate_geometry(s.points, sweep_above=0.0, **kw)
    assert swept.quality.swept.all() and not plain.quality.swept.any()
    sq = ~swept.quality.least_squares & ~plain.quality.least_squares
    assert np.median(swept.quality.condition_number[sq]) < 0.5 * np.median(plain.quality.condition_number[sq])


def test_point_evaluation_matches_patch_evaluation_closely():
    s = shapes.ellipsoid(2000, 2.0, 1.0, 1.5)
    a = errors(s, lb.estimate_geometry(s.points, evaluate="patch"))
    b = errors(s, lb.estimate_geometry(s.points, evaluate="point"))
    assert b["h_rms"] < 2 * a["h_rms"] and b["n_rms"] < 2 * a["n_rms"]


@pytest.mark.parametrize(
    "kwargs,name",
    [
        (dict(points=np.zeros((10, 2))), "points"),
        (dict(points=np.zeros((3, 10))), "points"),
        (dict(points=np.full((100, 3), np.nan)), "points"),
        (dict(points=np.random.default_rng(0).normal(size=(20, 3))), "points"),
        (dict(overlap=5), "overlap"),
        (dict(core_size=0), "core_size"),
        (dict(mode="cubic"), "mode"),
        (dict(weights="tent"), "weights"),
        (dict(orient="up"), "orient"),
        (dict(orient=np.zeros((4, 3))), "orient"),
        (dict(degree=0), "degree"),
        (dict(sigma=-1.0), "sigma"),
    ],
)
def test_invalid_arguments_name_the_argument(kwargs, name):
    pts = kwargs.pop("points", shapes.sphere(500).points)
    with pytest.raises(ValueError, match=name):
        lb.estimate_geometry(pts, **kwargs)


def test_degenerate_clouds_raise_not_crash():
    line = np.stack([np.arange(100.0), np.zeros(100), np.zeros(100)], axis=1)
    with pytest.raises((ValueError, lb.NumericalError)):
        lb.estimate_geometry(line)
    with pytest.raises((ValueError, lb.NumericalError)):
        lb.estimate_geometry(np.ones((100, 3)))
    # Duplicated points are fine.
    s = shapes.sphere(1000)
    geo = lb.estimate_geometry(np.vstack([s.points, s.points[:50]]))
    assert np.isfinite(geo.mean_curvature).all()


def test_float32_and_fortran_input():
    s = shapes.sphere(1500)
    a = lb.estimate_geometry(s.points)
    b = lb.estimate_geometry(np.asfortranarray(s.points))
    np.testing.assert_array_equal(a.mean_curvature, b.mean_curvature)
    c = lb.estimate_geometry(s.points.astype(np.float32))
    assert np.abs(c.mean_curvature - 1).max() < 1e-2
    assert a.normals.flags.c_contiguous and a.normals.dtype == np.float64


# --- the accuracy targets (defaults, N = 4890) -----------------------------------------

TARGETS = {  # normals RMS (rad), H rel. RMS
    "sphere": (1e-5, 1.5e-3),
    "ellipsoid": (1e-4, 6e-3),
    "torus": (3e-4, 1.9e-2),
}


def make(name, n):
    if name == "sphere":
        return shapes.sphere(n)
    if name == "ellipsoid":
        return shapes.ellipsoid(n, 2.0, 1.0, 1.5)
    return shapes.torus(n, 1.0, 0.3)


@pytest.mark.parametrize("name", list(TARGETS))
def test_accuracy_targets_at_4890(name):
    s = make(name, 4890)
    e = errors(s, lb.estimate_geometry(s.points))
    n_t, h_t = TARGETS[name]
    assert e["n_rms"] <= n_t and e["h_rms"] <= h_t, e
    assert e["n_max"] <= 10 * e["n_rms"] and e["h_max"] <= 10 * e["h_rms"], e
    assert e["k_rms"] <= 2 * h_t and e["k_max"] <= 10 * e["k_rms"], e


@pytest.mark.parametrize("name", ["sphere", "ellipsoid"])
def test_convergence_orders(name):
    es = [errors(make(name, n), lb.estimate_geometry(make(name, n).points)) for n in N_STUDY]
    p_n = order(N_STUDY, [e["n_rms"] for e in es])
    p_h = order(N_STUDY, [e["h_rms"] for e in es])
    assert p_n >= 3 and p_h >= 2, (p_n, p_h, es)


def test_torus_orientation_everywhere_including_inner_equator():
    for n in (948, 4890, 20000):
        s = shapes.torus(n, 1.0, 0.3)
        geo = lb.estimate_geometry(s.points)
        dots = np.einsum("ij,ij->i", geo.normals, s.normals)
        assert dots.min() > 0.99, (n, dots.min())  # no flipped or tilted normals anywhere
        inner = np.hypot(s.points[:, 0], s.points[:, 1]) < 0.75
        assert np.all(geo.gaussian_curvature[inner] < 0)


def test_refinement_inserts_knots_without_changing_geometry():
    s = shapes.ellipsoid(1500, 2.0, 1.0, 1.5)
    plain = lb.estimate_geometry(s.points, refine_tol=1e3)
    refined = lb.estimate_geometry(s.points, refine_tol=1e-6, max_refine=3)
    assert (plain.quality.refinements == 0).all()
    assert (refined.quality.refinements > 0).mean() > 0.5
    np.testing.assert_allclose(refined.mean_curvature, plain.mean_curvature, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(refined.normals, plain.normals, atol=1e-10)


def test_plane_has_zero_curvature_and_consistent_normals():
    x, y = _sunflower(2000, 1.0)
    pts = np.stack([x, y, 0.3 * x - 0.2 * y + 1.0], axis=1)
    geo = lb.estimate_geometry(pts, orient="consistent")
    n = np.array([-0.3, 0.2, 1.0]) / np.linalg.norm([-0.3, 0.2, 1.0])
    d = geo.normals @ n
    assert np.all(np.abs(np.abs(d) - 1) < 1e-9) and (np.all(d > 0) or np.all(d < 0))
    assert np.abs(geo.mean_curvature).max() < 1e-6 and np.abs(geo.gaussian_curvature).max() < 1e-6


try:
    from hypothesis import given, settings
    from hypothesis import strategies as st
    from hypothesis.extra.numpy import arrays
except ImportError:  # pragma: no cover
    given = None

if given is not None:

    @settings(max_examples=25, deadline=None)
    @given(
        arrays(
            np.float64,
            st.tuples(st.integers(1, 120), st.just(3)),
            elements=st.floats(-1e3, 1e3, allow_nan=False, width=32),
        ),
        st.integers(1, 12),
        st.sampled_from(["lsq", "square", "auto"]),
    )
    def test_arbitrary_clouds_never_crash(pts, core_size, mode):
        """Any finite cloud gives a Geometry or a ValueError/NumericalError, never a crash."""
        try:
            geo = lb.estimate_geometry(pts, core_size=core_size, mode=mode)
        except (ValueError, lb.NumericalError):
            return
        assert geo.normals.shape == pts.shape
        ok = geo.quality.ok
        assert np.all(np.isfinite(geo.mean_curvature[ok]))


def test_principal_curvatures_and_directions_on_torus_and_ellipsoid():
    for s in (shapes.torus(4890, 1.0, 0.3), shapes.ellipsoid(4890, 2.0, 1.0, 1.5)):
        geo = lb.estimate_geometry(s.points)
        rel = (geo.principal_curvatures - s.principal_curvatures) / np.abs(s.mean_curvature)[:, None]
        assert np.sqrt(np.mean(rel**2)) < 5e-3
        sep = (s.principal_curvatures[:, 0] - s.principal_curvatures[:, 1]) > 0.05  # not umbilic
        align = np.abs(np.einsum("ni,ni->n", geo.principal_directions[sep, 0], s.principal_directions[sep, 0]))
        assert np.percentile(1 - align, 99) < 1e-4
        d = geo.principal_directions
        assert np.abs(np.einsum("ni,ni->n", d[:, 0], geo.normals)).max() < 1e-10
        assert np.abs(np.einsum("ni,ni->n", d[:, 0], d[:, 1])).max() < 1e-10
