"""Determinism (issue 8): bit-identical results across repeated runs and across thread counts.

``estimate_geometry`` runs on rayon's global pool, whose size is fixed per process by
``RAYON_NUM_THREADS``, so its thread counts are compared across subprocesses; the Evolver has a
private pool per instance (``n_threads``).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import textwrap

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import shapes

FIELDS = ("normals", "mean_curvature", "gaussian_curvature", "principal_curvatures", "principal_directions")


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + repr(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def noisy_torus(n=2500, seed=3):
    s = shapes.torus(n, 1.0, 0.35)
    rng = np.random.default_rng(seed)
    return s.points + 1e-3 * rng.normal(size=s.points.shape)


def geometry_digest(points, **kw):
    g = lb.estimate_geometry(points, **kw)
    q = g.quality
    return digest(*(getattr(g, f) for f in FIELDS), q.patch_index, q.condition_number, q.residual, q.refinements)


SCRIPT = textwrap.dedent("""
    import hashlib, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_determinism import geometry_digest, noisy_torus
    for kw in ({{}}, {{"mode": "auto"}}, {{"evaluate": "point", "weights": "gaussian"}}):
        print(geometry_digest(noisy_torus(), **kw))
""")


def test_estimate_geometry_is_bitwise_identical_for_1_2_4_threads():
    tests = os.path.dirname(__file__)
    out = {}
    for threads in (1, 2, 4):
        env = {**os.environ, "RAYON_NUM_THREADS": str(threads)}
        res = subprocess.run(
            [sys.executable, "-c", SCRIPT.format(tests=tests)], env=env, capture_output=True, text=True, timeout=300
        )
        assert res.returncode == 0, res.stderr
        out[threads] = res.stdout.split()
    assert len(out[1]) == 3
    assert out[1] == out[2] == out[4]
    # ... and equal to this process (default pool size).
    assert out[1][0] == geometry_digest(noisy_torus())


def test_estimate_geometry_repeated_runs_are_identical():
    pts = noisy_torus()
    first = geometry_digest(pts)
    assert all(geometry_digest(pts) == first for _ in range(3))
    # The input is not modified.
    assert digest(pts) == digest(noisy_torus())


def evolver_digest(ev):
    return digest(
        ev.points,
        ev.normals,
        ev.mean_curvature,
        ev.gaussian_curvature,
        ev.principal_curvatures,
        ev.patch_index,
        np.array(sorted(ev.stats.items()), dtype=object).astype(str).astype("S"),
    )


SPHERE = shapes.sphere(800).points


def bumpy_speed(stage):
    """A callable law: MCF plus a position-dependent push (exercises the Python path)."""
    return -2.0 * stage.mean_curvature + 0.3 * stage.positions[:, 0] * stage.positions[:, 1]


@pytest.mark.parametrize(
    "kw",
    [
        dict(),
        dict(integrator="ssprk3", solver="gauss-seidel", gs_max_iter=20),
        dict(velocity=bumpy_speed, density="auto"),
        dict(refit="always"),
    ],
    ids=["mcf-euler", "ssprk3-gauss-seidel", "callable-density", "refit-always"],
)
def test_evolver_is_bitwise_identical_for_1_2_4_threads_and_repeats(kw):
    steps = 2 if kw.get("refit") or kw.get("solver") else 5
    digests = []
    for threads in (1, 2, 4, 2):  # the repeat of 2 threads checks repeated runs
        ev = lb.Evolver(SPHERE, dt=5e-4, n_threads=threads, **kw)
        ev.step(steps)
        digests.append(evolver_digest(ev))
    assert len(set(digests)) == 1, digests


def test_evolver_default_pool_matches_explicit_threads():
    a = lb.Evolver(SPHERE, dt=5e-4)
    b = lb.Evolver(SPHERE, dt=5e-4, n_threads=3)
    a.step(5)
    b.step(5)
    assert evolver_digest(a) == evolver_digest(b)
