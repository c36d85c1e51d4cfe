"""Thread counts and the meaning of ``sigma=None`` (issue 17's defects).

Every heavy call takes ``n_threads`` and gives the same bits for 1 and 2 threads; ``sigma=None``
means the same thing (no recentred weights: each point's rows from its core patch's own fit) for a
cloud and for an Evolver.
"""

from __future__ import annotations

import inspect

import lbspline_rs as lb
import numpy as np
import pytest


def _csr_equal(a: object, b: object) -> bool:
    a, b = a.tocsr(), b.tocsr()  # type: ignore[attr-defined]
    return (
        np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices) and np.array_equal(a.data, b.data)
    )


def _ops_equal(a: lb.SurfaceOperators, b: lb.SurfaceOperators) -> bool:
    return (
        _csr_equal(a.laplacian, b.laplacian)
        and all(_csr_equal(x, y) for x, y in zip(a.gradient, b.gradient))
        and np.array_equal(a.area, b.area)
    )


def test_estimate_geometry_takes_n_threads_with_the_same_bits() -> None:
    pts = lb.shapes.ellipsoid(1500, 2.0, 1.0, 1.5).points
    one, two = lb.estimate_geometry(pts, n_threads=1), lb.estimate_geometry(pts, n_threads=2)
    default = lb.estimate_geometry(pts)
    for g in (two, default):
        assert np.array_equal(one.normals, g.normals)
        assert np.array_equal(one.mean_curvature, g.mean_curvature)
        assert np.array_equal(one.gaussian_curvature, g.gaussian_curvature)
    with pytest.raises(ValueError, match="n_threads"):
        lb.estimate_geometry(pts, n_threads=0)


def test_cloud_operators_take_n_threads_with_the_same_bits() -> None:
    pts = lb.shapes.sphere(900).points
    a = lb.surface_operators(pts, n_threads=1)
    b = lb.surface_operators(pts, n_threads=2)
    assert _ops_equal(a, b)
    with pytest.raises(ValueError, match="n_threads"):
        lb.surface_operators(pts, n_threads=0)


def test_semi_implicit_steps_and_evolver_operators_same_bits_for_1_and_2_threads() -> None:
    pts = lb.shapes.sphere(900).points
    evs = [lb.Evolver(pts, dt=5e-3, integrator="semi-implicit", density=None, n_threads=n) for n in (1, 2)]
    for ev in evs:
        ev.step(3)
    assert np.array_equal(evs[0].points, evs[1].points)
    assert _ops_equal(evs[0].surface_operators(), evs[1].surface_operators())


def test_sigma_none_means_no_recentred_weights_for_a_cloud_and_an_evolver() -> None:
    pts = lb.shapes.sphere(900).points
    ev = lb.Evolver(pts, dt=1e-3, density=None)
    # An Evolver: sigma=None is its patches' own fits, evaluate="patch" (it used to mean sigma=0.3).
    assert _ops_equal(lb.surface_operators(ev, sigma=None), lb.surface_operators(ev, evaluate="patch"))
    assert not _ops_equal(lb.surface_operators(ev, sigma=None), lb.surface_operators(ev, sigma=0.3))
    # A cloud: sigma=None is unweighted fits, and then "point" and "patch" are the same rows.
    assert _ops_equal(
        lb.surface_operators(pts, sigma=None, evaluate="point"), lb.surface_operators(pts, sigma=None, evaluate="patch")
    )


# --- One set of defaults: the Rust option structs (docs/architecture.md, Defaults) ---------------

_PUBLIC = {
    "evolver": lambda: inspect.signature(lb.Evolver.__init__),
    "estimate_geometry": lambda: inspect.signature(lb.estimate_geometry),
    "surface_operators": lambda: inspect.signature(lb.surface_operators),
}


@pytest.mark.parametrize("name", sorted(_PUBLIC))
def test_public_defaults_are_the_rust_defaults(name: str) -> None:
    rust = lb._core.defaults()[name]
    params = _PUBLIC[name]().parameters
    shared = [k for k in rust if k in params]
    assert len(shared) >= 6, shared
    for key in shared:
        assert params[key].default == rust[key], key


def test_the_core_states_no_option_defaults() -> None:
    # Only n_threads (the global pool), the Evolver's checkpoint `state` and the optional oriented
    # `normals` (one-sheet patches; none: ball patches) may default in `_core`.
    for fn in (lb._core.estimate_geometry, lb._core.surface_operators, lb._core.evolver_surface_operators):
        sig = fn.__text_signature__ or ""
        options = [p for p in sig.strip("()").split(", ") if "=" in p and not p.startswith("n_threads")]
        assert options in ([], ["normals=None"]) and (options == [] or fn is lb._core.surface_operators)
    sig = lb._core.Evolver.__text_signature__ or ""
    assert {p for p in sig.strip("()").split(", ") if "=" in p} == {"n_threads=None", "state=None", "normals=None"}


def test_semi_implicit_steps_go_through_the_core_integrator() -> None:
    assert not hasattr(lb._core, "evolver_semi_implicit_step")
    assert "semi-implicit" in lb._core.defaults()["evolver"]["integrators"]
    ev = lb.Evolver(lb.shapes.sphere(600).points, dt=1e-2, integrator="semi-implicit-euler", density=None)
    ev.step(3)
    r = np.linalg.norm(ev.points, axis=1).mean()
    r_be = 1.0
    for _ in range(3):
        r_be /= 1.0 + 2.0 * 1e-2 / r_be**2
    assert abs(r / r_be - 1) < 1e-3
    assert ev.time == pytest.approx(0.03) and ev.step_count == 3
    # The explicit default substep factor of the implicit integrators is 0: no explicit stages.
    assert lb._core.default_stability("semi-implicit", 4) == 0.0
    assert lb._core.default_stability("euler", 4) > 0.0


def test_the_checks_of_the_input_run_in_the_pool_they_were_given() -> None:
    """The one-pass checks of every entry point (collinearity, duplicates, a far offset) honour
    ``n_threads`` too: a user who asked for one thread gets one."""
    from lbspline_rs import _validate

    last = lb._core.last_pool_threads
    pts = lb.shapes.sphere(900).points
    _validate.as_cloud(pts, n_threads=3)
    assert last() == 3
    _validate.first_occurrences(pts, 1)
    assert last() == 1
    _validate.far_offset(pts, 3)
    assert last() == 3
    lb.Evolver(pts, dt=1e-3, density=None, n_threads=1)
    assert last() == 1


def test_every_heavy_call_runs_in_the_pool_it_was_given() -> None:
    """Each call is made right after one in a pool of another size, so a call that ignored its
    ``n_threads`` would leave the previous count behind."""
    last = lb._core.last_pool_threads
    pts = lb.shapes.sphere(900).points
    ev1 = lb.Evolver(pts, dt=1e-2, integrator="semi-implicit", density=None, n_threads=1)
    assert last() == 1
    lb.estimate_geometry(pts, n_threads=3)
    assert last() == 3
    ev1.step()  # the semi-implicit step
    assert last() == 1
    lb.surface_operators(pts, n_threads=2)
    assert last() == 2
    ev1.surface_operators()
    assert last() == 1
    ev3 = lb.Evolver(pts, dt=1e-3, n_threads=3)
    ev1.step()
    assert last() == 1
    ev3.step()
    assert last() == 3
    ev1.set_points(ev1.points)
    assert last() == 1
    ev3.redistribute()
    assert last() == 3
    _ = ev1.normals  # the geometry of the current state
    assert last() == 1
