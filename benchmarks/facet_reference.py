"""What the clean dense resamplings of issue 18 measure: the Phong reference against the sampled surface.

Usage::

    python benchmarks/facet_reference.py [--data DIR] [--count 50000]

``real_clouds.py``'s ``resampled`` part samples each mesh uniformly by area *on its flat triangles* and
scores the normals against the Phong-blended vertex normals (the smooth interpolant of the vertex
normals). The points do not lie on that smooth surface: the exact normal of the surface they sample
is their triangle's own. This script reports, for the same samplings (seed 0) and the same tools
(ours with defaults; Open3D PCA k16 + tangent-plane orientation; CGAL jet k18 + MST), the median /
95th-percentile angle (degrees, sign ignored) against both references, and the angle between the
two references themselves. JSON: ``benchmarks/results/facet_reference.json``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import lbspline_rs as lb  # noqa: E402
import real_clouds as rc  # noqa: E402


def angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees between rows, sign ignored."""
    return np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", a, b)), 0.0, 1.0)))


def cell(a: np.ndarray) -> list[float]:
    return [float(np.median(a)), float(np.quantile(a, 0.95))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path(os.environ.get("LBSPLINE_CGAL_DATA", "/tmp/cgal/data/data")))
    ap.add_argument("--count", type=int, default=50000)
    args = ap.parse_args()
    started = dt.datetime.now(dt.timezone.utc)
    rows = []
    print(
        "| mesh | face vs Phong | ours vs Phong | Open3D vs Phong | CGAL vs Phong | ours vs face | Open3D vs face | CGAL vs face |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in rc.MESHES:
        path = args.data / "meshes" / f"{name}.off"
        if not path.is_file():
            print(f"(skipped {name}: {path} not found)")
            continue
        m = rc.read_mesh(path)
        pts, phong, fid = rc.resample(m, args.count)
        fn = m.face_normals / np.linalg.norm(m.face_normals, axis=1, keepdims=True)
        face = fn[fid]
        got = {
            "face": face,
            "ours": lb.estimate_geometry(pts).normals,
            "open3d": rc.open3d_oriented(pts),
            "cgal": rc.cgal_oriented(pts),
        }
        row = {"mesh": name, "vs_phong": {}, "vs_face": {}}
        for tool, n in got.items():
            row["vs_phong"][tool] = cell(angles(n, phong))
            if tool != "face":
                row["vs_face"][tool] = cell(angles(n, face))
        rows.append(row)
        fmt = lambda c: f"{c[0]:.2f} / {c[1]:.1f}"  # noqa: E731
        cells = [fmt(row["vs_phong"][t]) for t in ("face", "ours", "open3d", "cgal")]
        cells += [fmt(row["vs_face"][t]) for t in ("ours", "open3d", "cgal")]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    out = {
        "date": started.strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}",
        "count": args.count,
        "rows": rows,
    }
    dst = Path(__file__).resolve().parent / "results" / "facet_reference.json"
    dst.write_text(json.dumps(out, indent=1) + "\n")
    print(f"recorded in {dst}")


if __name__ == "__main__":
    main()
