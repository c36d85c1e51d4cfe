"""The bad-input matrix of issue 8 for estimate_geometry, Evolver and the B-spline functions.

Every refused input raises ``ValueError`` whose message starts with the argument's name; inputs of
another dtype or layout are converted and give bit for bit the result of the equivalent C-contiguous
float64 array. Degenerate clouds (on a line, coincident), duplicates and open surfaces are covered at
the end; the fuzz tests live in ``test_fuzz_robustness.py``.
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import shapes
from lbspline_rs.flows import MeanCurvatureFlow, RigidRotation, RigidTranslation

bs = lb.bspline
SPHERE = shapes.sphere(600).points


def geometry(points, **kw):
    return lb.estimate_geometry(points, **kw)


def evolver(points, **kw):
    return lb.Evolver(points, **{"dt": 1e-4, **kw})


TARGETS = {"estimate_geometry": geometry, "Evolver": evolver}


def refused(call, name, *fragments):
    with pytest.raises(ValueError) as info:
        call()
    msg = str(info.value)
    assert msg.startswith(f"{name}:"), msg
    for f in fragments:
        assert f in msg, msg
    return msg


def with_value(arr, index, value):
    out = np.array(arr, dtype=float)
    out[index] = value
    return out


# --- points ------------------------------------------------------------------------------------

BAD_POINTS = [
    ("nan", with_value(SPHERE, (17, 1), np.nan), ["finite", "row 17"]),
    ("inf", with_value(SPHERE, (3, 2), np.inf), ["finite", "row 3"]),
    ("-inf", with_value(SPHERE, (0, 0), -np.inf), ["finite", "row 0"]),
    ("N x 2", SPHERE[:, :2], ["(N, 3)", "(600, 2)"]),
    ("3 x N", SPHERE.T, ["(N, 3)", "did you mean .T?"]),
    ("1-D", SPHERE[:, 0], ["(N, 3)", "(600,)"]),
    ("flat", SPHERE.ravel(), ["(N, 3)"]),
    ("3-D", SPHERE[None], ["(N, 3)"]),
    ("empty", np.zeros((0, 3)), ["at least"]),
    ("empty 1-D", np.zeros(0), ["(N, 3)"]),
    ("scalar", 3.0, ["(N, 3)"]),
    ("too few", SPHERE[:20], ["at least", "got 20"]),
    ("complex", SPHERE.astype(complex), ["real"]),
    ("strings", np.full((50, 3), "a"), ["numeric"]),
    ("ragged", [[0.0, 1.0, 2.0], [1.0, 2.0]], ["convert"]),
    ("objects", np.array([[None] * 3] * 40, dtype=object), ["numeric"]),
    ("line", np.c_[np.linspace(0, 1, 200), 2 * np.linspace(0, 1, 200), np.zeros(200)], ["one line"]),
    ("coincident", np.ones((100, 3)), ["coincide"]),
]


@pytest.mark.parametrize("target", TARGETS)
@pytest.mark.parametrize("case, points, fragments", BAD_POINTS, ids=[c[0] for c in BAD_POINTS])
def test_bad_points_are_refused_naming_points(target, case, points, fragments):
    refused(lambda: TARGETS[target](points), "points", *fragments)


def test_too_few_points_for_one_patch_names_the_need():
    # The patch needs core + overlap points and at least the n_ctrl^2 unknowns.
    msg = refused(lambda: lb.estimate_geometry(SPHERE[:30]), "points", "need at least 31")
    assert "overlap=30" in msg
    assert lb.estimate_geometry(SPHERE[:40], core_size=4).normals.shape == (40, 3)
    refused(lambda: lb.Evolver(SPHERE[:34], dt=1e-3), "points", "need at least 35")


def variants(arr):
    """The same values as other dtypes/layouts: (label, array, float64 C-contiguous equivalent)."""
    f32 = arr.astype(np.float32)
    doubled = np.repeat(arr, 2, axis=0)
    ro = arr.copy()
    ro.setflags(write=False)
    ints = np.round(arr * 1000).astype(np.int64)
    return [
        ("float32", f32, f32.astype(np.float64)),
        ("int64", ints, ints.astype(np.float64)),
        ("int32", ints.astype(np.int32), ints.astype(np.float64)),
        ("strided", doubled[::2], arr),
        ("fortran", np.asfortranarray(arr), arr),
        ("read-only", ro, arr),
        ("list", arr.tolist(), arr),
        ("reversed columns view", arr[:, ::-1][:, ::-1], arr),
    ]


@pytest.mark.parametrize("label", [v[0] for v in variants(SPHERE)])
def test_estimate_geometry_converts_other_dtypes_and_layouts(label):
    arr, ref = next((a, r) for lab, a, r in variants(SPHERE) if lab == label)
    got = lb.estimate_geometry(arr)
    want = lb.estimate_geometry(np.ascontiguousarray(ref, dtype=np.float64))
    for f in ("normals", "mean_curvature", "gaussian_curvature", "principal_curvatures", "principal_directions"):
        assert getattr(got, f).tobytes() == getattr(want, f).tobytes(), f
        assert getattr(got, f).dtype == np.float64 and getattr(got, f).flags.c_contiguous


@pytest.mark.parametrize("label", ["float32", "int64", "strided", "fortran", "read-only"])
def test_evolver_converts_other_dtypes_and_layouts(label):
    arr, ref = next((a, r) for lab, a, r in variants(SPHERE) if lab == label)
    dt = 1e-4 * (1e6 if label.startswith("int") else 1.0)  # integer clouds are 1000x larger
    a = lb.Evolver(arr, dt=dt)
    b = lb.Evolver(np.ascontiguousarray(ref, dtype=np.float64), dt=dt)
    a.step(2)
    b.step(2)
    assert a.points.tobytes() == b.points.tobytes()
    assert a.mean_curvature.tobytes() == b.mean_curvature.tobytes()
    # set_points converts as well.
    moved = (b.points * 1.01).astype(np.float32)
    a.set_points(moved)
    b.set_points(moved.astype(np.float64))
    assert a.points.tobytes() == b.points.tobytes()


def test_orient_arrays_are_converted_and_checked():
    ref = shapes.sphere(600).normals
    want = lb.estimate_geometry(SPHERE, orient=ref)
    got = lb.estimate_geometry(SPHERE, orient=np.asfortranarray(ref.astype(np.float32)).astype(np.float64))
    assert got.normals.tobytes() == want.normals.tobytes()
    assert (
        lb.estimate_geometry(SPHERE, orient=[0, 0, 0]).normals.tobytes()
        == lb.estimate_geometry(SPHERE, orient=np.zeros(3)).normals.tobytes()
    )
    refused(lambda: lb.estimate_geometry(SPHERE, orient=with_value(ref, (4, 0), np.nan)), "orient", "finite")
    refused(lambda: lb.estimate_geometry(SPHERE, orient=[0, np.inf, 0]), "orient", "finite")
    refused(lambda: lb.estimate_geometry(SPHERE, orient=ref[:10]), "orient", "shape (10, 3)")


# --- options -----------------------------------------------------------------------------------

GEOMETRY_OPTIONS = [
    (dict(degree=0), "degree"),
    (dict(degree=6), "degree"),
    (dict(degree=1.5), "degree"),
    (dict(degree="4"), "degree"),
    (dict(n_ctrl=3), "n_ctrl"),
    (dict(n_ctrl=0), "n_ctrl"),
    (dict(core_size=0), "core_size"),
    (dict(core_size=-3), "core_size"),
    (dict(core_size=2.0), "core_size"),
    (dict(mode="square", core_size=30), "core_size"),
    (dict(mode="auto", core_size=26), "core_size"),
    (dict(overlap=-1), "overlap"),
    (dict(overlap=10), "overlap"),
    (dict(mode="cubic"), "mode"),
    (dict(mode=None), "mode"),
    (dict(weights="tent"), "weights"),
    (dict(evaluate="vertex"), "evaluate"),
    (dict(sigma=0), "sigma"),
    (dict(sigma=-1.0), "sigma"),
    (dict(sigma=np.nan), "sigma"),
    (dict(sigma=np.inf), "sigma"),
    (dict(refine_tol=0), "refine_tol"),
    (dict(refine_tol=-0.1), "refine_tol"),
    (dict(refine_tol=np.nan), "refine_tol"),
    (dict(max_refine=-1), "max_refine"),
    (dict(kappa_max=0), "kappa_max"),
    (dict(kappa_max=-1e4), "kappa_max"),
    (dict(sigma_min_tol=-1e-8), "sigma_min_tol"),
    (dict(sigma_min_tol=np.nan), "sigma_min_tol"),
    (dict(sweep_steps=0), "sweep_steps"),
    (dict(sweep_above=np.nan), "sweep_above"),
    (dict(sweep_above="x"), "sweep_above"),
    (dict(orient="up"), "orient"),
    (dict(orient=np.zeros((4, 3))), "orient"),
    (dict(orient=np.zeros(2)), "orient"),
]


@pytest.mark.parametrize("kw, name", GEOMETRY_OPTIONS, ids=[f"{n}={list(k.values())}" for k, n in GEOMETRY_OPTIONS])
def test_estimate_geometry_options(kw, name):
    refused(lambda: lb.estimate_geometry(SPHERE, **kw), name)


def test_square_mode_accepts_cores_up_to_the_unknowns():
    geo = lb.estimate_geometry(shapes.sphere(1500).points, mode="square", core_size=25)
    assert not geo.quality.least_squares.all()


EVOLVER_OPTIONS = [
    (dict(dt=0), "dt"),
    (dict(dt=-1e-3), "dt"),
    (dict(dt=np.nan), "dt"),
    (dict(dt=np.inf), "dt"),
    (dict(dt="fast"), "dt"),
    (dict(dt=None), "dt"),
    (dict(degree=0), "degree"),
    (dict(degree=6), "degree"),
    (dict(degree=2.0), "degree"),
    (dict(degree=3, n_ctrl=3), "n_ctrl"),
    (dict(core_size=0), "core_size"),
    (dict(overlap=-1), "overlap"),
    (dict(overlap=5), "overlap"),
    (dict(sigma=0), "sigma"),
    (dict(sigma=-0.3), "sigma"),
    (dict(interp_tol=0), "interp_tol"),
    (dict(interp_tol=-1e-6), "interp_tol"),
    (dict(interp_tol=np.nan), "interp_tol"),
    (dict(deviation_tol=0), "deviation_tol"),
    (dict(deviation_tol=-1), "deviation_tol"),
    (dict(gs_max_iter=0), "gs_max_iter"),
    (dict(stability=-1), "stability"),
    (dict(stability=np.inf), "stability"),
    (dict(density=(2.0, 1.0)), "density"),
    (dict(density=(0.0, 1.0)), "density"),
    (dict(density="on"), "density"),
    (dict(density=(1.0, np.inf)), "density"),
    (dict(velocity="flow"), "velocity"),
    (dict(velocity="willmore"), "velocity"),
    (dict(velocity="MCF"), "velocity"),
    (dict(velocity=3), "velocity"),
    (dict(velocity=None), "velocity"),
    (dict(velocity=MeanCurvatureFlow(np.nan)), "velocity"),
    (dict(velocity=RigidTranslation((0, np.inf, 0))), "velocity"),
    (dict(velocity=RigidRotation((0, 0, 1), (np.nan, 0, 0))), "velocity"),
    (dict(integrator="rk4"), "integrator"),
    (dict(solver="lu"), "solver"),
    (dict(refit="sometimes"), "refit"),
    (dict(n_threads=0), "n_threads"),
    (dict(n_threads=1.5), "n_threads"),
]


@pytest.mark.parametrize("kw, name", EVOLVER_OPTIONS, ids=[f"{n}={list(k.values())}" for k, n in EVOLVER_OPTIONS])
def test_evolver_options(kw, name):
    refused(lambda: lb.Evolver(SPHERE, **{"dt": 1e-4, **kw}), name)


def test_evolver_method_arguments():
    ev = lb.Evolver(SPHERE, dt=1e-4)
    refused(lambda: ev.step(-1), "n")
    refused(lambda: ev.step(1.5), "n")
    refused(lambda: ev.run(1e-3, every=0), "every")
    refused(lambda: ev.set_points(SPHERE[:10]), "points", "600")
    refused(lambda: ev.set_points(SPHERE.T), "points", ".T")
    refused(lambda: ev.set_points(with_value(SPHERE, (5, 0), np.nan)), "points", "finite")
    assert ev.step_count == 0
    refused(lambda: lb.Evolver.load(__file__), "path")  # not a checkpoint


@pytest.mark.parametrize(
    "bad, fragment",
    [
        (lambda s: np.zeros(3), "speeds"),  # wrong length
        (lambda s: np.zeros((s.positions.shape[0], 2)), "shape"),  # wrong shape
        (lambda s: "fast", "float64 arrays"),
        (lambda s: None, "float64 arrays"),
    ],
)
def test_velocity_laws_returning_garbage_are_named(bad, fragment):
    ev = lb.Evolver(SPHERE, dt=1e-4, velocity=bad)
    refused(ev.step, "velocity")
    assert ev.step_count == 0 and np.isfinite(ev.points).all()


def test_velocity_laws_returning_non_finite_values_raise_numerical_error():
    ev = lb.Evolver(SPHERE, dt=1e-4, velocity=lambda s: np.full(s.positions.shape[0], np.nan))
    with pytest.raises(lb.NumericalError, match="non-finite"):
        ev.step()
    ev = lb.Evolver(SPHERE, dt=1e-4, velocity=lambda s: np.full(s.positions.shape, np.inf))
    with pytest.raises(lb.NumericalError, match="non-finite"):
        ev.step()
    assert ev.step_count == 0


# --- B-spline functions ------------------------------------------------------------------------

T = bs.open_uniform_knots(7, 3)
X = np.linspace(0.0, 1.0, 9)
C1 = np.linspace(-1.0, 2.0, 7)
C2 = np.c_[C1, C1**2]
TU, TV = bs.open_uniform_knots(5, 2), bs.open_uniform_knots(6, 3)
CS = np.arange(30.0).reshape(5, 6) / 7.0
SURF = bs.BSplineSurface(TU, TV, CS, 2, 3)

# (label, function of the array arguments, the float64 arguments, the arguments' expected ndim)
BSPLINE = [
    ("find_span", lambda t, x: bs.find_span(t, 3, x), dict(t=T, x=X)),
    ("basis", lambda t, x: bs.basis(t, 3, x, nu=2), dict(t=T, x=X)),
    ("design_matrix", lambda x, t: bs.design_matrix(x, t, 3, nu=1), dict(x=X, t=T)),
    ("greville", lambda t: bs.greville(t, 3), dict(t=T)),
    ("evaluate", lambda t, c, x: bs.evaluate(t, c, 3, x, nu=1), dict(t=T, c=C2, x=X)),
    ("insert_knot", lambda t, c: bs.insert_knot(t, c, 3, 0.3), dict(t=T, c=C1)),
    (
        "surface_design_matrix",
        lambda u, v, tu, tv: bs.surface_design_matrix(u, v, tu, tv, 2, 3, 1, 1),
        dict(u=X, v=X[::-1], tu=TU, tv=TV),
    ),
    ("BSplineSurface", lambda tu, tv, c: bs.BSplineSurface(tu, tv, c, 2, 3)(X, X).copy(), dict(tu=TU, tv=TV, c=CS)),
    ("BSplineSurface.__call__", lambda u, v: SURF(u, v, 1, 0), dict(u=X, v=X)),
    ("BSplineSurface.derivatives", lambda u, v: SURF.derivatives(u, v)["S_uv"], dict(u=X, v=X)),
]


def bad_arrays(name, arr):
    yield "nan", with_value(arr, (1,) * arr.ndim, np.nan)
    yield "inf", with_value(arr, (0,) * arr.ndim, np.inf)
    if name in ("t", "tu", "tv"):
        yield "2-D", arr[None]
        yield "empty", np.zeros(0)
        yield "decreasing", arr[::-1]
    if name in ("x", "u", "v") and arr.ndim == 1:
        yield "outside", with_value(arr, 2, 1.5)
    if name == "c":
        yield "wrong length", arr[:-1]
        yield "too many dims", arr[..., None, None]


CASES = [
    (label, fn, args, name, kind, bad)
    for label, fn, args in BSPLINE
    for name in args
    for kind, bad in bad_arrays(name, args[name])
]


@pytest.mark.parametrize("label, fn, args, name, kind, bad", CASES, ids=[f"{c[0]}-{c[3]}-{c[4]}" for c in CASES])
def test_bspline_bad_arrays_name_the_argument(label, fn, args, name, kind, bad):
    refused(lambda: fn(**{**args, name: bad}), name)


def bspline_variants(arr):
    f32 = arr.astype(np.float32)
    doubled = np.repeat(arr, 2, axis=0)
    ro = arr.copy()
    ro.setflags(write=False)
    out = [
        ("float32", f32, f32.astype(np.float64)),
        ("strided", doubled[::2], arr),
        ("read-only", ro, arr),
        ("list", arr.tolist(), arr),
    ]
    if arr.ndim == 2:
        out.append(("fortran", np.asfortranarray(arr), arr))
    return out


CONVERSIONS = [
    (label, fn, args, name, kind, a, r)
    for label, fn, args in BSPLINE
    for name in args
    for kind, a, r in bspline_variants(args[name])
]


def _bytes(out):
    return b"".join(np.ascontiguousarray(o).tobytes() for o in (out if isinstance(out, tuple) else (out,)))


@pytest.mark.parametrize(
    "label, fn, args, name, kind, arr, ref", CONVERSIONS, ids=[f"{c[0]}-{c[3]}-{c[4]}" for c in CONVERSIONS]
)
def test_bspline_arrays_are_converted(label, fn, args, name, kind, arr, ref):
    try:
        want = fn(**{**args, name: np.ascontiguousarray(ref, dtype=np.float64)})
    except ValueError:  # float32 rounding made the knots invalid/the parameter leave the domain
        pytest.skip("float32 rounding changes validity")
    assert _bytes(fn(**{**args, name: arr})) == _bytes(want)


def test_bspline_integer_arrays_are_converted():
    t = np.array([0, 0, 0, 1, 2, 3, 3, 3])
    x = np.array([0, 1, 2, 3])
    ref = bs.design_matrix(x.astype(float), t.astype(float), 2)
    assert bs.design_matrix(x, t, 2).tobytes() == ref.tobytes()
    assert (
        bs.evaluate(t, np.arange(5), 2, x).tobytes()
        == bs.evaluate(t.astype(float), np.arange(5.0), 2, x.astype(float)).tobytes()
    )


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: bs.basis(T, 11, X), "k"),
        (lambda: bs.basis(T, -1, X), "k"),
        (lambda: bs.greville(T, 2.5), "k"),
        (lambda: bs.open_uniform_knots(0, 3), "n"),
        (lambda: bs.open_uniform_knots(5, 3, 0.0, np.nan), "b"),
        (lambda: bs.open_uniform_knots(5, 3, np.inf, 1.0), "a"),
        (lambda: bs.periodic_knots(5, 3, 1.0, 1.0), "interval"),
        (lambda: bs.insert_knot(T, C1, 3, np.inf), "x"),
        (lambda: bs.insert_knot(T, C1, 3, 0.3, m=-1), "m"),
        (lambda: bs.surface_design_matrix(X, X, TU, TV, 2, 3, du=-1), "du"),
        (lambda: bs.BSplineSurface(TU, TV, CS, 2, 3)(X, X[:3]), "v"),
        (lambda: SURF.derivatives(X, X, order=-1), "order"),
        (lambda: bs.BSplineSurface(TU, TV, CS[None, None], 2, 3), "c"),
    ],
)
def test_bspline_scalar_arguments(call, name):
    refused(call, name)


# --- degenerate and special clouds ---------------------------------------------------------------


def sunflower(n, radius=1.0):
    i = np.arange(n) + 0.5
    rho = radius * np.sqrt(i / n)
    phi = i * np.pi * (3 - np.sqrt(5))
    return rho * np.cos(phi), rho * np.sin(phi)


def test_exact_duplicates_are_merged_by_estimate_geometry():
    """Duplicates are merged and every copy gets the geometry of the merged point: the result is the
    one of the distinct cloud (without merging, duplicated points halve the patches' distinct points,
    below the 25 unknowns of the fit: H errors grew from 3e-4 to 5e-2 on this sphere)."""
    s = shapes.sphere(2000)
    rng = np.random.default_rng(0)
    extra = rng.choice(2000, 700, replace=False)
    cloud = np.vstack([s.points, s.points[extra], s.points])  # every point at least twice
    order = rng.permutation(len(cloud))
    cloud = cloud[order]
    ref = lb.estimate_geometry(s.points)
    geo = lb.estimate_geometry(cloud)
    src = np.r_[np.arange(2000), extra, np.arange(2000)][order]  # original index of every row
    # The first occurrences appear in another order than in s.points, so compare against the exact
    # geometry and the reference's accuracy, and require all copies to agree exactly.
    np.testing.assert_array_equal(geo.mean_curvature, geo.mean_curvature[np.unique(src, return_index=True)[1]][src])
    assert np.abs(geo.mean_curvature - 1).max() <= 2 * np.abs(ref.mean_curvature - 1).max()
    assert np.einsum("ij,ij->i", geo.normals, s.normals[src]).min() > 1 - 1e-8
    assert geo.quality.ok.all() and len(geo) == len(cloud)
    # A cloud with distinct rows in the same order as s.points gives exactly the reference.
    dup = lb.estimate_geometry(np.vstack([s.points, s.points[::3]]))
    assert dup.mean_curvature[:2000].tobytes() == ref.mean_curvature.tobytes()
    assert dup.normals[2000:].tobytes() == ref.normals[::3].tobytes()
    # Reference normals follow the merge.
    refn = lb.estimate_geometry(np.vstack([s.points, s.points[:5]]), orient=-np.vstack([s.normals, s.normals[:5]]))
    assert (refn.mean_curvature < 0).all()


def test_exact_duplicates_follow_one_rule_in_the_evolver_and_the_estimate():
    """``duplicates="merge"`` (the default of both) uses each distinct point once; ``"error"`` refuses
    the cloud in both, naming a repeated row."""
    cloud = np.vstack([SPHERE, SPHERE[:3]])
    ev = lb.Evolver(cloud, dt=1e-4)
    assert ev.n_points == SPHERE.shape[0]
    assert ev.points.tobytes() == lb.Evolver(SPHERE, dt=1e-4).points.tobytes()
    ev.step()
    for call in (
        lambda: lb.Evolver(cloud, dt=1e-4, duplicates="error"),
        lambda: lb.estimate_geometry(cloud, duplicates="error"),
    ):
        refused(call, "points", "3 exact duplicate", "row 600 repeats row 0")
    refused(lambda: lb.Evolver(cloud, dt=1e-4, duplicates="drop"), "duplicates", "merge")
    refused(lambda: lb.estimate_geometry(cloud, duplicates=None), "duplicates", "merge")
    # Nearly coincident points are distinct and accepted.
    near = lb.Evolver(np.vstack([SPHERE, SPHERE[:3] * (1 + 1e-9)]), dt=1e-4, duplicates="error")
    assert near.n_points == SPHERE.shape[0] + 3


def test_points_on_a_plane():
    x, y = sunflower(1500)
    pts = np.c_[x, y, np.zeros_like(x)]
    geo = lb.estimate_geometry(pts, orient="consistent")
    assert np.abs(np.abs(geo.normals[:, 2]) - 1).max() < 1e-12
    assert np.all(geo.normals[:, 2] > 0) or np.all(geo.normals[:, 2] < 0)
    assert np.abs(geo.mean_curvature).max() < 1e-9 and np.abs(geo.gaussian_curvature).max() < 1e-9
    # A flat disc does not move under mean-curvature flow (H = 0), boundary patches included.
    ev = lb.Evolver(pts, dt=1e-4)
    p0 = ev.points.copy()
    ev.step(5)
    assert np.abs(ev.points - p0).max() < 1e-9 and np.abs(ev.mean_curvature).max() < 1e-6


def test_open_hemisphere_works_with_boundary_patches():
    """Open surfaces are supported: patches at the rim are one-sided and less accurate, not wrong.
    Measured: H error 1e-4 inside, 4.3e-4 at the rim (4000-point sphere cut at the equator)."""
    s = shapes.sphere(4000)
    up = s.points[:, 2] > 0
    pts = s.points[up]
    rim = pts[:, 2] < 0.1
    geo = lb.estimate_geometry(pts)
    assert np.abs(geo.mean_curvature[~rim] - 1).max() < 2e-4
    assert np.abs(geo.mean_curvature[rim] - 1).max() < 1e-3
    assert np.einsum("ij,ij->i", geo.normals, s.normals[up]).min() > 1 - 1e-8  # outward, none flipped
    ev = lb.Evolver(pts, dt=1e-4)
    assert np.abs(ev.mean_curvature - 1).max() < 1e-3
    ev.step(10)
    assert np.isfinite(ev.points).all() and np.isfinite(ev.mean_curvature).all()
    r = np.linalg.norm(ev.points, axis=1)
    np.testing.assert_allclose(r[~rim], np.sqrt(1 - 4 * ev.time), rtol=2e-3)
