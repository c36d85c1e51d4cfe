"""The ``lbspline`` command and its TOML experiment files.

Config validation and the missing-optional-dependency path need nothing but the package. The run and
geometry pipelines are exercised twice: against a stand-in library written here from the public contract
in docs/architecture.md, Conventions (an exactly shrinking sphere), so the plumbing is tested on its own,
and against the real ``estimate_geometry``/``Evolver``.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import types
from pathlib import Path

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import cli, config, io

GOOD = """\
[input]
shape = "sphere"
n = 300

[flow]
name = "mcf"

[time]
dt = 1e-3
end = 0.01
every = 0.005

[output]
folder = "out"
fields = ["normals", "mean_curvature"]
plots = false
"""


def _write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------------------ config validation


def _replace(section: str, line: str) -> str:
    """GOOD with ``line`` appended to ``[section]`` (or replacing the key it sets)."""
    key = line.split("=")[0].strip()
    out, current = [], None
    for row in GOOD.splitlines():
        if row.startswith("["):
            if current == section:
                out.append(line)
            current = row.strip("[]")
        if current == section and row.split("=")[0].strip() == key:
            continue
        out.append(row)
    if current == section:
        out.append(line)
    return "\n".join(out) + "\n"


BAD_CONFIGS = [
    (_replace("time", "dt = -1"), "[time] dt must be a positive number, got -1"),
    (_replace("time", 'dt = "small"'), '[time] dt must be a positive number, got "small"'),
    (_replace("time", "dt = true"), "[time] dt must be a positive number, got true"),
    (_replace("time", "dt = nan"), "[time] dt must be a positive number, got nan"),
    (_replace("time", "end = 0"), "[time] end must be a positive number, got 0"),
    (_replace("time", "dt = 0.5"), "[time] dt must not exceed end = 0.01, got 0.5"),
    (_replace("time", "every = 1e-4"), "[time] every must be at least dt = 0.001, got 0.0001"),
    (_replace("time", "stepz = 3"), "[time] unknown key 'stepz'; expected one of dt, end, every"),
    (GOOD.replace("dt = 1e-3\n", ""), "[time] dt is required (a positive number)"),
    (_replace("input", 'shape = "cube"'), '[input] shape must be one of "sphere", "ellipsoid", "torus", got "cube"'),
    (_replace("input", "n = 2.5"), "[input] n must be an integer >= 20, got 2.5"),
    (_replace("input", "n = 3"), "[input] n must be an integer >= 20, got 3"),
    (_replace("input", "R = 2.0"), '[input] R is not a parameter of shape "sphere"; expected one of n, radius'),
    (_replace("input", "radius = -2"), "[input] radius must be a positive number, got -2"),
    (_replace("input", 'file = "a.ply"'), "[input] needs exactly one of file"),
    (GOOD.replace('shape = "sphere"\nn = 300', 'file = "cloud.stl"'), "[input] file must end in one of .ply"),
    (GOOD.replace('shape = "sphere"\nn = 300', 'file = "cloud.ply"\nn = 4'), "[input] n applies to a built-in shape"),
    (
        GOOD.replace('shape = "sphere"', 'shape = "torus"\nR = 1.0\nr = 1.5'),
        "[input] r must be smaller than R for a torus",
    ),
    (_replace("flow", 'name = "willmore"'), '[flow] name must be one of "mcf", "coupled", got "willmore"'),
    (_replace("flow", "scale = 0"), "[flow] scale must be a positive number, got 0"),
    (_replace("flow", "delta = 0.4"), '[flow] delta is not a parameter of flow "mcf"; expected one of scale'),
    (
        GOOD.replace('name = "mcf"', 'name = "coupled"\nu = { kind = "wave" }'),
        '[flow.u] kind must be one of "constant", "harmonic", "azimuthal", got "wave"',
    ),
    (
        GOOD.replace('name = "mcf"', 'name = "coupled"\nu = { kind = "harmonic", l = -1 }'),
        "[flow.u] l must be an integer >= 0 and <= 32, got -1",
    ),
    (GOOD.replace('name = "mcf"', 'name = "coupled"\nu = "x"'), '[flow.u] must be a table, got "x"'),
    (
        GOOD.replace('name = "mcf"', 'name = "coupled"\nepsilon = -0.1'),
        "[flow] epsilon must be a non-negative number, got -0.1",
    ),
    (
        _replace("output", 'fields = ["normals", "curl"]'),
        '[output] fields: unknown field "curl"; expected any of normals',
    ),
    (_replace("output", 'fields = "normals"'), '[output] fields must be an array of strings, got "normals"'),
    (_replace("output", 'fields = ["u"]'), '[output] fields: "u" exists only for flow "coupled"'),
    (_replace("output", "plots = 1"), "[output] plots must be true or false, got 1"),
    (_replace("output", "folder = 3"), "[output] folder must be a string, got 3"),
    (_replace("output", "checkpoint_every = -1"), "[output] checkpoint_every must be an integer >= 0, got -1"),
    (GOOD + "\n[geometry]\ndegree = 0\n", "[geometry] degree must be an integer >= 1 and <= 7, got 0"),
    (GOOD + "\n[geometry]\nknots = 3\n", "[geometry] unknown key 'knots'; expected one of degree, core_size, overlap"),
    (
        GOOD + "\n[solver]\ntol = 1\n",
        "unknown section [solver]; expected any of [input], [geometry], [flow], [time], [output]",
    ),
    (GOOD.replace("[time]", "[timing]"), "unknown section [timing]"),
    ('time = 3\n[input]\nshape = "sphere"\n', "[time] must be a table, got 3"),
    ('[input]\nshape = "sphere"\n', "[time] section is missing"),
    ("[input\nshape = 1", "exp.toml is not valid TOML"),
]


@pytest.mark.parametrize("text,message", BAD_CONFIGS, ids=[m[:50] for _, m in BAD_CONFIGS])
def test_bad_config_names_the_key(tmp_path: Path, capsys, text: str, message: str) -> None:
    code, out, err = _run(["run", str(_write(tmp_path, text))], capsys)
    assert code == cli.EXIT_USAGE == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("config error: " + message), lines[0]


def test_missing_config_file(tmp_path: Path, capsys) -> None:
    code, _, err = _run(["run", str(tmp_path / "nope.toml")], capsys)
    assert code == 2 and err.startswith("config error: cannot read") and "nope.toml" in err


def test_good_config_parses(tmp_path: Path) -> None:
    path = _write(
        tmp_path, GOOD.replace('name = "mcf"', 'name = "mcf"\nscale = 0.5') + "\n[geometry]\ncore_size = 30\n"
    )
    cfg = config.load_config(path)
    assert cfg.input.shape == "sphere" and cfg.input.n == 300 and cfg.input.params == {"radius": 1.0}
    assert cfg.flow.scale == 0.5 and cfg.time.n_steps == 10 and cfg.time.every == 0.005
    assert cfg.output.folder == tmp_path / "out"  # relative to the config file
    assert cfg.geometry.kwargs() == {"core_size": 30}


@pytest.mark.parametrize("name", sorted(cli.DEMOS))
def test_demo_presets_are_valid_configs(name: str, capsys) -> None:
    assert cli.main(["demo", name, "--print-config"]) == 0
    text = capsys.readouterr().out
    cfg = config.parse_config(config.tomllib.loads(text))
    assert cfg.time.dt == 1e-3
    assert cfg.input.n == (2842 if name == "ellipsoid" else 4890)


def test_demo_ellipsoid_uses_the_speed_that_fits_the_figure() -> None:
    cfg = config.parse_config(config.tomllib.loads(cli.DEMOS["ellipsoid"]))
    assert (cfg.input.params, cfg.flow.scale, cfg.time.end) == ({"a": 2.0, "b": 1.0, "c": 1.5}, 0.5, 0.8)


# ------------------------------------------------------------------------------------ help, usage


def test_help(capsys) -> None:
    code, out, _ = _run(["--help"], capsys)
    assert code == 0
    assert "usage: lbspline" in out and "{demo,run,geometry}" in out and "H = (k1 + k2)/2" in out
    for sub in ("demo", "run", "geometry"):
        code, out, _ = _run([sub, "--help"], capsys)
        assert code == 0 and f"usage: lbspline {sub}" in out


def test_usage_errors(capsys) -> None:
    assert _run([], capsys)[0] == 2
    code, _, err = _run(["demo", "cube"], capsys)
    assert code == 2 and "invalid choice: 'cube'" in err
    code, _, err = _run(["geometry", "in.ply"], capsys)
    assert code == 2 and "-o/--output" in err


def test_module_entry_point() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "lbspline_rs.cli", "--version"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and done.stdout.startswith("lbspline_rs ")


# ------------------------------------------------------------------------ optional dependencies


def test_missing_optional_dependency(tmp_path: Path, capsys, monkeypatch) -> None:
    _FakeLibrary().install(monkeypatch)
    src = io.write_ply(tmp_path / "in.ply", np.eye(3))
    monkeypatch.setitem(sys.modules, "plyfile", None)  # as if plyfile were not installed
    code, _, err = _run(["geometry", str(src), "-o", str(tmp_path / "o.npz")], capsys)
    assert code == 3 and "reading .ply files needs plyfile" in err and "Traceback" not in err


def test_geometry_bad_input_file(tmp_path: Path, capsys, monkeypatch) -> None:
    _FakeLibrary().install(monkeypatch)
    code, _, err = _run(["geometry", str(tmp_path / "in.stl"), "-o", str(tmp_path / "o.ply")], capsys)
    assert code == 2 and err.startswith("lbspline: error: path: unknown file extension '.stl'")


def test_geometry_refuses_an_e57_output_before_the_fit(tmp_path: Path, capsys, monkeypatch) -> None:
    # E57 is read only: the command says so at once instead of fitting and then failing to write.
    _FakeLibrary().install(monkeypatch)
    src = io.write_points(tmp_path / "in.xyz", np.eye(3))
    code, _, err = _run(["geometry", str(src), "-o", str(tmp_path / "o.e57")], capsys)
    assert code == 2 and err.startswith("lbspline: error: output: unknown file extension '.e57'")
    assert not (tmp_path / "o.e57").exists()


# ------------------------------------------------------------------- pipeline with a stand-in library


class _FakeLibrary:
    """The public contract of docs/architecture.md, Conventions, implemented exactly for spheres (radial motion)."""

    def __init__(self) -> None:
        def fib(n: int) -> np.ndarray:
            i = np.arange(n) + 0.5
            z = 1 - 2 * i / n
            phi = np.pi * (1 + 5**0.5) * i
            rho = np.sqrt(1 - z * z)
            return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])

        self.shapes = types.SimpleNamespace(
            sphere=lambda n: types.SimpleNamespace(points=fib(n)),
            ellipsoid=lambda n, a, b, c: types.SimpleNamespace(points=fib(n) * [a, b, c]),
            torus=lambda n, R, r: types.SimpleNamespace(points=fib(n)),
        )
        self.flows = types.SimpleNamespace(
            MeanCurvatureFlow=lambda scale: ("mcf", scale),
            CoupledFlow=lambda epsilon, delta, u: ("coupled", epsilon, delta, u),
        )
        lib = self

        class Evolver:
            def __init__(self, points, dt, velocity, **options):
                lib.last = self
                self.points, self.dt, self.velocity, self.options = np.array(points), dt, velocity, options
                self.time, self.progress = 0.0, None

            @property
            def normals(self):
                return self.points / np.linalg.norm(self.points, axis=1, keepdims=True)

            @property
            def mean_curvature(self):
                return 1.0 / np.linalg.norm(self.points, axis=1)

            gaussian_curvature = property(lambda self: self.mean_curvature**2)

            def speed(self):
                if self.velocity == "mcf":
                    return -2.0 * self.mean_curvature
                if self.velocity[0] == "mcf":
                    return -2.0 * self.velocity[1] * self.mean_curvature
                _, eps, delta, u = self.velocity
                return -2 * eps * self.mean_curvature + delta * u(
                    self.points, self.time
                )  # u(points, t) as flows.CoupledFlow

            def step(self):
                self.points = self.points + self.dt * self.speed()[:, None] * self.normals
                self.time += self.dt

            def run(self, until, callback=None, progress=False, checkpoint=None, checkpoint_every=None):
                self.progress, self.checkpoint = progress, (checkpoint, checkpoint_every)
                while self.time < until - 0.5 * self.dt:
                    self.step()
                    if callback is not None:
                        callback(self)

        self.Evolver = Evolver

        def estimate_geometry(points, **options):
            lib.geometry_options = options
            r = np.linalg.norm(points, axis=1)
            k = np.column_stack([1 / r, 1 / r])
            return types.SimpleNamespace(
                normals=points / r[:, None], mean_curvature=1 / r, gaussian_curvature=1 / r**2, principal_curvatures=k
            )

        self.estimate_geometry = estimate_geometry

    def install(self, monkeypatch) -> None:
        for name in ("shapes", "flows", "Evolver", "estimate_geometry"):
            monkeypatch.setattr(lb, name, getattr(self, name), raising=False)


def _read_series(folder: Path) -> list[tuple[float, Path]]:
    import xml.etree.ElementTree as ET

    root = ET.parse(folder / "cloud.pvd").getroot()
    return [(float(d.get("timestep")), folder / d.get("file")) for d in root.iter("DataSet")]


def test_run_pipeline_with_stand_in(tmp_path: Path, capsys, monkeypatch) -> None:
    fake = _FakeLibrary()
    fake.install(monkeypatch)
    text = GOOD.replace("plots = false", "plots = true") + "\n[geometry]\ncore_size = 25\n"
    code, out, err = _run(["run", str(_write(tmp_path, text)), "--no-progress"], capsys)
    assert code == 0, err
    assert fake.last.options == {"core_size": 25} and fake.last.progress is False and fake.last.dt == 1e-3
    # radius table at the output times, compared with sqrt(1 - 4t) by the command itself
    rows = [r for r in (line.split() for line in out.splitlines()) if len(r) == 4 and r[0].replace(".", "").isdigit()]
    times = [float(r[0]) for r in rows]
    assert times == pytest.approx([0.0, 0.005, 0.01])
    for t, r, exact, _ in ((float(a), float(b), float(c), d) for a, b, c, d in rows):
        assert exact == pytest.approx(np.sqrt(1 - 4 * t), abs=1e-6)
        assert r == pytest.approx(exact, rel=1e-4)  # forward Euler on the exact speed
    # the time series: every step's own coordinates, read back independently of the writer
    steps = _read_series(tmp_path / "out")
    assert [t for t, _ in steps] == pytest.approx([0.0, 0.005, 0.01])
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    radii = []
    for _, path in steps:
        reader = vtk.vtkXMLPolyDataReader()
        reader.SetFileName(str(path))
        reader.Update()
        poly = reader.GetOutput()
        x = vtk_to_numpy(poly.GetPoints().GetData())
        h = vtk_to_numpy(poly.GetPointData().GetArray("mean_curvature"))
        np.testing.assert_allclose(h, 1 / np.linalg.norm(x, axis=1), rtol=1e-12)
        radii.append(np.linalg.norm(x, axis=1).mean())
    assert radii[0] > radii[1] > radii[2]
    assert (tmp_path / "out" / "radius.png").stat().st_size > 5000
    assert (tmp_path / "out" / "snapshots.png").stat().st_size > 5000


def test_coupled_run_writes_u(tmp_path: Path, capsys, monkeypatch) -> None:
    _FakeLibrary().install(monkeypatch)
    text = GOOD.replace(
        'name = "mcf"', 'name = "coupled"\nu = { kind = "harmonic", l = 2, offset = 1.0, amplitude = 0.5 }'
    )
    text = text.replace('fields = ["normals", "mean_curvature"]', 'fields = ["u"]')
    code, _, err = _run(["run", str(_write(tmp_path, text)), "--no-progress"], capsys)
    assert code == 0, err
    from test_io import _read_vtp_independently

    t, path = _read_series(tmp_path / "out")[-1]
    data = _read_vtp_independently(path)
    assert "Normals" not in data and "mean_curvature" not in data
    x = data["Points"] - data["Points"].mean(axis=0)  # u is defined about the cloud's centroid
    expected = 1.0 + 0.5 * np.real((x[:, 0] + 1j * x[:, 1]) ** 2) / np.linalg.norm(x, axis=1) ** 2
    np.testing.assert_allclose(data["u"], expected, rtol=1e-12)
    assert t == pytest.approx(0.01)


def test_geometry_pipeline_with_stand_in(tmp_path: Path, capsys, monkeypatch) -> None:
    plyfile = pytest.importorskip("plyfile")
    fake = _FakeLibrary()
    fake.install(monkeypatch)
    rng = np.random.default_rng(2)
    x = rng.normal(size=(200, 3))
    x *= (1.5 / np.linalg.norm(x, axis=1))[:, None]
    src = io.write_ply(tmp_path / "in.ply", x)
    code, out, err = _run(
        ["geometry", str(src), "-o", str(tmp_path / "out.ply"), "--degree", "3", "--core-size", "20"], capsys
    )
    assert code == 0, err
    assert fake.geometry_options == {"degree": 3, "core_size": 20}
    assert "200 points" in out
    v = plyfile.PlyData.read(str(tmp_path / "out.ply"))["vertex"].data
    np.testing.assert_array_equal(np.column_stack([v["x"], v["y"], v["z"]]), x)
    np.testing.assert_allclose(v["mean_curvature"], 1 / 1.5, rtol=1e-14)
    np.testing.assert_allclose(np.column_stack([v["nx"], v["ny"], v["nz"]]), x / 1.5, rtol=1e-14)
    assert {"gaussian_curvature", "k1", "k2"} <= set(v.dtype.names)


# --------------------------------------------------------------------- the real library, when built


needs_evolver = pytest.mark.skipif(
    not hasattr(lb, "Evolver") or not hasattr(lb, "shapes"),
    reason="lbspline_rs.Evolver / shapes are not in this build yet",
)
needs_geometry = pytest.mark.skipif(
    not hasattr(lb, "estimate_geometry"), reason="estimate_geometry is not in this build yet"
)


@needs_evolver
def test_real_sphere_run(tmp_path: Path, capsys) -> None:
    text = GOOD.replace("n = 300", "n = 948").replace("plots = false", "plots = false\ncheckpoint_every = 4")
    code, out, err = _run(["run", str(_write(tmp_path, text)), "--no-progress"], capsys)
    assert code == 0, err
    last = [line.split() for line in out.splitlines() if line.startswith("  0.0100")][-1]
    assert float(last[3]) < 1e-3  # relative radius error at t = 0.01
    # The periodic checkpoint holds the final state and resumes.
    back = lb.Evolver.load(tmp_path / "out" / "checkpoint.npz")
    assert back.step_count == 10 and back.n_points == 948
    back.step(1)


@needs_geometry
def test_real_geometry(tmp_path: Path, capsys) -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(2000, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    src = io.write_points(tmp_path / "s.xyz", x)
    code, _, err = _run(["geometry", str(src), "-o", str(tmp_path / "s.ply")], capsys)
    assert code == 0, err
    _, fields = io.read_points(tmp_path / "s.ply")
    assert np.median(np.abs(fields["mean_curvature"] - 1)) < 0.05
    assert np.median((fields["normals"] * x).sum(1)) > 0.99


def test_a_diverging_run_exits_1_with_one_line(tmp_path, capsys, monkeypatch):
    """A NumericalError from the core becomes one line on stderr and exit code 1, not a traceback."""
    import lbspline_rs as lb
    from lbspline_rs import cli

    def boom(args):
        raise lb.NumericalError("step 3 (t = 0.003) failed: test")

    parser = cli.build_parser()
    args = parser.parse_args(["demo", "sphere"])
    monkeypatch.setattr(cli, "build_parser", lambda: _Fixed(parser, args, boom))
    assert cli.main(["demo", "sphere"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "NumericalError" in err[0] and "step 3" in err[0]


class _Fixed:
    def __init__(self, parser, args, func):
        self.parser, self.args, self.func = parser, args, func

    def parse_args(self, argv):
        self.args.func = self.func
        return self.args


@needs_evolver
def test_real_coupled_run(tmp_path: Path, capsys) -> None:
    """The coupled law through the real Evolver: u(points, t) is called with the stage's points."""
    text = GOOD.replace("n = 300", "n = 948").replace(
        'name = "mcf"',
        'name = "coupled"\nepsilon = 0.01\ndelta = 0.4\nu = { kind = "harmonic", l = 2, offset = 1.0, amplitude = 0.5 }',
    )
    code, out, err = _run(["run", str(_write(tmp_path, text)), "--no-progress"], capsys)
    assert code == 0, err
    back = lb.Evolver.load(
        tmp_path / "out" / "checkpoint.npz", velocity=lb.flows.CoupledFlow(0.01, 0.4, lambda x, t: 1.0 + 0 * x[:, 0])
    )
    # Growth where u is high: V = -2 eps H + delta u > 0 everywhere here, so the cloud expanded.
    assert np.linalg.norm(back.points, axis=1).mean() > 1.0
