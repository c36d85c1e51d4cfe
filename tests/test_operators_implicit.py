"""integrator="semi-implicit": (I - Δt L) x⁺ = x with L the Laplace–Beltrami matrix of the current cloud.

On a sphere of radius r, L x = -2 x / r², so the step maps r to r / (1 + 2 Δt / r²) exactly: the run
must follow that time-discrete recursion (an independent reference) to the operator's accuracy, far
beyond the explicit step limit Δt ~ h².
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest


def radius(points: np.ndarray) -> tuple[float, float]:
    d = np.linalg.norm(points - points.mean(axis=0), axis=1)
    return float(d.mean()), float(d.std() / d.mean())


def test_sphere_follows_the_backward_euler_recursion_at_ten_times_the_paper_step():
    # Density control off: its thinning events change the cloud (measured: with them the radius
    # leaves the recursion by 1.2e-4 at t = 0.2; the error against sqrt(1 - 4t) is unchanged).
    ev = lb.Evolver(lb.shapes.sphere(1806).points, dt=1e-2, integrator="semi-implicit", density=None)
    r_be = 1.0
    while ev.time < 0.2 - 5e-3:
        ev.step()
        r_be = r_be / (1 + 2 * ev.dt / r_be**2)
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
        ev = lb.Evolver(lb.shapes.sphere(948).points, dt=dt, integrator="semi-implicit")
        ev.run(until=0.1)
        errs.append(abs(radius(ev.points)[0] / np.sqrt(1 - 0.4) - 1))
    order = np.log2(errs[0] / errs[1])
    assert 0.8 < order < 1.3, errs


def test_explicit_euler_cannot_take_that_step():
    ev = lb.Evolver(lb.shapes.sphere(1806).points, dt=1e-2, integrator="euler", stability=0)
    with pytest.raises(lb.NumericalError):
        ev.run(until=0.2)


def test_semi_implicit_needs_mean_curvature_flow_and_checkpoints_continue(tmp_path):
    p = lb.shapes.sphere(948).points
    with pytest.raises(ValueError, match="integrator"):
        lb.Evolver(p, dt=1e-2, integrator="semi-implicit", velocity=lb.flows.RigidTranslation((1.0, 0, 0)))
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
