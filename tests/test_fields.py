"""Fields on the Evolver and the reaction–diffusion driver (issue 5), against exact solutions.

- shrinking unit sphere under MCF (r² = 1 − 4t): u = Y_l(ω) a(t) with
  a(t) = (r0/r)² exp(−l(l+1) ∫ dt/r²) solves ∂•u + u ∇_Γ·V = Δ_Γ u;
- without reactions ∫ u dA is conserved (and equals its exact initial value);
- a homogeneous steady state of the tumour kinetics stays put;
- a static sphere: u = Y_l exp(−l(l+1) D t), second order in time.
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import analysis
from lbspline_rs.fields import ReactionDiffusion, Schnakenberg


def harmonic(p: np.ndarray, l: int) -> np.ndarray:
    return np.real((p[:, 0] + 1j * p[:, 1]) ** l)


def rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_shrinking_sphere_closed_form_and_mass():
    p = lb.shapes.sphere(948).points
    ev = lb.Evolver(p, dt=2e-3, integrator="ssprk3", density=None)
    m_field = 1.0 + 0.3 * p[:, 2] + 0.2 * p[:, 0] ** 2
    rd = ReactionDiffusion(ev, {"u": 1.0, "m": 1.0}, initial={"u": harmonic(p, 2), "m": m_field})
    exact_mass = 4 * np.pi * (1 + 0.2 / 3)  # ∫ (1 + 0.3 z + 0.2 x²) dA on the unit sphere
    assert abs(rd.mass("m") / exact_mass - 1) <= 1e-4
    rd.run(until=0.1)
    t = ev.time
    assert t == pytest.approx(0.1)
    x = ev.points
    c = x.mean(axis=0)
    omega = (x - c) / np.linalg.norm(x - c, axis=1)[:, None]
    r2 = 1 - 4 * t
    a = np.exp(-6 * (-np.log(r2) / 4)) / r2
    assert rel(ev.fields["u"], a * harmonic(omega, 2)) <= 1e-3
    assert abs(rd.mass("m") / exact_mass - 1) <= 1e-4


def test_homogeneous_steady_state_stays_put():
    a, b, gamma, d = 0.1, 0.9, 30.0, 10.0
    p = lb.shapes.sphere(948).points

    def kinetics(t, f):
        u, w = f["u"], f["w"]
        return {"u": gamma * (a - u + u * u * w), "w": gamma * (b - u * u * w)}

    u0, w0 = a + b, b / (a + b) ** 2
    rd = ReactionDiffusion(p, {"u": 1.0, "w": d}, kinetics, dt=1e-3, initial={"u": u0, "w": w0})
    rd.run(until=0.05)
    assert np.abs(rd.fields["u"] - u0).max() <= 1e-10
    assert np.abs(rd.fields["w"] - w0).max() <= 1e-10


def test_static_sphere_decay_is_second_order_in_time():
    p = lb.shapes.sphere(1806).points
    errs = []
    for dt in (4e-3, 2e-3):
        rd = ReactionDiffusion(p, {"u": 1.0}, dt=dt, initial={"u": harmonic(p, 3)})
        rd.run(until=0.04)
        errs.append(rel(rd.fields["u"], np.exp(-12 * 0.04) * harmonic(p, 3)))
    assert errs[1] <= 1e-3
    # The time error dominates at these steps: order ~2 (SBDF2).
    assert np.log2(errs[0] / errs[1]) >= 1.5, errs


def test_reaction_only_matches_the_ode():
    p = lb.shapes.sphere(948).points
    rd = ReactionDiffusion(p, {"u": 0.0}, lambda t, f: {"u": -2.0 * f["u"]}, dt=1e-3, initial={"u": 1.0})
    rd.run(until=0.1)
    assert np.abs(rd.fields["u"] - np.exp(-0.2)).max() <= 1e-5


@pytest.mark.parametrize("moving", [False, True])
def test_a_blow_up_stops_with_the_last_good_state(moving: bool):
    # u' = u^3 from u = 1 + 0.1 z blows up at t = 1 / (2 u^2) (0.41 where u = 1.1); the explicit
    # reaction overflows a few steps later. The run stops with the time and the field named,
    # before the step that would overflow, so the fields (and the surface) are the last finite ones.
    p = lb.shapes.sphere(948).points
    u0 = 1.0 + 0.1 * p[:, 2]
    kinetics = lambda t, f: {"u": f["u"] ** 3}  # noqa: E731
    if moving:
        ev = lb.Evolver(p, dt=0.02, integrator="semi-implicit", density=None)
        rd = ReactionDiffusion(ev, {"u": 0.1}, kinetics, initial={"u": u0})
    else:
        rd = ReactionDiffusion(p, {"u": 0.1}, kinetics, dt=0.02, initial={"u": u0})
    seen: list[tuple[float, np.ndarray]] = []
    with pytest.raises(lb.NumericalError, match=r"blew up at t = .*field 'u'.*smaller dt") as err:
        rd.run(until=2.0, callback=lambda r: seen.append((r.time, r.fields["u"].copy())))
    t_last, u_last = seen[-1]
    assert 0.2 < t_last < 1.0
    assert rd.time == t_last and f"t = {t_last:.6g}" in str(err.value)
    np.testing.assert_array_equal(rd.fields["u"], u_last)
    assert np.isfinite(u_last).all() and u_last.max() > 10.0  # it had grown, finitely
    if moving:
        assert rd.evolver is not None and rd.evolver.time == pytest.approx(t_last)


def test_fields_are_saved_and_loaded_with_the_state(tmp_path):
    p = lb.shapes.sphere(948).points
    ev = lb.Evolver(p, dt=1e-3, density=None)
    ev.fields["u"] = harmonic(p, 2)
    ev.fields["c"] = 3.0
    ev.step(2)
    ev.save(tmp_path / "ck.npz")
    back = lb.Evolver.load(tmp_path / "ck.npz")
    assert list(back.fields) == ["u", "c"]
    np.testing.assert_array_equal(back.fields["u"], ev.fields["u"])
    np.testing.assert_array_equal(back.fields["c"], np.full(948, 3.0))


def test_bad_fields_are_refused():
    p = lb.shapes.sphere(948).points
    ev = lb.Evolver(p, dt=1e-3, density=None)
    with pytest.raises(ValueError, match="fields"):
        ev.fields["u"] = np.ones(10)
    with pytest.raises(ValueError, match="fields"):
        ev.fields[""] = np.ones(948)
    with pytest.raises(ValueError, match="diffusion"):
        ReactionDiffusion(ev, {"missing": 1.0})
    with pytest.raises(ValueError, match="dt"):
        ReactionDiffusion(p, {"u": 1.0}, initial={"u": 0.0})


@pytest.mark.parametrize("d", [10.0, 5.0])
def test_turing_mode_grows_at_the_linear_theory_rate(d):
    """Tumour kinetics linearised at (u*, w*): the l = 3 mode on the unit sphere grows for d = 10 and
    decays for d = 5 (threshold d ≈ 8.57), at the largest eigenvalue of J − l(l+1) diag(1, d)."""
    a, b, gamma = 0.1, 0.9, 30.0
    u0, w0 = a + b, b / (a + b) ** 2
    jac = gamma * np.array([[-1 + 2 * u0 * w0, u0**2], [-2 * u0 * w0, -(u0**2)]])
    lam, vec = np.linalg.eig(jac - 12.0 * np.diag([1.0, d]))
    k = int(np.argmax(lam.real))
    rate, v = float(lam[k].real), vec[:, k].real
    p = lb.shapes.sphere(948).points
    y = harmonic(p, 3)
    eps = 1e-6

    def kinetics(t, f):
        u, w = f["u"], f["w"]
        return {"u": gamma * (a - u + u * u * w), "w": gamma * (b - u * u * w)}

    rd = ReactionDiffusion(
        p, {"u": 1.0, "w": d}, kinetics, dt=1e-3, initial={"u": u0 + eps * v[0] * y, "w": w0 + eps * v[1] * y}
    )
    rd.run(until=0.5)
    area = rd.operators.area
    amp = float((area * (rd.fields["u"] - u0) * y).sum() / (area * y * y).sum())
    want = eps * v[0] * np.exp(rate * 0.5)
    assert (rate > 0) == (d > 8.57)
    assert abs(amp / want - 1) <= 1e-2, f"d={d}: amplitude {amp:.4e}, linear theory {want:.4e} (rate {rate:.3f})"


def test_fields_follow_density_control():
    """Density control (on by default) thins the shrinking sphere: removed points drop their values,
    the moved and kept points get the patch fit of the field at their new place. A field that is a
    function of the direction, u = x / |x|, must stay that function of the new points."""
    ev = lb.Evolver(lb.shapes.sphere(1806).points, dt=1e-3, integrator="ssprk3")
    ev.fields["u"] = ev.points[:, 0] / np.linalg.norm(ev.points, axis=1)
    ev.fields["c"] = 2.5
    n0 = ev.n_points
    ev.run(0.16)
    assert ev.n_points < n0 and ev.stats["repatches"] >= 1
    direction = ev.points[:, 0] / np.linalg.norm(ev.points, axis=1)
    assert ev.fields["u"].shape == (ev.n_points,)
    # Radial motion keeps each point's direction; the mapping interpolates on the patches.
    assert np.abs(ev.fields["u"] - direction).max() < 1e-4
    np.testing.assert_allclose(ev.fields["c"], 2.5, rtol=1e-8)


def test_reaction_diffusion_continues_through_density_events():
    """With density control the diffusing Y_1 field on the shrinking sphere keeps its closed form
    a(t) = (r0/r)^2 exp(-2 int dt/r^2) within 1e-3 across the thinning events (each restarts the
    two-step scheme from the mapped values)."""
    ev = lb.Evolver(lb.shapes.sphere(1806).points, dt=1e-3, integrator="ssprk3")
    rd = ReactionDiffusion(ev, {"u": 1.0}, initial={"u": ev.points[:, 2]})
    rd.run(0.16)
    assert ev.stats["repatches"] >= 1
    r = np.linalg.norm(ev.points, axis=1).mean()
    # r^2 = 1 - 4t, so int_0^t ds / r^2 = -log(1 - 4t) / 4 and a = (1/r^2) (1 - 4t)^(1/2).
    a = (1.0 / r**2) * (1 - 4 * ev.time) ** 0.5
    z = ev.points[:, 2] / np.linalg.norm(ev.points, axis=1)
    assert np.abs(rd.fields["u"] - a * z).max() <= 1e-3 * a


def test_long_tumour_analysis_helpers_against_closed_forms():
    # The unstable band of the linearised kinetics, d k⁴ − (d f_u + g_w) k² + det J < 0, is
    # k² ∈ (6, 15) γ / 30 for these parameters; on a sphere of radius R, k² = l (l + 1) / R².
    for gamma, radius in ((30.0, 1.0), (100.0, 1.0), (100.0, 1.78)):
        ls, rates = Schnakenberg(gamma).dispersion(10.0, radius=radius)
        k2 = ls * (ls + 1) / radius**2
        inside = (k2 > 6 * gamma / 30 + 1e-9) & (k2 < 15 * gamma / 30 - 1e-9)
        np.testing.assert_array_equal(rates > 1e-9, inside)
    # The degree analysis recovers a pure Y_5 on a sphere of radius 1.7 off the origin.
    p = lb.shapes.sphere(1806).points
    x, y = p[:, 0], p[:, 1]
    u = 1.0 + 0.3 * np.real((x + 1j * y) ** 5)
    area = lb.surface_operators(p).area * 1.7**2
    power, beyond = analysis.harmonic_power(1.7 * p + [0.3, -0.2, 0.1], u, area)
    assert np.argmax(power[1:]) + 1 == 5 and power[5] / power[1:].sum() > 1 - 1e-8 and beyond < 1e-6
    assert analysis.energy_degree_at(5.0, 1.0) == pytest.approx(5.0)
    assert analysis.energy_degree_at(5.0, 2.0) * (analysis.energy_degree_at(5.0, 2.0) + 1) == pytest.approx(30 * 4)


def test_turing_pattern_at_gamma_100_has_no_grid_scale_part_with_narrow_operator_weights():
    # γ = 100 (the long run's kinetics) on a static sphere: the pattern's degree lies in the unstable
    # band {5, 6} (l = 4 is marginal) and nothing grows beyond l = 20. Measured: with operator weights
    # sigma = 0.2, 97 % of the power at l = 5 and a relative rms beyond l = 20 of 9e-5; with the
    # default 0.3 the spurious eigenvalues -21 ... -33 lie in the band and that rms is 0.10. (0.2 is
    # clean on this cloud only: benchmarks/bench_spectrum_low_modes.py.)
    kinetics = Schnakenberg(100.0)
    u0, w0 = kinetics.steady_state
    p = lb.shapes.sphere(1806).points
    rng = np.random.default_rng(0)
    rd = ReactionDiffusion(
        p,
        {"u": 1.0, "w": 10.0},
        kinetics,
        dt=2e-3,
        operator_options={"sigma": 0.2},
        initial={"u": u0 + 0.01 * rng.standard_normal(1806), "w": w0},
    )
    rd.run(1.5)
    u = rd.fields["u"]
    assert u.std() > 0.2  # saturated pattern (from noise of 0.01)
    power, beyond = analysis.harmonic_power(p, u, rd.operators.area)
    ls, rates = kinetics.dispersion(10.0)
    assert rates[np.argmax(power[1:]) + 1] > 0, power
    assert beyond < 1e-3, beyond


def test_schnakenberg_kinetics_vanish_at_their_steady_state():
    kinetics = Schnakenberg()  # the paper's a = 0.1, b = 0.9, gamma = 30
    u0, w0 = kinetics.steady_state
    assert (u0, w0) == (1.0, 0.9)
    rates = kinetics(0.0, {"u": np.full(3, u0), "w": np.full(3, w0)})
    np.testing.assert_allclose(rates["u"], 0.0, atol=1e-12)
    np.testing.assert_allclose(rates["w"], 0.0, atol=1e-12)
    ls, growth = kinetics.dispersion(5.0)  # below the Turing threshold d ≈ 8.57: every mode decays
    assert ls[0] == 0 and np.all(growth < 0)
    assert np.any(kinetics.dispersion(10.0)[1] > 0)
