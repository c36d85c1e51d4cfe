"""Wall time and peak memory of estimate_geometry on Fibonacci spheres (issue 3).

    python benchmarks/bench_geometry.py [--sizes 4890 100000 1000000] [--repeat 3]

Each size runs in a fresh subprocess so that the peak RSS (ru_maxrss of the child) is that of one
call. In the same run: scipy's cKDTree(points).query(points, k=16) (tree build included) as a
reference, and Open3D's estimate_normals (KNN 16) when open3d is installed. Reports the best of
``--repeat`` runs and the log-log slope of time vs N.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np

CHILD = r"""
import json, resource, sys, time
import numpy as np
import lbspline_rs as lb
n, repeat, what, kw = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], json.loads(sys.argv[4])
pts = lb.shapes.sphere(n).points
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
best = float("inf")
for _ in range(repeat):
    t = time.perf_counter()
    if what == "lbspline":
        g = lb.estimate_geometry(pts, **kw)
    elif what == "ckdtree":
        from scipy.spatial import cKDTree
        cKDTree(pts).query(pts, k=16)
    else:
        import open3d as o3d
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
    best = min(best, time.perf_counter() - t)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"seconds": best, "peak_mb": peak / 1024, "input_mb": base / 1024}))
"""


def run(n: int, repeat: int, what: str, kw: dict) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(n), str(repeat), what, json.dumps(kw)],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", type=int, nargs="+", default=[4890, 100_000, 1_000_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--core-size", type=int, default=None, help="override the default core_size")
    args = ap.parse_args()
    kw = {} if args.core_size is None else {"core_size": args.core_size}
    try:
        import open3d  # noqa: F401
        tools = ["lbspline", "ckdtree", "open3d"]
    except ImportError:
        tools = ["lbspline", "ckdtree"]
    print(f"{'N':>9s} " + " ".join(f"{t + ' s':>12s} {t + ' MB':>12s}" for t in tools) + "   ratio lb/ckdtree")
    times = []
    for n in args.sizes:
        res = {t: run(n, args.repeat, t, kw) for t in tools}
        times.append(res["lbspline"]["seconds"])
        cols = " ".join(f"{res[t]['seconds']:12.3f} {res[t]['peak_mb']:12.0f}" for t in tools)
        print(f"{n:9d} {cols}   {res['lbspline']['seconds'] / res['ckdtree']['seconds']:8.2f}", flush=True)
    if len(args.sizes) > 1:
        slope = np.polyfit(np.log(args.sizes[1:] if len(args.sizes) > 2 else args.sizes),
                           np.log(times[1:] if len(args.sizes) > 2 else times), 1)[0]
        print(f"log-log slope of lbspline time vs N (sizes >= {args.sizes[1] if len(args.sizes) > 2 else args.sizes[0]}): {slope:.2f}")


if __name__ == "__main__":
    main()
