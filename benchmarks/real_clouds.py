"""Normals and curvature on noisy and real clouds (issue 18): our defaults against fixed-k jets.

Usage: ``python benchmarks/real_clouds.py [--n 20000] [--data DIR]``

1. Noise: Gaussian noise of 0.125 %, 0.6 % and 1.2 % of the bounding-box diagonal (PCPNet's levels)
   on ``lb.shapes.ellipsoid(n, 2, 1, 1.5)`` and ``lb.shapes.torus(n, 1, 0.3)``; RMS normal angle
   (degrees, sign ignored) and relative RMS error of |H| against the exact values, for our defaults
   (``scale="auto"``), the fine fits alone (``scale="fixed"``) and a quadratic osculating jet (PCA
   frame, least-squares height quadric, as CGAL's ``jet_estimate_normals``; numpy here) at
   k in {16, 32, 64, 112, 256}, all in the same run.
2. Real shapes (with ``--data``, the ``data`` folder of Debian's ``libcgal-demo`` package:
   ``apt-get download libcgal-demo``, ``dpkg -x``, untar ``usr/share/doc/libcgal-dev/data.tar.gz``):
   the vertices of the development set's closed meshes (duplicates removed), against the mesh's
   area-weighted vertex normals: median and 95th-percentile angle (sign ignored) and the fraction of
   normals pointing against the reference, for ``scale="auto"`` and ``"fixed"``, and in the same run
   (when installed) Open3D (PCA, k = 16, ``orient_normals_consistent_tangent_plane(16)``) and CGAL
   (``jet_estimate_normals(18)`` + ``mst_orient_normals(18)``). Their propagation leaves the global
   sign open, so theirs is counted with the better global sign; ours is outward by construction.

Writes ``benchmarks/results/real_clouds.json`` with the date and machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import lbspline_rs as lb  # noqa: E402
from _common import machine, record  # noqa: E402
from lbspline_rs.analysis import osculating_jet  # noqa: E402

LEVELS = (0.00125, 0.006, 0.012)
JET_K = (16, 32, 64, 112, 256)
MESHES = ("bear", "diplodocus", "camel", "hand", "elephant", "man", "cow", "elk", "dino")


def angles(n: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", n, ref)), 0.0, 1.0)))


def h_rel(h: np.ndarray, exact: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.abs(h) - np.abs(exact)) ** 2) / np.mean(exact**2)))


def read_off(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (duplicates removed) and area-weighted vertex normals of an OFF mesh."""
    toks = path.read_text().split()
    i = 1 if toks[0].upper().endswith("OFF") else 0
    nv, nf = int(toks[i]), int(toks[i + 1])
    i += 3
    v = np.array(toks[i : i + 3 * nv], float).reshape(nv, 3)
    i += 3 * nv
    vn = np.zeros_like(v)
    for _ in range(nf):
        k = int(toks[i])
        f = [int(t) for t in toks[i + 1 : i + 1 + k]]
        i += 1 + k
        # skip per-face colours, if any, up to the next face's vertex count
        while i < len(toks) and "." in toks[i]:
            i += 1
        for j in range(1, k - 1):
            nrm = np.cross(v[f[j]] - v[f[0]], v[f[j + 1]] - v[f[0]])
            for q in (f[0], f[j], f[j + 1]):
                vn[q] += nrm
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
    _, first = np.unique(v, axis=0, return_index=True)
    keep = np.sort(first)
    return v[keep], vn[keep]


def noise_table(n: int) -> list[dict]:
    rows = []
    rng = np.random.default_rng(0)
    for name, s in (("ellipsoid", lb.shapes.ellipsoid(n, 2, 1, 1.5)), ("torus", lb.shapes.torus(n, 1, 0.3))):
        diag = float(np.linalg.norm(s.points.max(0) - s.points.min(0)))
        for level in (0.0, *LEVELS):
            pts = s.points + rng.normal(scale=level * diag, size=s.points.shape)
            row: dict = {"shape": name, "noise": level}
            for sc in ("auto", "fixed"):
                t = time.perf_counter()
                g = lb.estimate_geometry(pts, scale=sc)
                row[sc] = {
                    "normal_rms_deg": float(np.sqrt(np.mean(angles(g.normals, s.normals) ** 2))),
                    "h_rel": h_rel(g.mean_curvature, s.mean_curvature),
                    "seconds": time.perf_counter() - t,
                    "inward": float(np.mean(np.einsum("ij,ij->i", g.normals, s.normals) < 0)),
                }
            for k in JET_K:
                nj, hj = osculating_jet(pts, k)
                row[f"jet{k}"] = {
                    "normal_rms_deg": float(np.sqrt(np.mean(angles(nj, s.normals) ** 2))),
                    "h_rel": h_rel(hj, s.mean_curvature),
                }
            jets = [row[f"jet{k}"] for k in JET_K]
            row["best_jet_normal"] = min(j["normal_rms_deg"] for j in jets)
            row["best_jet_h"] = min(j["h_rel"] for j in jets)
            rows.append(row)
            a = row["auto"]
            print(
                f"{name} {level * 100:.3f}%: auto {a['normal_rms_deg']:.3f} deg / {a['h_rel']:.3f} "
                f"(fixed {row['fixed']['normal_rms_deg']:.2f} / {row['fixed']['h_rel']:.3f}); best jet "
                f"{row['best_jet_normal']:.3f} / {row['best_jet_h']:.3f}; ratios "
                f"{a['normal_rms_deg'] / row['best_jet_normal']:.2f} / {a['h_rel'] / row['best_jet_h']:.2f}",
                flush=True,
            )
    return rows


def open3d_oriented(points: np.ndarray) -> np.ndarray:
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points)))
    pcd.estimate_normals(search_param=o3d.geometry.KDTreeSearchParamKNN(knn=16))
    pcd.orient_normals_consistent_tangent_plane(16)
    return np.asarray(pcd.normals, dtype=np.float64)


def cgal_oriented(points: np.ndarray) -> np.ndarray:
    from CGAL import CGAL_Point_set_processing_3 as psp
    from CGAL.CGAL_Point_set_3 import Point_set_3

    ps = Point_set_3()
    ps.insert_range(np.ascontiguousarray(points, dtype=np.float64).ravel())
    ps.add_normal_map()
    psp.jet_estimate_normals(ps, 18)
    psp.mst_orient_normals(ps, 18)
    fd, tmp = tempfile.mkstemp(suffix=".ply")
    os.close(fd)
    try:
        ps.write(tmp)
        raw = Path(tmp).read_bytes()
    finally:
        os.unlink(tmp)
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    header = raw[:end].decode("ascii").splitlines()
    n = next(int(h.split()[2]) for h in header if h.startswith("element vertex"))
    props = [h for h in header if h.startswith("property")]
    data = np.frombuffer(raw, "<f8", n * len(props), end).reshape(n, len(props))
    return np.ascontiguousarray(data[:, 3:6])


PEERS = {"open3d": open3d_oriented, "cgal": cgal_oriented}


def mesh_table(data: Path) -> list[dict]:
    rows = []
    for name in MESHES:
        path = data / "meshes" / f"{name}.off"
        if not path.is_file():
            continue
        try:
            v, vn = read_off(path)
        except (ValueError, IndexError) as exc:
            print(f"{name}: skipped ({exc})")
            continue
        row: dict = {"mesh": name, "points": int(v.shape[0])}
        for sc in ("auto", "fixed"):
            t = time.perf_counter()
            g = lb.estimate_geometry(v, scale=sc)
            a = angles(g.normals, vn)
            row[sc] = {
                "median_deg": float(np.median(a)),
                "p95_deg": float(np.quantile(a, 0.95)),
                "against_reference": float(np.mean(np.einsum("ij,ij->i", g.normals, vn) < 0)),
                "wider_scale": float(np.mean(g.quality.support > g.quality.support.min())),
                "seconds": time.perf_counter() - t,
            }
        for peer, fn in PEERS.items():
            try:
                t = time.perf_counter()
                n = fn(v)
                dt = time.perf_counter() - t
            except ImportError:
                continue
            a = angles(n, vn)
            against = float(np.mean(np.einsum("ij,ij->i", n, vn) < 0))
            row[peer] = {
                "median_deg": float(np.median(a)),
                "p95_deg": float(np.quantile(a, 0.95)),
                "against_reference": min(against, 1 - against),
                "seconds": dt,
            }
        rows.append(row)
        peers = " ".join(
            f"{p} {row[p]['median_deg']:.2f} / {row[p]['p95_deg']:.1f} / {row[p]['against_reference']:.3f};"
            for p in PEERS
            if p in row
        )
        a, f = row["auto"], row["fixed"]
        print(
            f"{name} ({row['points']}): auto {a['median_deg']:.2f} / {a['p95_deg']:.1f} / {a['against_reference']:.3f} "
            f"(wider {a['wider_scale']:.3f}); fixed {f['median_deg']:.2f} / {f['p95_deg']:.1f} / "
            f"{f['against_reference']:.3f}; {peers}",
            flush=True,
        )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--data", type=Path, default=None, help="the data folder of libcgal-demo")
    args = ap.parse_args()
    print(f"# real_clouds — {machine()}\n")
    out = {"n": args.n, "noise": noise_table(args.n)}
    if args.data is not None:
        out["meshes"] = mesh_table(args.data)
    path = record("real_clouds", out)
    print(f"recorded in {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
