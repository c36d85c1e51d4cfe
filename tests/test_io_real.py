"""Input as real data comes (issue 18, item 7): PLY with normals and colours, XYZ with normals
(``.pwn``), LAS/LAZ, E57, clouds far from the origin, and truncated or malformed files, which get one
line naming the file and the row or line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import lbspline_rs as lb
import numpy as np
import pytest
from lbspline_rs import io

SPHERE = lb.shapes.sphere(800)


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def test_ply_keeps_normals_and_colours(tmp_path: Path) -> None:
    plyfile = pytest.importorskip("plyfile")
    n = SPHERE.points.shape[0]
    rgb = np.arange(3 * n).reshape(n, 3) % 256
    vertex = np.empty(n, dtype=[(c, "f4") for c in ("x", "y", "z", "nx", "ny", "nz")] + [(c, "u1") for c in "rgb"])
    for j, c in enumerate("xyz"):
        vertex[c] = SPHERE.points[:, j]
        vertex["n" + c] = SPHERE.normals[:, j]
    vertex["r"], vertex["g"], vertex["b"] = rgb.T
    path = tmp_path / "colours.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(vertex, "vertex")]).write(str(path))
    points, fields = io.read_points(path)
    assert np.array_equal(points, SPHERE.points.astype(np.float32))
    assert np.array_equal(fields["normals"], SPHERE.normals.astype(np.float32))
    assert [fields[c].tolist() for c in "rgb"] == [rgb[:, j].tolist() for j in range(3)]


def test_pwn_and_headerless_xyz_with_normals(tmp_path: Path) -> None:
    table = np.c_[SPHERE.points, SPHERE.normals]
    for name in ("cloud.pwn", "cloud.xyz"):
        np.savetxt(tmp_path / name, table)
        points, fields = io.read_points(tmp_path / name)
        assert np.allclose(points, SPHERE.points, atol=1e-15) and np.allclose(fields["normals"], SPHERE.normals)
    # Six columns whose last three are not unit vectors are not taken for normals in an .xyz file.
    np.savetxt(tmp_path / "values.xyz", np.c_[SPHERE.points, 2 * SPHERE.normals])
    _, fields = io.read_points(tmp_path / "values.xyz")
    assert "normals" not in fields and set(fields) == {"column_3", "column_4", "column_5"}
    np.savetxt(tmp_path / "short.pwn", SPHERE.points)
    with pytest.raises(ValueError, match=r"short\.pwn: a \.pwn file has 6 columns"):
        io.read_points(tmp_path / "short.pwn")


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_las_round_trip_keeps_every_attribute(tmp_path: Path, ext: str) -> None:
    laspy = pytest.importorskip("laspy")
    if ext == ".laz":
        pytest.importorskip("lazrs")
    n = SPHERE.points.shape[0]
    offset = np.array([512_000.0, 4_180_000.0, 250.0])  # a UTM-like position
    las = laspy.create(point_format=3, file_version="1.2")
    las.header.offsets = offset
    las.header.scales = [1e-6, 1e-6, 1e-6]
    las.x, las.y, las.z = (SPHERE.points + offset).T
    las.intensity = np.arange(n) % 65535
    las.classification = np.full(n, 2)
    for c in ("nx", "ny", "nz"):
        las.add_extra_dim(laspy.ExtraBytesParams(name=c, type=np.float64))
    las.nx, las.ny, las.nz = SPHERE.normals.T
    las.write(str(tmp_path / f"scan{ext}"))
    points, fields = io.read_points(tmp_path / f"scan{ext}")
    assert np.abs(points - (SPHERE.points + offset)).max() < 1e-6  # the file's scale and offset applied
    assert np.array_equal(fields["normals"], SPHERE.normals)
    assert fields["intensity"].tolist() == list(np.arange(n) % 65535)
    assert set(fields["classification"].tolist()) == {2.0}
    assert {"gps_time", "red", "return_number"} <= set(fields)


def test_e57_scans_are_read(tmp_path: Path) -> None:
    pye57 = pytest.importorskip("pye57")
    path = tmp_path / "scan.e57"
    e57 = pye57.E57(str(path), mode="w")
    pts = SPHERE.points
    intensity = np.linspace(0, 1, pts.shape[0])
    e57.write_scan_raw(
        {"cartesianX": pts[:, 0], "cartesianY": pts[:, 1], "cartesianZ": pts[:, 2], "intensity": intensity}
    )
    e57.close()
    points, fields = io.read_points(path)
    assert np.abs(points - pts).max() < 1e-6
    assert np.abs(fields["intensity"] - intensity).max() < 1e-6


def test_a_cloud_far_from_the_origin_gets_the_geometry_of_the_centred_one() -> None:
    """Coordinates offset by 10^6 (georeferenced LiDAR): the estimate moves the cloud to its centre
    first, so normals and curvatures match those of the centred cloud to the rounding of the offset
    coordinates (1e-10 of the size), far below the accuracy of the fits."""
    e = lb.shapes.ellipsoid(3000, 2.0, 1.0, 1.5)
    ref = lb.estimate_geometry(e.points)
    for offset in ([1e6, -2e6, 3e5], [0.0, 0.0, 4e6]):
        far = lb.estimate_geometry(e.points + np.asarray(offset))
        assert np.abs(far.normals - ref.normals).max() < 1e-6
        assert np.abs(far.mean_curvature - ref.mean_curvature).max() < 1e-5
        assert (np.einsum("ij,ij->i", far.normals, e.normals) > 0).all()
    # A viewpoint is moved with the cloud.
    view = lb.estimate_geometry(e.points + 1e6, orient=np.full(3, 1e6))
    assert (np.einsum("ij,ij->i", view.normals, e.normals) < 0).all()  # towards the centre: inward


def test_truncated_and_malformed_files_get_one_line(tmp_path: Path) -> None:
    pytest.importorskip("plyfile")
    good = tmp_path / "good.ply"
    io.write_ply(good, SPHERE.points, SPHERE.normals)
    data = good.read_bytes()
    (tmp_path / "trunc.ply").write_bytes(data[: len(data) // 2])
    (tmp_path / "noise.npz").write_bytes(os.urandom(600))
    (tmp_path / "noise.npy").write_bytes(os.urandom(600))
    (tmp_path / "noise.xyz").write_bytes(os.urandom(600))
    (tmp_path / "word.xyz").write_text("0 0 0\n1 0 0\n0 1 0\n0 0 one\n")
    (tmp_path / "ragged.csv").write_text("0,0,0\n1,0,0\n0,1\n")
    cases = {
        "trunc.ply": r"trunc\.ply: not a readable PLY file \(.*row \d+.*\)",
        "noise.npz": r"noise\.npz: not a numpy \.npz archive",
        "noise.npy": r"noise\.npy: not a numpy \.npy array",
        "noise.xyz": r"noise\.xyz: not a text file",
        "word.xyz": r"word\.xyz: line 4: 'one' is not a number",
        "ragged.csv": r"ragged\.csv: line 3 has 2 columns, the first data line has 3",
    }
    for name, pattern in cases.items():
        with pytest.raises(ValueError, match=pattern) as info:
            io.read_points(tmp_path / name)
        assert "\n" not in str(info.value)
    if pytest.importorskip("laspy"):
        (tmp_path / "noise.las").write_bytes(os.urandom(600))
        with pytest.raises(ValueError, match=r"noise\.las: not a readable LAS/LAZ file"):
            io.read_points(tmp_path / "noise.las")


def test_the_cli_reports_a_truncated_ply_in_one_line(tmp_path: Path) -> None:
    pytest.importorskip("plyfile")
    good = tmp_path / "good.ply"
    io.write_ply(good, SPHERE.points)
    data = good.read_bytes()
    (tmp_path / "trunc.ply").write_bytes(data[: len(data) - 100])
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "lbspline_rs.cli",
            "geometry",
            str(tmp_path / "trunc.ply"),
            "-o",
            str(tmp_path / "o.ply"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "trunc.ply: not a readable PLY file" in lines[0] and "row" in lines[0]
