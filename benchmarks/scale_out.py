"""Scale-out (issue 20): lbspline_rs.dask on a LocalCluster against the single-process call.

Workload: a generated scene, written to LAZ chunk by chunk (never held whole): half the points on a
terrain-like sheet, half on closed shapes of lbspline_rs.shapes (spheres, ellipsoids, tori) standing
above it, all at about the same spacing (5 cm), georeferenced (UTM-like offsets).

Stages:

1. ``--points 1e7`` (default): the LAZ scene; single process (read, ``lb.estimate_geometry`` with
   every core, write LAZ) against ``lbspline_rs.dask.estimate_geometry_file`` on a LocalCluster of
   ``--workers`` single-threaded workers (default 2), on the same machine, in subprocesses so that each
   peak memory is its own. Reported: seconds, throughput ratio, the overhead by stage (survey, scatter,
   halo, orientation, I/O), peak memory of every worker, accuracy on the shapes against their exact
   normals and H, and the inward fractions.
2. ``--stream 1e8``: the same scene at 1e8 points streamed disk to disk by the cluster only.

    python benchmarks/scale_out.py                        # 1e7: single vs 2 workers
    python benchmarks/scale_out.py --output zarr          # ... Dask writing a Zarr store (or parquet, folder)
    nice python benchmarks/scale_out.py --stream 1e8 --skip-compare
    python benchmarks/scale_out.py --scratch S --keep-scene   # reuse the scene's LAZ in S between runs

Writes ``benchmarks/results/scale_out.json`` (merged by stage); figures in BENCHMARKS.md,
"Scale-out (issue 20)".
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import lbspline_rs as lb
import numpy as np

RESULTS = Path(__file__).parent / "results" / "scale_out.json"
SPACING = 0.05  # metres between neighbours, terrain and shapes alike
SHAPE_POINTS = 1_000_000  # points per shape (one chunk each)
OFFSET = np.array([512_000.0, 5_300_000.0, 200.0])
PITCH = 45.0  # metres between the shapes' centres


def scene_layout(n_points: int) -> dict[str, float | int]:
    """Half the points on the terrain, half on shapes of SHAPE_POINTS each."""
    n_shapes = max(1, (n_points // 2) // SHAPE_POINTS)
    n_terrain = n_points - n_shapes * SHAPE_POINTS
    side = math.sqrt(n_terrain) * SPACING
    return {
        "n_shapes": n_shapes,
        "n_terrain": n_terrain,
        "side": side,
        "chunks_terrain": math.ceil(n_terrain / SHAPE_POINTS),
    }


def terrain_height(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 2.0 * np.sin(x / 7.0) * np.cos(y / 5.0) + 0.5 * np.sin(x / 1.3 + y / 2.1)


def shape_chunk(j: int, n_shapes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shape ``j``: points (local metres), exact outward normals and H. Sizes give SPACING."""
    cols = max(1, int(math.ceil(math.sqrt(n_shapes))))
    cx = (j % cols + 0.5) * PITCH
    cy = (j // cols + 0.5) * PITCH
    centre = np.array([cx, cy, 25.0])
    kind = j % 3
    n = SHAPE_POINTS
    if kind == 0:
        r = SPACING * math.sqrt(n / (4 * math.pi))
        s = lb.shapes.sphere(n, r)
    elif kind == 1:
        area = 4 * math.pi * ((1.3**1.6 * 1.0**1.6 + 1.3**1.6 * 0.8**1.6 + 1.0**1.6 * 0.8**1.6) / 3) ** (1 / 1.6)
        k = SPACING * math.sqrt(n / area)
        s = lb.shapes.ellipsoid(n, 1.3 * k, 1.0 * k, 0.8 * k)
    else:
        k = SPACING * math.sqrt(n / (4 * math.pi**2 * 1.0 * 0.4))
        s = lb.shapes.torus(n, 1.0 * k, 0.4 * k)
    return s.points + centre, s.normals, s.mean_curvature


def terrain_chunk(c: int, layout: dict[str, float | int]) -> np.ndarray:
    """Chunk ``c`` of the terrain: a strip in y, points on a jittered grid of SPACING."""
    n_t = int(layout["n_terrain"])
    a, b = c * SHAPE_POINTS, min(n_t, (c + 1) * SHAPE_POINTS)
    per_row = int(math.ceil(math.sqrt(n_t)))
    i = np.arange(a, b)
    rng = np.random.default_rng(c)
    x = (i % per_row + 0.5 + rng.uniform(-0.3, 0.3, len(i))) * SPACING
    y = (i // per_row + 0.5 + rng.uniform(-0.3, 0.3, len(i))) * SPACING
    return np.column_stack([x, y, terrain_height(x, y)])


def write_scene(path: Path, n_points: int) -> dict[str, float | int]:
    """The scene as LAZ, chunk by chunk (bounded memory), with a classification (2 terrain, 6 shape)."""
    import laspy
    from lbspline_rs.io import LasExtraWriter

    layout = scene_layout(n_points)
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.offsets = OFFSET
    header.scales = np.full(3, 1e-4)
    t0 = time.perf_counter()
    with LasExtraWriter(path, header, []) as w:
        for c in range(int(layout["chunks_terrain"])):
            pts = terrain_chunk(c, layout) + OFFSET
            rec = laspy.ScaleAwarePointRecord.zeros(len(pts), header=header)
            rec.x, rec.y, rec.z = pts.T
            rec.classification = np.full(len(pts), 2, dtype=np.uint8)
            rec.intensity = (np.arange(len(pts)) % 4096).astype(np.uint16)
            w.write(rec, {})
        for j in range(int(layout["n_shapes"])):
            pts = shape_chunk(j, int(layout["n_shapes"]))[0] + OFFSET
            rec = laspy.ScaleAwarePointRecord.zeros(len(pts), header=header)
            rec.x, rec.y, rec.z = pts.T
            rec.classification = np.full(len(pts), 6, dtype=np.uint8)
            w.write(rec, {})
    layout["write_seconds"] = time.perf_counter() - t0
    layout["laz_bytes"] = path.stat().st_size
    return layout


def _geometry_rows(out: Path, start: int, count: int) -> dict[str, np.ndarray]:
    """Columns nx ny nz H of rows start .. start + count - 1 of a LAZ file or a Zarr/Parquet store."""
    names = ("nx", "ny", "nz", "H")
    if out.suffix == ".zarr":
        import zarr

        group = zarr.open_group(str(out), mode="r")
        return {k: group[k][start : start + count] for k in names}
    if out.suffix == ".parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(str(out), columns=list(names)).slice(start, count)
        return {k: table.column(k).to_numpy() for k in names}
    from lbspline_rs.io import read_las_chunk

    _, rec = read_las_chunk(out, start, count)
    return {k: np.asarray(rec[k]) for k in names}


def shape_accuracy(out: Path, layout: dict[str, float | int]) -> dict[str, float]:
    """Mean |H - H_exact| and normal angle, and the inward fraction, over the shapes' points."""
    start = int(layout["n_terrain"])
    h_err, n_err, inward, count = 0.0, 0.0, 0, 0
    for j in range(int(layout["n_shapes"])):
        rec = _geometry_rows(out, start + j * SHAPE_POINTS, SHAPE_POINTS)
        _, normals, h = shape_chunk(j, int(layout["n_shapes"]))
        got = np.column_stack([rec["nx"], rec["ny"], rec["nz"]]).astype(np.float64)
        dots = np.einsum("ij,ij->i", got, normals)
        h_err += float(np.nansum(np.abs(np.asarray(rec["H"], dtype=np.float64) - h)))
        n_err += float(np.nansum(np.arccos(np.clip(np.abs(dots), 0, 1))))
        inward += int(np.sum(dots < 0))
        count += len(h)
    return {
        "shape_H_error": h_err / count,
        "shape_normal_error_rad": n_err / count,
        "shape_inward_fraction": inward / count,
    }


# ------------------------------------------------------------------------------------ the two runs


def run_single(src: str, dst: str) -> dict[str, float]:
    """Single process: read the LAZ, fit with every core, write a LAZ with the same extra dimensions."""
    from lbspline_rs import io
    from lbspline_rs.dask import LAS_FIELDS

    t0 = time.perf_counter()
    n, header = io.las_info(src)
    centre = 0.5 * (np.asarray(header.mins) + np.asarray(header.maxs))
    pts, rec = io.read_las_chunk(src, 0, n, offset=centre)
    t1, c1 = time.perf_counter(), _cpu()
    geo = lb.estimate_geometry(pts)
    t2, c2 = time.perf_counter(), _cpu()
    k = geo.principal_curvatures
    values = dict(
        zip(
            LAS_FIELDS,
            (*geo.normals.T, geo.mean_curvature, geo.gaussian_curvature, k[:, 0], k[:, 1], geo.quality.confidence),
        )
    )
    with io.LasExtraWriter(dst, header, list(LAS_FIELDS)) as w:
        w.write(rec, values)
    t3 = time.perf_counter()
    return {
        "read_seconds": t1 - t0,
        "fit_seconds": t2 - t1,
        "write_seconds": t3 - t2,
        "seconds": t3 - t0,
        "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
        "cpu_seconds": _cpu(),
        "read_cpu_seconds": c1,
        "fit_cpu_seconds": c2 - c1,
        "rusage": _usage(),
    }


def _cpu() -> float:
    """User + system CPU seconds of this process: the work, whatever else loads the machine."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return float(r.ru_utime + r.ru_stime)


def _usage() -> dict[str, float]:
    """User and system CPU seconds and minor page faults of this process (a worker's)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return {"user_s": float(r.ru_utime), "system_s": float(r.ru_stime), "minor_faults": float(r.ru_minflt)}


def run_dask(src: str, dst: str, workers: int, tile_points: int) -> dict[str, object]:
    import distributed
    import lbspline_rs.dask as lbd

    # The cluster that estimate_geometry_file starts when given no client (lbd.CLUSTER_CONFIG); the
    # benchmark brings it itself only to read the workers' figures at the end.
    with (
        lbd.local_client(workers, processes=True) as client,
        distributed.get_task_stream(client) as stream,
    ):
        info = lbd.estimate_geometry_file(src, dst, client=client, tile_points=tile_points, verbose=True)
        rss = client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20)
        cpu = client.run(_cpu)
        usage = client.run(_usage)
    # Compute seconds per kind of task (the key's stage name), and the transfers between workers
    # (the task stream is collected when its block ends).
    compute: dict[str, float] = {}
    transfer = 0.0
    for task in stream.data:
        stage = str(task["key"]).split("-")[1] if str(task["key"]).startswith("lbspline-") else "other"
        for ss in task["startstops"]:
            if ss["action"] == "compute":
                compute[stage] = compute.get(stage, 0.0) + ss["stop"] - ss["start"]
            elif ss["action"] == "transfer":
                transfer += ss["stop"] - ss["start"]
    info["task_compute_seconds"] = compute
    info["task_transfer_seconds"] = transfer
    info["worker_peak_rss_gb"] = sorted(float(v) for v in rss.values())
    info["worker_cpu_seconds"] = sorted(float(v) for v in cpu.values())
    info["worker_rusage"] = sorted(usage.values(), key=lambda u: u["user_s"] + u["system_s"])
    info["client_peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    info["client_cpu_seconds"] = _cpu()
    return info


def _in_subprocess(kind: str, *args: str) -> dict[str, object]:
    cmd = [sys.executable, __file__, "--run", kind, *args]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    sys.stderr.write(out.stderr[-2000:])
    for line in out.stdout.splitlines():
        if not line.startswith("RESULT "):
            print("   ", line, flush=True)
    last = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return dict(json.loads(last[len("RESULT ") :]))


def _machine() -> dict[str, object]:
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return {
        "cpus": os.cpu_count(),
        "memory_gb": round(mem, 1),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "load_average_at_start": os.getloadavg(),
    }


def _save(stage: str, data: dict[str, object]) -> None:
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    results[stage] = data
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2, default=float) + "\n")


def _scene(src: Path, n: int, keep: bool) -> dict[str, float | int]:
    """The scene's LAZ: written now, or the one a previous ``--keep-scene`` run left (its layout
    beside it)."""
    meta = src.with_suffix(".json")
    if keep and src.exists() and meta.exists():
        print(f"reusing the {n}-point scene {src}", flush=True)
        return dict(json.loads(meta.read_text()))
    print(f"writing the {n}-point scene to {src}", flush=True)
    layout = write_scene(src, n)
    print(f"  {layout}", flush=True)
    if keep:
        meta.write_text(json.dumps(layout))
    return layout


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", type=float, default=1e7, help="points of the compared scene (default 1e7)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--tile-points", type=int, default=2_000_000, help="tiles of 1e6-2e6 own points")
    p.add_argument("--stream", type=float, default=0, help="also stream a scene of this many points (1e8)")
    p.add_argument("--skip-compare", action="store_true", help="only the stream")
    p.add_argument("--scratch", default=None, help="folder for the LAZ files (default: a temporary one)")
    p.add_argument(
        "--output",
        choices=("laz", "folder", "zarr", "parquet"),
        default="laz",
        help="what Dask writes: one LAZ file (default, by the client), or by the workers one LAZ per chunk "
        "(a folder), a Zarr store or a Parquet dataset",
    )
    p.add_argument("--folder", action="store_true", help="the same as --output folder")
    p.add_argument(
        "--keep-scene",
        action="store_true",
        help="keep the scene's LAZ in --scratch and reuse it on the next run (the scene is deterministic)",
    )
    p.add_argument("--run", nargs="+", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.folder:
        args.output = "folder"
    if args.run:  # a subprocess of one run
        kind, rest = args.run[0], args.run[1:]
        res = run_single(*rest) if kind == "single" else run_dask(rest[0], rest[1], int(rest[2]), int(rest[3]))
        print("RESULT " + json.dumps(res, default=float))
        return 0
    scratch = Path(args.scratch or tempfile.mkdtemp(prefix="lbspline-scale-out-"))
    scratch.mkdir(parents=True, exist_ok=True)
    date = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    if not args.skip_compare:
        n = int(args.points)
        src = scratch / f"scene_{n}.laz"
        layout = _scene(src, n, args.keep_scene)
        machine = _machine()
        print("single process", flush=True)
        single = _in_subprocess("single", str(src), str(scratch / "single.laz"))
        single.update(shape_accuracy(scratch / "single.laz", layout))
        print(f"  {single}", flush=True)
        print(f"dask: {args.workers} workers x 1 thread", flush=True)
        out = (
            scratch
            / {"laz": "dask.laz", "folder": "dask_chunks", "zarr": "dask.zarr", "parquet": "dask.parquet"}[args.output]
        )
        dsk = _in_subprocess("dask", str(src), str(out), str(args.workers), str(args.tile_points))
        if args.output != "folder":
            dsk.update(shape_accuracy(out, layout))
        print(f"  {dsk}", flush=True)
        ratio = float(single["seconds"]) / float(dsk["seconds"])  # type: ignore[arg-type]
        timings = dict(dsk["timings"])  # type: ignore[call-overload]
        fit = float(timings["fit"])
        summary = {
            "date": date,
            "machine": machine,
            "load_average_at_end": os.getloadavg(),
            "points": n,
            "layout": layout,
            "tile_points": args.tile_points,
            "output": {
                "laz": "one LAZ file",
                "folder": "one LAZ per chunk (a folder)",
                "zarr": "a Zarr store",
                "parquet": "a Parquet dataset",
            }[args.output],
            "single": single,
            "dask": dsk,
            "throughput_ratio": ratio,
            "overhead_fraction": float(dsk["seconds"]) / float(single["seconds"]) - 1.0,  # type: ignore[arg-type]
            "fit_vs_single_fit": fit / float(single["fit_seconds"]),  # type: ignore[arg-type]
            # CPU seconds of all processes: the overhead free of the machine's other load.
            "cpu_overhead_fraction": (sum(dsk["worker_cpu_seconds"]) + float(dsk["client_cpu_seconds"]))  # type: ignore[arg-type, call-overload]
            / float(single["cpu_seconds"])  # type: ignore[arg-type]
            - 1.0,
        }
        print(f"throughput ratio (dask / single) = {ratio:.2f}", flush=True)
        _save(f"compare_{n:.0e}" + ("" if args.output == "laz" else f"_{args.output}"), summary)
        for f in ((src,) if not args.keep_scene else ()) + (scratch / "single.laz", scratch / "dask.laz"):
            f.unlink(missing_ok=True)
        for d in ("dask_chunks", "dask.zarr", "dask.parquet"):
            shutil.rmtree(scratch / d, ignore_errors=True)
    if args.stream:
        n = int(args.stream)
        src = scratch / f"scene_{n}.laz"
        machine = _machine()
        layout = _scene(src, n, args.keep_scene)
        dsk = _in_subprocess("dask", str(src), str(scratch / "dask.laz"), str(args.workers), str(args.tile_points))
        dsk.update(shape_accuracy(scratch / "dask.laz", layout))
        print(f"  {dsk}", flush=True)
        _save(
            f"stream_{n:.0e}",
            {
                "date": date,
                "machine": machine,
                "load_average_at_end": os.getloadavg(),
                "points": n,
                "layout": layout,
                "dask": dsk,
            },
        )
        for f in ((src,) if not args.keep_scene else ()) + (scratch / "dask.laz",):
            f.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
