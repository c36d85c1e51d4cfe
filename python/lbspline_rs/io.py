"""Reading and writing point clouds: PLY, plain-text columns, numpy files and ParaView time series.

Every reader returns ``(points, fields)``: an ``(N, 3)`` C-contiguous float64 array and a dict of
per-point float64 arrays found in the file (``"normals"`` as ``(N, 3)`` when the file has them, other
scalars as ``(N,)`` under their own names). Every writer writes to a temporary file in the target folder
and renames it into place, so a reader never sees half a file.

Formats
-------
``.ply``
    Read with ``plyfile`` (ASCII or binary); written as binary little-endian by :func:`write_ply`.
``.xyz``, ``.txt``, ``.csv``
    Columns separated by whitespace or commas; ``#`` starts a comment. An optional header line names
    the columns (``x y z nx ny nz H``); without one the first three columns are the coordinates,
    columns 4–6 are the normals when every row of them is a unit vector (to 1%: the ``xyz + normal``
    files of CGAL, Open3D and MeshLab), and further columns come back as ``column_3``, ``column_4``, ...
``.pwn``
    Points with normals: six columns ``x y z nx ny nz`` (CGAL's format), no header.
``.las``, ``.laz``
    ASPRS LAS (LAZ compressed), read with ``laspy`` (and ``lazrs`` for LAZ): the coordinates with
    the file's scales and offsets applied, and every other point dimension (intensity, returns,
    classification, GPS time, colours, extra bytes such as ``nx ny nz``) as a per-point field.
``.e57``
    ASTM E57 scans, read with ``pye57``: every scan in the file, moved by its pose into the file's
    frame and concatenated, with intensity and colours when the scans carry them.
``.npy``
    One ``(N, 3)`` array.
``.npz``
    Arrays ``points`` (required when there is more than one array), optionally ``normals`` and
    per-point scalars.
``.zarr``, ``.parquet`` (written only)
    Column stores for large results (:class:`TableWriter`, :func:`write_table`): one 1-D column per
    coordinate, attribute and geometry field. ``.zarr`` is a Zarr (format 3) group with one array per
    column, chunked like the writer's chunks; ``.parquet`` is a Parquet dataset, a folder of
    ``part-<chunk:06d>.parquet`` files (one row group each) that ``pyarrow.parquet.read_table``,
    pandas, Dask and DuckDB read as one table in chunk order. Both are assembled in a staging folder
    beside the target and renamed into place when complete.
``.vtp`` + ``.pvd``
    A ParaView time series written by :class:`TimeSeriesWriter` (VTK XML PolyData, one vertex cell per
    point, raw appended binary data); every step carries its own coordinates and fields.
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any
from xml.sax.saxutils import quoteattr

import numpy as np
from numpy.typing import NDArray

from ._validate import as_float_array, as_points

__all__ = [
    "read_points",
    "write_points",
    "write_ply",
    "write_las",
    "las_info",
    "read_las_chunk",
    "las_fields",
    "las_header_for",
    "LasExtraWriter",
    "TableWriter",
    "write_table",
    "table_columns",
    "las_attributes",
    "las_record",
    "geometry_values",
    "GEOMETRY_FIELDS",
    "TimeSeriesWriter",
    "READ_EXTENSIONS",
    "WRITE_EXTENSIONS",
    "TABLE_EXTENSIONS",
    "check_table_path",
]

READ_EXTENSIONS = (".ply", ".xyz", ".txt", ".csv", ".pwn", ".npy", ".npz", ".las", ".laz", ".e57")
#: What :func:`write_points` writes: E57 scans are read only.
WRITE_EXTENSIONS = tuple(e for e in READ_EXTENSIONS if e != ".e57")
#: Column stores (written only): a Zarr group or a Parquet dataset folder (:class:`TableWriter`).
TABLE_EXTENSIONS = (".zarr", ".parquet")
#: The geometry written beside the points, float32: LAS/LAZ extra dimensions and Zarr/Parquet
#: columns alike (:func:`geometry_values`). ``quality`` is ``Quality.confidence``.
GEOMETRY_FIELDS = ("nx", "ny", "nz", "H", "K", "k1", "k2", "quality")
_TEXT_EXTENSIONS = (".xyz", ".txt", ".csv")
_NORMAL_NAMES = ("nx", "ny", "nz")
_COORD_NAMES = ("x", "y", "z")
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")

Fields = dict[str, NDArray[np.float64]]
PathLike = str | os.PathLike[str]


# --------------------------------------------------------------------------------------------------
# shared helpers
# --------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _atomic_open(path: Path, mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` and rename it onto ``path`` when the block succeeds."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _extension(path: PathLike, allowed: tuple[str, ...], name: str = "path") -> str:
    ext = Path(path).suffix.lower()
    if ext not in allowed:
        raise ValueError(
            f"{name}: unknown file extension {ext or '(none)'!r} for {str(path)!r}; expected one of {', '.join(allowed)}"
        )
    return ext


def _check_normals(normals: Any, n: int) -> NDArray[np.float64] | None:
    if normals is None:
        return None
    arr = as_float_array(normals, "normals", ndim=2)
    if arr.shape != (n, 3):
        raise ValueError(f"normals: expected shape ({n}, 3) to match points, got {arr.shape}")
    return arr


def _check_fields(fields: Mapping[str, Any], n: int, max_components: int = 1, reserved: tuple[str, ...] = ()) -> Fields:
    """Per-point arrays of shape ``(n,)`` (or ``(n, k)`` with ``k <= max_components``), float64."""
    out: Fields = {}
    for key, value in fields.items():
        if not _NAME_RE.match(key):
            raise ValueError(
                f"{key!r}: field names must be letters, digits, '_', '.', '-' and start with a letter or '_'"
            )
        if key.lower() in reserved:
            raise ValueError(f"{key}: this name is reserved for coordinates/normals; pass normals via normals=")
        arr = as_float_array(value, key)
        if arr.ndim == 2 and arr.shape[1] == 1:
            arr = arr[:, 0]
        ok_shape = (arr.ndim == 1 and arr.shape[0] == n) or (
            max_components > 1 and arr.ndim == 2 and arr.shape[0] == n and 1 <= arr.shape[1] <= max_components
        )
        if not ok_shape:
            want = f"({n},)" if max_components == 1 else f"({n},) or ({n}, k) with k <= {max_components}"
            raise ValueError(f"{key}: expected a per-point array of shape {want}, got {arr.shape}")
        out[key] = np.ascontiguousarray(arr)
    return out


def _float_dtype(dtype: Any) -> np.dtype[Any]:
    dt = np.dtype(dtype)
    if dt not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise ValueError(f"dtype: expected float32 or float64, got {dt}")
    return dt


# --------------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------------


def read_points(path: PathLike) -> tuple[NDArray[np.float64], Fields]:
    """Read a point cloud and the per-point arrays stored with it.

    Parameters
    ----------
    path : str or path-like
        A ``.ply``, ``.xyz``, ``.txt``, ``.csv``, ``.npy`` or ``.npz`` file (see the module docstring
        for what each may contain).

    Returns
    -------
    points : (N, 3) ndarray of float64
        The coordinates, C-contiguous.
    fields : dict of str to ndarray
        ``"normals"`` as ``(N, 3)`` when the file stores normals (PLY ``nx ny nz``, text columns named
        ``nx ny nz``, an npz array ``normals``), and every other per-point scalar as ``(N,)`` float64.

    Raises
    ------
    ValueError
        For an unknown extension, a file without coordinates, wrong shapes or non-finite coordinates,
        and for a truncated or malformed file: one line that names the file and, where the format
        has them, the row or line.
    FileNotFoundError
        When ``path`` does not exist.
    ImportError
        When the optional reader of the format (``plyfile``, ``laspy``/``lazrs``, ``pye57``) is not
        installed.

    Examples
    --------
    >>> points, fields = read_points("bunny.ply")          # doctest: +SKIP
    >>> normals = fields.get("normals")                    # doctest: +SKIP
    """
    ext = _extension(path, READ_EXTENSIONS)
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"path: no such file {str(p)!r}")
    if ext == ".ply":
        points, fields = _read_ply(p)
    elif ext == ".npy":
        points, fields = as_points(_load_numpy(p), f"{p.name}"), {}
    elif ext == ".npz":
        points, fields = _read_npz(p)
    elif ext in (".las", ".laz"):
        points, fields = _read_las(p)
    elif ext == ".e57":
        points, fields = _read_e57(p)
    else:
        points, fields = _read_text(p, pwn=ext == ".pwn")
    return points, _check_read_fields(fields, points.shape[0], p.name)


def _check_read_fields(fields: Fields, n: int, source: str) -> Fields:
    """Float64 per-point arrays; arrays that are not per-point (first dimension not N) are left out."""
    out: Fields = {}
    for key, value in fields.items():
        arr = as_float_array(value, f"{source}: {key}", finite=False)
        if arr.ndim == 0 or arr.shape[0] != n:
            continue
        if key == "normals" and arr.shape != (n, 3):
            raise ValueError(f"{source}: normals have shape {arr.shape}, expected ({n}, 3)")
        out[key] = np.ascontiguousarray(arr)
    if "normals" in out:
        out = {"normals": out.pop("normals"), **out}
    return out


def _read_ply(path: Path) -> tuple[NDArray[np.float64], Fields]:
    try:
        from plyfile import PlyData
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("reading .ply files needs plyfile: pip install 'lbspline_rs[io]'") from exc
    try:
        ply = PlyData.read(str(path))
    except Exception as exc:  # plyfile raises its own parse errors, struct/EOF errors and others
        raise ValueError(f"{path.name}: not a readable PLY file ({_one_line(exc)})") from None
    if "vertex" not in ply:
        raise ValueError(f"{path.name}: a PLY file with a 'vertex' element was expected")
    vertex = ply["vertex"].data
    names = vertex.dtype.names or ()
    missing = [c for c in _COORD_NAMES if c not in names]
    if missing:
        raise ValueError(f"{path.name}: vertex element lacks the coordinate properties {missing}")
    points = as_points(np.column_stack([vertex[c] for c in _COORD_NAMES]), path.name)
    fields: Fields = {}
    if all(c in names for c in _NORMAL_NAMES):
        fields["normals"] = np.column_stack([vertex[c] for c in _NORMAL_NAMES]).astype(np.float64)
    for name in names:
        if name in _COORD_NAMES or name in _NORMAL_NAMES or vertex.dtype[name].kind not in "biuf":
            continue  # list properties (object dtype) are not per-point scalars
        fields[name] = np.asarray(vertex[name], dtype=np.float64)
    return points, fields


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _load_numpy(path: Path) -> Any:
    """``np.load`` with a corrupt or foreign file reported as one line naming it (numpy would call
    random bytes "pickled (object) data")."""
    import zipfile

    what = "numpy .npz archive" if path.suffix.lower() == ".npz" else "numpy .npy array"
    with open(path, "rb") as f:
        magic = f.read(6)
    expected = b"PK\x03\x04" if what.endswith("archive") else b"\x93NUMPY"
    if not magic.startswith(expected[: len(magic)]) or len(magic) < len(expected):
        raise ValueError(f"{path.name}: not a {what} (the file is corrupt or in another format)")
    try:
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                return {k: data[k] for k in data.files}
        return data
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ValueError(f"{path.name}: not a readable {what} ({_one_line(exc)})") from None


def _read_npz(path: Path) -> tuple[NDArray[np.float64], Fields]:
    arrays = _load_numpy(path)
    if "points" in arrays:
        points = as_points(arrays.pop("points"), f"{path.name}: points")
    elif len(arrays) == 1:
        points = as_points(arrays.popitem()[1], path.name)
    else:
        raise ValueError(f"{path.name}: an .npz file needs an array named 'points' (found {sorted(arrays)})")
    return points, dict(arrays)


def _split_tokens(line: str, comma: bool) -> list[str]:
    return [t.strip() for t in line.split(",")] if comma else line.split()


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _text_layout(lines: list[str]) -> tuple[bool, list[str] | None, int]:
    """Find the separator, an optional header and the index of the first data line."""
    content = [(i, ln.strip()) for i, ln in enumerate(lines) if ln.strip()]
    data = [(i, ln) for i, ln in content if not ln.startswith("#")]
    if not data:
        raise ValueError("no data lines")
    first_i, first = data[0]
    comma = "," in first
    tokens = _split_tokens(first, comma)
    if not all(_is_number(t) for t in tokens):
        return comma, tokens, first_i + 1
    # a commented header such as "# x y z nx ny nz" on the last comment line before the data
    comments = [ln for i, ln in content if i < first_i]
    if comments:
        names = _split_tokens(comments[-1].lstrip("#").strip(), comma)
        if len(names) == len(tokens) and {"x", "y", "z"} <= {n.lower() for n in names}:
            return comma, names, first_i
    return comma, None, first_i


def _bad_text_line(path: Path, lines: list[str], start: int, comma: bool) -> str:
    """The first data line that is not a row of numbers like the first one (for the error)."""
    width = None
    for no in range(start, len(lines)):
        ln = lines[no].strip()
        if not ln or ln.startswith("#"):
            continue
        tokens = _split_tokens(ln, comma)
        bad = next((t for t in tokens if not _is_number(t)), None)
        if bad is not None:
            return f"{path.name}: line {no + 1}: {bad!r} is not a number"
        if width is None:
            width = len(tokens)
        elif len(tokens) != width:
            return f"{path.name}: line {no + 1} has {len(tokens)} columns, the first data line has {width}"
    return f"{path.name}: could not parse the numeric columns"


def _unit_rows(a: NDArray[np.float64]) -> bool:
    norms = np.linalg.norm(a, axis=1)
    return bool(a.shape[0] > 0 and np.all(np.abs(norms - 1.0) <= 1e-2))


def _read_text(path: Path, pwn: bool = False) -> tuple[NDArray[np.float64], Fields]:
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise ValueError(f"{path.name}: not a text file of numeric columns (it holds binary data)") from None
    try:
        comma, header, start = _text_layout(lines)
    except ValueError as exc:
        raise ValueError(f"{path.name}: {exc}") from exc
    body = [ln for ln in lines[start:] if ln.strip() and not ln.lstrip().startswith("#")]
    try:
        table = np.loadtxt(body, delimiter="," if comma else None, ndmin=2, dtype=np.float64)
    except ValueError:
        raise ValueError(_bad_text_line(path, lines, start, comma)) from None
    if header is None:
        if table.shape[1] < 3:
            raise ValueError(f"{path.name}: expected at least 3 columns (x y z), got {table.shape[1]}")
        if pwn and table.shape[1] < 6:
            raise ValueError(f"{path.name}: a .pwn file has 6 columns (x y z nx ny nz), got {table.shape[1]}")
        normals = table.shape[1] >= 6 and (pwn or _unit_rows(table[:, 3:6]))
        named = [*_COORD_NAMES, *(_NORMAL_NAMES if normals else ())]
        header = [*named, *(f"column_{j}" for j in range(len(named), table.shape[1]))]
    if len(header) != table.shape[1]:
        raise ValueError(f"{path.name}: header names {len(header)} columns but the data has {table.shape[1]}")
    return _columns_to_cloud(table, [h.strip().strip('"').strip("'") for h in header], path.name)


def _columns_to_cloud(table: NDArray[np.float64], header: list[str], source: str) -> tuple[NDArray[np.float64], Fields]:
    index = {name.lower(): j for j, name in enumerate(header)}
    if not all(c in index for c in _COORD_NAMES):
        raise ValueError(f"{source}: the header {header} lacks columns named x, y and z")
    points = as_points(table[:, [index[c] for c in _COORD_NAMES]], source)
    fields: Fields = {}
    used = {index[c] for c in _COORD_NAMES}
    if all(c in index for c in _NORMAL_NAMES):
        fields["normals"] = np.ascontiguousarray(table[:, [index[c] for c in _NORMAL_NAMES]])
        used |= {index[c] for c in _NORMAL_NAMES}
    for j, name in enumerate(header):
        if j not in used:
            fields[name] = np.ascontiguousarray(table[:, j])
    return points, fields


def _read_las(path: Path) -> tuple[NDArray[np.float64], Fields]:
    try:
        import laspy
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("reading .las/.laz files needs laspy and lazrs: pip install 'lbspline_rs[las]'") from exc
    _check_las_header(path)
    try:
        las = laspy.read(str(path))
        points = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)]).astype(np.float64)
        names = [n for n in las.point_format.dimension_names if n not in ("X", "Y", "Z")]
        fields: Fields = {n: np.asarray(las[n], dtype=np.float64) for n in names}
    except Exception as exc:  # laspy's own errors, LAZ decompression errors, truncated data
        raise ValueError(f"{path.name}: not a readable LAS/LAZ file ({_one_line(exc)})") from None
    if all(c in fields for c in _NORMAL_NAMES):
        fields = {"normals": np.column_stack([fields.pop(c) for c in _NORMAL_NAMES]), **fields}
    return as_points(points, path.name), fields


def _laspy() -> Any:
    try:
        import laspy
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("LAS/LAZ files need laspy and lazrs: pip install 'lbspline_rs[las]'") from exc
    return laspy


def las_info(path: PathLike) -> tuple[int, Any]:
    """The point count and the header (a ``laspy.LasHeader``) of a LAS/LAZ file, without its points.

    Raises
    ------
    ValueError
        When ``path`` is not a readable LAS/LAZ file (one line naming it).
    """
    laspy = _laspy()
    p = Path(path)
    _extension(p, (".las", ".laz"))
    if not p.is_file():
        raise FileNotFoundError(f"path: no such file {str(p)!r}")
    _check_las_header(p)
    try:
        with laspy.open(str(p)) as reader:
            header = reader.header
            n = int(header.point_count)
    except Exception as exc:
        raise ValueError(f"{p.name}: not a readable LAS/LAZ file ({_one_line(exc)})") from None
    if not p.suffix.lower() == ".laz":
        # An uncompressed file is a fixed-size record per point: a truncated file is caught here,
        # before any chunk is read (a LAZ file's chunks say so when they are read).
        need = int(header.offset_to_point_data) + n * int(header.point_format.size)
        size = p.stat().st_size
        if size < need:
            raise ValueError(
                f"{p.name}: truncated LAS file: the header announces {n} points ({need} bytes) but the file has {size} bytes"
            )
    return n, header


def _check_las_header(path: Path) -> None:
    """The fixed part of a LAS header, checked before laspy sees it: a corrupt header's counts can
    make a reader allocate without bound (VLR counts of 1e9 in random bytes)."""
    import struct

    size = path.stat().st_size
    with open(path, "rb") as f:
        raw = f.read(227)
    if len(raw) < 227 or raw[:4] != b"LASF":
        raise ValueError(f"{path.name}: not a readable LAS/LAZ file (no LASF signature and 227-byte header)")
    major, minor = raw[24], raw[25]
    header_size, offset, n_vlrs = struct.unpack_from("<HII", raw, 94)
    if major != 1 or minor > 4 or header_size < 227 or not header_size <= offset <= size or n_vlrs * 54 > offset:
        raise ValueError(
            f"{path.name}: not a readable LAS/LAZ file (corrupt header: version {major}.{minor}, header size "
            f"{header_size}, point data at {offset} of {size} bytes, {n_vlrs} VLRs)"
        )


def read_las_chunk(
    path: PathLike, start: int, count: int, *, offset: Any = None, chunk: int | None = None
) -> tuple[NDArray[np.float64], Any]:
    """Read ``count`` points from point ``start`` of a LAS/LAZ file, keeping every attribute.

    Parameters
    ----------
    path : str or path-like
        A ``.las`` or ``.laz`` file (LAZ needs ``lazrs``; its chunk table makes the seek cheap).
    start, count : int
        The points ``start .. start + count - 1`` in file order.
    offset : (3,) array_like, optional
        Subtracted from the coordinates after the file's scales and offsets are applied. Georeferenced
        coordinates (1e5–1e7 m) keep only millimetres of a float64's digits once squared in a fit;
        de-meaned coordinates keep them all (docs/architecture.md, Scale-out).
    chunk : int, optional
        The chunk's number, named in the error of an unreadable chunk.

    Returns
    -------
    points : (count, 3) ndarray of float64
        Coordinates minus ``offset``.
    record : laspy.ScaleAwarePointRecord
        The chunk's points with all their dimensions (intensity, returns, classification, GPS time,
        colours, extra bytes), as the file stores them.

    Raises
    ------
    ValueError
        A truncated or corrupt file: one line naming the file, the chunk and its points.
    """
    laspy = _laspy()
    p = Path(path)
    what = f"{p.name}: chunk {chunk if chunk is not None else start} (points {start}..{start + count - 1})"
    _check_las_header(p)
    try:
        with laspy.open(str(p)) as reader:
            if start:
                reader.seek(int(start))
            record = reader.read_points(int(count))
    except Exception as exc:  # laspy's own errors, LAZ decompression errors, truncated data
        raise ValueError(f"{what}: not readable ({_one_line(exc)})") from None
    if len(record) != count:
        raise ValueError(f"{what}: the file ends after {len(record)} of the chunk's {count} points (truncated)")
    points = np.column_stack([np.asarray(record.x), np.asarray(record.y), np.asarray(record.z)]).astype(
        np.float64, copy=False
    )
    if offset is not None:
        points -= np.asarray(offset, dtype=np.float64).reshape(1, 3)
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{what}: non-finite coordinates")
    return points, record


def las_fields(record: Any) -> Fields:
    """Every dimension of a laspy point record except X, Y, Z, as float64 arrays (normals grouped)."""
    names = [n for n in record.point_format.dimension_names if n not in ("X", "Y", "Z")]
    fields: Fields = {n: np.asarray(record[n], dtype=np.float64) for n in names}
    if all(c in fields for c in _NORMAL_NAMES):
        fields = {"normals": np.column_stack([fields.pop(c) for c in _NORMAL_NAMES]), **fields}
    return fields


def las_header_for(points: NDArray[np.float64]) -> Any:
    """A LAS 1.4 header (point format 6) whose scale keeps float64 coordinates to about 1e-9 of the extent."""
    laspy = _laspy()
    header = laspy.LasHeader(point_format=6, version="1.4")
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    extent = float(np.max(hi - lo)) if points.shape[0] else 1.0
    # X = (x - offset) / scale must fit an int32: half the extent over 2e9 steps, rounded up to a power of ten.
    scale = 10.0 ** math.ceil(math.log10(max(extent, 1e-300) / 2e9))
    header.offsets = centre
    header.scales = np.full(3, scale)
    return header


class LasExtraWriter:
    """Stream points into a LAS/LAZ file with extra dimensions (float32), chunk by chunk, atomically.

    Parameters
    ----------
    path : str or path-like
        ``.las`` or ``.laz``; written to a temporary file beside it and renamed on :meth:`close`.
    header : laspy.LasHeader
        The template (an input file's header keeps its point format, scales, offsets and VLRs).
    extra : sequence of str
        Names of the float32 extra dimensions to add (those the template already has are reused).
    """

    def __init__(self, path: PathLike, header: Any, extra: tuple[str, ...] | list[str]) -> None:
        laspy = _laspy()
        self.path = Path(path)
        _extension(self.path, (".las", ".laz"))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        header = copy.deepcopy(header)
        have = set(header.point_format.dimension_names)
        new = [laspy.ExtraBytesParams(name=n, type=np.float32) for n in extra if n not in have]
        if new:
            header.add_extra_dims(new)
        header.point_count = 0
        self.header = header
        self.extra = tuple(extra)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=self.path.suffix, dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        self._writer = laspy.open(
            str(self._tmp), mode="w", header=header, do_compress=self.path.suffix.lower() == ".laz"
        )
        self.count = 0

    def write(self, record: Any, values: Mapping[str, Any], points: Any = None) -> None:
        """Append points: ``record`` (a laspy record of the template's format or its raw structured
        array, or None with ``points`` (n, 3) for a new cloud) and one ``(n,)`` array per extra
        dimension."""
        laspy = _laspy()
        n = len(record) if record is not None else int(np.asarray(points).shape[0])
        out = laspy.ScaleAwarePointRecord.zeros(n, header=self.header)
        if isinstance(record, np.ndarray):  # the raw structured array of a record of the same format
            for name in record.dtype.names or ():
                out.array[name] = record[name]
        elif record is not None:
            for name in record.point_format.dimension_names:
                out[name] = record[name]
        else:
            pts = np.asarray(points, dtype=np.float64)
            out.x, out.y, out.z = pts[:, 0], pts[:, 1], pts[:, 2]
        for name in self.extra:
            v = np.asarray(values[name])
            if v.shape != (n,):
                raise ValueError(f"{name}: expected shape ({n},), got {v.shape}")
            out[name] = v.astype(np.float32)
        self._writer.write_points(out)
        self.count += n

    def close(self) -> Path:
        """Finish the file and move it into place."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file."""
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.close()
            self._writer = None
        with contextlib.suppress(OSError):
            os.unlink(self._tmp)

    def __enter__(self) -> LasExtraWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_las(path: PathLike, points: Any, normals: Any = None, **scalars: Any) -> Path:
    """Write a LAS/LAZ file: the points (LAS 1.4, point format 6), normals as extra dimensions
    ``nx ny nz`` and every scalar as a float32 extra dimension named by its keyword.

    :func:`read_points` reads it back: normals as ``"normals"``, scalars under their names (to
    float32 precision; coordinates to about 1e-9 of the extent).
    """
    pts = as_points(points, "points")
    nrm = _check_normals(normals, pts.shape[0])
    fields = _check_fields(scalars, pts.shape[0], reserved=_COORD_NAMES + _NORMAL_NAMES + ("points", "normals"))
    values: dict[str, Any] = dict(fields)
    if nrm is not None:
        values = {**{c: nrm[:, j] for j, c in enumerate(_NORMAL_NAMES)}, **values}
    with LasExtraWriter(path, las_header_for(pts), list(values)) as w:
        w.write(None, values, points=pts)
    return Path(path)


def _read_e57(path: Path) -> tuple[NDArray[np.float64], Fields]:
    try:
        import pye57
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("reading .e57 files needs pye57: pip install 'lbspline_rs[e57]'") from exc
    names = {
        "intensity": "intensity",
        "colorRed": "red",
        "colorGreen": "green",
        "colorBlue": "blue",
    }
    try:
        e57 = pye57.E57(str(path))
        parts: list[dict[str, NDArray[np.float64]]] = []
        for k in range(e57.scan_count):
            header = e57.get_header(k)
            scan = e57.read_scan(
                k,
                intensity="intensity" in header.point_fields,
                colors="colorRed" in header.point_fields,
                ignore_missing_fields=True,
            )
            parts.append({key: np.asarray(v, dtype=np.float64) for key, v in scan.items()})
    except Exception as exc:  # libE57 errors on corrupt or truncated files
        raise ValueError(f"{path.name}: not a readable E57 file ({_one_line(exc)})") from None
    if not parts:
        raise ValueError(f"{path.name}: the E57 file holds no scan")
    points = np.concatenate([np.column_stack([q["cartesianX"], q["cartesianY"], q["cartesianZ"]]) for q in parts])
    fields: Fields = {}
    for key, name in names.items():
        if all(key in q for q in parts):
            fields[name] = np.concatenate([q[key] for q in parts])
    return as_points(points, path.name), fields


# --------------------------------------------------------------------------------------------------
# writing single clouds
# --------------------------------------------------------------------------------------------------


def write_ply(path: PathLike, points: Any, normals: Any = None, *, dtype: Any = np.float64, **scalars: Any) -> Path:
    """Write a binary little-endian PLY file with optional normals and per-point scalars.

    Parameters
    ----------
    path : str or path-like
        Target file; must end in ``.ply``. Written atomically (temporary file, then rename).
    points : (N, 3) array_like
        Coordinates.
    normals : (N, 3) array_like, optional
        Stored as properties ``nx ny nz``.
    dtype : {numpy.float64, numpy.float32}, optional
        Storage type of every property (``double`` or ``float`` in the header).
    **scalars : (N,) array_like
        Per-point scalars, each stored as a property named by its keyword (e.g. ``mean_curvature=H``).

    Returns
    -------
    pathlib.Path
        The written file.

    Raises
    ------
    ValueError
        Wrong shapes, non-finite values, a reserved or malformed scalar name, or a bad ``dtype``.
    """
    p = Path(path)
    _extension(p, (".ply",))
    pts = as_points(points, "points")
    n = pts.shape[0]
    nrm = _check_normals(normals, n)
    fields = _check_fields(scalars, n, reserved=_COORD_NAMES + _NORMAL_NAMES)
    dt = _float_dtype(dtype)
    columns: dict[str, NDArray[np.float64]] = {c: pts[:, j] for j, c in enumerate(_COORD_NAMES)}
    if nrm is not None:
        columns.update({c: nrm[:, j] for j, c in enumerate(_NORMAL_NAMES)})
    columns.update(fields)
    record = np.empty(n, dtype=[(name, dt.newbyteorder("<")) for name in columns])
    for name, col in columns.items():
        record[name] = col
    ply_type = "double" if dt == np.float64 else "float"
    header = ["ply", "format binary_little_endian 1.0", "comment written by lbspline_rs", f"element vertex {n}"]
    header += [f"property {ply_type} {name}" for name in columns]
    header.append("end_header")
    with _atomic_open(p) as handle:
        handle.write(("\n".join(header) + "\n").encode("ascii"))
        handle.write(record.tobytes())
    return p


def write_points(path: PathLike, points: Any, normals: Any = None, **scalars: Any) -> Path:
    """Write a point cloud in the format given by the extension of ``path``.

    Parameters
    ----------
    path : str or path-like
        ``.ply`` (binary float64, see :func:`write_ply`), ``.xyz``/``.txt``/``.pwn`` (space separated,
        header line ``x y z [nx ny nz] names...``), ``.csv`` (comma separated, same header), ``.npy``
        (points only), ``.npz`` (arrays ``points``, ``normals`` and one per scalar) or ``.las``/``.laz``
        (:func:`write_las`). E57 is read only.
    points : (N, 3) array_like
        Coordinates.
    normals : (N, 3) array_like, optional
        Unit normals.
    **scalars : (N,) array_like
        Per-point scalars.

    Returns
    -------
    pathlib.Path
        The written file, which :func:`read_points` reads back to the same values (text files carry
        17 significant digits, so float64 values survive exactly).

    Raises
    ------
    ValueError
        Unknown or read-only (``.e57``) extension, wrong shapes, or normals/scalars for ``.npy``.
    """
    if Path(path).suffix.lower() == ".e57":
        raise ValueError(f"path: E57 scans are read only, not written ({str(path)!r}); write .ply, .las or .npz")
    ext = _extension(path, WRITE_EXTENSIONS)
    if ext == ".ply":
        return write_ply(path, points, normals, **scalars)
    if ext in (".las", ".laz"):
        return write_las(path, points, normals, **scalars)
    p = Path(path)
    pts = as_points(points, "points")
    nrm = _check_normals(normals, pts.shape[0])
    fields = _check_fields(scalars, pts.shape[0], reserved=_COORD_NAMES + _NORMAL_NAMES + ("points", "normals"))
    if ext == ".npy":
        if nrm is not None or fields:
            raise ValueError("path: an .npy file holds the points only; use .npz to store normals or scalars")
        with _atomic_open(p) as handle:
            np.save(handle, pts)
    elif ext == ".npz":
        arrays = {"points": pts, **({"normals": nrm} if nrm is not None else {}), **fields}
        with _atomic_open(p) as handle:
            np.savez(handle, **arrays)  # type: ignore[arg-type]
    else:
        names = [*_COORD_NAMES, *(_NORMAL_NAMES if nrm is not None else ()), *fields]
        table = np.column_stack([pts, *([nrm] if nrm is not None else []), *fields.values()])
        sep = "," if ext == ".csv" else " "
        with _atomic_open(p, "w") as handle:
            np.savetxt(handle, table, fmt="%.17g", delimiter=sep, header=sep.join(names), comments="")
    return p


# --------------------------------------------------------------------------------------------------
# column stores: Zarr and Parquet
# --------------------------------------------------------------------------------------------------


def geometry_values(
    normals: Any, mean_curvature: Any, gaussian_curvature: Any, principal_curvatures: Any, confidence: Any
) -> dict[str, NDArray[np.float32]]:
    """The :data:`GEOMETRY_FIELDS` columns (float32) of a geometry: what the LAS/LAZ writers add as
    extra dimensions and the Zarr/Parquet writers as columns."""
    n = np.asarray(normals)
    k = np.asarray(principal_curvatures)
    cols = (n[:, 0], n[:, 1], n[:, 2], mean_curvature, gaussian_curvature, k[:, 0], k[:, 1], confidence)
    return {name: np.asarray(v, dtype=np.float32) for name, v in zip(GEOMETRY_FIELDS, cols)}


def las_record(array: Any, header: Any) -> Any:
    """The laspy record (``ScaleAwarePointRecord``) of ``header``'s point format, scales and offsets
    over ``array``, its raw structured array (``record.array``: what pickles between processes,
    where laspy's record objects do not). ``array=None`` gives one zero point (for the dtypes)."""
    laspy = _laspy()
    raw = np.zeros(1, dtype=header.point_format.dtype()) if array is None else np.asarray(array)
    return laspy.ScaleAwarePointRecord(raw, header.point_format, header.scales, header.offsets)


def las_attributes(record: Any) -> dict[str, NDArray[Any]]:
    """Every dimension of a laspy point record except X, Y, Z, in the dtype laspy gives it (bit
    fields unpacked, scaled extra bytes as floats): the attributes a column store keeps."""
    return {
        name: np.asarray(record[name]) for name in record.point_format.dimension_names if name not in ("X", "Y", "Z")
    }


def table_columns(
    points: Any, attributes: Mapping[str, Any] | None, values: Mapping[str, Any]
) -> dict[str, NDArray[Any]]:
    """The columns of a Zarr/Parquet output, in order: ``x y z`` (float64, the file's own
    coordinates), the input's attributes, then the geometry ``values`` (an attribute of the same
    name as a geometry field, e.g. the normals of an earlier run, is replaced by the new value)."""
    pts = np.asarray(points, dtype=np.float64)
    cols: dict[str, NDArray[Any]] = {c: np.ascontiguousarray(pts[:, j]) for j, c in enumerate(_COORD_NAMES)}
    for name, v in (attributes or {}).items():
        if name not in values and name not in cols:
            cols[name] = np.ascontiguousarray(v)
    cols.update({name: np.ascontiguousarray(v) for name, v in values.items()})
    return cols


def _table_format(path: Path, name: str) -> str:
    return _extension(path, TABLE_EXTENSIONS, name)[1:]


def _is_table_store(path: Path, fmt: str) -> bool:
    """Whether ``path`` is a store this module wrote (so that writing over it is safe)."""
    if not path.is_dir():
        return False
    if fmt == "zarr":
        return (path / "zarr.json").is_file() or (path / ".zgroup").is_file()
    return all(p.suffix == ".parquet" and p.is_file() for p in path.iterdir())


def check_table_path(path: PathLike, name: str = "output") -> Path:
    """Check that a Zarr/Parquet output can be written at ``path`` before any work is done.

    Raises
    ------
    ValueError
        An extension other than :data:`TABLE_EXTENSIONS`, or a parent that is not a folder.
    FileExistsError
        ``path`` is a folder that is not a Zarr store or Parquet dataset (it is never replaced).
    """
    p = Path(path)
    fmt = _table_format(p, name)
    parent = p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{name}: cannot write {str(p)!r}: {str(parent)!r} is not a folder")
    if p.is_dir() and not _is_table_store(p, fmt):
        raise FileExistsError(
            f"{name}: {str(p)!r} is a folder that is not a {'Zarr store' if fmt == 'zarr' else 'Parquet dataset'}; "
            "remove it or choose another path"
        )
    return p


def _zarr() -> Any:
    try:
        import zarr
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("writing .zarr stores needs zarr: pip install 'lbspline_rs[zarr]'") from exc
    return zarr


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("writing .parquet datasets needs pyarrow: pip install 'lbspline_rs[parquet]'") from exc
    return pa, pq


@dataclass(frozen=True)
class TableWriter:
    """A Zarr store or Parquet dataset of ``n_rows`` rows written chunk by chunk, atomically.

    Chunk ``c`` holds rows ``c * chunk_rows`` to ``min(n_rows, (c + 1) * chunk_rows) - 1``. The
    chunks may be written in any order and by any process: the writer is a small picklable value
    (paths and the schema), so Dask tasks can each write their own chunk. Every chunk's files are
    written to temporary names and renamed, so a chunk is never half written and a retried task
    replaces its own chunk instead of adding rows; the store is built in a staging folder beside
    ``path`` and appears at ``path`` only at :meth:`commit`.

    Use :meth:`create` (on the client), :meth:`write_chunk` (anywhere), then :meth:`commit` or
    :meth:`abort` (on the client).

    Attributes
    ----------
    path : str
        The target, ``.zarr`` or ``.parquet``.
    staging : str
        The folder the chunks are written to.
    schema : tuple of (name, dtype string)
        The columns, in order.
    n_rows, chunk_rows : int
    """

    path: str
    staging: str
    schema: tuple[tuple[str, str], ...]
    n_rows: int
    chunk_rows: int

    @property
    def format(self) -> str:
        """``"zarr"`` or ``"parquet"``."""
        return Path(self.path).suffix.lower()[1:]

    @property
    def n_chunks(self) -> int:
        """Number of chunks."""
        return max(1, math.ceil(self.n_rows / self.chunk_rows))

    @classmethod
    def create(
        cls,
        path: PathLike,
        schema: Mapping[str, Any],
        n_rows: int,
        chunk_rows: int,
        attrs: Mapping[str, Any] | None = None,
    ) -> TableWriter:
        """Start a store at ``path`` (checked by :func:`check_table_path`) for columns ``schema``
        (name to dtype), ``n_rows`` rows in chunks of ``chunk_rows``; ``attrs`` (JSON values) go to
        the Zarr group's attributes or the Parquet schema's metadata."""
        p = check_table_path(path)
        if int(n_rows) < 1 or int(chunk_rows) < 1:
            raise ValueError(f"{p.name}: need at least one row and one row per chunk, got {n_rows} and {chunk_rows}")
        p.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent))
        cols = tuple((str(k), np.dtype(v).str) for k, v in schema.items())
        for k, _ in cols:
            if not _NAME_RE.match(k):
                raise ValueError(f"{p.name}: malformed column name {k!r}")
        writer = cls(str(p), str(staging), cols, int(n_rows), int(chunk_rows))
        meta = {"columns": [k for k, _ in cols], **dict(attrs or {})}
        try:
            if writer.format == "zarr":
                zarr = _zarr()
                group = zarr.open_group(str(staging), mode="w", zarr_format=3, attributes={"lbspline_rs": meta})
                for k, dt in cols:
                    group.create_array(k, shape=(writer.n_rows,), chunks=(writer.chunk_rows,), dtype=dt, fill_value=0)
            else:
                _pyarrow()
                import json

                (staging / "_lbspline_meta.json").write_text(json.dumps(meta))
        except BaseException:
            writer.abort()
            raise
        return writer

    def rows(self, c: int) -> tuple[int, int]:
        """The first row and the row count of chunk ``c``."""
        a = int(c) * self.chunk_rows
        return a, min(self.chunk_rows, self.n_rows - a)

    def write_chunk(self, c: int, columns: Mapping[str, Any]) -> None:
        """Write chunk ``c``: every column of the schema, each of the chunk's row count."""
        a, m = self.rows(c)
        if not 0 <= c < self.n_chunks:
            raise ValueError(f"{Path(self.path).name}: chunk {c} out of range (the store has {self.n_chunks})")
        names = [k for k, _ in self.schema]
        if set(columns) != set(names):
            raise ValueError(
                f"{Path(self.path).name}: chunk {c} has columns {sorted(columns)}, the store {sorted(names)}"
            )
        arrays = {}
        for k, dt in self.schema:
            v = np.asarray(columns[k])
            if v.shape != (m,):
                raise ValueError(
                    f"{Path(self.path).name}: chunk {c} column {k!r}: expected shape ({m},), got {v.shape}"
                )
            arrays[k] = np.ascontiguousarray(v, dtype=np.dtype(dt))
        if self.format == "zarr":
            zarr = _zarr()
            group = zarr.open_group(self.staging, mode="r+")
            # One whole chunk per array: zarr's local store writes each chunk file to a temporary
            # name and renames it, so a retried chunk replaces its own files.
            for k, v in arrays.items():
                group[k][a : a + m] = v
            return
        pa, pq = _pyarrow()
        schema = pa.schema(
            [pa.field(k, pa.from_numpy_dtype(np.dtype(dt))) for k, dt in self.schema],
            metadata={b"lbspline_rs": (Path(self.staging) / "_lbspline_meta.json").read_bytes()},
        )
        table = pa.Table.from_arrays([pa.array(arrays[k]) for k in names], schema=schema)
        with _atomic_open(Path(self.staging) / f"part-{c:06d}.parquet") as handle:
            pq.write_table(table, handle, row_group_size=max(m, 1))

    def commit(self) -> Path:
        """Check that every chunk was written, then move the store into place (an earlier store at
        ``path`` is replaced).

        Raises
        ------
        RuntimeError
            A chunk is missing (the staging folder is kept for inspection until :meth:`abort`).
        """
        staging, target = Path(self.staging), Path(self.path)
        if self.format == "parquet":
            have = {p.name for p in staging.glob("part-*.parquet")}
            missing = [c for c in range(self.n_chunks) if f"part-{c:06d}.parquet" not in have]
            if missing:
                raise RuntimeError(f"{target.name}: chunk(s) {missing[:5]} were never written")
            (staging / "_lbspline_meta.json").unlink()
        check_table_path(target)
        old = None
        if target.exists() or target.is_symlink():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
            os.replace(target, old / target.name)
        os.replace(staging, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return target

    def abort(self) -> None:
        """Remove the staging folder (nothing appears at ``path``)."""
        shutil.rmtree(self.staging, ignore_errors=True)


def write_table(
    path: PathLike, columns: Mapping[str, Any], *, chunk_rows: int = 1_000_000, attrs: Mapping[str, Any] | None = None
) -> Path:
    """Write equal-length 1-D ``columns`` as a Zarr store or Parquet dataset (by the extension of
    ``path``), in chunks of ``chunk_rows`` rows, atomically (see :class:`TableWriter`).

    Returns
    -------
    pathlib.Path
        The written store.
    """
    cols = {k: np.asarray(v) for k, v in columns.items()}
    lengths = {v.shape for v in cols.values()}
    if len(lengths) != 1 or len(next(iter(lengths))) != 1:
        raise ValueError(f"columns: expected equal-length 1-D arrays, got shapes {sorted(lengths)}")
    n = int(next(iter(lengths))[0])
    writer = TableWriter.create(path, {k: v.dtype for k, v in cols.items()}, n, chunk_rows, attrs)
    try:
        for c in range(writer.n_chunks):
            a, m = writer.rows(c)
            writer.write_chunk(c, {k: v[a : a + m] for k, v in cols.items()})
        return writer.commit()
    finally:
        writer.abort()


# --------------------------------------------------------------------------------------------------
# ParaView time series
# --------------------------------------------------------------------------------------------------


def _vtk_type(arr: NDArray[Any]) -> str:
    return {"f8": "Float64", "f4": "Float32", "i8": "Int64"}[arr.dtype.str[1:]]


def _vtp_bytes(
    points: NDArray[Any], normals: NDArray[Any] | None, fields: Mapping[str, NDArray[Any]], time: float
) -> bytes:
    """A VTK XML PolyData file (raw appended data, UInt64 headers) with one vertex cell per point."""
    n = points.shape[0]
    blocks: list[bytes] = []
    offset = 0

    def array_xml(name: str, arr: NDArray[Any], extra: str = "") -> str:
        nonlocal offset
        arr = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<"))
        comps = 1 if arr.ndim == 1 else arr.shape[1]
        data = arr.tobytes()
        blocks.append(np.array(len(data), dtype="<u8").tobytes() + data)
        xml = (
            f'<DataArray type="{_vtk_type(arr)}" Name={quoteattr(name)} NumberOfComponents="{comps}" '
            f'format="appended" offset="{offset}"{extra}/>'
        )
        offset += 8 + len(data)
        return xml

    time_xml = array_xml("TimeValue", np.array([time], dtype=np.float64), ' NumberOfTuples="1"')
    points_xml = array_xml("Points", points)
    conn_xml = array_xml("connectivity", np.arange(n, dtype=np.int64))
    offs_xml = array_xml("offsets", np.arange(1, n + 1, dtype=np.int64))
    pd_arrays = ([array_xml("Normals", normals)] if normals is not None else []) + [
        array_xml(k, v) for k, v in fields.items()
    ]
    scalars = next((k for k, v in fields.items() if v.ndim == 1), None)
    attrs = (' Normals="Normals"' if normals is not None else "") + (
        f" Scalars={quoteattr(scalars)}" if scalars else ""
    )
    xml = "\n".join(
        [
            '<?xml version="1.0"?>',
            '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
            "<PolyData>",
            f"<FieldData>{time_xml}</FieldData>",
            f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="0">',
            f"<Points>{points_xml}</Points>",
            f"<Verts>{conn_xml}{offs_xml}</Verts>",
            f"<PointData{attrs}>{''.join(pd_arrays)}</PointData>",
            "</Piece>",
            "</PolyData>",
            '<AppendedData encoding="raw">',
            "_",
        ]
    ).encode("utf-8")
    return xml + b"".join(blocks) + b"\n</AppendedData>\n</VTKFile>\n"


def _as_time(value: Any) -> float:
    t = as_float_array(value, "time", finite=False)
    if t.ndim != 0:
        raise ValueError(f"time: expected a number, got an array of shape {t.shape}")
    if not np.isfinite(t):
        raise ValueError(f"time: must be finite, got {float(t)}")
    return float(t)


class TimeSeriesWriter:
    """Write a moving point cloud as a ParaView time series: one ``.vtp`` per step and a ``.pvd`` index.

    Parameters
    ----------
    folder : str or path-like
        Output folder, created when missing. Steps go to ``{prefix}_{index:06d}.vtp`` and the index to
        ``{prefix}.pvd``; both are written atomically, and the index is rewritten after every step so
        that an interrupted run still opens in ParaView.
    prefix : str, optional
        File name stem (default ``"cloud"``).
    dtype : {numpy.float64, numpy.float32}, optional
        Storage type of coordinates, normals and fields.

    Examples
    --------
    >>> with TimeSeriesWriter("out") as series:                       # doctest: +SKIP
    ...     for t, x, n, H in steps:
    ...         series.write(t, x, normals=n, mean_curvature=H)
    """

    def __init__(self, folder: PathLike, prefix: str = "cloud", dtype: Any = np.float64) -> None:
        if not _NAME_RE.match(prefix):
            raise ValueError(f"prefix: expected a plain file name stem, got {prefix!r}")
        self.folder = Path(folder)
        self.prefix = prefix
        self.dtype = _float_dtype(dtype)
        self.steps: list[tuple[float, Path]] = []
        self.closed = False
        self.folder.mkdir(parents=True, exist_ok=True)

    @property
    def index_path(self) -> Path:
        """Path of the ``.pvd`` index file."""
        return self.folder / f"{self.prefix}.pvd"

    def write(self, time: float, points: Any, normals: Any = None, **fields: Any) -> Path:
        """Write one step and update the index.

        Parameters
        ----------
        time : float
            Simulated time of the step; must be finite and larger than the previous step's.
        points : (N, 3) array_like
            Coordinates at this step (N may change between steps).
        normals : (N, 3) array_like, optional
            Stored as the point data ``Normals`` (ParaView's normals attribute).
        **fields : (N,) or (N, k) array_like
            Per-point scalars or vectors (k <= 9), stored under their keyword names.

        Returns
        -------
        pathlib.Path
            The written ``.vtp`` file.
        """
        if self.closed:
            raise ValueError("TimeSeriesWriter: write() after close()")
        tval = _as_time(time)
        if self.steps and tval <= self.steps[-1][0]:
            raise ValueError(f"time: must increase from step to step, got {tval!r} after {self.steps[-1][0]!r}")
        pts = as_points(points, "points")
        nrm = _check_normals(normals, pts.shape[0])
        flds = _check_fields(fields, pts.shape[0], max_components=9, reserved=("normals", "points"))
        cast = {k: v.astype(self.dtype) for k, v in flds.items()}
        content = _vtp_bytes(pts.astype(self.dtype), None if nrm is None else nrm.astype(self.dtype), cast, tval)
        path = self.folder / f"{self.prefix}_{len(self.steps):06d}.vtp"
        with _atomic_open(path) as handle:
            handle.write(content)
        self.steps.append((tval, path))
        self._write_index()
        return path

    def _write_index(self) -> None:
        rows = [f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(p.name)}/>' for t, p in self.steps]
        text = "\n".join(
            [
                '<?xml version="1.0"?>',
                '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
                "  <Collection>",
            ]
            + rows
            + ["  </Collection>", "</VTKFile>", ""]
        )
        with _atomic_open(self.index_path, "w") as handle:
            handle.write(text)

    def close(self) -> Path:
        """Write the ``.pvd`` index (also for a series without steps) and refuse further writes.

        Returns
        -------
        pathlib.Path
            The index file.
        """
        if not self.closed:
            self._write_index()
            self.closed = True
        return self.index_path

    def __enter__(self) -> TimeSeriesWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
