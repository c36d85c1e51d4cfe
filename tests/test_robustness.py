"""Interrupted runs, exceptions from user code and divergence (issue 8).

A run interrupted by an exception in the run callback, by Ctrl-C (``KeyboardInterrupt`` raised from
a callback or from the velocity law) or by divergence leaves the last good state in memory and in
its checkpoint, and resuming from it reproduces the uninterrupted run bit for bit.
"""

from __future__ import annotations

import re

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import shapes

SPHERE = shapes.sphere(700).points
END = 12 * 5e-4  # 12 steps


def state(ev):
    return (
        ev.step_count,
        ev.time,
        ev.points.tobytes(),
        ev.mean_curvature.tobytes(),
        ev.normals.tobytes(),
        ev.patch_index.tobytes(),
        tuple(sorted(ev.stats.items())),
    )


def wavy(stage):
    """A callable law (MCF plus a smooth push) so the Python path is used."""
    return -2.0 * stage.mean_curvature + 0.2 * np.sin(3.0 * stage.positions[:, 2])


def make(velocity="mcf", **kw):
    return lb.Evolver(SPHERE, dt=5e-4, velocity=velocity, **{"integrator": "ssprk3", "density": "auto", **kw})


@pytest.fixture(scope="module")
def straight():
    """The uninterrupted runs, by law."""
    out = {}
    for name, law in (("mcf", "mcf"), ("wavy", wavy)):
        ev = make(law)
        ev.run(END)
        out[name] = state(ev)
    return out


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt()], ids=["RuntimeError", "KeyboardInterrupt"])
def test_exception_in_the_run_callback_then_resume_is_bit_exact(tmp_path, straight, exc):
    ev = make()
    ck = tmp_path / "ck.npz"

    def callback(e):
        if e.step_count == 5:
            raise exc

    with pytest.raises(type(exc)):
        ev.run(END, callback=callback, checkpoint=ck)
    assert ev.step_count == 5
    back = lb.Evolver.load(ck)
    assert state(back) == state(ev)
    back.run(END)
    assert state(back) == straight["mcf"]


@pytest.mark.parametrize("exc", [KeyboardInterrupt, ValueError], ids=["KeyboardInterrupt", "ValueError"])
def test_exception_in_the_velocity_law_propagates_unchanged_and_resume_is_bit_exact(tmp_path, straight, exc):
    """Ctrl-C during a step lands in the (Python) velocity law most of the time. It used to come
    out as a NumericalError; now the law's own exception propagates, the step is rolled back and
    the run's checkpoint holds the last good state."""
    calls = {"n": 0}

    def law(stage):
        calls["n"] += 1
        if calls["n"] == 3 * 7 + 2:  # second stage of the 8th SSP-RK3 step
            raise exc("stop here")
        return wavy(stage)

    ev = make(law)
    ck = tmp_path / "ck.npz"
    with pytest.raises(exc, match="stop here") as info:
        ev.run(END, checkpoint=ck)
    notes = getattr(info.value, "__notes__", None)
    if notes is not None:  # Python >= 3.11
        assert any("step 8" in n and "keeps the state" in n for n in notes), notes
    assert ev.step_count == 7
    ref = make(wavy)
    ref.step(7)
    assert state(ev) == state(ref)
    with pytest.raises(ValueError, match="velocity"):
        lb.Evolver.load(ck)  # a callable law must be passed again
    back = lb.Evolver.load(ck, velocity=wavy)
    assert state(back) == state(ev)
    back.run(END)
    assert state(back) == straight["wavy"]


def test_a_callback_returning_false_stops_and_the_checkpoint_continues_bit_exact(tmp_path, straight):
    ev = make()
    ck = tmp_path / "ck.npz"
    ev.run(END, callback=lambda e: e.step_count < 4, checkpoint=ck)
    assert ev.step_count == 4
    back = lb.Evolver.load(ck)
    back.run(END)
    assert state(back) == straight["mcf"]


def test_repeated_save_load_cycles_are_bit_exact(tmp_path, straight):
    ev = make()
    path = tmp_path / "cycle.npz"
    while ev.time < END - 0.5 * ev.dt:
        ev.step()
        ev.save(path)
        ev = lb.Evolver.load(path)
    assert state(ev) == straight["mcf"]


# --- divergence -----------------------------------------------------------------------------------

MESSAGE = re.compile(r"^step (\d+) \(t = ([0-9.]+)\) failed: (.+)\. The last good state is kept")
INDICATORS = (
    "the fit error",
    "is no longer finite",
    "the interpolation error is no longer finite",
    "the surface is degenerate",
    "non-finite",
)


@pytest.mark.parametrize(
    "kw",
    [
        # Far beyond the explicit limit, the fit error trips. Mean curvature flow as a user law: the
        # built-in "mcf" takes such steps semi-implicitly instead (tests/test_evolver_hard_starts.py).
        dict(dt=0.05, velocity=lambda s: -2.0 * s.mean_curvature),
        dict(dt=0.05, velocity=lambda s: -2.0 * s.mean_curvature, integrator="ssprk3"),
        dict(dt=1e-3, velocity=lambda s: np.full(s.positions.shape[0], 1e300)),  # overflow
        dict(dt=1e-3, velocity=lambda s: np.where(s.positions[:, 2] > 0.9, np.inf, 0.0)),  # non-finite speeds
        dict(dt=1e-3, velocity=lambda s: -2e3 * s.mean_curvature),  # blows up after a few steps
    ],
    ids=["mcf-law-euler", "mcf-law-ssprk3", "overflow", "inf-speeds", "stiff-law"],
)
def test_divergence_names_step_time_indicator_and_keeps_the_last_good_state(tmp_path, kw):
    ev = lb.Evolver(SPHERE, **{"stability": 0, **kw})
    snapshots = []
    with pytest.raises(lb.NumericalError) as info:
        for _ in range(100):
            snapshots.append(state(ev))
            ev.step()
    msg = str(info.value)
    m = MESSAGE.match(msg)
    assert m, msg
    step, time, why = int(m.group(1)), float(m.group(2)), m.group(3)
    assert any(i in why for i in INDICATORS), msg
    assert "dt" in msg
    # The last good state: the one before the failing step, readable and saveable.
    assert step == ev.step_count + 1 and time == pytest.approx(ev.time, abs=1e-6)
    assert state(ev) == snapshots[-1]
    for arr in (ev.points, ev.normals, ev.mean_curvature, ev.gaussian_curvature):
        assert np.isfinite(arr).all()
    ev.save(tmp_path / "last.npz")
    velocity = kw.get("velocity")
    back = lb.Evolver.load(tmp_path / "last.npz", velocity=None if velocity is None else velocity)
    assert state(back) == snapshots[-1]


def test_run_with_a_checkpoint_saves_the_last_good_state_on_divergence(tmp_path):
    ev = lb.Evolver(SPHERE, dt=0.05, stability=0)
    ck = tmp_path / "div.npz"
    with pytest.raises(lb.NumericalError):
        ev.run(10.0, checkpoint=ck)
    back = lb.Evolver.load(ck)
    assert state(back) == state(ev) and back.step_count >= 1
    assert np.isfinite(back.points).all() and np.isfinite(back.mean_curvature).all()


# --- noise (the study is benchmarks/bench_noise.py) --------------------------------------------------


@pytest.mark.parametrize(
    "kw", [dict(scale="fixed"), dict(degree=2, overlap=150, scale="fixed")], ids=["fine-fits", "degree2-overlap150"]
)
def test_least_squares_errors_grow_linearly_with_noise_without_flips(kw):
    """Least squares at one scale degrades gracefully: normal and H errors grow in proportion to the
    noise (a decade per decade, once above the noise-free error) and no normal flips, up to 1% of the
    radius. (The default ``scale="auto"`` widens the fits as the noise grows, so its errors grow
    less: tests/test_noise_scale.py.)"""
    base = shapes.sphere(2500).points
    rms = {}
    for sigma in (1e-4, 1e-3, 1e-2):
        pts = base + sigma * np.random.default_rng(1).normal(size=base.shape)
        truth = pts / np.linalg.norm(pts, axis=1)[:, None]
        geo = lb.estimate_geometry(pts, **kw)
        dots = np.einsum("ij,ij->i", geo.normals, truth)
        assert (dots > 0).all()  # no flipped normal
        ang = np.arccos(np.clip(dots, -1, 1))
        rms[sigma] = np.sqrt(np.mean(ang**2))
        assert ang.max() <= 8 * rms[sigma]  # no isolated blow-ups
        assert np.isfinite(geo.mean_curvature).all()
    for lo, hi in ((1e-4, 1e-3), (1e-3, 1e-2)):
        assert rms[hi] <= 12 * rms[lo], rms  # at most linear growth
        assert rms[hi] >= rms[lo], rms
    if "degree" not in kw:  # the fine fits are noise-dominated from 1e-4 on: close to linear
        assert rms[1e-2] >= 5 * rms[1e-3], rms
