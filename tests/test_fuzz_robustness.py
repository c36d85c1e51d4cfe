"""Fuzzing (issue 8): random smooth star-shaped surfaces with noise, duplicates, outliers and
coordinate scales from 1e-4 to 1e4 into estimate_geometry and short Evolver runs.

The contract: a result whose arrays are finite (estimate_geometry: wherever ``quality.ok``; NaN
only where it is False), or ``ValueError`` / ``lbspline_rs.NumericalError`` — never another
exception, a crash, a hang or a Rust panic. The last test runs a seeded fuzz loop in a subprocess
with a time limit and greps its output for panics (a panic caught inside the core still prints
"panicked at" on stderr; one that crossed the FFI would be a ``PanicException``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import lbspline_rs as lb
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

SETTINGS = dict(
    deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large], derandomize=True
)
ALLOWED = (ValueError, lb.NumericalError)


def star_cloud(n, seed, amplitude, scale, noise, duplicates, outliers, uniform):
    """Points on ``r(u) = 1 + amplitude * p(u)`` (``u`` a unit vector, ``p`` a random cubic
    polynomial in its components scaled to max |p| <= 1: smooth, spherical-harmonic-like), then
    noise, duplicates and outliers, then scaled by ``scale`` and shifted by ``3 * scale``."""
    rng = np.random.default_rng(seed)
    if uniform:
        u = rng.normal(size=(n, 3))
    else:  # Fibonacci lattice
        i = np.arange(n) + 0.5
        z = 1 - 2 * i / n
        s = np.sqrt(1 - z * z)
        a = np.pi * (1 + 5**0.5) * i
        u = np.c_[s * np.cos(a), s * np.sin(a), z]
    u /= np.linalg.norm(u, axis=1)[:, None]
    exps = [(a, b, c) for a in range(4) for b in range(4) for c in range(4) if 0 < a + b + c <= 3]
    coef = rng.normal(size=len(exps))
    p = sum(k * u[:, 0] ** a * u[:, 1] ** b * u[:, 2] ** c for k, (a, b, c) in zip(coef, exps))
    p /= max(np.abs(p).max(), 1e-12)
    pts = u * (1 + amplitude * p)[:, None]
    pts = pts + noise * rng.normal(size=pts.shape)
    if duplicates:
        pts = np.vstack([pts, pts[rng.integers(0, n, duplicates)]])
    if outliers:
        d = rng.normal(size=(outliers, 3))
        pts = np.vstack([pts, d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0.3, 3.0, (outliers, 1))])
    return rng.permutation(pts) * scale + 3.0 * scale


clouds = st.builds(
    star_cloud,
    n=st.integers(150, 900),
    seed=st.integers(0, 2**31),
    amplitude=st.sampled_from([0.0, 0.05, 0.2, 0.4]),
    scale=st.sampled_from([1e-4, 1e-2, 1.0, 37.0, 1e4]),
    noise=st.sampled_from([0.0, 1e-4, 3e-3, 3e-2]),
    duplicates=st.sampled_from([0, 0, 1, 40]),
    outliers=st.sampled_from([0, 0, 1, 5]),
    uniform=st.booleans(),
)


evolver_clouds = st.builds(
    star_cloud,
    n=st.integers(200, 700),
    seed=st.integers(0, 2**31),
    amplitude=st.sampled_from([0.0, 0.1, 0.3]),
    scale=st.sampled_from([1e-4, 1e-2, 1.0, 37.0, 1e4]),
    noise=st.sampled_from([0.0, 0.0, 1e-4, 3e-3]),
    duplicates=st.sampled_from([0, 0, 0, 1]),  # the Evolver refuses duplicates
    outliers=st.sampled_from([0, 0, 0, 1]),
    uniform=st.booleans(),
)


def check_geometry(geo, n):
    assert geo.normals.shape == (n, 3) and len(geo) == n
    ok = geo.quality.ok
    for arr in (
        geo.normals,
        geo.mean_curvature,
        geo.gaussian_curvature,
        geo.principal_curvatures,
        geo.principal_directions,
    ):
        finite = np.isfinite(arr).reshape(n, -1).all(axis=1)
        assert np.array_equal(finite, ok), "non-finite values where quality.ok is True (or finite where False)"
    assert np.isfinite(geo.quality.condition_number[ok]).all()
    assert np.allclose(np.linalg.norm(geo.normals[ok], axis=1), 1.0)
    pk = geo.principal_curvatures[ok]
    assert np.all(pk[:, 0] >= pk[:, 1])


@settings(max_examples=40, **SETTINGS)
@given(
    clouds, st.sampled_from(["lsq", "square", "auto"]), st.sampled_from([4, 8, 16]), st.sampled_from(["patch", "point"])
)
def test_fuzzed_clouds_into_estimate_geometry(pts, mode, core_size, evaluate):
    try:
        geo = lb.estimate_geometry(pts, mode=mode, core_size=core_size, evaluate=evaluate)
    except ALLOWED:
        return
    check_geometry(geo, len(pts))


@settings(max_examples=20, **SETTINGS)
@given(
    evolver_clouds,
    st.sampled_from(["mcf", "callable", "rotation"]),
    st.sampled_from(["euler", "ssprk3"]),
    st.sampled_from([None, "auto"]),
)
def test_fuzzed_clouds_into_short_evolver_runs(pts, law, integrator, density):
    scale = float(np.abs(pts).max()) / 4.0
    velocity = {
        "mcf": "mcf",
        "callable": lambda s: -2.0 * s.mean_curvature + np.mean(2.0 * s.mean_curvature[: s.n_points]),
        "rotation": lb.flows.RigidRotation((0.0, 0.0, 1.0), tuple(np.full(3, 3.0 * scale))),
    }[law]
    try:
        ev = lb.Evolver(pts, dt=1e-4 * scale**2, velocity=velocity, integrator=integrator, density=density)
        ev.step(3)
    except ALLOWED:
        return
    for arr in (ev.points, ev.normals, ev.mean_curvature, ev.gaussian_curvature, ev.principal_curvatures):
        assert np.isfinite(arr).all()
    assert ev.step_count == 3


FUZZ = textwrap.dedent("""
    import numpy as np, sys, tempfile, os
    sys.path.insert(0, {tests!r})
    import lbspline_rs as lb
    from test_fuzz_robustness import star_cloud
    bs = lb.bspline
    rng = np.random.default_rng(12345)
    allowed = (ValueError, lb.NumericalError)
    counts = dict(ok=0, refused=0)

    def attempt(fn):
        try:
            fn()
            counts["ok"] += 1
        except allowed:
            counts["refused"] += 1

    def garbage():
        shape = [(0, 3), (5, 3), (40, 3), (3, 40), (60,), (10, 2), (0,), (2, 2, 3)][rng.integers(8)]
        a = rng.normal(size=shape) * 10.0 ** rng.integers(-8, 9)
        if a.size and rng.random() < 0.3:
            a.flat[rng.integers(a.size)] = [np.nan, np.inf, -np.inf, 1e308][rng.integers(4)]
        return a

    for k in range({n}):
        pts = star_cloud(int(rng.integers(40, 400)), int(rng.integers(2**31)), 0.3, 10.0 ** rng.integers(-3, 4),
                         [0.0, 1e-3, 0.1][rng.integers(3)], int(rng.integers(0, 20)), int(rng.integers(0, 4)),
                         bool(rng.integers(2)))
        if rng.random() < 0.2:  # flatten, collapse or make it tiny
            pts[:, rng.integers(3)] = [0.0, 1.0, 1e-300][rng.integers(3)]
        attempt(lambda: lb.estimate_geometry(pts, core_size=int(rng.integers(1, 30)), overlap=int(rng.integers(0, 60)),
                                             degree=int(rng.integers(1, 6)),
                                             mode=["lsq", "square", "auto"][rng.integers(3)]))
        attempt(lambda: lb.estimate_geometry(garbage()))
        attempt(lambda: lb.Evolver(pts, dt=float(10.0 ** rng.integers(-6, 0)), core_size=int(rng.integers(1, 9)),
                                   density=[None, "auto"][rng.integers(2)]).step(2))
        t = np.sort(rng.normal(size=rng.integers(0, 14)))
        deg = int(rng.integers(-1, 7))
        x = rng.uniform(-0.5, 1.5, rng.integers(0, 6))
        attempt(lambda: bs.basis(t, deg, x, nu=int(rng.integers(0, 4))))
        attempt(lambda: bs.evaluate(t, rng.normal(size=max(len(t) - deg - 1, 0)), deg, x))
        attempt(lambda: bs.surface_design_matrix(x, x[::-1], t, t, deg, deg, 1, 1))
        attempt(lambda: bs.BSplineSurface(t, t, rng.normal(size=(max(len(t) - deg - 1, 0),) * 2 + (3,)), deg, deg)(x, x))
        attempt(lambda: bs.insert_knot(t, rng.normal(size=max(len(t) - deg - 1, 0)), deg, float(rng.normal())))

    # Damaged checkpoints.
    d = tempfile.mkdtemp()
    ev = lb.Evolver(star_cloud(300, 1, 0.2, 1.0, 0.0, 0, 0, False), dt=1e-4)
    path = os.path.join(d, "ev.npz")
    ev.save(path)
    raw = open(path, "rb").read()
    for k in range(60):
        b = bytearray(raw[: int(rng.integers(len(raw) // 2, len(raw) + 1))])
        for _ in range(int(rng.integers(0, 4))):
            b[int(rng.integers(len(b)))] ^= int(rng.integers(1, 256))
        open(path, "wb").write(bytes(b))
        attempt(lambda: lb.Evolver.load(path))
    print("FUZZ DONE", counts)
""")


def test_fuzz_run_has_zero_panics():
    tests = os.path.dirname(__file__)
    env = {**os.environ, "RUST_BACKTRACE": "1"}
    res = subprocess.run(
        [sys.executable, "-c", FUZZ.format(tests=tests, n=120)], capture_output=True, text=True, timeout=240, env=env
    )
    out = res.stdout + res.stderr
    assert "PanicException" not in out and "panicked" not in out, out[-3000:]
    assert res.returncode == 0, out[-3000:]
    assert "FUZZ DONE" in res.stdout
