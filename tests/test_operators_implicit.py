"""Linearly implicit MCF with L the Laplace–Beltrami matrix of the current cloud.

``integrator="semi-implicit-euler"``: (I - Δt L) x⁺ = x. ``integrator="semi-implicit"``: its Richardson
extrapolation x⁺ = f + (I - Δt L)⁻¹ 2 (m - f), f one full step, m two half steps (second order).
On a sphere of radius r, L x = -2 x / r², so each scheme maps r by a closed-form recursion: the runs
must follow those time-discrete recursions (independent references) to the operator's accuracy, far
beyond the explicit step limit Δt ~ h², and converge to r(t) = sqrt(1 - 4t) at their orders.
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest


def radius(points: np.ndarray) -> tuple[float, float]:
    d = np.linalg.norm(points - points.mean(axis=0), axis=1)
    return float(d.mean()), float(d.std() / d.mean())


def euler_radius(r: float, h: float) -> float:
    return r / (1 + 2 * h / r**2)


def extrapolated_radius(r: float, dt: float) -> float:
    """One step of the second-order scheme on the exact sphere (L x = -2 x / r² at each stage)."""
    full = euler_radius(r, dt)
    mid = euler_radius(euler_radius(r, dt / 2), dt / 2)
    return full + 2 * (mid - full) / (1 + 2 * dt / r**2)


def test_sphere_follows_the_backward_euler_recursion_at_ten_times_the_paper_step():
    # Density control off: its thinning events change the cloud (measured: with them the radius
    # leaves the recursion by 1.2e-4 at t = 0.2; the error against sqrt(1 - 4t) is unchanged).
    ev = lb.Evolver(lb.shapes.sphere(1806).points, dt=1e-2, integrator="semi-implicit-euler", density=None)
    r_be = 1.0
    while ev.time < 0.2 - 5e-3:
        ev.step()
        r_be = euler_radius(r_be, ev.dt)
        r, spread = radius(ev.points)
        assert abs(r / r_be - 1) <= 1e-4, f"t={ev.time:.2f}: r={r:.6f}, recursion {r_be:.6f}"
        assert spread <= 1e-4
    assert ev.step_count == 20
    # The remaining error against sqrt(1 - 4t) is backward Euler's time error (first order).
    err = radius(ev.points)[0] / np.sqrt(1 - 4 * 0.2) - 1
    assert 0.09 < err < 0.11


def test_time_error_is_first_order():
    errs = []
    for dt in (2e-2, 1e-2):
        ev = lb.Evolver(lb.shapes.sphere(948).points, dt=dt, integrator="semi-implicit-euler")
        ev.run(until=0.1)
        errs.append(abs(radius(ev.points)[0] / np.sqrt(1 - 0.4) - 1))
    order = np.log2(errs[0] / errs[1])
    assert 0.8 < order < 1.3, errs


def test_second_order_step_follows_its_recursion_to_t_02_at_ten_times_the_paper_step():
    ev = lb.Evolver(lb.shapes.sphere(1806).points, dt=1e-2, integrator="semi-implicit", density=None)
    r_rec, r_be = 1.0, 1.0
    while ev.time < 0.2 - 5e-3:
        ev.step()
        r_rec = extrapolated_radius(r_rec, ev.dt)
        r_be = euler_radius(r_be, ev.dt)
        r, spread = radius(ev.points)
        assert abs(r / r_rec - 1) <= 1e-4, f"t={ev.time:.2f}: r={r:.6f}, recursion {r_rec:.6f}"
        # No growing non-uniform mode (plain extrapolation grows one from t ~ 0.13).
        assert spread <= 1e-4, f"t={ev.time:.2f}: spread {spread:.2e}"
    exact = np.sqrt(1 - 4 * 0.2)
    err, err_be = r / exact - 1, r_be / exact - 1
    # Measured: 1.014e-2 (recursion 1.006e-2) against backward Euler's 9.83e-2, 9.7x smaller.
    assert 0 < err < 0.12 * err_be, (err, err_be)


def test_time_error_is_second_order():
    # Against the exact radius at t = 0.1. The scheme's own recursion gives orders 1.84 and 1.92
    # for these steps (pre-asymptotic at 2e-2); the cloud adds its spatial error of ~1.4e-5.
    dts = (2e-2, 1e-2, 5e-3)
    errs = []
    for dt in dts:
        ev = lb.Evolver(lb.shapes.sphere(1806).points, dt=dt, integrator="semi-implicit", density=None)
        ev.run(until=0.1)
        r = radius(ev.points)[0]
        rec = 1.0
        for _ in range(ev.step_count):
            rec = extrapolated_radius(rec, dt)
        assert abs(r / rec - 1) < 3e-5, (dt, r, rec)
        errs.append(abs(r / np.sqrt(1 - 0.4) - 1))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 1.75) & (orders < 2.2)), (errs, orders)


def test_explicit_euler_cannot_take_that_step():
    # As a user law (no semi-implicit replacement) the explicit step diverges ...
    p = lb.shapes.sphere(1806).points

    def law(stage):
        return -2.0 * stage.mean_curvature[:, None] * stage.normals

    ev = lb.Evolver(p, dt=1e-2, integrator="euler", stability=0, velocity=law)
    with pytest.raises(lb.NumericalError):
        ev.run(until=0.2)
    # ... while mean curvature flow's explicit steps, once the divergence indicator shows them
    # unsafe (after 6 growing steps here), are taken semi-implicitly, reported in stats, and the
    # radius ends within the semi-implicit integrator's own error at this dt (1.0e-2).
    ev = lb.Evolver(p, dt=1e-2, integrator="euler", stability=0)
    ev.run(until=0.2)
    assert 0 < ev.stats["implicit_steps"] < 20
    r = np.linalg.norm(ev.points, axis=1)
    assert abs(r.mean() - np.sqrt(1 - 0.8)) < 2e-2 and r.std() < 1e-3


def test_semi_implicit_needs_mean_curvature_flow_and_checkpoints_continue(tmp_path):
    p = lb.shapes.sphere(948).points
    with pytest.raises(ValueError, match="integrator"):
        lb.Evolver(p, dt=1e-2, integrator="semi-implicit", velocity=lb.flows.RigidTranslation((1.0, 0, 0)))
    with pytest.raises(ValueError, match="integrator"):
        lb.Evolver(p, dt=1e-2, integrator="semi-implicit-euler", velocity=lb.flows.RigidTranslation((1.0, 0, 0)))
    with pytest.raises(ValueError, match="integrator"):
        lb.Evolver(p, dt=1e-2, integrator="implicit")
    a = lb.Evolver(p, dt=1e-2, integrator="semi-implicit")
    a.step(2)
    a.save(tmp_path / "ck.npz")
    b = lb.Evolver.load(tmp_path / "ck.npz")
    a.step(2)
    b.step(2)
    np.testing.assert_array_equal(a.points, b.points)
    assert b.time == pytest.approx(0.04)
