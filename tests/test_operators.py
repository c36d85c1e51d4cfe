"""Surface operators from the patch fits (issue 5), against exact fields.

- unit sphere: ``Re (x + i y)^l`` (and other harmonics) satisfy ``Δ_Γ Y = -l(l+1) Y``;
- torus (R, r) = (1, 0.3): an analytic field and its Laplace–Beltrami in the angles (the closed
  form is checked against a finite-difference evaluation of the coordinate formula);
- area weights against exact areas (sphere, torus 4π²Rr, ellipsoid by scipy quadrature);
- gradient of linear functions = tangential projection; divergence of tangential and normal fields;
- spectrum: no eigenvalue of the Laplace–Beltrami matrix with a positive real part.
"""

from __future__ import annotations

import lbspline_rs as lb
import numpy as np
import pytest
import scipy.sparse as sp
from scipy import integrate

N_PAPER = (948, 1806, 2964, 3816, 4890)


def harmonic(p: np.ndarray, l: int) -> np.ndarray:
    return np.real((p[:, 0] + 1j * p[:, 1]) ** l)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.fixture(scope="module")
def sphere_ops():
    out = {}
    for n in N_PAPER:
        s = lb.shapes.sphere(n)
        out[n] = (s, lb.surface_operators(s.points))
    return out


# ---------------------------------------------------------------- sphere: Laplace–Beltrami
@pytest.mark.parametrize("l", [1, 2, 3, 4, 5, 6])
def test_spherical_harmonics_at_4890(sphere_ops, l):
    s, ops = sphere_ops[4890]
    f = harmonic(s.points, l)
    err = rel(ops.lap(f), -l * (l + 1) * f)
    assert err <= (2e-3 if l <= 2 else 3e-2), f"l={l}: {err:.3e}"


def test_other_harmonics(sphere_ops):
    s, ops = sphere_ops[4890]
    x, y, z = s.points.T
    for f, lam in ((z, 2), (x * y, 6), (3 * z**2 - 1, 6), (z * (5 * z**2 - 3), 12), (x * y * z, 12)):
        err = rel(ops.lap(f), -lam * f)
        assert err <= 2e-3, f"eigenvalue {lam}: {err:.3e}"


@pytest.mark.parametrize("l", [2, 6])
def test_convergence_order(sphere_ops, l):
    errs, hs = [], []
    for n in N_PAPER:
        s, ops = sphere_ops[n]
        f = harmonic(s.points, l)
        errs.append(rel(ops.lap(f), -l * (l + 1) * f))
        hs.append(n**-0.5)
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert order >= 2.0, f"l={l}: order {order:.2f}, errors {errs}"


def test_constants_are_in_the_kernel(sphere_ops):
    s, ops = sphere_ops[948]
    one = np.ones(ops.n_points)
    scale = abs(ops.laplacian).sum(axis=1).max()
    assert np.abs(ops.lap(one)).max() <= 1e-12 * scale
    assert np.abs(ops.gradient @ one).max() <= 1e-12 * abs(ops.gradient).sum(axis=1).max()


def test_matrices_are_csr_of_the_documented_shapes(sphere_ops):
    _, ops = sphere_ops[948]
    n = ops.n_points
    assert sp.isspmatrix_csr(ops.laplacian) and ops.laplacian.shape == (n, n)
    assert sp.isspmatrix_csr(ops.gradient) and ops.gradient.shape == (3 * n, n)
    assert sp.isspmatrix_csr(ops.divergence) and ops.divergence.shape == (n, 3 * n)
    assert ops.area.shape == (n,)
    # Local rows: every row references only its patch (a few dozen points).
    assert ops.laplacian.getnnz(axis=1).max() <= 80


# ---------------------------------------------------------------- torus
R, r = 1.0, 0.3


def torus_angles(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    th = np.arctan2(p[:, 1], p[:, 0])
    ph = np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]) - R)
    return th, ph


def torus_field(th, ph):
    return np.cos(2 * th) * np.sin(ph) + np.cos(ph) + 0.5 * np.sin(th) * np.cos(2 * ph)


def torus_laplacian_closed_form(th, ph):
    """Δ f = f_θθ/ρ² + f_φφ/r² − sin φ f_φ/(r ρ), ρ = R + r cos φ (metric diag(ρ², r²))."""
    rho = R + r * np.cos(ph)
    f_thth = -4 * np.cos(2 * th) * np.sin(ph) - 0.5 * np.sin(th) * np.cos(2 * ph)
    f_ph = np.cos(2 * th) * np.cos(ph) - np.sin(ph) - np.sin(th) * np.sin(2 * ph)
    f_phph = -np.cos(2 * th) * np.sin(ph) - np.cos(ph) - 2 * np.sin(th) * np.cos(2 * ph)
    return f_thth / rho**2 + f_phph / r**2 - np.sin(ph) / (r * rho) * f_ph


def test_torus_closed_form_matches_the_coordinate_formula():
    """(1/√g) ∂_i(√g g^{ij} ∂_j f) by central differences of the parameterisation alone."""
    rng = np.random.default_rng(0)
    th, ph = rng.uniform(-np.pi, np.pi, 50), rng.uniform(-np.pi, np.pi, 50)
    h = 1e-4

    def flux(a, b, i):  # √g g^{ii} ∂_i f, with √g = r ρ, g^{θθ} = 1/ρ², g^{φφ} = 1/r²
        rho = R + r * np.cos(b)
        if i == 0:
            return r * rho / rho**2 * (torus_field(a + h, b) - torus_field(a - h, b)) / (2 * h)
        return r * rho / r**2 * (torus_field(a, b + h) - torus_field(a, b - h)) / (2 * h)

    sqrt_g = r * (R + r * np.cos(ph))
    fd = ((flux(th + h, ph, 0) - flux(th - h, ph, 0)) + (flux(th, ph + h, 1) - flux(th, ph - h, 1))) / (2 * h) / sqrt_g
    np.testing.assert_allclose(fd, torus_laplacian_closed_form(th, ph), rtol=1e-5, atol=1e-5)


def test_torus_laplacian():
    errs = []
    for n in (2000, 4890):
        p = lb.shapes.torus(n, R, r).points
        ops = lb.surface_operators(p)
        th, ph = torus_angles(p)
        errs.append(rel(ops.lap(torus_field(th, ph)), torus_laplacian_closed_form(th, ph)))
    # Measured: 8.5e-3 and 1.4e-3 (the torus's tube curvature 1/0.3 makes it harder than the sphere).
    assert errs[1] <= 3e-3, errs
    order = np.log(errs[0] / errs[1]) / np.log(np.sqrt(4890 / 2000))
    assert order >= 2.0, f"order {order:.2f}, errors {errs}"


# ---------------------------------------------------------------- area weights
def ellipsoid_area(a: float, b: float, c: float) -> float:
    def integrand(v, u):  # X = (a sin v cos u, b sin v sin u, c cos v)
        su, cu, sv, cv = np.sin(u), np.cos(u), np.sin(v), np.cos(v)
        n = np.array([b * c * sv**2 * cu, a * c * sv**2 * su, a * b * sv * cv])
        return np.sqrt((n**2).sum())

    return integrate.dblquad(integrand, 0, 2 * np.pi, 0, np.pi, epsabs=1e-12, epsrel=1e-12)[0]


@pytest.mark.parametrize(
    "shape, exact",
    [
        (lambda: lb.shapes.sphere(4890), 4 * np.pi),
        (lambda: lb.shapes.sphere(1806, r=2.5), 4 * np.pi * 2.5**2),
        (lambda: lb.shapes.torus(4890, 1.0, 0.3), 4 * np.pi**2 * 0.3),
        (lambda: lb.shapes.ellipsoid(4890, 2.0, 1.0, 1.5), None),
    ],
    ids=["sphere", "sphere-r2.5", "torus", "ellipsoid"],
)
def test_area_weights_integrate_one(shape, exact):
    s = shape()
    if exact is None:
        exact = ellipsoid_area(2.0, 1.0, 1.5)
    ops = lb.surface_operators(s.points)
    assert abs(ops.integrate(np.ones(ops.n_points)) / exact - 1) <= 1e-4
    assert ops.area.min() > 0


def test_area_weights_integrate_smooth_fields(sphere_ops):
    s, ops = sphere_ops[4890]
    x, y, z = s.points.T
    # ∫ z² dA = 4π/3, ∫ x⁴ dA = 4π/5 on the unit sphere; ∫ Y_l dA = 0.
    assert abs(ops.integrate(z**2) / (4 * np.pi / 3) - 1) <= 1e-4
    assert abs(ops.integrate(x**4) / (4 * np.pi / 5) - 1) <= 1e-4
    assert abs(ops.integrate(harmonic(s.points, 3))) <= 1e-4 * 4 * np.pi


# ---------------------------------------------------------------- gradient and divergence
def test_gradient_of_linear_functions_is_the_tangential_projection():
    for s in (lb.shapes.sphere(2964), lb.shapes.torus(4890, 1.0, 0.3), lb.shapes.ellipsoid(4890, 2.0, 1.0, 1.5)):
        ops = lb.surface_operators(s.points)
        a = np.array([0.3, -1.2, 0.7])
        g = ops.grad(s.points @ a)
        want = a - (s.normals @ a)[:, None] * s.normals
        err = np.linalg.norm(g - want) / np.linalg.norm(want)
        assert err <= 1e-3, err


def test_divergence_of_tangential_and_normal_fields(sphere_ops):
    s, ops = sphere_ops[4890]
    p, n = s.points, s.normals
    x, y, z = p.T
    # Tangential gradient of x² − y² (exact): its divergence is Δ(x² − y²) = −6 (x² − y²).
    g = np.c_[2 * x, -2 * y, np.zeros_like(x)]
    v = g - (g * n).sum(axis=1)[:, None] * n
    f = x**2 - y**2
    assert rel(ops.div(v), -6 * f) <= 2e-3
    # A rotation (Killing) field is divergence free.
    rot = np.cross([0.2, -0.5, 1.0], p)
    assert np.abs(ops.div(rot)).max() <= 1e-3 * np.abs(rot).max()
    # div_Γ n = k1 + k2 = 2 on the unit sphere (outward normals).
    assert np.abs(ops.div(n) - 2.0).max() <= 1e-3


def test_divergence_of_gradient_is_close_to_the_laplacian(sphere_ops):
    s, ops = sphere_ops[4890]
    f = harmonic(s.points, 2)
    assert rel(ops.div(ops.grad(f)), -6 * f) <= 2e-3


# ---------------------------------------------------------------- spectrum
@pytest.mark.parametrize("n", [400, 900])
def test_no_eigenvalue_with_positive_real_part(n):
    ops = lb.surface_operators(lb.shapes.sphere(n).points)
    lam = np.linalg.eigvals(ops.laplacian.toarray())
    scale = np.abs(lam).max()
    assert lam.real.max() <= 1e-10 * scale, f"largest real part {lam.real.max():.3e}"
    # The l = 1 eigenvalues -2 are the closest to 0 after the constant.
    top = np.sort(lam.real)[::-1]
    assert abs(top[0]) <= 1e-10 * scale and np.allclose(top[1:4], -2.0, atol=2e-2)


def test_sparse_eigensolver_finds_no_growing_mode():
    ops = lb.surface_operators(lb.shapes.sphere(1806).points)
    import scipy.sparse.linalg as sla

    # Shift–invert around +1: the eigenvalues nearest a positive shift are the largest real ones.
    lam = sla.eigs(ops.laplacian.tocsc(), k=8, sigma=1.0, which="LM", return_eigenvectors=False)
    assert lam.real.max() <= 1e-8, lam


def test_the_spectrum_guard_can_fail():
    """Unweighted fits and the static estimator's wider weights give growing modes when every row is
    kept as fitted; stabilising removes them (docs/architecture.md, Stability)."""
    p = lb.shapes.sphere(400).points
    for kw in (dict(sigma=None), dict(core_size=8, overlap=30, sigma=0.35, evaluate="patch")):
        lam = np.linalg.eigvals(lb.surface_operators(p, stabilize=False, **kw).laplacian.toarray())
        assert lam.real.max() > 0.1, kw
        lam = np.linalg.eigvals(lb.surface_operators(p, **kw).laplacian.toarray())
        assert lam.real.max() <= 1e-6 * np.abs(lam).max(), kw


# ---------------------------------------------------------------- Evolver state and errors
def test_operators_of_an_evolver_state():
    s = lb.shapes.sphere(2964)
    ev = lb.Evolver(s.points, dt=1e-3)
    ev.run(until=0.05)
    ops = lb.surface_operators(ev)
    p = ev.points
    c = p.mean(axis=0)
    rad = np.linalg.norm(p - c, axis=1).mean()
    f = harmonic((p - c) / rad, 2)
    # Δ Y_2 = -6 Y_2 / r² on a sphere of radius r = sqrt(1 - 4 t).
    assert rel(ops.lap(f), -6 * f / rad**2) <= 2e-3
    assert abs(ops.integrate(np.ones(ev.n_points)) / (4 * np.pi * rad**2) - 1) <= 1e-4
    assert ops.laplacian.shape == (ev.n_points, ev.n_points)


def test_bad_input_is_refused_with_the_argument_name():
    p = lb.shapes.sphere(500).points
    with pytest.raises(ValueError, match="points_or_evolver"):
        lb.surface_operators(p[:, :2])
    bad = p.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="points_or_evolver"):
        lb.surface_operators(bad)
    with pytest.raises(ValueError, match="overlap"):
        lb.surface_operators(p, overlap=5)
    with pytest.raises(ValueError, match="evaluate"):
        lb.surface_operators(p, evaluate="nowhere")
    with pytest.raises(ValueError, match="sigma"):
        lb.surface_operators(p, sigma=-1.0)
    with pytest.raises(ValueError, match="points"):
        lb.surface_operators(p[:20])
    ops = lb.surface_operators(p)
    with pytest.raises(ValueError, match="f"):
        ops.lap(np.ones(3))
    with pytest.raises(ValueError, match="v"):
        ops.div(np.ones((500, 2)))


def _random_sphere(n: int, seed: int) -> np.ndarray:
    p = np.random.default_rng(seed).normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1)[:, None]


@pytest.mark.parametrize("n", [800, 3000])
def test_area_weights_of_a_random_sampling_integrate_to_high_order(n) -> None:
    # A uniformly random sampling's least-squares area rows carry negative weights (single areas
    # down to -15 times the mean here at 800 points), and with them the weights integrate smooth
    # fields to high order; the area limiter (src/operators/area.rs) must leave them so. Exact
    # integrals over the unit sphere: z^2 -> 4 pi / 3, x^4 -> 4 pi / 5. Measured: 7.8e-5 and 6.6e-4
    # (800 points), 5.7e-5 and 2.8e-4 (3000); on another random sampling of 800 points a limiter
    # ramp from q = 1.5 gave 6.8e-3 and 9.1e-3 (BENCHMARKS.md, "Area weights on real shapes").
    p = _random_sphere(n, 1)
    a = lb.surface_operators(p).area
    assert abs(a.sum() / (4 * np.pi) - 1) < 5e-4
    assert abs(a @ p[:, 2] ** 2 / (4 * np.pi / 3) - 1) < 5e-4
    assert abs(a @ p[:, 0] ** 4 / (4 * np.pi / 5) - 1) < 2e-3
