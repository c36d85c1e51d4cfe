"""Smoke tests for the figures: each writes a PNG that decodes to a non-blank image of the right size."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")

from lbspline_rs import plotting  # noqa: E402


def _image(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    assert path.is_file() and path.stat().st_size > 5000
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300
    gray = img[..., :3].mean(axis=2)
    assert gray.std() > 0.02  # not blank
    assert (gray < 0.5).mean() > 0.002  # some dark ink: axes, text, points
    return img


def _ellipsoid(n: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    x = u * [2.0, 1.0, 1.5]
    g = x / np.array([4.0, 1.0, 2.25])
    h = np.linalg.norm(g, axis=1)
    H = (4.0 + 1.0 + 2.25 - (x * x).sum(1)) / (2 * 9.0 * h**3)
    return x, H


def test_plot_cloud(tmp_path: Path) -> None:
    x, H = _ellipsoid()
    path = plotting.plot_cloud(x, H, tmp_path / "cloud.png", title="ellipsoid (2, 1, 1.5): H", cmap="coolwarm")
    img = _image(path)
    assert abs(img.shape[1] / img.shape[0] - 6.4 / 5.4) < 0.05


def test_plot_cloud_constant_values_and_pdf(tmp_path: Path) -> None:
    u = np.random.default_rng(1).normal(size=(500, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert plotting.plot_cloud(u, np.ones(500), tmp_path / "c.pdf").read_bytes()[:4] == b"%PDF"


def test_plot_snapshots_shrinking(tmp_path: Path) -> None:
    x, H = _ellipsoid(800)
    snaps = [(t, x * s, H / s) for t, s in [(0.0, 1.0), (0.2, 0.8), (0.4, 0.55), (0.6, 0.3), (0.8, 0.1)]]
    img = _image(plotting.plot_snapshots(snaps, tmp_path / "snaps.png", title="shrinking ellipsoid"))
    assert img.shape[1] > img.shape[0]  # a row of panels (4 per row, then a second row)


def test_plot_radius_vs_exact(tmp_path: Path) -> None:
    t = np.linspace(0, 0.2, 11)
    exact = lambda s: np.sqrt(1 - 4 * s)  # noqa: E731
    r = exact(t) * (1 + 1e-4 * t)
    _image(plotting.plot_radius_vs_exact(t, r, exact, tmp_path / "radius.png"))


def test_plot_accuracy_study(tmp_path: Path) -> None:
    rows = []
    for shape, c in [("sphere", 1.0), ("ellipsoid", 3.0), ("torus", 10.0)]:
        for n in [1000, 2000, 4890, 10000, 20000]:
            h = n**-0.5
            rows += [
                {"shape": shape, "quantity": "normal angle (deg)", "n": n, "error": c * h**3},
                {"shape": shape, "quantity": "relative H", "n": n, "error": c * h**2},
            ]
    _image(plotting.plot_accuracy_study(rows, tmp_path / "acc.png", title="accuracy study"))


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda p: plotting.plot_cloud(np.zeros((5, 2)), np.zeros(5), p / "a.png"), r"points: expected an \(N, 3\)"),
        (lambda p: plotting.plot_cloud(np.zeros((5, 3)), np.zeros(4), p / "a.png"), r"values: expected 5 values"),
        (lambda p: plotting.plot_cloud(np.zeros((5, 3)), np.zeros(5), p / "a.gif"), r"path: unknown figure extension"),
        (lambda p: plotting.plot_snapshots([], p / "a.png"), r"snapshots: expected at least one"),
        (lambda p: plotting.plot_snapshots([(0.0, np.zeros((3, 3)))], p / "a.png"), r"snapshots\[0\]: expected \(time"),
        (
            lambda p: plotting.plot_radius_vs_exact([0, 1], [1], np.sqrt, p / "a.png"),
            r"radii: expected one radius per time",
        ),
        (lambda p: plotting.plot_accuracy_study([{"shape": "s", "n": 1}], p / "a.png"), r"rows\[0\]: missing key"),
    ],
)
def test_bad_input(tmp_path: Path, call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call(tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_pyplot_state_untouched(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    plotting.plot_cloud(np.eye(3), np.arange(3.0), tmp_path / "x.png")
    assert plt.get_fignums() == before


class _FakePolyData:
    """Stands in for pyvista.PolyData: records the points and the point arrays it is given."""

    def __init__(self, points):
        self.points = np.asarray(points)

        class _Data(dict):
            active_normals_name = None

        self.point_data = _Data()


def test_pyvista_hand_off_carries_points_normals_curvatures_and_fields(monkeypatch):
    import sys
    import types

    import lbspline_rs as lb

    monkeypatch.setitem(sys.modules, "pyvista", types.SimpleNamespace(PolyData=_FakePolyData))
    ev = lb.Evolver(lb.shapes.sphere(600).points, dt=1e-3, density=None)
    ev.fields["u"] = np.arange(ev.n_points, dtype=float)
    cloud = ev.to_pyvista()
    np.testing.assert_array_equal(cloud.points, ev.points)
    assert cloud.point_data.active_normals_name == "normals"
    np.testing.assert_array_equal(cloud.point_data["normals"], ev.normals)
    np.testing.assert_array_equal(cloud.point_data["mean_curvature"], ev.mean_curvature)
    np.testing.assert_array_equal(cloud.point_data["u"], ev.fields["u"])
    pts = lb.shapes.sphere(500).points
    geo = lb.estimate_geometry(pts)
    cloud = geo.to_pyvista(pts)
    np.testing.assert_array_equal(cloud.point_data["principal_curvatures"], geo.principal_curvatures)
    with pytest.raises(ValueError, match="mean_curvature"):
        lb.plotting.to_pyvista(pts, mean_curvature=np.ones(3))
