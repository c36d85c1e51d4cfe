"""The torn-cloud check of mean curvature flow (docs/architecture.md, Singularities of the flow):
every state of an MCF step is held to the least area of the patched surface the run has reached,
``stats["least_area"]``. These tests check that measure against exact areas, and that it is kept
by checkpoints and left alone by other laws; the refusal itself is tested in the core
(``src/evolve/tearing.rs``)."""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st


@pytest.mark.parametrize("integrator", ["euler", "semi-implicit"])
def test_the_least_area_follows_the_shrinking_sphere_s_exact_area(integrator: str) -> None:
    """On the sphere r(t)^2 = 1 - 4t. A slow flow's area is measured at the start and after every
    16th step (no point moves half a spacing in one step here), so the least area is the exact
    area at the last such step, to the quadrature's 2e-3, and never below the exact area now."""
    dt = 2e-3
    ev = lb.Evolver(lb.shapes.sphere(2000).points, dt=dt, integrator=integrator)
    assert ev.stats["least_area"] == 0.0  # nothing measured before the first MCF step
    for k in range(1, 21):
        ev.step()
        least = ev.stats["least_area"]
        measured = dt * 16 * (k // 16)
        assert least == pytest.approx(4 * np.pi * (1 - 4 * measured), rel=2e-3)
        assert least >= 4 * np.pi * (1 - 4 * ev.time) * (1 - 2e-3)


def test_the_least_area_is_checkpointed(tmp_path) -> None:
    ev = lb.Evolver(lb.shapes.sphere(1200).points, dt=1e-3)
    ev.step(3)
    ev.save(tmp_path / "s.npz")
    back = lb.Evolver.load(tmp_path / "s.npz")
    assert back.stats["least_area"] == ev.stats["least_area"] > 0
    ev.step(2)
    back.step(2)
    assert back.stats == ev.stats


def test_other_laws_measure_no_area() -> None:
    """A growing surface's area rises: the check is for mean curvature flow only."""
    p = lb.shapes.sphere(1200).points
    ev = lb.Evolver(p, dt=5e-3, velocity=lambda st: np.ones(st.positions.shape[0]))
    ev.step(4)
    assert ev.stats["least_area"] == 0.0


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    axes=st.tuples(st.floats(0.8, 1.6), st.floats(0.8, 1.6), st.floats(0.8, 1.6)),
    seed=st.integers(0, 2**16),
)
def test_mcf_of_random_ellipsoids_never_reads_as_torn(axes: tuple[float, float, float], seed: int) -> None:
    """Uniformly random samplings of ellipsoids (uneven: nearest-neighbour distances vary several
    times) under MCF: the least area falls step by step and stays within a per cent of the area
    the surface operators integrate, and no state reads as torn."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((1500, 3))
    p = u / np.linalg.norm(u, axis=1, keepdims=True) * np.asarray(axes)
    ev = lb.Evolver(p, dt=1e-3)
    previous = np.inf
    for _ in range(4):
        ev.step()
        least = ev.stats["least_area"]
        assert 0 < least <= previous
        previous = least
    area = float(lb.surface_operators(ev).area.sum())
    assert least == pytest.approx(area, rel=1e-2)
