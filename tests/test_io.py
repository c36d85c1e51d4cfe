"""File formats: every written file is read back by an independent reader and compared exactly.

Independent readers: ``plyfile`` and ``meshio`` for PLY, ``numpy.loadtxt``/``numpy.load`` for text and
numpy files, the ``vtk`` package for ``.vtp`` when installed (otherwise a small XML + ``numpy.frombuffer``
parser written here from the VTK file-format specification), ``xml.etree`` for ``.pvd``. Files written by
those libraries are read with :func:`lbspline_rs.io.read_points`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from lbspline_rs import io


@pytest.fixture
def plyfile():
    """The independent PLY reader/writer (in the ``test`` extra); PLY tests skip without it."""
    return pytest.importorskip("plyfile")


@pytest.fixture
def cloud() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    x = rng.normal(size=(257, 3)) * [1.0, 2.0, 1e-3] + [0.0, 0.0, 1e6]  # awkward scales on purpose
    n = rng.normal(size=(257, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return x, n, rng.normal(size=257), rng.uniform(-1e-300, 1e300, size=257)


# ------------------------------------------------------------------------------------------- PLY


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_write_ply_read_by_plyfile(tmp_path: Path, cloud, dtype, plyfile) -> None:
    x, n, h, k = cloud
    k = k if dtype == np.float64 else h * 2
    path = io.write_ply(tmp_path / "c.ply", x, n, dtype=dtype, mean_curvature=h, K=k)
    ply = plyfile.PlyData.read(str(path))
    assert ply.text is False and ply.byte_order == "<"
    v = ply["vertex"].data
    assert v.dtype.names == ("x", "y", "z", "nx", "ny", "nz", "mean_curvature", "K")
    assert all(v.dtype[name] == np.dtype(dtype) for name in v.dtype.names)
    got = np.column_stack([v[c] for c in "xyz"])
    np.testing.assert_array_equal(got, x.astype(dtype))
    np.testing.assert_array_equal(np.column_stack([v[c] for c in ("nx", "ny", "nz")]), n.astype(dtype))
    np.testing.assert_array_equal(v["mean_curvature"], h.astype(dtype))
    np.testing.assert_array_equal(v["K"], k.astype(dtype))


def test_write_ply_read_by_meshio(tmp_path: Path, cloud) -> None:
    meshio = pytest.importorskip("meshio")
    x, n, h, _ = cloud
    mesh = meshio.read(io.write_ply(tmp_path / "c.ply", x, n, H=h))
    np.testing.assert_array_equal(mesh.points, x)
    np.testing.assert_array_equal(mesh.point_data["H"], h)
    np.testing.assert_array_equal(np.column_stack([mesh.point_data[c] for c in ("nx", "ny", "nz")]), n)


@pytest.mark.parametrize("text", [True, False])
def test_read_ply_written_by_plyfile(tmp_path: Path, cloud, text: bool, plyfile) -> None:
    x, n, h, _ = cloud
    dt = [
        ("x", "f4"),
        ("y", "f4"),
        ("z", "f8"),
        ("nx", "f8"),
        ("ny", "f8"),
        ("nz", "f8"),
        ("quality", "f8"),
        ("label", "u1"),
    ]
    arr = np.empty(len(x), dtype=dt)
    for j, c in enumerate("xyz"):
        arr[c] = x[:, j]
    for j, c in enumerate(("nx", "ny", "nz")):
        arr[c] = n[:, j]
    arr["quality"], arr["label"] = h, np.arange(len(x)) % 7
    face = np.array([([0, 1, 2],)], dtype=[("vertex_indices", "i4", (3,))])
    el = plyfile.PlyElement.describe(arr, "vertex")
    plyfile.PlyData([el, plyfile.PlyElement.describe(face, "face")], text=text).write(str(tmp_path / "p.ply"))
    points, fields = io.read_points(tmp_path / "p.ply")
    assert points.dtype == np.float64 and points.flags.c_contiguous and points.shape == x.shape
    np.testing.assert_array_equal(points[:, :2], x[:, :2].astype("f4").astype("f8"))
    if not text:  # ASCII PLY stores repr-like decimals of float64: compare exactly only for binary
        np.testing.assert_array_equal(points[:, 2], x[:, 2])
        np.testing.assert_array_equal(fields["quality"], h)
    else:
        np.testing.assert_allclose(points[:, 2], x[:, 2], rtol=1e-15)
    assert list(fields) == ["normals", "quality", "label"]
    np.testing.assert_allclose(fields["normals"], n, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(fields["label"], np.arange(len(x)) % 7)


def test_ply_round_trip(tmp_path: Path, cloud, plyfile) -> None:
    x, n, h, k = cloud
    points, fields = io.read_points(io.write_ply(tmp_path / "r.ply", x, n, H=h, K=k))
    np.testing.assert_array_equal(points, x)
    np.testing.assert_array_equal(fields["normals"], n)
    np.testing.assert_array_equal(fields["H"], h)
    np.testing.assert_array_equal(fields["K"], k)


def test_ply_without_vertex_coordinates(tmp_path: Path, plyfile) -> None:
    arr = np.zeros(3, dtype=[("x", "f8"), ("y", "f8")])
    plyfile.PlyData([plyfile.PlyElement.describe(arr, "vertex")]).write(str(tmp_path / "bad.ply"))
    with pytest.raises(ValueError, match=r"bad.ply.*\['z'\]"):
        io.read_points(tmp_path / "bad.ply")


# ------------------------------------------------------------------------------ text and numpy


@pytest.mark.parametrize("ext,sep", [(".xyz", None), (".txt", None), (".csv", ",")])
def test_text_round_trip_and_independent_reader(tmp_path: Path, cloud, ext: str, sep) -> None:
    x, n, h, k = cloud
    path = io.write_points(tmp_path / f"c{ext}", x, n, H=h, K=k)
    header = path.read_text().splitlines()[0]
    assert header.replace(",", " ").split() == ["x", "y", "z", "nx", "ny", "nz", "H", "K"]
    table = np.loadtxt(path, delimiter=sep, skiprows=1)
    np.testing.assert_array_equal(table, np.column_stack([x, n, h, k]))
    points, fields = io.read_points(path)
    np.testing.assert_array_equal(points, x)
    np.testing.assert_array_equal(fields["normals"], n)
    np.testing.assert_array_equal(fields["H"], h)
    np.testing.assert_array_equal(fields["K"], k)


def test_e57_is_refused_as_an_output(tmp_path: Path, cloud) -> None:
    # E57 is read only: writing one must not produce a text file under an .e57 name.
    x = cloud[0]
    with pytest.raises(ValueError, match=r"path: E57 scans are read only.*out\.e57"):
        io.write_points(tmp_path / "out.e57", x)
    assert not (tmp_path / "out.e57").exists()


def test_text_without_header_and_with_comments(tmp_path: Path, cloud) -> None:
    x, _, h, _ = cloud
    path = tmp_path / "plain.xyz"
    np.savetxt(path, np.column_stack([x, h]), fmt="%.17g", header="scanned by hand\nsecond comment")
    points, fields = io.read_points(path)
    np.testing.assert_array_equal(points, x)
    assert list(fields) == ["column_3"]
    np.testing.assert_array_equal(fields["column_3"], h)


def test_text_commented_header_and_column_order(tmp_path: Path, cloud) -> None:
    x, n, h, _ = cloud
    path = tmp_path / "c.csv"
    np.savetxt(
        path,
        np.column_stack([h, x[:, 2], n, x[:, 0], x[:, 1]]),
        fmt="%.17g",
        delimiter=",",
        header="H, Z, NX, NY, NZ, X, Y",
    )  # savetxt prefixes '# '
    points, fields = io.read_points(path)
    np.testing.assert_array_equal(points, x)
    np.testing.assert_array_equal(fields["normals"], n)
    np.testing.assert_array_equal(fields["H"], h)


def test_npy_and_npz_round_trip(tmp_path: Path, cloud) -> None:
    x, n, h, _ = cloud
    np.testing.assert_array_equal(np.load(io.write_points(tmp_path / "c.npy", x)), x)
    points, fields = io.read_points(tmp_path / "c.npy")
    np.testing.assert_array_equal(points, x)
    assert fields == {}
    with np.load(io.write_points(tmp_path / "c.npz", x, n, H=h)) as data:
        assert sorted(data.files) == ["H", "normals", "points"]
        np.testing.assert_array_equal(data["points"], x)
        np.testing.assert_array_equal(data["normals"], n)
    points, fields = io.read_points(tmp_path / "c.npz")
    np.testing.assert_array_equal(points, x)
    np.testing.assert_array_equal(fields["normals"], n)
    np.testing.assert_array_equal(fields["H"], h)


def test_npz_written_by_numpy(tmp_path: Path, cloud) -> None:
    x, _, h, _ = cloud
    np.savez(tmp_path / "a.npz", x.astype(np.float32))
    points, _ = io.read_points(tmp_path / "a.npz")
    np.testing.assert_array_equal(points, x.astype(np.float32).astype(np.float64))
    np.savez(tmp_path / "b.npz", points=x, H=h, dt=np.float64(0.1))
    _, fields = io.read_points(tmp_path / "b.npz")
    assert list(fields) == ["H"]  # the scalar dt is not per-point
    np.savez(tmp_path / "c.npz", a=x, b=x)
    with pytest.raises(ValueError, match="named 'points'"):
        io.read_points(tmp_path / "c.npz")


# ------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda p, x: io.write_ply(p / "a.ply", x.T), r"points: expected an \(N, 3\).*did you mean \.T"),
        (lambda p, x: io.write_ply(p / "a.ply", x, x[:-1]), r"normals: expected shape \(257, 3\)"),
        (lambda p, x: io.write_ply(p / "a.ply", x, H=x[:, 0][:-2]), r"H: expected a per-point array"),
        (lambda p, x: io.write_ply(p / "a.ply", x, nx=x[:, 0]), r"nx: this name is reserved"),
        (lambda p, x: io.write_ply(p / "a.ply", x, **{"bad name": x[:, 0]}), r"'bad name': field names"),
        (lambda p, x: io.write_ply(p / "a.ply", x, dtype=np.int32), r"dtype: expected float32 or float64"),
        (lambda p, x: io.write_ply(p / "a.ply", np.where(x > 1, np.nan, x)), r"points: coordinates must be finite"),
        (lambda p, x: io.write_ply(p / "a.obj", x), r"path: unknown file extension '\.obj'"),
        (lambda p, x: io.write_points(p / "a.vtk", x), r"path: unknown file extension '\.vtk'"),
        (lambda p, x: io.write_points(p / "a.npy", x, x), r"path: an \.npy file holds the points only"),
        (lambda p, x: io.read_points(p / "a.stl"), r"path: unknown file extension '\.stl'"),
        (lambda p, x: io.read_points(p / "missing.ply"), r"no such file"),
    ],
)
def test_bad_input(tmp_path: Path, cloud, call, match: str) -> None:
    with pytest.raises((ValueError, FileNotFoundError), match=match):
        call(tmp_path, cloud[0])
    assert not [f for f in tmp_path.iterdir() if f.name.endswith(".tmp")]  # no temporary files left


def test_bad_text_files(tmp_path: Path) -> None:
    (tmp_path / "two.xyz").write_text("1 2\n3 4\n")
    with pytest.raises(ValueError, match=r"two.xyz: expected at least 3 columns \(x y z\), got 2"):
        io.read_points(tmp_path / "two.xyz")
    (tmp_path / "hdr.csv").write_text("a,b,c\n1,2,3\n")
    with pytest.raises(ValueError, match="lacks columns named x, y and z"):
        io.read_points(tmp_path / "hdr.csv")
    (tmp_path / "ragged.txt").write_text("x y z\n1 2 3\n4 5\n")
    with pytest.raises(ValueError, match="ragged.txt: line 3 has 2 columns, the first data line has 3"):
        io.read_points(tmp_path / "ragged.txt")
    (tmp_path / "empty.txt").write_text("# nothing\n")
    with pytest.raises(ValueError, match="empty.txt: no data lines"):
        io.read_points(tmp_path / "empty.txt")


def test_failed_write_keeps_old_file(tmp_path: Path, cloud, monkeypatch) -> None:
    x, *_ = cloud
    path = io.write_ply(tmp_path / "keep.ply", x)
    before = path.read_bytes()

    def boom(*_a, **_k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(io.os, "fsync", boom)  # fails after the data went to the temporary file
    with pytest.raises(RuntimeError):
        io.write_ply(path, x * 2)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(f.name for f in tmp_path.iterdir()) == ["keep.ply"]


# ------------------------------------------------------------------------ ParaView time series


def _read_vtp_independently(path: Path) -> dict[str, np.ndarray]:
    """Parse a VTK XML PolyData file with raw appended data (VTK file-format spec), without vtk."""
    raw = path.read_bytes()
    start = raw.index(b'<AppendedData encoding="raw">')
    marker = raw.index(b"_", start) + 1
    root = ET.fromstring(raw[:start] + b"</VTKFile>")
    header = np.dtype("<u8") if root.get("header_type") == "UInt64" else np.dtype("<u4")
    types = {"Float64": "<f8", "Float32": "<f4", "Int64": "<i8", "Int32": "<i4"}
    out = {}
    for arr in root.iter("DataArray"):
        off = marker + int(arr.get("offset"))
        nbytes = int(np.frombuffer(raw, header, 1, off)[0])
        data = np.frombuffer(
            raw, types[arr.get("type")], nbytes // np.dtype(types[arr.get("type")]).itemsize, off + header.itemsize
        )
        comps = int(arr.get("NumberOfComponents", "1"))
        out[arr.get("Name")] = data.reshape(-1, comps) if comps > 1 else data
    piece = root.find("PolyData/Piece")
    out["_n_points"], out["_n_verts"] = int(piece.get("NumberOfPoints")), int(piece.get("NumberOfVerts"))
    return out


def _read_vtp_with_vtk(path: Path) -> dict[str, np.ndarray]:
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    poly = reader.GetOutput()
    pd = poly.GetPointData()
    out = {"Points": vtk_to_numpy(poly.GetPoints().GetData())}
    out.update({pd.GetArrayName(i): vtk_to_numpy(pd.GetArray(i)) for i in range(pd.GetNumberOfArrays())})
    out["TimeValue"] = vtk_to_numpy(poly.GetFieldData().GetArray("TimeValue"))
    out["_n_points"], out["_n_verts"] = poly.GetNumberOfPoints(), poly.GetNumberOfVerts()
    if pd.GetNormals() is not None:
        out["_normals_attribute"] = vtk_to_numpy(pd.GetNormals())
    return out


def _series(tmp_path: Path, dtype=np.float64):
    rng = np.random.default_rng(3)
    steps = []
    for i, t in enumerate([0.0, 1e-3, 0.25]):
        n_pts = 100 - 10 * i  # the number of points may change
        x = rng.normal(size=(n_pts, 3))
        steps.append(
            (t, x, x / np.linalg.norm(x, axis=1, keepdims=True), rng.normal(size=n_pts), rng.normal(size=(n_pts, 3)))
        )
    with io.TimeSeriesWriter(tmp_path / "series", prefix="mcf", dtype=dtype) as writer:
        paths = [writer.write(t, x, normals=n, mean_curvature=h, velocity=v) for t, x, n, h, v in steps]
    return writer, paths, steps


@pytest.mark.parametrize("reader", [_read_vtp_independently, _read_vtp_with_vtk])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_time_series_values(tmp_path: Path, reader, dtype) -> None:
    _, paths, steps = _series(tmp_path, dtype)
    for path, (t, x, n, h, v) in zip(paths, steps):
        got = reader(path)
        assert got["_n_points"] == got["_n_verts"] == len(x)
        np.testing.assert_array_equal(got["Points"], x.astype(dtype))
        np.testing.assert_array_equal(got["Normals"], n.astype(dtype))
        np.testing.assert_array_equal(got["mean_curvature"], h.astype(dtype))
        np.testing.assert_array_equal(got["velocity"], v.astype(dtype))
        np.testing.assert_array_equal(got["TimeValue"], [t])
        if "_normals_attribute" in got:
            np.testing.assert_array_equal(got["_normals_attribute"], n.astype(dtype))
        if "connectivity" in got:
            np.testing.assert_array_equal(got["connectivity"], np.arange(len(x)))
            np.testing.assert_array_equal(got["offsets"], np.arange(1, len(x) + 1))


def test_time_series_index(tmp_path: Path) -> None:
    writer, paths, steps = _series(tmp_path)
    root = ET.parse(writer.index_path).getroot()
    assert root.get("type") == "Collection" and writer.index_path.name == "mcf.pvd"
    datasets = root.findall("Collection/DataSet")
    assert [float(d.get("timestep")) for d in datasets] == [s[0] for s in steps]
    assert [writer.index_path.parent / d.get("file") for d in datasets] == paths
    assert all(p.is_file() for p in paths)
    assert not list((tmp_path / "series").glob("*.tmp"))


def test_time_series_index_after_each_step_and_errors(tmp_path: Path) -> None:
    x = np.eye(3)
    writer = io.TimeSeriesWriter(tmp_path / "ts")
    writer.write(0.5, x)
    assert len(ET.parse(writer.index_path).getroot().findall("Collection/DataSet")) == 1  # before close
    with pytest.raises(ValueError, match="time: must increase"):
        writer.write(0.5, x)
    with pytest.raises(ValueError, match=r"time: must be finite, got inf"):
        writer.write(np.inf, x)
    with pytest.raises(ValueError, match=r"normals: expected shape \(3, 3\)"):
        writer.write(1.0, x, normals=x[:2])
    with pytest.raises(ValueError, match=r"u: expected a per-point array"):
        writer.write(1.0, x, u=np.zeros(4))
    with pytest.raises(ValueError, match=r"points: expected an \(N, 3\)"):
        writer.write(1.0, x[:, :2])
    writer.close()
    with pytest.raises(ValueError, match="after close"):
        writer.write(2.0, x)
    with pytest.raises(ValueError, match="prefix"):
        io.TimeSeriesWriter(tmp_path, prefix="a/b")
