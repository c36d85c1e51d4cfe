"""Orientation across tiles (issue 20, item 3): lbspline_rs.dask on small tiles of the development
clouds against the single-process call, and the single call's own spread under permutations of its
input (the patches and sign trees follow the point order, so "equal to the single call" can mean no
more than within that spread).

The clouds are issue 18's development meshes (their vertices; the reference is the mesh's outward
area-weighted vertex normals) and point sets with normals in the file, from Debian's CGAL data
package (``--data``, as ``real_clouds.py``). Tiles: ``lbd.estimate_geometry(P, client,
tile_points=...)`` on a threads ``LocalCluster`` of 2 workers x 1 thread. Reported per cloud: the
inward fraction of the single call, its minimum and maximum over ``--permutations`` permutations,
and of the tiled call at each tile size.

    python benchmarks/tiled_orientation.py --data /tmp/cgal/data/data
    python benchmarks/tiled_orientation.py --data /tmp/cgal/data/data --only 'man*16,man*11' --permutations 0

Writes ``benchmarks/results/tiled_orientation.json``; figures in BENCHMARKS.md, "Rays among the
whole cloud's discs".
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

import lbspline_rs as lb  # noqa: E402
import real_clouds as rc  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "tiled_orientation.json"
#: (cloud, tile sizes): meshes by name, point sets by file name. Tiles of a few thousand points
#: cut the coarse meshes' limbs; a tile needs at least lbspline_rs.dask.MIN_TILE_POINTS own points.
CLOUDS = {
    "man": (3000, 6000),
    "camel": (3000, 6000),
    "bear": (4200,),
    "diplodocus": (3000,),
    "hippo1.ply": (5000,),
    "kitten.xyz": (3000,),
    "building.ply": (12500,),
}


#: Copies of a coarse mesh side by side ("man*16": 16 copies on a 4 x 4 grid, 1.5 bounding boxes
#: apart, in a shuffled order): a coarse cloud above ``lbspline_rs.dask.WHOLE_RAYS_BELOW`` points,
#: where the tiles' signs meet over the tile graph alone, or just below it. Not in the default run
#: (a single call of 2.8e5 points takes about 10 s): ask for them with ``--only``.
COPIES = {"man*16": (40000, 20000), "man*11": (40000, 20000)}


def load(data: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    if "*" in name:
        base, count = name.split("*")
        p0, r0 = load(data, base)
        k = int(count)
        w = 1.5 * (p0.max(0) - p0.min(0))
        g = int(np.ceil(np.sqrt(k)))
        pts = np.vstack([p0 + np.array([w[0] * (i % g), w[1] * (i // g), 0.0]) for i in range(k)])
        order = np.random.default_rng(0).permutation(len(pts))
        return pts[order], np.vstack([r0] * k)[order]
    if "." in name:
        pts, ref = rc.read_points(data / "points_3" / name)
        return np.asarray(pts, dtype=np.float64), np.asarray(ref, dtype=np.float64)
    m = rc.read_mesh(data / "meshes" / f"{name}.off")
    return m.vertices, m.vertex_normals


def inward(normals: np.ndarray, ref: np.ndarray) -> float:
    return float(np.mean(np.einsum("ij,ij->i", np.nan_to_num(normals), ref) <= 0))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, required=True, help="the data folder of libcgal-demo")
    p.add_argument("--permutations", type=int, default=5)
    p.add_argument("--only", default=None, help="comma-separated clouds")
    args = p.parse_args()
    import lbspline_rs.dask as lbd

    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    names = args.only.split(",") if args.only else list(CLOUDS)
    rows = []
    t_start = time.time()
    with lbd.local_client(workers=2, processes=False) as client:
        for name in names:
            pts, ref = load(args.data, name)
            single = inward(lb.estimate_geometry(pts).normals, ref)
            perm = []
            for seed in range(args.permutations):
                order = np.random.default_rng(seed).permutation(len(pts))
                perm.append(inward(lb.estimate_geometry(pts[order]).normals, ref[order]))
            row = {"cloud": name, "points": int(len(pts)), "single": single, "permuted": perm, "tiles": []}
            for tile_points in CLOUDS.get(name, COPIES.get(name, (3000,))):
                t0 = time.perf_counter()
                geo = lbd.estimate_geometry(pts, client=client, tile_points=tile_points)
                tiles = len(
                    lbd.plan_tiles(
                        pts - pts.mean(0),
                        len(pts),
                        pts.min(0) - pts.mean(0),
                        pts.max(0) - pts.mean(0),
                        tile_points=tile_points,
                        halo=0.0,
                    ).boxes
                )
                row["tiles"].append(
                    {
                        "tile_points": tile_points,
                        "n_tiles": tiles,
                        "inward": inward(geo.normals, ref),
                        "seconds": time.perf_counter() - t0,
                    }
                )
            rows.append(row)
            row["date"] = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
            row["commit"] = commit
            tiled = ", ".join(f"{t['inward']:.2%} in tiles of {t['tile_points']}" for t in row["tiles"])
            spread = f", permuted {min(perm):.2%}-{max(perm):.2%}" if perm else ""
            print(f"{name} ({len(pts)}): single {single:.2%}{spread}; {tiled}", flush=True)
    # Clouds not run now keep their rows from the last file (each row has its own date).
    if RESULTS.exists():
        done = {r["cloud"] for r in rows}
        last = json.loads(RESULTS.read_text())
        kept = [r for r in last.get("rows", []) if r["cloud"] not in done]
        for r in kept:  # (rows of files written before rows had their own)
            r.setdefault("date", last.get("date"))
            r.setdefault("commit", last.get("commit"))
        rows = kept + rows
    out = {
        "rows": rows,
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "seconds": time.time() - t_start,
        "machine": f"{platform.machine()}, {platform.processor() or platform.platform()}",
        "commit": commit,
        "command": "python benchmarks/tiled_orientation.py " + " ".join(sys.argv[1:]),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=1) + "\n")
    print(f"recorded in {RESULTS}")


if __name__ == "__main__":
    main()
