"""The Evolver from hard starts (issue 19, items 2 and 3).

- Thin parts: the patches keep to one sheet (``src/patch/sheet.rs``), checked on a torus whose tube
  is narrower than a ball patch's reach, against its exact normals.
- Hard starts: the divergence indicator counts a patch's fit error growth over its first fit (up
  to a spacing of it), so a noisy start steps explicitly and smooths; mean curvature flow from a
  start too noisy for any explicit step is stepped semi-implicitly instead, with every
  integrator; a clean start keeps the explicit step; a torn cloud is still stopped.
- Singularities: a thin torus pinches at about ``t = r^2 / 2`` (its tube, of radius ``r`` much below
  the torus' ``R``, shrinks as ``r(t)^2 = r^2 - 2 t``); the collapse is reported as a
  ``NumericalError`` with the time and the points, and the last good state is kept.
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree


def _noisy_sphere(sigma: float = 5e-3, n: int = 4890) -> np.ndarray:
    rng = np.random.default_rng(7)
    p = lb.shapes.sphere(n).points
    return p + rng.normal(0.0, sigma, p.shape)


@pytest.mark.parametrize("integrator", ["euler", "ssprk3", "semi-implicit", "semi-implicit-euler"])
def test_a_noisy_start_smooths_with_every_integrator(integrator: str) -> None:
    # The noisy start: 10 % of the spacing (sigma = 5e-3) on the 4890-point unit sphere.
    # Its first fits miss their points by up to 1.2 spacings; the divergence indicator allows for
    # that (up to one spacing of it) and counts growth over it, so explicit steps go on.
    p = _noisy_sphere()
    r0 = np.linalg.norm(p, axis=1)
    ev = lb.Evolver(p, dt=1e-3, integrator=integrator)
    ev.run(until=0.02)
    assert ev.time == pytest.approx(0.02, abs=1e-12)
    r = np.linalg.norm(ev.points, axis=1)
    assert r.std() < 0.1 * r0.std()  # the noise decays (5.0e-3 -> 4.1e-4 measured)
    exact = np.sqrt(r0.mean() ** 2 - 4 * 0.02)
    assert abs(r.mean() - exact) < 1e-3
    assert ev.stats["implicit_steps"] == 0


@pytest.mark.parametrize("integrator", ["euler", "ssprk3"])
def test_a_start_too_noisy_for_explicit_steps_is_stepped_semi_implicitly(integrator: str) -> None:
    # Noise of a third of the spacing: the first fits miss by up to 5 spacings, no explicit step
    # is safe, and every MCF step is taken semi-implicitly instead, reported in stats.
    p = _noisy_sphere(sigma=1.5e-2)
    r0 = np.linalg.norm(p, axis=1)
    ev = lb.Evolver(p, dt=1e-3, integrator=integrator)
    ev.run(until=0.02)
    r = np.linalg.norm(ev.points, axis=1)
    assert r.std() < 0.1 * r0.std()  # 1.5e-2 -> 1.2e-3 measured
    assert abs(r.mean() - np.sqrt(r0.mean() ** 2 - 4 * 0.02)) < 1e-3
    assert ev.stats["implicit_steps"] == 20


def test_a_clean_start_keeps_the_explicit_step() -> None:
    ev = lb.Evolver(lb.shapes.sphere(1200).points, dt=1e-3, integrator="euler")
    ev.step(5)
    assert ev.stats["implicit_steps"] == 0
    assert ev.stats["substeps"] >= 5


def _mcf_law(stage: lb.flows.Stage) -> np.ndarray:
    return -2.0 * stage.mean_curvature[:, None] * stage.normals


def test_the_semi_implicit_replacement_is_for_mcf_only() -> None:
    # A user law has no implicit form: its unsafe explicit step still fails, the state kept, and
    # the error says that the start was too poor a fit.
    p = _noisy_sphere(sigma=1.5e-2)
    ev = lb.Evolver(p, dt=1e-3, velocity=_mcf_law)
    with pytest.raises(lb.NumericalError, match="its first fit already missed its points"):
        ev.step()
    assert ev.time == 0.0 and ev.stats["implicit_steps"] == 0
    np.testing.assert_array_equal(ev.points, p)
    # From the milder noisy start the same law steps, and it smooths too.
    q = _noisy_sphere()
    ev = lb.Evolver(q, dt=1e-3, velocity=_mcf_law)
    ev.step(10)
    assert np.linalg.norm(ev.points, axis=1).std() < 0.5 * np.linalg.norm(q, axis=1).std()


def test_a_torn_cloud_is_still_stopped_from_a_hard_start() -> None:
    # The indicator counts growth over the first fit: a law that scatters the points by half a
    # spacing per step tears the noisy start's patches, and the step is refused with its growth.
    p = _noisy_sphere()
    rng = np.random.default_rng(3)

    def tear(stage: lb.flows.Stage) -> np.ndarray:
        return rng.normal(0.0, 25.0, stage.positions.shape)  # 2.5e-2 per step of 1e-3

    ev = lb.Evolver(p, dt=1e-3, velocity=tear)
    with pytest.raises(lb.NumericalError, match="grew by more than a quarter"):
        ev.step()
    np.testing.assert_array_equal(ev.points, p)


def test_patches_keep_to_one_sheet_of_a_thin_tube() -> None:
    # A torus whose tube (radius 0.05, 1.35 spacings at 1500 points, about 8 points round it) is
    # narrower than the reach of a ball patch of 38 points: every ball takes points of the far side.
    s = lb.shapes.torus(1500, 1.0, 0.05)
    _, ball = cKDTree(s.points).query(s.points, 38)
    ball_worst = np.min(np.einsum("ikd,id->ik", s.normals[ball], s.normals), axis=1)
    assert np.all(ball_worst < -0.97)  # the far side: normals at more than 166 degrees
    ev = lb.Evolver(s.points, dt=1e-6)
    st = ev._core.get_state()
    off, members, n_core = st["member_offsets"], st["members"], st["n_core"]
    worst = 1.0
    for k in range(len(n_core)):
        m = members[off[k] : off[k + 1]]
        core = s.points[m[: n_core[k]]]
        center = m[np.argmin(np.linalg.norm(core - core.mean(axis=0), axis=1))]
        worst = min(worst, float(np.min(s.normals[m] @ s.normals[center])))
    # Members lie within 90 degrees of their patch centre's normal as the estimate sees it, whose
    # normals are off by up to 31 degrees on a tube this coarse, so exactly within about 127
    # (measured worst: 123 degrees, against the core point nearest the core's centroid).
    assert worst > -0.6, f"a patch takes points of the tube's far side (normal dot {worst:.3f})"


def test_a_thin_torus_pinch_is_reported_with_its_time_and_points(tmp_path) -> None:
    r = 0.3
    ev = lb.Evolver(lb.shapes.torus(3000, 1.0, r).points, dt=1e-3, integrator="semi-implicit")
    with pytest.raises(lb.NumericalError, match="thin part collapsed") as info:
        ev.run(until=1.0)
    msg = str(info.value)
    assert "points " in msg and "singularity" in msg
    # The thin-tube pinch time r^2 / 2 = 0.045; the torus' own curvature (r / R = 0.3) delays it
    # a little (measured 0.046).
    assert 0.9 * r * r / 2 < ev.time < 1.15 * r * r / 2
    # The last good state is kept and can be saved.
    assert np.all(np.isfinite(ev.points))
    t, n = ev.time, ev.n_points
    ev.save(tmp_path / "last.npz")
    back = lb.Evolver.load(tmp_path / "last.npz")
    assert back.time == t and back.n_points == n
    np.testing.assert_array_equal(back.points, ev.points)


@pytest.mark.parametrize("dt", [2e-3, 4e-3])
def test_a_collapse_is_located_within_its_step(dt: float) -> None:
    # The step in which the thin torus' faces cross is halved around the crossing (down to
    # dt / 16): the state kept is the last good one that shorter steps reach inside that step,
    # short of its end (before, the step's start), and the message names both times.
    import re

    ev = lb.Evolver(lb.shapes.torus(3000, 1.0, 0.3).points, dt=dt, integrator="semi-implicit")
    with pytest.raises(lb.NumericalError, match="located by halving") as info:
        ev.run(until=1.0)
    msg = str(info.value)
    a, b = (float(x) for x in re.search(r"collapsed between t = ([0-9.]+) and t = ([0-9.]+)", msg).groups())
    assert b - a == pytest.approx(dt, abs=2e-6), (a, b)
    assert a - 1e-9 <= ev.time <= b - dt / 16 + 1e-6, (a, ev.time, b)
    assert f"the last good one, at t = {ev.time:.6f}, before the collapse by t = {b:.6f}" in msg
    assert np.all(np.isfinite(ev.points))
    # The thin-tube estimate r^2 / 2 = 0.045, delayed a little by the torus' own curvature.
    assert 0.9 * 0.045 < ev.time < 1.15 * 0.045


def test_growth_to_three_times_the_area_holds_the_resolution() -> None:
    # Issue 19 item 3: a sphere growing at unit normal speed, r = 1 + t, to area x3. Before, the
    # 1806 points stayed 1806 until r = 2 (insertion only past twice the initial spacing).
    p = lb.shapes.sphere(1806).points
    h0 = cKDTree(p).query(p, 2)[0][:, 1].mean()
    ev = lb.Evolver(p, dt=1e-2, velocity=lambda s: np.ones(s.positions.shape[0]))
    end = np.sqrt(3.0) - 1.0
    worst = 0.0
    while ev.time < end - 1e-12:
        ev.run(until=min(ev.time + 0.05, end))
        x = ev.points
        h = cKDTree(x).query(x, 2)[0][:, 1].mean()
        worst = max(worst, abs(h / h0 - 1.0))
        assert ev.stats["spacing_ratio"] == pytest.approx(h / h0, rel=0.05)
        r = np.linalg.norm(x, axis=1)
        assert np.abs(r - (1.0 + ev.time)).max() < 1e-5  # still the exact sphere
    assert worst <= 0.25  # the bound (measured: 0.10)
    assert ev.n_points > 2.5 * 1806 and ev.stats["points_inserted"] > 0


def test_shrinking_holds_the_resolution_until_the_patches_run_out() -> None:
    # The paper's sphere (N = 4890, SSP-RK3, dt = 1e-3) to t = 0.24 (radius 0.2): removals keep the
    # mean spacing within 25 % of the initial one (measured: at least 0.775 of it); then the cloud
    # is refused a step once fewer than twice a patch's points are left.
    ev = lb.Evolver(lb.shapes.sphere(4890).points, dt=1e-3, integrator="ssprk3")
    low = 1.0
    while ev.time < 0.24 - 1e-12:
        ev.run(until=min(ev.time + 0.01, 0.24))
        low = min(low, ev.stats["spacing_ratio"])
    assert 0.75 <= low < 1.0
    r = np.linalg.norm(ev.points, axis=1)
    assert abs(r.mean() - np.sqrt(1 - 4 * 0.24)) < 5e-4
    with pytest.raises(lb.NumericalError, match="fewer than its patches need"):
        ev.run(until=0.2499)


@pytest.mark.parametrize("gaussian", [False, True], ids=["uniform-jitter", "gaussian-jitter"])
@pytest.mark.parametrize("density", [None, "auto"])
def test_a_quarter_spacing_jittered_sphere_flows_explicitly(gaussian: bool, density: str | None) -> None:
    # Issue 19 item 2: 2000 points jittered tangentially by 25 % of the spacing (the sampling on which
    # the linearised curvature operator grows at 9.66 against the physical 2 / r^2). Explicit Euler
    # with its substeps runs to t = 0.1 on the exact radius, with density control and without; a
    # shrinking, jittered start does not gain points (it was measured gaining 33 % when growth
    # insertion compared with the start's nearest-neighbour spacing, which jitter shortens).
    rng = np.random.default_rng(0)
    p = lb.shapes.sphere(2000).points
    h = cKDTree(p).query(p, 2)[0][:, 1].mean()
    step = rng.normal(0, 0.25 * h, p.shape) if gaussian else rng.uniform(-0.25 * h, 0.25 * h, p.shape)
    step -= np.einsum("ij,ij->i", step, p)[:, None] * p
    q = p + step
    q /= np.linalg.norm(q, axis=1)[:, None]
    ev = lb.Evolver(q, dt=1e-3, integrator="euler", density=density)
    ev.run(until=0.1)
    r = np.linalg.norm(ev.points, axis=1)
    assert abs(r.mean() - np.sqrt(1 - 0.4)) < 1e-3 and r.std() < 1e-4
    assert ev.n_points <= 2000


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), axes=st.tuples(*[st.floats(0.6, 1.6)] * 3))
def test_mcf_stays_in_its_start_box_on_uneven_samplings(seed: int, axes: tuple[float, float, float]) -> None:
    # The comparison principle: a closed surface under mean curvature flow stays on its side of
    # every plane it starts on one side of, so inside its start's bounding box. The discrete flow
    # with density control (thinning, insertion, relaxation onto the patches) may not ratchet out
    # of it event by event (src/evolve/density.rs, RESAMPLE_ESCAPE_SPACINGS: half a spacing per
    # event). Uniformly random samples of an ellipsoid: density varying about 2:1 and close pairs.
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(2500, 3))
    p = u / np.linalg.norm(u, axis=1, keepdims=True) * np.asarray(axes)
    h = cKDTree(p).query(p, 2)[0][:, 1].mean()
    lo, hi = p.min(axis=0), p.max(axis=0)
    ev = lb.Evolver(p, dt=2e-3, integrator="semi-implicit")
    ev.step(10)
    x = ev.points
    out = np.maximum(lo - x, 0.0).max(axis=1) + np.maximum(x - hi, 0.0).max(axis=1)
    assert out.max() <= 0.5 * h, (out.max() / h, ev.stats)
    assert ev.n_points <= 1.25 * len(p)
