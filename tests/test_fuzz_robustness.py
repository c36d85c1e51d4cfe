"""Fuzzing (issue 8): random smooth star-shaped surfaces with noise, duplicates, outliers and
coordinate scales from 1e-4 to 1e4 into estimate_geometry and short Evolver runs.

The contract: a result whose arrays are finite (estimate_geometry: wherever ``quality.ok``; NaN
only where it is False), or ``ValueError`` / ``lbspline_rs.NumericalError`` — never another
exception, a crash, a hang or a Rust panic. The last test runs a seeded fuzz loop in a subprocess
with a time limit and greps its output for panics (a panic caught inside the core still prints
"panicked at" on stderr; one that crossed the FFI would be a ``PanicException``).

Refusing is allowed, but a library that refused everything would pass such a contract, so every
test also counts what was accepted: the valid inputs the generators make (clean star clouds for the
Evolver, every generated cloud for estimate_geometry, and in the fuzz loop the clouds, the spline
calls and an intact checkpoint) must be accepted in a stated share (``MIN_ACCEPTED``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import lbspline_rs as lb
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

SETTINGS = dict(
    deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large], derandomize=True
)
ALLOWED = (ValueError, lb.NumericalError)
#: Least share of the valid inputs of each kind that must be accepted (what is measured here, with
#: the seeds fixed, is in the comments of the tests; the bounds leave room for a few refusals).
MIN_ACCEPTED = {
    "geometry": 0.9,  # estimate_geometry of the generated clouds (duplicates are merged, outliers allowed)
    "evolver": 0.5,  # 3 Evolver steps of clean clouds (no duplicates or outliers, noise <= 1e-4)
    "fuzz geometry": 0.3,  # the fuzz loop's clouds with random patch options (some are rightly refused)
    "fuzz evolver": 0.4,  # the fuzz loop's clean clouds (deduplicated), random dt, core size and density
    "fuzz bspline": 0.1,  # random knot vectors, degrees and parameters (most degrees are too high)
    "fuzz checkpoint intact": 1.0,  # the undamaged checkpoint
}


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


def accepted_share(outcomes: list[bool], kind: str, at_least: int) -> None:
    """Assert that at least ``at_least`` valid inputs were tried and ``MIN_ACCEPTED[kind]`` of them
    were accepted (``outcomes``: one bool per valid input, True when accepted)."""
    assert len(outcomes) >= at_least, f"{kind}: only {len(outcomes)} valid inputs generated (need {at_least})"
    share = sum(outcomes) / len(outcomes)
    assert share >= MIN_ACCEPTED[kind], (
        f"{kind}: {sum(outcomes)} of {len(outcomes)} valid inputs accepted ({share:.0%} < {MIN_ACCEPTED[kind]:.0%})"
    )


@st.composite
def star_clouds(draw, **parameters):
    """``(points, parameters)``: a :func:`star_cloud` and the arguments it was made with."""
    kw = {name: draw(strategy) for name, strategy in parameters.items()}
    return star_cloud(**kw), kw


clouds = star_clouds(
    n=st.integers(150, 900),
    seed=st.integers(0, 2**31),
    amplitude=st.sampled_from([0.0, 0.05, 0.2, 0.4]),
    scale=st.sampled_from([1e-4, 1e-2, 1.0, 37.0, 1e4]),
    noise=st.sampled_from([0.0, 1e-4, 3e-3, 3e-2]),
    duplicates=st.sampled_from([0, 0, 1, 40]),
    outliers=st.sampled_from([0, 0, 1, 5]),
    uniform=st.booleans(),
)


evolver_clouds = star_clouds(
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


def test_fuzzed_clouds_into_estimate_geometry():
    # Every generated cloud is valid input (estimate_geometry merges exact duplicates, and the patch
    # options drawn here fit every mode); accepted means a result with quality.ok at half the points
    # or more. Measured: 40 of 40 accepted, all with quality.ok everywhere.
    accepted: list[bool] = []

    @settings(max_examples=40, **SETTINGS)
    @given(
        clouds,
        st.sampled_from(["lsq", "square", "auto"]),
        st.sampled_from([4, 8, 16]),
        st.sampled_from(["patch", "point"]),
    )
    def fuzz(cloud, mode, core_size, evaluate):
        pts, _ = cloud
        try:
            geo = lb.estimate_geometry(pts, mode=mode, core_size=core_size, evaluate=evaluate)
        except ALLOWED:
            accepted.append(False)
            return
        check_geometry(geo, len(pts))
        accepted.append(bool(geo.quality.ok.mean() >= 0.5))  # not NaN at most points

    fuzz()
    accepted_share(accepted, "geometry", at_least=20)


def test_fuzzed_clouds_into_short_evolver_runs():
    # Valid here: no duplicates (the Evolver refuses them) and no outliers, noise <= 1e-4 (noisier or
    # outlying clouds may rightly stop with a NumericalError on the fit error, and so may some clean
    # ones at amplitude 0.3). Measured: 10 of 14 accepted.
    accepted: list[bool] = []

    @settings(max_examples=20, **SETTINGS)
    @given(
        evolver_clouds,
        st.sampled_from(["mcf", "callable", "rotation"]),
        st.sampled_from(["euler", "ssprk3"]),
        st.sampled_from([None, "auto"]),
    )
    def fuzz(cloud, law, integrator, density):
        pts, kw = cloud
        valid = kw["duplicates"] == 0 and kw["outliers"] == 0 and kw["noise"] <= 1e-4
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
            if valid:
                accepted.append(False)
            return
        for arr in (ev.points, ev.normals, ev.mean_curvature, ev.gaussian_curvature, ev.principal_curvatures):
            assert np.isfinite(arr).all()
        assert ev.step_count == 3
        if valid:
            accepted.append(True)

    fuzz()
    accepted_share(accepted, "evolver", at_least=4)


FUZZ = textwrap.dedent("""
    import json, numpy as np, sys, tempfile, os
    sys.path.insert(0, {tests!r})
    import lbspline_rs as lb
    from test_fuzz_robustness import star_cloud
    bs = lb.bspline
    rng = np.random.default_rng(12345)
    allowed = (ValueError, lb.NumericalError)
    counts = dict()  # kind -> dict(ok=..., refused=...)

    # The checkpoint that is damaged below (written first, so that the prelude cannot touch it).
    d = tempfile.mkdtemp()
    ev = lb.Evolver(star_cloud(300, 1, 0.2, 1.0, 0.0, 0, 0, False), dt=1e-4)
    path = os.path.join(d, "ev.npz")
    ev.save(path)
    raw = open(path, "rb").read()
    {prelude}

    def attempt(kind, fn):
        c = counts.setdefault(kind, dict(ok=0, refused=0))
        try:
            fn()
            c["ok"] += 1
        except allowed:
            c["refused"] += 1

    def garbage():
        shape = [(0, 3), (5, 3), (40, 3), (3, 40), (60,), (10, 2), (0,), (2, 2, 3)][rng.integers(8)]
        a = rng.normal(size=shape) * 10.0 ** rng.integers(-8, 9)
        if a.size and rng.random() < 0.3:
            a.flat[rng.integers(a.size)] = [np.nan, np.inf, -np.inf, 1e308][rng.integers(4)]
        return a

    for k in range({n}):
        n_pts, seed, scale = int(rng.integers(40, 400)), int(rng.integers(2**31)), 10.0 ** rng.integers(-3, 4)
        noise, dups, outliers = [0.0, 1e-3, 0.1][rng.integers(3)], int(rng.integers(0, 20)), int(rng.integers(0, 4))
        pts = star_cloud(n_pts, seed, 0.3, scale, noise, dups, outliers, bool(rng.integers(2)))
        flat = rng.random() < 0.2
        if flat:  # flatten, collapse or make it tiny
            pts[:, rng.integers(3)] = [0.0, 1.0, 1e-300][rng.integers(3)]
        cloud = "flattened" if flat else "cloud"
        # What the Evolver should take: no noise, no outliers, patches (34 neighbours) well inside
        # the cloud. Its dt is not scaled to the cloud, so even these may rightly diverge.
        clean = "clean" if not flat and noise == 0 and outliers == 0 and n_pts >= 100 else "other"
        attempt(f"geometry {{cloud}}", lambda: lb.estimate_geometry(pts, core_size=int(rng.integers(1, 30)),
                                             overlap=int(rng.integers(0, 60)), degree=int(rng.integers(1, 6)),
                                             mode=["lsq", "square", "auto"][rng.integers(3)]))
        attempt("geometry garbage", lambda: lb.estimate_geometry(garbage()))
        # The Evolver refuses exact duplicates (covered by the bad-input tests): it gets the cloud
        # without them, so that its steps run.
        distinct = np.unique(pts, axis=0)
        attempt(f"evolver {{clean}}", lambda: lb.Evolver(distinct, dt=float(10.0 ** rng.integers(-6, 0)),
                                   core_size=int(rng.integers(1, 9)), density=[None, "auto"][rng.integers(2)]).step(2))
        t = np.sort(rng.normal(size=rng.integers(0, 14)))
        deg = int(rng.integers(-1, 7))
        x = rng.uniform(-0.5, 1.5, rng.integers(0, 6))
        attempt("bspline", lambda: bs.basis(t, deg, x, nu=int(rng.integers(0, 4))))
        attempt("bspline", lambda: bs.evaluate(t, rng.normal(size=max(len(t) - deg - 1, 0)), deg, x))
        attempt("bspline", lambda: bs.surface_design_matrix(x, x[::-1], t, t, deg, deg, 1, 1))
        attempt("bspline",
                lambda: bs.BSplineSurface(t, t, rng.normal(size=(max(len(t) - deg - 1, 0),) * 2 + (3,)), deg, deg)(x, x))
        attempt("bspline", lambda: bs.insert_knot(t, rng.normal(size=max(len(t) - deg - 1, 0)), deg, float(rng.normal())))

    # Damaged checkpoints (and the intact one first).
    attempt("checkpoint intact", lambda: lb.Evolver.load(path))
    for k in range(60):
        b = bytearray(raw[: int(rng.integers(len(raw) // 2, len(raw) + 1))])
        for _ in range(int(rng.integers(0, 4))):
            b[int(rng.integers(len(b)))] ^= int(rng.integers(1, 256))
        open(path, "wb").write(bytes(b))
        attempt("checkpoint damaged", lambda: lb.Evolver.load(path))
    print("FUZZ DONE", json.dumps(counts))
""")

#: Kinds of the fuzz loop whose inputs are meant to be accepted: their ``MIN_ACCEPTED`` entry and the
#: least number of such inputs (garbage arrays, flattened or noisy clouds and damaged checkpoints may
#: all be refused).
FUZZ_ACCEPTED = {
    "geometry cloud": ("fuzz geometry", 50),
    "evolver clean": ("fuzz evolver", 3),
    "bspline": ("fuzz bspline", 300),
    "checkpoint intact": ("fuzz checkpoint intact", 1),
}


def run_fuzz(n: int, prelude: str = "") -> dict[str, dict[str, int]]:
    """Run the fuzz loop in a subprocess: assert no panic and a clean exit, return its counts."""
    tests = os.path.dirname(__file__)
    env = {**os.environ, "RUST_BACKTRACE": "1"}
    code = FUZZ.format(tests=tests, n=n, prelude=prelude)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240, env=env)
    out = res.stdout + res.stderr
    assert "PanicException" not in out and "panicked" not in out, out[-3000:]
    assert res.returncode == 0, out[-3000:]
    done = [line for line in res.stdout.splitlines() if line.startswith("FUZZ DONE ")]
    assert done, out[-3000:]
    return json.loads(done[-1].removeprefix("FUZZ DONE "))


def check_fuzz_accepted(counts: dict[str, dict[str, int]]) -> None:
    for kind, (bound, at_least) in FUZZ_ACCEPTED.items():
        c = counts.get(kind, {"ok": 0, "refused": 0})
        accepted_share([True] * c["ok"] + [False] * c["refused"], bound, at_least=at_least)


def test_fuzz_run_has_zero_panics():
    # Measured (n = 120): estimate_geometry takes 50 of the 103 unflattened clouds with random patch
    # options, the Evolver 3 of the 5 clean ones (and 18 of 115 others), the spline calls 131 of 600;
    # the intact checkpoint loads, none of the 60 damaged ones does.
    counts = run_fuzz(120)
    check_fuzz_accepted(counts)


# ---------------------------------------------------------------------- the counts are not vacuous
def _refuse(*args, **kwargs):
    raise ValueError("refused (test double)")


class _RefusingEvolver:
    def __init__(self, *args, **kwargs):
        _refuse()

    load = staticmethod(_refuse)


#: Prelude of the fuzz loop (after its checkpoint is written) that makes the library refuse everything.
REFUSE_EVERYTHING = """
from test_fuzz_robustness import _refuse, _RefusingEvolver
lb.estimate_geometry = _refuse
lb.Evolver = _RefusingEvolver
for _name in ("basis", "evaluate", "surface_design_matrix", "BSplineSurface", "insert_knot"):
    setattr(bs, _name, _refuse)
"""


def test_a_library_that_refuses_everything_fails_the_fuzz_tests(monkeypatch):
    """The contract alone (a result or ValueError/NumericalError) holds for a library that refuses
    every input; the acceptance counts of the three fuzz tests must not."""
    counts = run_fuzz(4, prelude=REFUSE_EVERYTHING)
    for kind in FUZZ_ACCEPTED:
        assert counts[kind]["ok"] == 0, (kind, counts[kind])
    with pytest.raises(AssertionError, match="valid inputs"):
        check_fuzz_accepted(counts)
    monkeypatch.setattr(lb, "estimate_geometry", _refuse)
    monkeypatch.setattr(lb, "Evolver", _RefusingEvolver)
    with pytest.raises(AssertionError, match="geometry: 0 of 40 valid inputs accepted"):
        test_fuzzed_clouds_into_estimate_geometry()
    with pytest.raises(AssertionError, match=r"evolver: 0 of \d+ valid inputs accepted"):
        test_fuzzed_clouds_into_short_evolver_runs()
