"""The Evolver: properties (hypothesis), exact solutions, rigid motions, determinism, checkpoints,
divergence and bad input."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from lbspline_rs.flows import RigidRotation, RigidTranslation


def fibonacci_sphere(n: int, r: float = 1.0, center=(0.0, 0.0, 0.0)) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    s = np.sqrt(1 - z * z)
    a = np.pi * (1 + 5**0.5) * np.arange(n)
    return r * np.c_[s * np.cos(a), s * np.sin(a), z] + np.asarray(center)


def radius(points: np.ndarray) -> tuple[float, float]:
    d = np.linalg.norm(points - points.mean(axis=0), axis=1)
    return float(d.mean()), float(d.std() / d.mean())


SPHERE = fibonacci_sphere(900)


def small(**kw):
    return lb.Evolver(SPHERE, **{"dt": 1e-3, **kw})


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(500, 1200),
    st.floats(2e-4, 1e-3),
    st.sampled_from(["mcf", "translation", "speed"]),
    st.integers(1, 6),
    st.sampled_from(["euler", "ssprk3"]),
)
def test_evolver_properties(n, dt, law, steps, integrator):
    velocity = {
        "mcf": "mcf",
        "translation": RigidTranslation((0.3, -0.2, 0.1)),
        "speed": lambda stage: np.full(stage.positions.shape[0], 0.5),
    }[law]
    ev = lb.Evolver(fibonacci_sphere(n), dt=dt, velocity=velocity, integrator=integrator, density="auto")
    for k in range(1, steps + 1):
        ev.step()
        # Time advances by dt per step.
        assert ev.step_count == k
        assert ev.time == pytest.approx(k * dt, rel=1e-12)
        # Every point is in exactly one core, and every core holds a point.
        idx = ev.patch_index
        assert idx.shape == (ev.n_points,)
        assert idx.min() >= 0 and idx.max() < ev.n_patches
        assert np.unique(idx).size == ev.n_patches
        # All outputs finite.
        for arr in (ev.points, ev.normals, ev.mean_curvature, ev.gaussian_curvature, ev.principal_curvatures):
            assert np.isfinite(arr).all()
    # Density bounds: no two points closer than d_min after control (it removes such pairs).
    from scipy.spatial import cKDTree

    d, _ = cKDTree(ev.points).query(ev.points, k=2)
    init, _ = cKDTree(fibonacci_sphere(n)).query(fibonacci_sphere(n), k=2)
    assert d[:, 1].min() >= lb.evolver.AUTO_DENSITY[0] * init[:, 1].mean() * (1 - 1e-9)


def test_constant_normal_speed_is_exact_under_euler():
    """V = s n grows a sphere as r0 + s t; forward Euler is exact for it (r' is constant)."""
    ev = small(velocity=lambda stage: np.full(stage.positions.shape[0], 0.5))
    exact = SPHERE / np.linalg.norm(SPHERE, axis=1)[:, None]
    angle = np.arccos(np.clip((ev.normals * exact).sum(axis=1), -1, 1))
    ev.run(0.05)
    r = np.linalg.norm(ev.points, axis=1)  # about the exact center
    # Points move along estimated normals: radii are exact up to second order in the angle error.
    np.testing.assert_allclose(r, 1.0 + 0.5 * ev.time, rtol=0, atol=0.5 * ev.time * 2 * angle.max() ** 2 + 1e-12)


def test_sphere_mcf_short_time_radius():
    """Early MCF follows r(t) = sqrt(1 - 4t) up to forward Euler's own error."""
    ev = small()
    h_err0 = np.abs(ev.mean_curvature - 1.0).max()
    ev.run(0.03)
    r, _ = radius(ev.points)
    # Forward Euler on r' = -2/r from r0 = 1, dt = 1e-3: its own answer at t = 0.03.
    re = 1.0
    for _ in range(30):
        re -= 2e-3 / re
    assert abs(r / re - 1) < 2e-3
    # The curvature of the moving cloud is as accurate as the initial estimate (no degradation).
    assert np.abs(ev.mean_curvature * r - 1.0).max() <= 1.2 * h_err0


@pytest.mark.parametrize("integrator", ["euler", "ssprk3"])
def test_refit_always_follows_the_same_flow(integrator):
    """The traditional method (re-patch and re-fit every step) and the in-place method give the same
    radius, both within forward Euler's (or SSP-RK3's) own error of the exact r(t) = sqrt(1 - 4t)."""
    radii = {}
    for refit in ("never", "always"):
        ev = small(refit=refit, integrator=integrator)
        ev.run(0.03)
        radii[refit] = radius(ev.points)[0]
    exact = np.sqrt(1 - 4 * 0.03)
    errs = {k: r / exact - 1 for k, r in radii.items()}
    assert abs(errs["always"] - errs["never"]) <= 0.1 * abs(errs["never"]) + 1e-6, errs
    assert all(abs(e) < 3e-3 for e in errs.values()), errs


def test_sphere_mcf_target_euler_t02():
    ev = lb.Evolver(fibonacci_sphere(4890), dt=1e-3)
    ev.run(0.2)
    r, spread = radius(ev.points)
    assert abs(r / np.sqrt(1 - 0.8) - 1) <= 5e-3
    assert spread <= 1e-3
    ev.run(0.24)


def test_sphere_mcf_target_ssprk3():
    ev = lb.Evolver(fibonacci_sphere(4890), dt=1e-3, integrator="ssprk3")
    for t in (0.05, 0.10, 0.15, 0.20):
        ev.run(t)
        r, spread = radius(ev.points)
        assert abs(r / np.sqrt(1 - 4 * t) - 1) <= 1e-3
        assert spread <= 1e-3
    ev.run(0.24)


def test_sphere_mcf_with_density_control_reaches_t024():
    """The defaults include density control: the shrinking sphere loses most of its points and
    still follows r(t) to t = 0.24 (r = 0.2)."""
    ev = lb.Evolver(fibonacci_sphere(4890), dt=1e-3, integrator="ssprk3")
    ev.run(0.2)
    r, spread = radius(ev.points)
    assert ev.n_points < 4890 / 2 and ev.stats["repatches"] >= 1
    assert abs(r / np.sqrt(1 - 0.8) - 1) <= 1e-4 and spread <= 1e-4
    ev.run(0.24)
    r, _ = radius(ev.points)
    assert ev.n_points < 4890 / 4
    assert abs(r / np.sqrt(1 - 0.96) - 1) <= 1e-3


def test_sphere_mcf_without_density_control():
    """Without density control the points keep their identity to t = 0.24."""
    ev = lb.Evolver(fibonacci_sphere(4890), dt=1e-3, integrator="ssprk3", density=None)
    ev.run(0.2)
    r, spread = radius(ev.points)
    assert ev.n_points == 4890
    assert abs(r / np.sqrt(1 - 0.8) - 1) <= 1e-3 and spread <= 1e-3


def test_rigid_translation_preserves_shape_and_curvature():
    ev = small(velocity=RigidTranslation((0.4, -0.3, 0.2)))
    h0 = ev.mean_curvature.copy()
    p0 = ev.points.copy()
    ev.step(1000)
    shift = np.array([0.4, -0.3, 0.2]) * ev.time
    np.testing.assert_allclose(ev.points, p0 + shift, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ev.mean_curvature, h0, rtol=1e-8)


def test_rigid_rotation_with_ssprk3_preserves_shape_and_curvature():
    ev = small(velocity=RigidRotation((0.0, 0.0, 1.0)), integrator="ssprk3")
    h0 = ev.mean_curvature.copy()
    k0 = ev.gaussian_curvature.copy()
    p0 = ev.points.copy()
    ev.step(1000)
    c, s = np.cos(ev.time), np.sin(ev.time)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(ev.points, p0 @ rot.T, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ev.mean_curvature, h0, rtol=1e-8)
    np.testing.assert_allclose(ev.gaussian_curvature, k0, rtol=1e-8)


def test_results_do_not_depend_on_thread_count():
    a = small(n_threads=1)
    b = small(n_threads=2)
    a.step(15)
    b.step(15)
    assert a.points.tobytes() == b.points.tobytes()
    assert a.mean_curvature.tobytes() == b.mean_curvature.tobytes()


def test_save_load_continue_is_bit_exact(tmp_path):
    straight = small()
    straight.step(20)
    resumed = small()
    resumed.step(8)
    resumed.save(tmp_path / "state.npz")
    back = lb.Evolver.load(tmp_path / "state.npz")
    assert back.time == resumed.time and back.step_count == 8
    assert back.points.tobytes() == resumed.points.tobytes()
    back.step(12)
    assert back.points.tobytes() == straight.points.tobytes()
    assert back.stats == straight.stats


def test_knot_insertion_keeps_the_surface_and_survives_a_restart(tmp_path):
    """Section 3.4: with a tight deviation tolerance every net is refined after the first step. Boehm
    insertion leaves each surface unchanged, so the geometry right after it equals a run without it
    (the later solves differ: the spline space is larger); refined nets restart bit for bit."""
    refined = small(deviation_tol=1e-6, density=None)
    plain = small(density=None)
    refined.step(1)
    plain.step(1)
    assert refined.stats["knot_insertions"] == refined.n_patches
    assert plain.stats["knot_insertions"] == 0
    np.testing.assert_allclose(refined.mean_curvature, plain.mean_curvature, rtol=1e-9)
    np.testing.assert_allclose(refined.normals, plain.normals, atol=1e-11)
    refined.save(tmp_path / "refined.npz")
    back = lb.Evolver.load(tmp_path / "refined.npz")
    refined.step(3)
    back.step(3)
    assert back.points.tobytes() == refined.points.tobytes()
    assert back.stats == refined.stats


def test_interrupted_run_leaves_a_resumable_checkpoint(tmp_path):
    straight = small()
    straight.run(0.012)
    ev = small()

    def stop_at_five(e):
        if e.step_count == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        ev.run(0.012, callback=stop_at_five, checkpoint=tmp_path / "ck.npz")
    back = lb.Evolver.load(tmp_path / "ck.npz")
    assert back.step_count == 5
    back.run(0.012)
    assert back.points.tobytes() == straight.points.tobytes()


def _mcf_law(stage):
    # Mean curvature flow as a user law: no semi-implicit step replaces its unsafe explicit one.
    return -2.0 * stage.mean_curvature[:, None] * stage.normals


def test_divergence_names_the_step_and_keeps_the_last_good_state(tmp_path):
    ev = small(dt=0.05, velocity=_mcf_law, stability=0)  # far beyond the explicit limit ~0.3 h^2
    last = None
    with pytest.raises(lb.NumericalError) as info:
        for _ in range(50):
            last = (ev.step_count, ev.time, ev.points.copy())
            ev.step()
    msg = str(info.value)
    assert "step" in msg and "dt" in msg and "t =" in msg
    assert ev.step_count == last[0] and ev.time == last[1]
    assert ev.points.tobytes() == last[2].tobytes()
    ev.save(tmp_path / "last.npz")
    assert lb.Evolver.load(tmp_path / "last.npz", velocity=_mcf_law).step_count == last[0]


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(dt=0), "dt"),
        (dict(dt=-1e-3), "dt"),
        (dict(dt=np.nan), "dt"),
        (dict(velocity="flow"), "velocity"),
        (dict(velocity=3), "velocity"),
        (dict(integrator="rk4"), "integrator"),
        (dict(degree=6), "degree"),
        (dict(degree=3, n_ctrl=3), "n_ctrl"),
        (dict(core_size=0), "core_size"),
        (dict(interp_tol=0), "interp_tol"),
        (dict(density=(2.0, 1.0)), "density"),
        (dict(refit="sometimes"), "refit"),
        (dict(n_threads=0), "n_threads"),
        (dict(solver="lu"), "solver"),
    ],
)
def test_bad_options_name_the_argument(kw, name):
    with pytest.raises(ValueError) as info:
        lb.Evolver(SPHERE, **{"dt": 1e-3, **kw})
    assert str(info.value).startswith(f"{name}:")


@pytest.mark.parametrize(
    "points, hint",
    [
        (np.zeros((5, 2)), "(N, 3)"),
        (SPHERE.T, ".T"),
        (np.full((100, 3), np.nan), "finite"),
        (np.zeros((2, 3)), "at least"),
    ],
)
def test_bad_points(points, hint):
    with pytest.raises(ValueError, match=r"points: .*" + __import__("re").escape(hint)):
        lb.Evolver(points, dt=1e-3)


def test_law_returning_the_wrong_shape_is_reported():
    ev = small(velocity=lambda stage: np.zeros(3))
    with pytest.raises(ValueError, match="velocity"):
        ev.step()
    assert ev.step_count == 0


def test_ellipsoid_rounds_off_and_vanishes_on_time():
    """Issue 4's ellipsoid (2, 1, 1.5), N = 2842, dt = 1e-3: the extent ratio falls monotonically and
    the extinction time, extrapolated from the nearly round last stretch (r^2 = 4 (t* - t)), is within
    2% of the converged mesh reference t* = 0.504 (libigl implicit MCF refined in N and dt)."""
    from lbspline_rs.analysis import extents, extinction_time

    ev = lb.Evolver(lb.shapes.ellipsoid(2842, 2.0, 1.0, 1.5).points, dt=1e-3, integrator="ssprk3")
    rows = []
    try:
        while ev.time < 0.6:
            ev.step(5)
            ext = extents(ev.points)
            r2 = (np.linalg.norm(ev.points - ev.points.mean(axis=0), axis=1) ** 2).mean()
            rows.append((ev.time, ext[0] / ext[-1], r2))
    except lb.NumericalError:
        pass  # the cloud became too coarse for its patches near the end
    t, ratio, r2 = (np.array(c) for c in zip(*rows))
    assert ratio[-1] < 1.25 and np.all(np.diff(ratio) <= 1e-12)
    assert abs(extinction_time(t, r2, ratio) / 0.504 - 1) <= 0.02


# ---------------------------------------------------------------- run(until) ends at until
def test_run_ends_at_until_with_a_shortened_last_step():
    """Issue 19: ``run(until=0.0105)`` at dt = 1e-3 used to stop at 0.010, so that
    ``while ev.time < T: ev.run(until=T)`` never ended."""
    p = lb.shapes.sphere(600).points
    ev = lb.Evolver(p, dt=1e-3)
    ev.run(until=0.0105)
    assert ev.step_count == 11
    assert abs(ev.time - 0.0105) <= 1e-15
    calls = 0
    while ev.time < 0.0207 and calls < 3:
        ev.run(until=0.0207)
        calls += 1
    assert calls == 1 and abs(ev.time - 0.0207) <= 1e-15
    assert ev.dt == 1e-3  # the short step did not change the Evolver's step
    ev.run(until=0.0)  # already past: no step
    assert ev.step_count == 22


def test_a_step_of_given_length_is_the_step_of_an_evolver_with_that_dt():
    p = lb.shapes.sphere(600).points
    a = lb.Evolver(p, dt=1e-3)
    a.step(dt=4e-4)
    b = lb.Evolver(p, dt=4e-4)
    b.step()
    assert np.array_equal(a.points, b.points) and a.time == b.time
    with pytest.raises(ValueError, match="dt"):
        a.step(dt=-1.0)


def two_density_sphere() -> np.ndarray:
    """The unit sphere, its upper half sampled twice as finely as its lower half (four times the density),
    as a mesh's vertices are denser where the shape is finer."""
    lower, upper = fibonacci_sphere(1500), fibonacci_sphere(6000)
    return np.vstack([lower[lower[:, 2] < 0], upper[upper[:, 2] >= 0]])


def test_an_uneven_start_is_held_to_its_own_density_and_restarts_bit_exact(tmp_path):
    """Density control holds each part of an uneven start to its own spacing (the uneven starts of
    docs/architecture.md, Data flow of a time step): the start keeps its points but the seam's close pairs
    (with one global spacing the first step thinned 8 % of the points), a shrinking sphere is thinned in
    both halves alike, and a restart across the events is bit-exact."""
    p = two_density_sphere()
    ratio0 = np.sum(p[:, 2] >= 0.05) / np.sum(p[:, 2] <= -0.05)

    def run(ev: lb.Evolver, until: float) -> None:
        ev.run(until=until)

    straight = lb.Evolver(p, dt=2e-3)
    straight.step()
    assert straight.n_points > 0.98 * len(p)  # the seam's close pairs only
    run(straight, 0.16)
    d = np.linalg.norm(straight.points, axis=1)  # about the sphere's centre: the cloud's centroid is not
    assert abs(d.mean() - np.sqrt(1 - 4 * 0.16)) < 1e-3 and d.std() < 1e-3 * d.mean()
    r = d.mean()
    assert straight.stats["points_removed"] > 0.3 * len(p)  # the area fell to 0.36
    x = straight.points
    ratio = np.sum(x[:, 2] >= 0.05 * r) / np.sum(x[:, 2] <= -0.05 * r)
    assert abs(ratio / ratio0 - 1) < 0.2, (ratio0, ratio)

    resumed = lb.Evolver(p, dt=2e-3)
    run(resumed, 0.1)
    resumed.save(tmp_path / "state.npz")
    back = lb.Evolver.load(tmp_path / "state.npz")
    run(back, 0.16)
    assert back.points.tobytes() == straight.points.tobytes()
    assert back.stats == straight.stats


def random_torus(n: int, big: float, small: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniformly at random (by area) on the torus of radii ``big``, ``small``."""
    out = np.empty((0, 3))
    while len(out) < n:
        th, ph = rng.uniform(0, 2 * np.pi, (2, 2 * n))
        kept = rng.uniform(0, big + small, 2 * n) <= big + small * np.cos(ph)
        th, ph = th[kept], ph[kept]
        ring = big + small * np.cos(ph)
        out = np.vstack([out, np.stack([ring * np.cos(th), ring * np.sin(th), small * np.sin(ph)], axis=1)])
    return np.ascontiguousarray(out[:n])


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.floats(0.01, 100.0), st.floats(-1e3, 1e3))
def test_density_control_leaves_an_unmoved_under_resolved_start_alone(tmp_path_factory, seed, scale, offset):
    """Property: on an uneven start that the sampling barely resolves (a randomly sampled thin torus,
    its tube about 3 spacings across, any rotation, scale and offset) density control before any motion
    changes nothing: removal and insertion take each point's own start spacing where it is below or
    above its patch's (docs/architecture.md, Data flow of a time step). With the patches' spacing alone,
    its close pairs were thinned at once. About one draw in ten has every core patch's spacing within
    0.75–1.33 of the mean: an even start, which keeps the paper's global rule (its close pairs thinned
    at the first control, as on jittered spheres); those draws are not this property's."""
    from lbspline_rs._checkpoint import load_checkpoint

    rng = np.random.default_rng(seed)
    p = random_torus(1500, 1.0, 0.05, rng)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    p = np.ascontiguousarray(scale * p @ q.T + offset)
    ev = lb.Evolver(p, dt=1e-5 * scale**2)
    path = tmp_path_factory.mktemp("torus") / "start.npz"
    ev.save(path)
    assume(not np.all(load_checkpoint(path, "Evolver")[0]["reference_scale"] == 1.0))
    before = ev.points.copy()
    ev.control_density()
    assert ev.points.tobytes() == before.tobytes()
    assert ev.stats["points_removed"] == ev.stats["points_inserted"] == ev.stats["repatches"] == 0


def test_a_checkpoint_without_reference_scales_loads_as_an_even_start(tmp_path):
    """Checkpoints written before the per-point reference and start spacings hold none: they load with
    every scale 1 (an even start's), so an even run continues bit for bit."""
    from lbspline_rs._checkpoint import load_checkpoint, save_checkpoint

    straight = small()
    straight.step(20)
    resumed = small()
    resumed.step(8)
    resumed.save(tmp_path / "state.npz")
    arrays, meta = load_checkpoint(tmp_path / "state.npz", "Evolver")
    assert np.all(arrays.pop("reference_scale") == 1.0)
    assert np.all(arrays.pop("start_spacing") == 1.0)
    save_checkpoint(tmp_path / "old.npz", "Evolver", arrays, meta)
    back = lb.Evolver.load(tmp_path / "old.npz")
    back.step(12)
    assert back.points.tobytes() == straight.points.tobytes()


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(1.6, 3.0), st.floats(-0.5, 0.5), st.integers(0, 2))
# A CI draw (2026-12-24): a relaxation's projection jumped across its patch and left a point
# 0.16 off the sphere (std 2.05e-3); closest_point_uv now takes only steps that come nearer.
@example(3.0, 0.0, 2)
def test_uneven_starts_shrink_under_mcf_on_the_sphere(fine, split, axis):
    """Property: a unit sphere sampled ``fine`` times more finely on one side of the plane ``x[axis] =
    split`` than on the other follows r(t) = sqrt(1 - 4t) under MCF with density control, and each side
    keeps its own density (the ratio of points per area within 30 % of the start's; one global spacing
    thinned the fine side towards the coarse one's)."""
    n_coarse = 700
    coarse, dense = fibonacci_sphere(n_coarse), fibonacci_sphere(int(n_coarse * fine * fine))
    p = np.vstack([coarse[coarse[:, axis] < split], dense[dense[:, axis] >= split]])
    ev = lb.Evolver(p, dt=1e-3)
    ev.run(until=0.05)
    d = np.linalg.norm(ev.points, axis=1)
    assert abs(d.mean() - np.sqrt(1 - 4 * 0.05)) < 2e-3 and d.std() < 2e-3

    def density_ratio(points: np.ndarray) -> float:
        side = (points / np.linalg.norm(points, axis=1)[:, None])[:, axis] >= split
        # points per unit area on each side: the caps' areas are 2 pi (1 -+ split) on the unit sphere
        return float(side.sum() / (1 - split) / ((~side).sum() / (1 + split)))

    assert abs(density_ratio(ev.points) / density_ratio(p) - 1) < 0.3
