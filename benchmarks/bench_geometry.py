"""Wall time and peak memory of estimate_geometry on Fibonacci spheres (issue 3).

    python benchmarks/bench_geometry.py [--sizes 4890 100000 1000000] [--repeat 3]

Each size runs in a fresh subprocess so that the peak RSS (ru_maxrss of the child) is that of one
call. In the same run: scipy's cKDTree(points).query(points, k=16) (tree build included) as a
reference, and Open3D's estimate_normals (KNN 16) when open3d is installed. Reports the best of
``--repeat`` runs, the ratio to Open3D and the log-log slope of time vs N, and writes them with the
date, machine and load average to ``benchmarks/results/bench_geometry.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import record  # noqa: E402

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
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(n), str(repeat), what, json.dumps(kw)],
        check=True,
        capture_output=True,
        text=True,
    )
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
    load_before = os.getloadavg()
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    print(
        f"{'N':>9s} "
        + " ".join(f"{t + ' s':>12s} {t + ' MB':>12s}" for t in tools)
        + "   lb/ckdtree"
        + ("   lb/open3d" if "open3d" in tools else "")
    )
    times, rows = [], []
    for n in args.sizes:
        res = {t: run(n, args.repeat, t, kw) for t in tools}
        times.append(res["lbspline"]["seconds"])
        cols = " ".join(f"{res[t]['seconds']:12.3f} {res[t]['peak_mb']:12.0f}" for t in tools)
        ratios = {f"lbspline/{t}": res["lbspline"]["seconds"] / res[t]["seconds"] for t in tools if t != "lbspline"}
        print(f"{n:9d} {cols}   " + "   ".join(f"{r:9.2f}" for r in ratios.values()), flush=True)
        rows.append({"n": n, **res, **ratios})
    slope = None
    if len(args.sizes) > 1:
        slope = float(
            np.polyfit(
                np.log(args.sizes[1:] if len(args.sizes) > 2 else args.sizes),
                np.log(times[1:] if len(args.sizes) > 2 else times),
                1,
            )[0]
        )
        print(
            f"log-log slope of lbspline time vs N (sizes >= {args.sizes[1] if len(args.sizes) > 2 else args.sizes[0]}): {slope:.2f}"
        )
    load_after = os.getloadavg()
    print(f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f} (1-min)")
    path = record(
        "bench_geometry",
        {
            "started": started,
            "command": " ".join(sys.argv),
            "options": kw,
            "repeat": args.repeat,
            "load_average_before": load_before,
            "load_average_after": load_after,
            "rows": rows,
            "slope": slope,
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
