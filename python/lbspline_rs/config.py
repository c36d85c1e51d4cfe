"""The TOML experiment file of ``lbspline run``, parsed into validated, frozen dataclasses.

A complete example (every key but one of ``file``/``shape`` is optional)::

    [input]
    shape = "ellipsoid"     # "sphere" | "ellipsoid" | "torus"   (or: file = "cloud.ply")
    n = 2842                # number of points of a built-in shape
    a = 2.0                 # shape parameters: sphere radius; ellipsoid a, b, c; torus R, r
    b = 1.0
    c = 1.5

    [geometry]              # options of estimate_geometry / Evolver, passed through when given
    degree = 3
    core_size = 30
    overlap = 1.5

    [flow]
    name = "mcf"            # "mcf" | "coupled"
    scale = 0.5             # mcf: normal speed -scale (k1 + k2); 1 is sphere-exact, 0.5 is -H
    # coupled: V = -epsilon (k1 + k2) + delta u, with a prescribed field u:
    # epsilon = 0.01
    # delta = 0.4
    # u = { kind = "harmonic", l = 3, offset = 1.0, amplitude = 0.5, decay = 0.0 }

    [time]
    dt = 1e-3
    end = 0.8
    every = 0.2             # output cadence in simulated time (default: end / 10)

    [output]
    folder = "out"          # relative paths are relative to the config file's folder
    fields = ["normals", "mean_curvature"]
    series = true           # ParaView .vtp/.pvd time series
    plots = true            # PNG figures
    checkpoint_every = 100  # steps between checkpoints (<folder>/checkpoint.npz); 0: only on Ctrl-C

Every problem is reported as one :class:`ConfigError` line naming the key and what was expected, e.g.
``[time] dt must be a positive number, got -1``.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "ConfigError",
    "Config",
    "InputConfig",
    "GeometryConfig",
    "FlowConfig",
    "FieldConfig",
    "TimeConfig",
    "OutputConfig",
    "load_config",
    "parse_config",
    "SHAPES",
    "FLOWS",
    "FIELDS",
    "FIELD_KINDS",
]

SHAPES: dict[str, dict[str, float]] = {
    "sphere": {"radius": 1.0},
    "ellipsoid": {"a": 2.0, "b": 1.0, "c": 1.5},
    "torus": {"R": 1.0, "r": 0.3},
}
FLOWS = ("mcf", "coupled")
FIELDS = ("normals", "mean_curvature", "gaussian_curvature", "principal_curvatures", "u")
FIELD_KINDS = ("constant", "harmonic", "azimuthal")


class ConfigError(ValueError):
    """A bad experiment file; the message is one line naming the key and what was expected."""


# ------------------------------------------------------------------------------------------ schema


@dataclass(frozen=True)
class InputConfig:
    """``[input]``: a cloud file, or a built-in shape with its size and parameters."""

    file: Path | None = None
    shape: str | None = None
    n: int = 4890
    params: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class GeometryConfig:
    """``[geometry]``: keyword options for ``estimate_geometry``/``Evolver`` (only those given)."""

    degree: int | None = None
    core_size: int | None = None
    overlap: float | None = None

    def kwargs(self) -> dict[str, Any]:
        """The options that were set, as keyword arguments."""
        return {
            k: v
            for k, v in (("degree", self.degree), ("core_size", self.core_size), ("overlap", self.overlap))
            if v is not None
        }


@dataclass(frozen=True)
class FieldConfig:
    """A prescribed scalar field ``u(x, t) = (offset + amplitude * g(x)) * exp(-decay * t)``.

    ``g`` is 0 for ``kind = "constant"``, ``Re((x + i y)^l) / |x|^l`` for ``"harmonic"`` and
    ``cos(l * atan2(y, x))`` for ``"azimuthal"``.
    """

    kind: str = "constant"
    l: int = 1
    offset: float = 1.0
    amplitude: float = 0.0
    decay: float = 0.0


@dataclass(frozen=True)
class FlowConfig:
    """``[flow]``: the velocity law (normal speed, outward positive)."""

    name: str = "mcf"
    scale: float = 1.0
    epsilon: float = 0.01
    delta: float = 0.4
    u: FieldConfig = field(default_factory=FieldConfig)


@dataclass(frozen=True)
class TimeConfig:
    """``[time]``: step, end time and output cadence (all in simulated time)."""

    dt: float
    end: float
    every: float

    @property
    def n_steps(self) -> int:
        """Number of steps to reach ``end``."""
        return int(round(self.end / self.dt))


@dataclass(frozen=True)
class OutputConfig:
    """``[output]``: where results go and what they hold."""

    folder: Path = Path("out")
    fields: tuple[str, ...] = ("normals", "mean_curvature")
    series: bool = True
    plots: bool = True
    #: Steps between exact checkpoints written to ``folder/checkpoint.npz`` (0: only when a run is
    #: interrupted or diverges).
    checkpoint_every: int = 0

    @property
    def checkpoint(self) -> Path:
        """Where ``lbspline run`` keeps the exact state (:meth:`lbspline_rs.Evolver.load` resumes it)."""
        return self.folder / "checkpoint.npz"


@dataclass(frozen=True)
class Config:
    """A validated experiment."""

    input: InputConfig
    flow: FlowConfig
    time: TimeConfig
    output: OutputConfig
    geometry: GeometryConfig = field(default_factory=GeometryConfig)


# -------------------------------------------------------------------------------------- checking


def _show(value: Any) -> str:
    """A value as it would be written in TOML, for messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    return str(value)


class _Section:
    """Typed access to one TOML table; every getter names ``[section] key`` in its error."""

    def __init__(self, name: str, table: Any, allowed: tuple[str, ...]) -> None:
        self.name = name
        if not isinstance(table, dict):
            raise ConfigError(f"[{name}] must be a table, got {_show(table)}")
        unknown = [k for k in table if k not in allowed]
        if unknown:
            raise ConfigError(f"[{name}] unknown key {unknown[0]!r}; expected one of {', '.join(allowed)}")
        self.table = table

    def fail(self, key: str, expected: str, value: Any) -> ConfigError:
        return ConfigError(f"[{self.name}] {key} must be {expected}, got {_show(value)}")

    def has(self, key: str) -> bool:
        return key in self.table

    def number(
        self, key: str, default: float | None = None, positive: bool = False, nonnegative: bool = False
    ) -> float:
        value = self.table.get(key, default)
        what = "a positive number" if positive else "a non-negative number" if nonnegative else "a number"
        if value is None or isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(key, what, value)
        if (positive and value <= 0) or (nonnegative and value < 0):
            raise self.fail(key, what, value)
        return float(value)

    def integer(
        self, key: str, default: int | None = None, minimum: int | None = None, maximum: int | None = None
    ) -> int:
        value = self.table.get(key, default)
        bounds = ("" if minimum is None else f" >= {minimum}") + (
            "" if maximum is None else f" and <= {maximum}" if minimum is not None else f" <= {maximum}"
        )
        if value is None or isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"an integer{bounds}", value)
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise self.fail(key, f"an integer{bounds}", value)
        return value

    def string(self, key: str, choices: tuple[str, ...] | None = None, default: str | None = None) -> str:
        value = self.table.get(key, default)
        expected = f"one of {', '.join(_show(c) for c in choices)}" if choices else "a string"
        if not isinstance(value, str) or (choices and value not in choices) or not value:
            raise self.fail(key, expected, value)
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self.table.get(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, "true or false", value)
        return value


def _resolve(base: Path, value: str) -> Path:
    p = Path(os.path.expanduser(value))
    return p if p.is_absolute() else base / p


def _input(section: _Section, base: Path) -> InputConfig:
    if section.has("file") == section.has("shape"):
        raise ConfigError('[input] needs exactly one of file = "cloud.ply" or shape = "sphere"|"ellipsoid"|"torus"')
    if section.has("file"):
        from .io import READ_EXTENSIONS

        extra = [k for k in section.table if k != "file"]
        if extra:
            raise ConfigError(f"[input] {extra[0]} applies to a built-in shape, not to file = ...")
        path = _resolve(base, section.string("file"))
        if path.suffix.lower() not in READ_EXTENSIONS:
            raise ConfigError(
                f"[input] file must end in one of {', '.join(READ_EXTENSIONS)}, got {_show(str(path.name))}"
            )
        return InputConfig(file=path)
    shape = section.string("shape", tuple(SHAPES))
    allowed = ("shape", "n", *SHAPES[shape])
    wrong = [k for k in section.table if k not in allowed]
    if wrong:
        raise ConfigError(
            f'[input] {wrong[0]} is not a parameter of shape "{shape}"; expected one of {", ".join(allowed[1:])}'
        )
    params = {k: section.number(k, d, positive=True) for k, d in SHAPES[shape].items()}
    if shape == "torus" and params["r"] >= params["R"]:
        raise ConfigError(f"[input] r must be smaller than R for a torus, got r = {params['r']:g}, R = {params['R']:g}")
    return InputConfig(shape=shape, n=section.integer("n", 4890, minimum=20), params=params)


def _field(value: Any) -> FieldConfig:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return FieldConfig(kind="constant", offset=_Section("flow", {"u": value}, ("u",)).number("u"))
    s = _Section("flow.u", value, ("kind", "l", "offset", "amplitude", "decay"))
    return FieldConfig(
        kind=s.string("kind", FIELD_KINDS, "constant"),
        l=s.integer("l", 1, minimum=0, maximum=32),
        offset=s.number("offset", 1.0),
        amplitude=s.number("amplitude", 0.0),
        decay=s.number("decay", 0.0, nonnegative=True),
    )


def _flow(section: _Section) -> FlowConfig:
    name = section.string("name", FLOWS, "mcf")
    own = {"mcf": ("name", "scale"), "coupled": ("name", "epsilon", "delta", "u")}[name]
    wrong = [k for k in section.table if k not in own]
    if wrong:
        raise ConfigError(
            f'[flow] {wrong[0]} is not a parameter of flow "{name}"; expected one of {", ".join(own[1:])}'
        )
    if name == "mcf":
        return FlowConfig(name=name, scale=section.number("scale", 1.0, positive=True))
    return FlowConfig(
        name=name,
        epsilon=section.number("epsilon", 0.01, nonnegative=True),
        delta=section.number("delta", 0.4),
        u=_field(section.table.get("u", 1.0)),
    )


def _time(section: _Section) -> TimeConfig:
    for key in ("dt", "end"):
        if not section.has(key):
            raise ConfigError(f"[time] {key} is required (a positive number)")
    dt, end = section.number("dt", positive=True), section.number("end", positive=True)
    if dt > end:
        raise ConfigError(f"[time] dt must not exceed end = {end:g}, got {dt:g}")
    every = section.number("every", end / 10, positive=True)
    if every < dt * (1 - 1e-9):
        raise ConfigError(f"[time] every must be at least dt = {dt:g}, got {every:g}")
    return TimeConfig(dt=dt, end=end, every=every)


def _output(section: _Section, base: Path) -> OutputConfig:
    raw = section.table.get("fields", list(OutputConfig.fields))
    if not isinstance(raw, list) or not all(isinstance(v, str) for v in raw):
        raise section.fail("fields", "an array of strings", raw)
    bad = [v for v in raw if v not in FIELDS]
    if bad:
        raise ConfigError(f"[output] fields: unknown field {_show(bad[0])}; expected any of {', '.join(FIELDS)}")
    return OutputConfig(
        folder=_resolve(base, section.string("folder", default="out")),
        fields=tuple(dict.fromkeys(raw)),
        series=section.boolean("series", True),
        plots=section.boolean("plots", True),
        checkpoint_every=section.integer("checkpoint_every", default=0, minimum=0),
    )


def _geometry(section: _Section) -> GeometryConfig:
    return GeometryConfig(
        degree=section.integer("degree", minimum=1, maximum=7) if section.has("degree") else None,
        core_size=section.integer("core_size", minimum=4) if section.has("core_size") else None,
        overlap=section.number("overlap", positive=True) if section.has("overlap") else None,
    )


def parse_config(data: Mapping[str, Any], base: str | os.PathLike[str] = ".") -> Config:
    """Validate a parsed TOML document.

    Parameters
    ----------
    data : mapping
        The document (as from :func:`tomllib.loads`).
    base : path-like, optional
        Folder against which relative ``file`` and ``folder`` paths are resolved.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        On the first problem found, naming the section and key.
    """
    sections = ("input", "geometry", "flow", "time", "output")
    unknown = [k for k in data if k not in sections]
    if unknown:
        raise ConfigError(f"unknown section [{unknown[0]}]; expected any of {', '.join(f'[{s}]' for s in sections)}")
    for required in ("input", "time"):
        if required not in data:
            raise ConfigError(f"[{required}] section is missing")
    root = Path(base)
    inp = _input(
        _Section("input", data["input"], ("file", "shape", "n", *sorted({k for p in SHAPES.values() for k in p}))), root
    )
    flow = _flow(_Section("flow", data.get("flow", {}), ("name", "scale", "epsilon", "delta", "u")))
    time = _time(_Section("time", data["time"], ("dt", "end", "every")))
    out = _output(
        _Section("output", data.get("output", {}), ("folder", "fields", "series", "plots", "checkpoint_every")), root
    )
    if "u" in out.fields and flow.name != "coupled":
        raise ConfigError('[output] fields: "u" exists only for flow "coupled"')
    geo = _geometry(_Section("geometry", data.get("geometry", {}), ("degree", "core_size", "overlap")))
    return Config(input=inp, flow=flow, time=time, output=out, geometry=geo)


def load_config(path: str | os.PathLike[str]) -> Config:
    """Read and validate an experiment file.

    Parameters
    ----------
    path : path-like
        A TOML file; relative paths inside it are resolved against its folder.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        When the file is missing, is not valid TOML, or fails validation.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read {str(p)!r}: {exc.strerror or exc}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p.name} is not valid TOML: {exc}") from exc
    return parse_config(data, p.resolve().parent)
