"""Spectrum of the linearised curvature response on a small sphere (the stability guard of
docs/architecture.md, Stability).

Perturb each point radially by eps, measure the change of the radial MCF velocity -(k1 + k2) at every
point (central differences), and check that no eigenvalue of that Jacobian exceeds the physical
uniform-shrink rate d/dr(-2/r) = 2/r^2 beyond a small tolerance: growing modes above it are the
anti-diffusive artefacts that make explicit flows blow up.
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
from test_evolver import fibonacci_sphere


def spectrum(n: int, eps: float = 1e-6, **options) -> np.ndarray:
    """Eigenvalues of d(radial MCF speed)/d(radial displacement) with the patches held fixed."""
    base = fibonacci_sphere(n)
    radial = base / np.linalg.norm(base, axis=1)[:, None]
    ev = lb.Evolver(base, dt=1e-3, density=None, **options)

    def speed(points):
        ev.set_points(points)
        return -2.0 * ev.mean_curvature * (ev.normals * radial).sum(axis=1)

    jac = np.empty((n, n))
    for j in range(n):
        plus, minus = base.copy(), base.copy()
        plus[j] += eps * radial[j]
        minus[j] -= eps * radial[j]
        jac[:, j] = (speed(plus) - speed(minus)) / (2 * eps)
    return np.linalg.eigvals(jac)


def test_default_operator_has_no_spurious_growing_mode():
    lam = spectrum(300)
    # The uniform shrink mode of the unit sphere grows at exactly 2 / r^2 = 2.
    assert lam.real.max() <= 2.0 * 1.05, f"largest growth rate {lam.real.max():.3f}"


def test_default_operator_is_clean_at_a_finer_sampling():
    lam = spectrum(1500)
    assert lam.real.max() <= 2.0 * 1.05, f"largest growth rate {lam.real.max():.3f}"


def test_unweighted_and_wider_weights_have_growing_modes():
    """The guard can fail: unweighted least squares is anti-diffusive (docs/architecture.md, Stability); wider weights
    (sigma 0.35, the static default) leave semi-localised growing modes at N = 1500 (measured 7.5)."""
    assert spectrum(300, sigma=None).real.max() > 2.0 * 1.05
    assert spectrum(300, core_size=6, sigma=0.5).real.max() > 2.0 * 1.05
    assert spectrum(1500, sigma=0.35).real.max() > 2.0 * 1.05
