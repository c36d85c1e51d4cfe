"""Zarr stores and Parquet datasets as outputs (issue 20, item 4): io.TableWriter, io.write_table and
the single-process ``lbspline geometry ... -o out.zarr|out.parquet``, read back with zarr and pyarrow
themselves. The Dask file form's stores are tested in tests/test_dask.py."""

from __future__ import annotations

from pathlib import Path

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import cli, io

zarr = pytest.importorskip("zarr")
pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

COLUMNS = {
    "x": np.linspace(512_000.0, 512_001.0, 10),  # georeferenced: float64 digits must survive
    "y": np.arange(10, dtype=np.float64),
    "z": -np.arange(10, dtype=np.float64),
    "classification": (np.arange(10) % 7).astype(np.uint8),
    "H": np.linspace(-1, 1, 10).astype(np.float32),
}


def read_zarr(path: Path) -> dict[str, np.ndarray]:
    group = zarr.open_group(str(path), mode="r")
    return {k: group[k][:] for k in group.attrs["lbspline_rs"]["columns"]}


def read_parquet(path: Path) -> dict[str, np.ndarray]:
    table = pq.read_table(str(path))
    return {k: table.column(k).to_numpy() for k in table.column_names}


READERS = {".zarr": read_zarr, ".parquet": read_parquet}


@pytest.mark.parametrize("ext", [".zarr", ".parquet"])
def test_write_table_round_trip_in_chunks(tmp_path: Path, ext: str) -> None:
    path = io.write_table(tmp_path / f"o{ext}", COLUMNS, chunk_rows=3, attrs={"source": "scan.laz"})
    back = READERS[ext](path)
    assert list(back) == list(COLUMNS)  # the columns in order
    for k, v in COLUMNS.items():
        assert back[k].dtype == v.dtype, k
        np.testing.assert_array_equal(back[k], v, err_msg=k)
    if ext == ".parquet":  # one file per chunk, read in chunk order
        assert sorted(p.name for p in path.iterdir()) == [f"part-{c:06d}.parquet" for c in range(4)]
    else:
        assert zarr.open_group(str(path), mode="r").attrs["lbspline_rs"]["source"] == "scan.laz"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no staging folder left
    # Written again: the earlier store is replaced, not merged.
    short = {k: v[:4] for k, v in COLUMNS.items()}
    io.write_table(path, short, chunk_rows=3)
    assert len(READERS[ext](path)["x"]) == 4


@pytest.mark.parametrize("ext", [".zarr", ".parquet"])
def test_a_retried_chunk_replaces_itself_and_nothing_appears_before_commit(tmp_path: Path, ext: str) -> None:
    target = tmp_path / f"o{ext}"
    w = io.TableWriter.create(target, {k: v.dtype for k, v in COLUMNS.items()}, 10, 4)
    assert w.n_chunks == 3 and w.rows(2) == (8, 2)
    for c in (2, 0, 1, 1):  # any order; chunk 1 twice, as a retried task writes it
        a, m = w.rows(c)
        w.write_chunk(c, {k: v[a : a + m] for k, v in COLUMNS.items()})
        assert not target.exists()
    assert not [p for p in Path(w.staging).rglob("*.tmp")]  # every file renamed into place
    w.commit()
    back = READERS[ext](target)
    for k, v in COLUMNS.items():
        np.testing.assert_array_equal(back[k], v, err_msg=k)
    # A chunk never written: commit refuses and names it; abort leaves nothing behind.
    w2 = io.TableWriter.create(tmp_path / f"p{ext}", {k: v.dtype for k, v in COLUMNS.items()}, 10, 4)
    w2.write_chunk(0, {k: v[:4] for k, v in COLUMNS.items()})
    if ext == ".parquet":
        with pytest.raises(RuntimeError, match=r"p\.parquet: chunk\(s\) \[1, 2\] were never written"):
            w2.commit()
    w2.abort()
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]


def test_bad_table_outputs_name_the_path(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"output: unknown file extension '\.feather' for .*o\.feather"):
        io.check_table_path(tmp_path / "o.feather")
    (tmp_path / "data.zarr").mkdir()
    (tmp_path / "data.zarr" / "mine.txt").write_text("not a store")
    with pytest.raises(FileExistsError, match=r"output: .*data\.zarr' is a folder that is not a Zarr store"):
        io.write_table(tmp_path / "data.zarr", COLUMNS)
    assert (tmp_path / "data.zarr" / "mine.txt").exists()  # never replaced
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match=r"output: cannot write .*file/o\.parquet'.*is not a folder"):
        io.write_table(tmp_path / "file" / "o.parquet", COLUMNS)
    w = io.TableWriter.create(tmp_path / "o.zarr", {"x": np.float64}, 5, 5)
    with pytest.raises(ValueError, match=r"o\.zarr: chunk 0 column 'x': expected shape \(5,\)"):
        w.write_chunk(0, {"x": np.zeros(4)})
    with pytest.raises(ValueError, match=r"o\.zarr: chunk 0 has columns \['y'\]"):
        w.write_chunk(0, {"y": np.zeros(5)})
    w.abort()


@pytest.mark.parametrize("ext", [".zarr", ".parquet"])
def test_cli_single_process_writes_the_columns_of_the_dask_form(tmp_path: Path, capsys, ext: str) -> None:
    pytest.importorskip("lazrs")
    s = lb.shapes.sphere(3000, 2.0)
    intensity = np.arange(3000) % 100
    src = io.write_points(tmp_path / "in.laz", s.points + [512_000.0, 5_300_000.0, 0.0], intensity=intensity)
    out = tmp_path / f"out{ext}"
    assert cli.main(["geometry", str(src), "-o", str(out)]) == 0, capsys.readouterr().err
    back = READERS[ext](out)
    n, _ = io.las_info(src)
    pts, record = io.read_las_chunk(src, 0, n)
    geo = lb.estimate_geometry(pts)
    # The file's own coordinates (float64, not de-meaned), every LAS dimension, the geometry as float32.
    np.testing.assert_array_equal(np.column_stack([back["x"], back["y"], back["z"]]), pts)
    for name, v in io.las_attributes(record).items():
        np.testing.assert_array_equal(back[name], v, err_msg=name)
    np.testing.assert_array_equal(back["intensity"], intensity)
    np.testing.assert_array_equal(np.column_stack([back["nx"], back["ny"], back["nz"]]), geo.normals.astype(np.float32))
    for name, v in (
        ("H", geo.mean_curvature),
        ("K", geo.gaussian_curvature),
        ("k1", geo.principal_curvatures[:, 0]),
        ("k2", geo.principal_curvatures[:, 1]),
        ("quality", geo.quality.confidence),
    ):
        assert back[name].dtype == np.float32
        np.testing.assert_array_equal(back[name], v.astype(np.float32), err_msg=name)
    assert list(back)[-8:] == list(io.GEOMETRY_FIELDS)
    # A bad output: one line naming it, exit code 2, before any fit.
    capsys.readouterr()
    assert cli.main(["geometry", str(src), "-o", str(tmp_path / "out.arrow")]) == 2
    err = capsys.readouterr().err
    assert "output: unknown file extension '.arrow'" in err and ".zarr, .parquet" in err
    (tmp_path / "busy.parquet").mkdir()
    (tmp_path / "busy.parquet" / "notes.txt").write_text("x")
    capsys.readouterr()
    assert cli.main(["geometry", str(src), "-o", str(tmp_path / "busy.parquet")]) == 2
    err = capsys.readouterr().err
    assert "busy.parquet' is a folder that is not a Parquet dataset" in err and "Traceback" not in err
