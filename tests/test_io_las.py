"""LAS/LAZ in and out for large clouds (issue 20): chunked reading with every attribute, extra-dimension
writing, and errors that name the file and the chunk."""

from __future__ import annotations

from pathlib import Path

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import io

laspy = pytest.importorskip("laspy")
pytest.importorskip("lazrs")

SPHERE = lb.shapes.sphere(4000)
OFFSET = np.array([512_000.0, 5_300_000.0, 250.0])  # georeferenced: UTM metres


def _scan(path: Path, n: int = 4000) -> Path:
    """A point-format-3 scan (GPS time, RGB) with intensity, classification and returns."""
    las = laspy.create(point_format=3, file_version="1.2")
    las.header.offsets = OFFSET
    las.header.scales = [1e-4, 1e-4, 1e-4]
    pts = SPHERE.points[:n] * 50.0 + OFFSET
    las.x, las.y, las.z = pts.T
    las.intensity = np.arange(n) % 65535
    las.classification = (np.arange(n) % 7).astype(np.uint8)
    las.return_number = np.ones(n, dtype=np.uint8)
    las.number_of_returns = np.ones(n, dtype=np.uint8)
    las.gps_time = np.linspace(1e5, 1e5 + 60.0, n)
    las.red, las.green, las.blue = (
        (np.arange(n) % 256 * 257).astype(np.uint16),
        np.zeros(n, np.uint16),
        np.ones(n, np.uint16),
    )
    las.write(str(path))
    return path


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_chunks_cover_the_file_with_every_attribute_and_demeaned(tmp_path: Path, ext: str) -> None:
    path = _scan(tmp_path / f"scan{ext}")
    n, header = io.las_info(path)
    assert n == 4000 and header.point_format.id == 3
    whole = laspy.read(str(path))
    centre = OFFSET + 1.0
    parts, records = [], []
    for c, start in enumerate(range(0, n, 1500)):
        count = min(1500, n - start)
        pts, rec = io.read_las_chunk(path, start, count, offset=centre, chunk=c)
        assert pts.shape == (count, 3)
        parts.append(pts)
        records.append(rec)
    pts = np.concatenate(parts)
    # Scales and offsets applied, then de-meaned: exactly the file's coordinates minus the centre.
    np.testing.assert_array_equal(pts + centre, np.column_stack([whole.x, whole.y, whole.z]))
    assert np.abs(pts).max() < 60.0
    for name in whole.point_format.dimension_names:
        got = np.concatenate([np.asarray(r[name]) for r in records])
        np.testing.assert_array_equal(got, np.asarray(whole[name]), err_msg=name)
    fields = io.las_fields(records[0])
    assert {"intensity", "classification", "gps_time", "red"} <= set(fields)


def test_truncated_las_names_the_file_before_reading(tmp_path: Path) -> None:
    path = _scan(tmp_path / "scan.las")
    raw = path.read_bytes()
    (tmp_path / "cut.las").write_bytes(raw[: len(raw) - 1000])
    with pytest.raises(ValueError, match=r"cut\.las: truncated LAS file: the header announces 4000 points"):
        io.las_info(tmp_path / "cut.las")


def test_truncated_laz_names_the_file_and_the_chunk(tmp_path: Path) -> None:
    path = _scan(tmp_path / "scan.laz")
    raw = path.read_bytes()
    (tmp_path / "cut.laz").write_bytes(raw[: len(raw) // 2])
    n, _ = io.las_info(tmp_path / "cut.laz")  # the header is intact
    # The whole file is one LAZ chunk (50 000 points), so the first of our chunks already fails.
    with pytest.raises(ValueError, match=r"cut\.laz: chunk 0 \(points 0\.\.999\): not readable"):
        for c, start in enumerate(range(0, n, 1000)):
            io.read_las_chunk(tmp_path / "cut.laz", start, 1000, chunk=c)


def test_corrupt_las_header_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "noise.laz").write_bytes(b"LASF" + bytes(range(256)) * 2)
    with pytest.raises(ValueError, match=r"noise\.laz: not a readable LAS/LAZ file"):
        io.las_info(tmp_path / "noise.laz")


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_write_las_extra_dimensions_round_trip(tmp_path: Path, ext: str) -> None:
    pts = SPHERE.points * 1000.0 + OFFSET
    path = io.write_points(tmp_path / f"geo{ext}", pts, SPHERE.normals, H=SPHERE.mean_curvature / 1000.0)
    back, fields = io.read_points(path)
    # Coordinates to the header's scale (1e-9 of the extent rounded up to a power of ten).
    assert np.abs(back - pts).max() <= 1e-6
    np.testing.assert_allclose(fields["normals"], SPHERE.normals, atol=1e-7)
    np.testing.assert_allclose(fields["H"], 1e-3, rtol=1e-7)


def test_extra_writer_keeps_the_input_record(tmp_path: Path) -> None:
    path = _scan(tmp_path / "scan.laz")
    n, header = io.las_info(path)
    _, rec = io.read_las_chunk(path, 0, n)
    with io.LasExtraWriter(tmp_path / "out.laz", header, ["nx", "ny", "nz", "H"]) as w:
        half = n // 2
        w.write(np.asarray(rec.array[:half]), {k: np.full(half, 0.5) for k in ("nx", "ny", "nz", "H")})
        w.write(rec[half:], {k: np.full(n - half, 0.25) for k in ("nx", "ny", "nz", "H")})
    out = laspy.read(str(tmp_path / "out.laz"))
    src = laspy.read(str(path))
    for name in src.point_format.dimension_names:
        np.testing.assert_array_equal(np.asarray(out[name]), np.asarray(src[name]), err_msg=name)
    assert np.asarray(out["H"])[0] == np.float32(0.5) and np.asarray(out["H"])[-1] == np.float32(0.25)
    assert not list(tmp_path.glob(".out.laz.*"))  # the temporary file was renamed into place


def test_extra_writer_aborts_without_a_partial_file(tmp_path: Path) -> None:
    path = _scan(tmp_path / "scan.las")
    _, header = io.las_info(path)
    with (
        pytest.raises(ValueError, match="H: expected shape"),
        io.LasExtraWriter(tmp_path / "o.las", header, ["H"]) as w,
    ):
        _, rec = io.read_las_chunk(path, 0, 10)
        w.write(rec, {"H": np.zeros(3)})
    assert not list(tmp_path.glob("*o.las*"))
