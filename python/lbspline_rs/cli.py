"""The ``lbspline`` command: demos of the paper's experiments, TOML-driven runs, and cloud geometry.

::

    lbspline demo sphere|ellipsoid|torus|tumor [-o OUT] [--print-config]
    lbspline run experiment.toml
    lbspline geometry in.ply -o out.ply
    lbspline geometry big.laz -o out.laz --workers N   (or --scheduler ADDRESS: tiles on Dask)
    lbspline geometry big.laz -o out.zarr --workers N  (or out.parquet: a column store)

Exit codes: 0 success, 1 a failure while running, 2 a usage, input-file or config error (one line on
stderr naming the problem), 3 an optional dependency is not installed, 130 interrupted (Ctrl-C).

The commands call the public API (``lbspline_rs.estimate_geometry``, ``lbspline_rs.Evolver``,
``lbspline_rs.shapes``, ``lbspline_rs.flows``) at call time, so this module imports without them.
"""

from __future__ import annotations

import argparse
import math
import sys
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from .config import Config, ConfigError, FieldConfig, load_config, parse_config

__all__ = ["main", "build_parser", "DEMOS", "EXIT_OK", "EXIT_FAILURE", "EXIT_USAGE", "EXIT_UNAVAILABLE"]

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_UNAVAILABLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

# The paper's settings (section 4). Where the paper leaves a value open the preset says so.
DEMOS: dict[str, str] = {
    "sphere": """\
# Unit sphere under mean curvature flow (paper section 4.1, example 1): N = 4890, dt = 1e-3.
# Exact radius r(t) = sqrt(1 - 4 t) with normal speed -(k1 + k2) = -2H.
[input]
shape = "sphere"
n = 4890

[flow]
name = "mcf"
scale = 1.0

[time]
dt = 1e-3
end = 0.2
every = 0.05

[output]
folder = "sphere_mcf"
fields = ["normals", "mean_curvature"]
""",
    "ellipsoid": """\
# Ellipsoid (2, 1, 1.5) under mean curvature flow (paper section 4.1, example 2): N = 2842, dt = 1e-3,
# snapshots at t = 0, 0.2, ..., 0.8. The paper's figure needs the speed -H = -(k1 + k2)/2 (scale 0.5):
# with the sphere-exact speed -(k1 + k2) this ellipsoid is gone at t = 0.504.
[input]
shape = "ellipsoid"
n = 2842
a = 2.0
b = 1.0
c = 1.5

[flow]
name = "mcf"
scale = 0.5

[time]
dt = 1e-3
end = 0.8
every = 0.2

[output]
folder = "ellipsoid_mcf"
fields = ["normals", "mean_curvature"]
""",
    "torus": """\
# Torus (R = 1, r = 0.3) with a curvature- and field-driven law V = -epsilon (k1 + k2) + delta u
# (paper section 4.2), snapshots at t = 0, 0.25, 0.5. The paper gives neither epsilon, delta nor u;
# this preset uses the tumour values (epsilon = 0.01, delta = 0.4), N = 4890, dt = 1e-3, and a field
# with strong initial gradients that decay in time, u = cos(3 phi) exp(-2 t).
[input]
shape = "torus"
n = 4890
R = 1.0
r = 0.3

[flow]
name = "coupled"
epsilon = 0.01
delta = 0.4
u = { kind = "azimuthal", l = 3, offset = 0.0, amplitude = 1.0, decay = 2.0 }

[time]
dt = 1e-3
end = 0.5
every = 0.25

[output]
folder = "torus_coupled"
fields = ["normals", "mean_curvature", "u"]
""",
    "tumor": """\
# Tumour-growth interface (paper section 4.3): V = -epsilon (k1 + k2) + delta u with epsilon = 0.01,
# delta = 0.4, N = 4890, dt = 1e-3. The paper prescribes u without giving it; this preset starts from
# the unit sphere with a growth factor u = 1 + 0.5 Re((x + i y)^3) / |x|^3 and runs to t = 1.
[input]
shape = "sphere"
n = 4890

[flow]
name = "coupled"
epsilon = 0.01
delta = 0.4
u = { kind = "harmonic", l = 3, offset = 1.0, amplitude = 0.5 }

[time]
dt = 1e-3
end = 1.0
every = 0.25

[output]
folder = "tumor_growth"
fields = ["normals", "mean_curvature", "u"]
""",
}


# ------------------------------------------------------------------------------------ the library


def _library() -> Any:
    import lbspline_rs

    return lbspline_rs


def field_values(spec: FieldConfig, points: np.ndarray, t: float) -> np.ndarray:
    """Evaluate a prescribed field ``u(x, t)`` of the config at ``points``.

    Parameters
    ----------
    spec : FieldConfig
        The ``[flow] u`` description.
    points : (N, 3) ndarray
        Where to evaluate.
    t : float
        Time.

    Returns
    -------
    (N,) ndarray
        ``(offset + amplitude * g(x)) * exp(-decay * t)``.
    """
    if spec.kind == "constant":
        g = np.zeros(len(points))
    else:
        centred = points - points.mean(axis=0)
        z = centred[:, 0] + 1j * centred[:, 1]
        if spec.kind == "harmonic":
            g = np.real(z**spec.l) / np.maximum(np.linalg.norm(centred, axis=1), 1e-300) ** spec.l
        else:  # azimuthal
            g = np.cos(spec.l * np.angle(z))
    return (spec.offset + spec.amplitude * g) * math.exp(-spec.decay * t)


def _initial_points(cfg: Config, lb: Any) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    if cfg.input.file is not None:
        from .io import read_points

        return read_points(cfg.input.file)
    shapes = lb.shapes
    p = dict(cfg.input.params)
    if cfg.input.shape == "sphere":
        return np.asarray(shapes.sphere(cfg.input.n).points, dtype=np.float64) * p["radius"], {}
    if cfg.input.shape == "ellipsoid":
        return np.asarray(shapes.ellipsoid(cfg.input.n, p["a"], p["b"], p["c"]).points, dtype=np.float64), {}
    return np.asarray(shapes.torus(cfg.input.n, p["R"], p["r"]).points, dtype=np.float64), {}


def _velocity(cfg: Config, lb: Any) -> Any:
    """The ``velocity=`` argument of ``Evolver`` for the configured flow."""
    flow = cfg.flow
    if flow.name == "mcf" and flow.scale == 1.0:
        return "mcf"
    flows = lb.flows
    if flow.name == "mcf":
        return flows.MeanCurvatureFlow(scale=flow.scale)
    coupled = flows.CoupledFlow
    return coupled(epsilon=flow.epsilon, delta=flow.delta, u=lambda x, t: field_values(flow.u, x, t))


# ------------------------------------------------------------------------------------ recording


@dataclass
class _Recorder:
    """Collects radii every step, and fields, series steps and snapshots at the output times."""

    cfg: Config
    series: Any = None
    times: list[float] = field(default_factory=list)
    radii: list[float] = field(default_factory=list)
    snapshots: list[tuple[float, np.ndarray, np.ndarray]] = field(default_factory=list)
    next_output: float = 0.0

    def fields_of(self, ev: Any) -> tuple[np.ndarray | None, dict[str, np.ndarray]]:
        out: dict[str, np.ndarray] = {}
        normals = None
        for name in self.cfg.output.fields:
            if name == "normals":
                normals = np.asarray(ev.normals)
            elif name == "u":
                out["u"] = field_values(self.cfg.flow.u, np.asarray(ev.points), float(ev.time))
            else:
                value = getattr(ev, name, None)
                if value is not None:
                    out[name] = np.asarray(value)
        return normals, out

    def __call__(self, ev: Any) -> None:
        t = float(ev.time)
        points = np.asarray(ev.points)
        self.times.append(t)
        self.radii.append(float(np.linalg.norm(points - points.mean(axis=0), axis=1).mean()))
        if t + 0.5 * self.cfg.time.dt < self.next_output:
            return
        self.next_output += self.cfg.time.every
        normals, fields = self.fields_of(ev)
        if self.series is not None:
            self.series.write(t, points, normals=normals, **fields)
        colour = fields.get("u") if self.cfg.flow.name == "coupled" else None
        colour = colour if colour is not None else np.asarray(ev.mean_curvature)
        self.snapshots.append((t, points.copy(), np.asarray(colour, dtype=np.float64).copy()))


def _exact_sphere_radius(cfg: Config) -> Callable[[np.ndarray], np.ndarray] | None:
    """``r(t) = sqrt(r0² − 4 scale t)`` when the run is a sphere under MCF, else ``None``."""
    if cfg.input.shape != "sphere" or cfg.flow.name != "mcf":
        return None
    r0, s = cfg.input.params["radius"], cfg.flow.scale
    return lambda t: np.sqrt(np.clip(r0 * r0 - 4.0 * s * np.asarray(t, dtype=np.float64), 0.0, None))


def _report(cfg: Config, rec: _Recorder, out: TextIO) -> None:
    exact = _exact_sphere_radius(cfg)
    t = np.array(rec.times)
    r = np.array(rec.radii)
    print(f"{'t':>8s} {'mean radius':>12s}" + (f" {'exact':>10s} {'rel. error':>10s}" if exact else ""), file=out)
    for ts, *_ in rec.snapshots:
        i = int(np.argmin(np.abs(t - ts)))
        line = f"{t[i]:8.4f} {r[i]:12.6f}"
        if exact is not None:
            e = float(exact(t[i]))
            line += f" {e:10.6f} {abs(r[i] - e) / e:10.2e}"
        print(line, file=out)


def _plots(cfg: Config, rec: _Recorder, folder: Path, out: TextIO) -> None:
    try:
        from . import plotting

        label = "u" if cfg.flow.name == "coupled" else "mean curvature H"
        written = [
            plotting.plot_snapshots(
                rec.snapshots,
                folder / "snapshots.png",
                label=label,
                title=f"{cfg.input.shape or 'cloud'}: {cfg.flow.name}",
                shared_scale=cfg.flow.name == "coupled",
            )
        ]
        exact = _exact_sphere_radius(cfg)
        if exact is not None:
            written.append(plotting.plot_radius_vs_exact(rec.times, rec.radii, exact, folder / "radius.png"))
        print("figures: " + ", ".join(str(p) for p in written), file=out)
    except ImportError as exc:
        print(f"figures skipped: {exc}", file=out)


# ------------------------------------------------------------------------------------ commands


def run_config(cfg: Config, progress: bool = True, out: TextIO | None = None) -> int:
    """Run an experiment: evolve, write the time series and figures, print the radius table.

    Parameters
    ----------
    cfg : Config
        A validated experiment.
    progress : bool, optional
        Show the Evolver's progress bar.
    out : text stream, optional
        Where the report goes (default: standard output).

    Returns
    -------
    int
        The exit code.
    """
    out = sys.stdout if out is None else out
    lb = _library()
    evolver_cls = lb.Evolver
    points, _ = _initial_points(cfg, lb)
    velocity = _velocity(cfg, lb)
    folder = cfg.output.folder
    folder.mkdir(parents=True, exist_ok=True)
    ev = evolver_cls(points, dt=cfg.time.dt, velocity=velocity, **cfg.geometry.kwargs())
    from .io import TimeSeriesWriter

    series = TimeSeriesWriter(folder, prefix="cloud") if cfg.output.series else None
    rec = _Recorder(cfg, series)
    start = _time.perf_counter()
    try:
        rec(ev)  # the initial state
        ev.run(
            until=cfg.time.end,
            callback=lambda *_a, **_k: rec(ev),
            progress=progress,
            checkpoint=cfg.output.checkpoint,
            checkpoint_every=cfg.output.checkpoint_every,
        )
    except BaseException:
        print(f"the last good state is in {cfg.output.checkpoint} (lbspline_rs.Evolver.load resumes it)", file=out)
        raise
    finally:
        if series is not None:
            series.close()
    print(
        f"{len(points)} points, {len(rec.times) - 1} steps of dt = {cfg.time.dt:g} to t = {float(ev.time):.4g} "
        f"in {_time.perf_counter() - start:.1f} s",
        file=out,
    )
    _report(cfg, rec, out)
    if series is not None:
        print(f"time series: {series.index_path}", file=out)
    if cfg.output.plots:
        _plots(cfg, rec, folder, out)
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    text = DEMOS[args.name]
    if args.print_config:
        print(text, end="")
        return EXIT_OK
    from .config import tomllib

    cfg = parse_config(tomllib.loads(text), Path.cwd())
    if args.output is not None:
        from dataclasses import replace

        cfg = replace(cfg, output=replace(cfg.output, folder=Path(args.output)))
    return run_config(cfg, progress=not args.no_progress)


def _cmd_run(args: argparse.Namespace) -> int:
    return run_config(load_config(args.config), progress=not args.no_progress)


def _cmd_geometry_dask(args: argparse.Namespace, options: dict[str, Any]) -> int:
    """Disk to disk on Dask: chunks in, tiles fitted by the workers, chunks out (bounded memory)."""
    from .dask import DEFAULT_CHUNK_POINTS, DEFAULT_TILE_POINTS, estimate_geometry_file

    info = estimate_geometry_file(
        args.input,
        args.output,
        workers=args.scheduler if args.scheduler else args.workers,
        tile_points=args.tile_points or DEFAULT_TILE_POINTS,
        chunk_points=args.chunk_points or DEFAULT_CHUNK_POINTS,
        workdir=args.workdir,
        progress=not args.no_progress,
        verbose=not args.no_progress,
        **options,
    )
    print(
        f"{info['n_points']} points in {info['n_tiles']} tiles (halo {info['halo_fraction']:.1%}) in "
        f"{info['seconds']:.2f} s; {info['n_components']} component(s); wrote {info['output']}"
    )
    return EXIT_OK


def _write_geometry_table(args: argparse.Namespace, estimate: Callable[..., Any], options: dict[str, Any]) -> int:
    """One process to a Zarr store or Parquet dataset: the columns of the Dask file form (the
    coordinates, a LAS/LAZ input's every dimension, the float32 geometry of io.GEOMETRY_FIELDS)."""
    from . import io as lio

    lio.check_table_path(args.output, "output")  # before the fit: a bad output fails at once
    src = Path(args.input)
    attrs = None
    if src.suffix.lower() in (".las", ".laz"):
        n, _ = lio.las_info(src)
        points, record = lio.read_las_chunk(src, 0, n)
        attrs = lio.las_attributes(record)
    else:
        points, _ = lio.read_points(src)
    start = _time.perf_counter()
    geo = estimate(points, **options)
    seconds = _time.perf_counter() - start
    values = lio.geometry_values(
        geo.normals, geo.mean_curvature, geo.gaussian_curvature, geo.principal_curvatures, geo.quality.confidence
    )
    path = lio.write_table(args.output, lio.table_columns(points, attrs, values), attrs={"source": src.name})
    h = np.asarray(geo.mean_curvature)
    print(f"{len(points)} points in {seconds:.2f} s; mean curvature in [{h.min():.4g}, {h.max():.4g}]; wrote {path}")
    return EXIT_OK


def _cmd_geometry(args: argparse.Namespace) -> int:
    from .io import TABLE_EXTENSIONS, WRITE_EXTENSIONS, read_points, write_points

    out_ext = Path(args.output).suffix.lower()
    # Checked before the input is read and fitted (a Dask folder output has no extension).
    if out_ext not in WRITE_EXTENSIONS + TABLE_EXTENSIONS and not (
        (args.workers is not None or args.scheduler is not None) and out_ext == ""
    ):
        raise ValueError(
            f"output: unknown file extension {out_ext or '(none)'!r} for {args.output!r}; "
            f"expected one of {', '.join(WRITE_EXTENSIONS + TABLE_EXTENSIONS)}"
        )

    if args.workers is not None or args.scheduler is not None:
        opts = {
            k: v
            for k, v in (("degree", args.degree), ("core_size", args.core_size), ("overlap", args.overlap))
            if v is not None
        }
        return _cmd_geometry_dask(args, opts)
    lb = _library()
    estimate = lb.estimate_geometry
    options = {
        k: v
        for k, v in (("degree", args.degree), ("core_size", args.core_size), ("overlap", args.overlap))
        if v is not None
    }
    if Path(args.output).suffix.lower() in TABLE_EXTENSIONS:
        return _write_geometry_table(args, estimate, options)
    points, _ = read_points(args.input)
    start = _time.perf_counter()
    geo = estimate(points, **options)
    seconds = _time.perf_counter() - start
    scalars = {"mean_curvature": geo.mean_curvature, "gaussian_curvature": geo.gaussian_curvature}
    k = getattr(geo, "principal_curvatures", None)
    if k is not None:
        scalars.update(k1=np.asarray(k)[:, 0], k2=np.asarray(k)[:, 1])
    path = write_points(args.output, points, geo.normals, **scalars)
    h = np.asarray(geo.mean_curvature)
    print(f"{len(points)} points in {seconds:.2f} s; mean curvature in [{h.min():.4g}, {h.max():.4g}]; wrote {path}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``lbspline`` (exposed for documentation tools)."""
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="lbspline",
        description="Normals, curvatures and moving-surface evolution of 3-D point clouds with localized B-spline patches.",
        epilog="Conventions: H = (k1 + k2)/2, outward normals, mean curvature flow speed -(k1 + k2) = -2H.",
    )
    parser.add_argument("--version", action="version", version=f"lbspline_rs {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="{demo,run,geometry}", required=True)

    demo = sub.add_parser(
        "demo",
        help="run one of the paper's experiments at its settings",
        description="Run one of the paper's experiments and write a time series and figures.",
    )
    demo.add_argument("name", choices=sorted(DEMOS), help="which experiment")
    demo.add_argument("-o", "--output", help="output folder (default: named after the demo)")
    demo.add_argument("--print-config", action="store_true", help="print the experiment as TOML and exit")
    demo.add_argument("--no-progress", action="store_true", help="no progress bar")
    demo.set_defaults(func=_cmd_demo)

    run = sub.add_parser(
        "run",
        help="run an experiment described by a TOML file",
        description="Run an experiment from a TOML file (see `lbspline demo sphere --print-config`).",
    )
    run.add_argument("config", help="experiment file (.toml)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)

    geo = sub.add_parser(
        "geometry",
        help="write normals and curvatures of a point cloud",
        description="Estimate normals and curvatures of a cloud (.ply/.xyz/.csv/.txt/.npy/.npz/.las/.laz). "
        "With --workers or --scheduler the cloud is cut into tiles with halos and fitted on Dask, streaming "
        "chunk by chunk from disk to disk; a .las/.laz output keeps every attribute of a .las/.laz input and "
        "adds the extra dimensions nx ny nz H K k1 k2 quality. An output ending in .zarr (a Zarr store) or "
        ".parquet (a Parquet dataset: a folder of one part-NNNNNN.parquet per chunk) gets one column per "
        "coordinate (x y z, float64, as in the input), per attribute of a .las/.laz input and per geometry "
        "field (nx ny nz H K k1 k2 quality, float32), with or without Dask; it needs zarr or pyarrow. Every "
        "output appears only when complete.",
    )
    geo.add_argument("input", help="input cloud")
    geo.add_argument(
        "-o",
        "--output",
        required=True,
        help="output file (.ply, .xyz, .csv, .txt, .npz, .las, .laz), column store (.zarr, .parquet), "
        "or with --workers/--scheduler a folder (one .laz per chunk)",
    )
    geo.add_argument("--degree", type=int, help="B-spline degree")
    geo.add_argument("--core-size", type=int, help="points per core patch")
    geo.add_argument("--overlap", type=float, help="overlap factor of the patches")
    scale = geo.add_mutually_exclusive_group()
    scale.add_argument("--workers", type=int, help="run on a local Dask cluster of N single-threaded workers")
    scale.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask cluster at ADDRESS (tcp://host:8786)")
    geo.add_argument("--tile-points", type=int, help="own points per tile on Dask (default 1000000)")
    geo.add_argument("--chunk-points", type=int, help="points per chunk read and written on Dask (default 1000000)")
    geo.add_argument("--workdir", help="scratch folder on Dask (shared by all workers; default beside the output)")
    geo.add_argument("--no-progress", action="store_true", help="no Dask progress bar")
    geo.set_defaults(func=_cmd_geometry)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``lbspline``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code (see the module docstring).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version and usage errors
        return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_USAGE
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ImportError as exc:  # an optional dependency (plyfile, matplotlib, ...) is not installed
        print(f"lbspline: {exc}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    except (ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"lbspline: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("lbspline: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except RuntimeError as exc:  # lbspline_rs.NumericalError: a diverging run (its output so far is kept)
        print(f"lbspline: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
