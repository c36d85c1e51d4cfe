"""Static geometry of clouds beyond one machine: spatial tiles with halos on Dask (issue 20).

The static geometry is local: a point's normal and curvatures come from patches of its few hundred
nearest neighbours at most. So a cloud cut into spatial tiles, each fitted together with a halo of
its neighbours' points, gives every tile's own points the geometry the whole cloud would give them.
The only global steps are the orientation and the outward sign, which need a small second pass over
the tile graph (docs/architecture.md, Scale-out).

::

    import lbspline_rs.dask as lbd
    geo = lbd.estimate_geometry(points, tile_points=500_000)            # numpy in, numpy out
    lbd.estimate_geometry_file("big.laz", "out.laz", workers=8)         # disk to disk, bounded memory

Pipeline (every stage a set of Dask tasks, retried when a worker dies; each writes its files
atomically, so a retried task neither doubles nor loses output):

1. *Survey*, per input chunk: bounds, count and a hash-selected sample of the points.
2. *Plan*, on the client: a k-d tree of median splits of the sample cuts the bounds into tiles of at
   most ``tile_points`` points; the halo width comes from the sample's spacing (:func:`halo_width`).
3. *Scatter*, per chunk: every point goes to its own tile and to the halos of the tiles whose box,
   grown by the halo, holds it; one scratch file per chunk, sorted by tile.
4. *Fit*, per tile: :func:`lbspline_rs.estimate_geometry` on the tile and its halo with
   ``orient='consistent'``; the tile keeps its own points' geometry.
5. *Orient*: the normals that two tiles computed for the same points decide their relative sign;
   the signs are propagated over the tile graph (a maximum spanning forest of the agreements).
6. *Wind* (``orient='outward'`` or ``'inward'``): each connected component is turned outward by
   its signed volume where that is clear, else, as the single-process call does, by its winding
   number at points just inside and outside its samples (summed tile by tile) where that is
   clear, and by the signed volume otherwise.
7. *Assemble*, per chunk: the results in input order, signs applied.

Results do not depend on the number of workers or threads: the tiles depend only on the data, every
tile's fit is deterministic, and the client reduces the tiles' sums in tile order.

Requires the optional extra ``lbspline_rs[dask]`` (dask, distributed, scipy).
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import inspect
import math
import multiprocessing
import os
import shutil
import signal
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validate import as_float_array, as_points
from .io import GEOMETRY_FIELDS, TABLE_EXTENSIONS

__all__ = [
    "estimate_geometry",
    "estimate_geometry_file",
    "plan_tiles",
    "halo_width",
    "Tiling",
    "DEFAULT_TILE_POINTS",
    "DEFAULT_CHUNK_POINTS",
    "KEEP_FREED_BYTES",
    "CLUSTER_CONFIG",
    "local_client",
]

#: Own points per tile (before the halo; a tile holds between half and all of it). A worker fitting
#: tiles of 1e6 peaked at 0.5 GB, and their halo added 18 % on the benchmark's scene (BENCHMARKS.md,
#: "Scale-out (issue 20)")
DEFAULT_TILE_POINTS = 1_000_000
#: Points per input chunk (survey, scatter and assembly work chunk by chunk).
DEFAULT_CHUNK_POINTS = 1_000_000
#: Sample size of the survey: enough for the median splits and for the spacing of ~1000 tiles.
SAMPLE_POINTS = 200_000
#: A tile needs at least this many own points: well above the widest patch of the adaptive scale
#: (664 points), so that its fit is not all boundary.
MIN_TILE_POINTS = 2_000
#: Points in the widest support a point's geometry can come from: the adaptive scale's widest
#: quadratic patch (664 points, ``scale='auto'``, lbspline_rs.geometry) or the fixed patches.
WIDEST_SUPPORT = 664
#: The halo is this many times the radius of the widest support. Measured on a torus of 2e5 points
#: in 8 tiles (BENCHMARKS.md, "Scale-out (issue 20)"): clean, the seam points' H error equals the
#: single-process call's from 0.15 (2.3 spacings); with noise of 0.7 spacing, where the adaptive
#: scale takes its widest patches, it is 1.33x at 0.15, 1.08x at 0.5 and 1.00x at 1.0. 1.5 leaves a
#: margin of half the widest support for density changes the sample does not resolve.
HALO_FACTOR = 1.5

#: A segment of a tile's signs (below) with fewer points joins the neighbour segment it agrees with
#: most before the tile graph: a coarse mesh leaves many segments of a few points between costly
#: edges, and each would otherwise be a unit of the graph with samples of its own.
MIN_UNIT_POINTS = 64

#: A cloud of at most this many points whose tiles redo their signs point by point casts each
#: tile's rays among the discs of the whole cloud (``_Whole.discs``), as the single process does: the
#: rays of a tile among its own points leak where its bounds cut the surface. Each tile then holds
#: every point's disc (64 bytes a point: 13 MB here), so larger clouds keep their tiles' own signs
#: and the tile graph alone (docs/architecture.md, Scale-out, step 4).
WHOLE_RAYS_BELOW = 200_000

#: An edge between two units of a tile votes on their relative sign with ``n_i . n_j`` times
#: ``1 - elevation / SIGN_VOTE_ELEVATION`` (none from this elevation out of the tangent planes on):
#: across the gap of a thin part the other face's points are offset along the normals, and at the
#: rim of a plate 0.6 spacings thick such an edge still had an elevation of 0.36 (its faces, right,
#: were joined the wrong way round at 0.5; tests/test_dask.py).
SIGN_VOTE_ELEVATION = 0.25

#: The weight of an edge between two units of a tile that does not vote (too steep): it keeps the
#: relative sign the tile's tree gave its points where no vote decides: below the vote of any edge
#: but one whose normals are within a thousandth of perpendicular or that is nearly too steep.
TREE_SIGN_WEIGHT = 1e-3

#: Area per point in the winding number: a hexagonal packing at the nearest-neighbour distance
#: (``sqrt(3) / 2 h^2``, as the single process's sign check: ``src/patch/reorient.rs``).
_HEXAGON = 0.866

#: Freed memory a worker process keeps for its next task, and the size up to which its arrays come
#: from the heap instead of fresh mappings (glibc's ``M_TRIM_THRESHOLD`` and ``M_MMAP_THRESHOLD``,
#: set with ``mallopt`` by the first task in each worker process). Dask starts its workers with
#: ``MALLOC_TRIM_THRESHOLD_=65536``, which also fixes the mapping threshold at 128 KiB, so every
#: array of every tile was mapped and faulted in afresh: the stages of the 10^7-point benchmark run
#: in one worker thread spent 18-20 s of system time on 2.9-3.5e6 page faults, 7-8 s with these
#: settings (BENCHMARKS.md, "The workers keep their freed memory"); each fit then ends with
#: ``malloc_trim`` (``_release_freed_memory``), which keeps the peak per worker within its bound.
#: On a cluster the caller brought, Dask's setting is restored at the end of each call. 0 leaves the
#: allocator alone.
KEEP_FREED_BYTES = 1 << 30

#: Dask settings of the LocalCluster that a call starts itself (:func:`local_client`; a cluster the
#: caller brought keeps its own): the event loops' tick and the statistical profiler at what
#: distributed's own test clusters use, the system and memory monitors at 2 s and 1 s. At Dask's
#: defaults (a 20 ms tick, a profile sample every 10 ms, monitors at 0.5 s and 0.1 s) an idle
#: cluster of 2 worker processes burnt 2.5 CPU-s in 20 s, about 6 of a 10^7-point run's 45 s of
#: wall time; with these, 0.47 (BENCHMARKS.md, "A quieter cluster").
CLUSTER_CONFIG: dict[str, Any] = {
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}

_SEAM_FAULT_ENV = "LBSPLINE_DASK_FAULT_ONCE"  # tests: path of a marker; the first fit of tile 0 kills its worker


# --------------------------------------------------------------------------------------------------
# the plan: tiles as leaves of a k-d tree of median splits
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tiling:
    """Spatial tiles: the leaves of a k-d tree of median splits over the cloud's (de-meaned) bounds.

    Coordinates here are relative to ``centre`` (the bounds' centre): every stage works in them.
    """

    centre: NDArray[np.float64]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    axis: NDArray[np.int64]
    """Per node: the split axis (-1 at a leaf)."""
    split: NDArray[np.float64]
    left: NDArray[np.int64]
    right: NDArray[np.int64]
    leaf: NDArray[np.int64]
    """Per node: the tile number at a leaf, -1 elsewhere."""
    boxes: NDArray[np.float64]
    """(T, 2, 3): each tile's lower and upper corner."""
    halo: float
    spacing: float
    n_points: int

    @property
    def n_tiles(self) -> int:
        """Number of tiles."""
        return int(self.boxes.shape[0])

    @property
    def depth(self) -> int:
        """Levels of the tree (the routing makes this many steps)."""
        return _depth(self.left, self.right, self.leaf)

    def tile_of(self, points: Any) -> NDArray[np.int64]:
        """The tile owning each of ``points`` (de-meaned coordinates, like :attr:`boxes`)."""
        pts = np.asarray(points, dtype=np.float64)
        node = np.zeros(pts.shape[0], dtype=np.int64)
        rows = np.arange(pts.shape[0])
        for _ in range(self.depth):
            inner = self.leaf[node] < 0
            if not inner.any():
                break
            ax = np.maximum(self.axis[node], 0)
            right = pts[rows, ax] >= self.split[node]
            node = np.where(inner, np.where(right, self.right[node], self.left[node]), node)
        return self.leaf[node]

    def seam_distance(self, points: Any) -> NDArray[np.float64]:
        """Distance of each point to the nearest face its tile shares with another tile (inf for a
        single tile): small values are the seam points of the tests and benchmarks."""
        pts = np.asarray(points, dtype=np.float64)
        box = self.boxes[self.tile_of(pts)]
        inner_lo = box[:, 0] > self.lo + 1e-12 * (self.hi - self.lo).max()
        inner_hi = box[:, 1] < self.hi - 1e-12 * (self.hi - self.lo).max()
        d_lo = np.where(inner_lo, pts - box[:, 0], np.inf)
        d_hi = np.where(inner_hi, box[:, 1] - pts, np.inf)
        return np.asarray(np.minimum(d_lo, d_hi).min(axis=1), dtype=np.float64)


def _depth(left: NDArray[np.int64], right: NDArray[np.int64], leaf: NDArray[np.int64]) -> int:
    depth = np.zeros(len(leaf), dtype=np.int64)
    for k in range(len(leaf)):  # children come after their parent
        if leaf[k] < 0:
            depth[left[k]] = depth[right[k]] = depth[k] + 1
    return int(depth.max()) + 1


def _splitmix(x: NDArray[np.int64]) -> NDArray[np.uint64]:
    """A 64-bit hash of the global point numbers (splitmix64): the survey's sample is the same
    whatever the chunking, and unlike every k-th point it does not alias with index-ordered lattices
    (the Fibonacci samples of ``lbspline_rs.shapes``)."""
    with np.errstate(over="ignore"):
        z = x.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return np.asarray(z ^ (z >> np.uint64(31)), dtype=np.uint64)


def _sample_mask(start: int, n: int, stride: int) -> NDArray[np.bool_]:
    if stride <= 1:
        return np.ones(n, dtype=bool)
    return np.asarray(_splitmix(np.arange(start, start + n, dtype=np.int64)) % np.uint64(stride) == 0)


def halo_width(sample: Any, n_points: int, support: int = WIDEST_SUPPORT, factor: float = HALO_FACTOR) -> float:
    """The halo width for a cloud of ``n_points`` from a uniform ``sample`` of it.

    The radius that holds ``support`` points at full density is estimated from the sample's
    ``j``-th neighbour distance (``j ~ support * rate``), scaled as the square root of the count (a
    surface: points in a disc grow as its area); the 90th percentile over the sample keeps the
    sparser regions inside the halo. The halo is ``factor`` times that radius.

    Parameters
    ----------
    sample : (M, 3) array_like
        Points drawn uniformly from the cloud (all of it when small).
    n_points : int
        Size of the whole cloud.
    support, factor :
        Points of the widest patch support, and the multiple of its radius.

    Returns
    -------
    float
        The halo width in the cloud's length units.
    """
    from scipy.spatial import cKDTree

    pts = as_points(sample, "sample")
    m = pts.shape[0]
    if m < 8:
        raise ValueError(f"sample: need at least 8 points to estimate the spacing, got {m}")
    rate = min(1.0, m / max(n_points, 1))
    j = int(min(max(4, math.ceil(support * rate)), m - 1, 256))
    tree = cKDTree(pts)
    query = pts[:: max(1, m // 4000)]
    dist, _ = tree.query(query, k=j + 1)
    rj = dist[:, j]
    radius = float(np.percentile(rj, 90)) * math.sqrt(max(support * rate, 1.0) / j)
    return factor * radius


def _spacing(sample: NDArray[np.float64], n_points: int) -> float:
    from scipy.spatial import cKDTree

    m = sample.shape[0]
    d, _ = cKDTree(sample).query(sample[:: max(1, m // 4000)], k=2)
    return float(np.median(d[:, 1]) * math.sqrt(min(1.0, m / max(n_points, 1))))


def plan_tiles(
    sample: Any,
    n_points: int,
    lo: Any,
    hi: Any,
    *,
    tile_points: int = DEFAULT_TILE_POINTS,
    halo: float | None = None,
    centre: Any = None,
) -> Tiling:
    """Cut the bounds into tiles of at most ``tile_points`` points by median splits of a sample.

    Parameters
    ----------
    sample : (M, 3) array_like
        A uniform sample of the cloud, in the same (de-meaned) coordinates as ``lo`` and ``hi``.
    n_points : int
        Size of the whole cloud: a node holding ``s`` sample points holds about
        ``s * n_points / M`` points.
    lo, hi : (3,) array_like
        The cloud's bounds.
    tile_points : int
        Largest expected own-point count of a tile (a leaf holds between half and all of it).
    halo : float, optional
        Halo width (default :func:`halo_width` of the sample).
    centre : (3,) array_like, optional
        Stored with the tiling: the offset the coordinates were de-meaned by.

    Returns
    -------
    Tiling
    """
    pts = as_points(sample, "sample")
    tile_points = int(tile_points)
    if tile_points < MIN_TILE_POINTS:
        raise ValueError(
            f"tile_points: must be at least {MIN_TILE_POINTS} (a tile is fitted on its own), got {tile_points}"
        )
    lo_a = as_float_array(lo, "lo", ndim=1)
    hi_a = as_float_array(hi, "hi", ndim=1)
    scale = n_points / max(pts.shape[0], 1)
    axis: list[int] = []
    split: list[float] = []
    left: list[int] = []
    right: list[int] = []
    leaf: list[int] = []
    boxes: list[NDArray[np.float64]] = []
    # Breadth-first over (sample indices, box); children are appended after their parent.
    queue: list[tuple[NDArray[np.int64], NDArray[np.float64]]] = [
        (np.arange(pts.shape[0]), np.stack([lo_a, hi_a]).astype(np.float64))
    ]
    k = 0
    while k < len(queue):
        idx, box = queue[k]
        axis.append(-1)
        split.append(0.0)
        left.append(-1)
        right.append(-1)
        leaf.append(-1)
        sub = pts[idx]
        cut = None
        if len(idx) * scale > tile_points and len(idx) >= 4:
            ext = sub.max(axis=0) - sub.min(axis=0)
            for ax in np.argsort(-ext, kind="stable"):
                s = float(np.median(sub[:, ax]))
                lower = sub[:, ax] < s
                if 0 < lower.sum() < len(idx):
                    cut = (int(ax), s, lower)
                    break
        if cut is None:
            leaf[k] = len(boxes)
            boxes.append(box)
        else:
            ax, s, lower = cut
            axis[k], split[k] = ax, s
            bl, br = box.copy(), box.copy()
            bl[1, ax] = s
            br[0, ax] = s
            left[k] = len(queue)
            queue.append((idx[lower], bl))
            right[k] = len(queue)
            queue.append((idx[~lower], br))
        k += 1
    if halo is None:
        halo = halo_width(pts, n_points)
    return Tiling(
        centre=np.zeros(3) if centre is None else as_float_array(centre, "centre", ndim=1),
        lo=lo_a,
        hi=hi_a,
        axis=np.array(axis, dtype=np.int64),
        split=np.array(split, dtype=np.float64),
        left=np.array(left, dtype=np.int64),
        right=np.array(right, dtype=np.int64),
        leaf=np.array(leaf, dtype=np.int64),
        boxes=np.array(boxes, dtype=np.float64).reshape(-1, 2, 3),
        halo=float(halo),
        spacing=_spacing(pts, n_points),
        n_points=int(n_points),
    )


def _route(tiling: Tiling, pts: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Every (point, tile) pair where the tile's box grown by the halo holds the point, sorted by
    tile and then point, and each point's own tile.

    Descending the tree, a point goes left when it lies below the split plus the halo and right
    when above the split minus the halo: the leaves it reaches are exactly those whose grown boxes
    hold it; its own tile is the leaf it reaches by the splits alone. The descent is depth first
    over index sets that stay in ascending order, so each leaf's points come out sorted and the
    leaves are put in tile order without a sort."""
    h = tiling.halo
    n = pts.shape[0]
    cols = [np.ascontiguousarray(pts[:, d]) for d in range(3)]
    own = np.full(n, -1, dtype=np.int64)
    at_leaf: dict[int, NDArray[np.int64]] = {}
    stack: list[tuple[int, NDArray[np.int64], NDArray[np.bool_]]] = [
        (0, np.arange(n, dtype=np.int64), np.ones(n, dtype=bool))
    ]
    while stack:
        k, idx, on_path = stack.pop()
        t = int(tiling.leaf[k])
        if t >= 0:
            at_leaf[t] = idx
            own[idx[on_path]] = t
            continue
        x = cols[int(tiling.axis[k])][idx]
        s = float(tiling.split[k])
        below = x < s
        go_l = x < s + h
        go_r = x >= s - h
        stack.append((int(tiling.right[k]), idx[go_r], (on_path & ~below)[go_r]))
        stack.append((int(tiling.left[k]), idx[go_l], (on_path & below)[go_l]))
    tiles = sorted(at_leaf)
    pid = np.concatenate([at_leaf[t] for t in tiles]) if tiles else np.zeros(0, dtype=np.int64)
    tile = np.repeat(np.array(tiles, dtype=np.int64), [len(at_leaf[t]) for t in tiles])
    return pid, tile, own


# --------------------------------------------------------------------------------------------------
# tasks (run on the workers; every file is written to a temporary name and renamed into place)
# --------------------------------------------------------------------------------------------------

_SCATTER_DTYPE = np.dtype([("xyz", "<f8", (3,)), ("gidx", "<i8"), ("owner", "<i4"), ("flags", "u1")])
_OWN, _SHARED = 1, 2
_HALO_DTYPE = np.dtype([("gidx", "<i8"), ("owner", "<i4"), ("unit", "<i4"), ("n", "<f4", (3,))])
_SHARED_DTYPE = np.dtype([("gidx", "<i8"), ("unit", "<i4"), ("n", "<f4", (3,))])
#: The winding-number samples of a unit: the global number and its hash, the point, the normal and
#: the depth of the two test points.
_SAMPLE_DTYPE = np.dtype(
    [("hash", "<u8"), ("gidx", "<i8"), ("unit", "<i4"), ("x", "<f8", (3,)), ("n", "<f8", (3,)), ("e", "<f8")]
)


def _save_raw(path: Path, arr: NDArray[Any]) -> None:
    """Raw bytes (the reader knows the dtype). Not ``np.save``: ``np.load`` parses the header with
    ``ast``, and CPython 3.11's parser fails when worker threads run it concurrently ("AST
    constructor recursion depth mismatch")."""
    with _scratch_open(path) as handle:
        np.ascontiguousarray(arr).tofile(handle)


@contextlib.contextmanager
def _scratch_open(path: Path) -> Iterator[Any]:
    """A temporary file renamed onto ``path`` when the block succeeds: a reader never sees half a
    file, and a task that dies leaves only a temporary. Without the fsync of io's writers: scratch
    files need to outlive a worker process, not the machine, and the fsyncs took a tenth of the
    fits' time."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _load_raw(path: Path, dtype: Any, start: int = 0, stop: int | None = None) -> NDArray[Any]:
    dt = np.dtype(dtype)
    count = -1 if stop is None else max(0, stop - start)
    return np.fromfile(path, dtype=dt, count=count, offset=start * dt.itemsize)


def _save_pickle(path: Path, obj: Any) -> None:
    import pickle

    with _scratch_open(path) as handle:
        pickle.dump(obj, handle, protocol=pickle.HIGHEST_PROTOCOL)


def _load_pickle(path: Path) -> Any:
    import pickle

    with open(path, "rb") as handle:
        return pickle.load(handle)


def _load_chunk(ref: Any, centre: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """A chunk's coordinates: an array (scattered numpy, computed dask block) or a file range."""
    if isinstance(ref, tuple) and ref and ref[0] == "las":
        from .io import read_las_chunk

        _, path, start, count, c = ref
        pts, _ = read_las_chunk(path, start, count, offset=centre, chunk=c)
        return pts
    if isinstance(ref, tuple) and ref and ref[0] == "npy":
        _, path, start, count, c = ref
        try:
            arr = np.load(path, mmap_mode="r")[start : start + count]
            pts = np.array(arr, dtype=np.float64)
        except (OSError, ValueError) as exc:
            raise ValueError(
                f"{Path(path).name}: chunk {c} (points {start}..{start + count - 1}): not readable ({exc})"
            ) from None
    else:
        pts = np.array(ref, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise ValueError("points: a chunk is not an (n, 3) array of finite coordinates")
    if centre is not None:
        pts -= centre
    return pts


def _survey_task(ref: Any, start: int, stride: int, workdir: str, c: int) -> dict[str, Any]:
    _keep_freed_memory()
    rec_dtype = None
    if isinstance(ref, tuple) and ref[0] == "las":
        from .io import read_las_chunk

        _, path, a, count, cc = ref
        pts, record = read_las_chunk(path, a, count, chunk=cc)
        # Keep the decoded records for the output: one LAZ decode of the chunk instead of three.
        raw = np.asarray(record.array)
        rec_dtype = raw.dtype
        _save_raw(Path(workdir) / "xyz" / f"c{c:06d}.rec", raw)
    else:
        pts = _load_chunk(ref)
    if isinstance(ref, tuple):
        _save_raw(Path(workdir) / "xyz" / f"c{c:06d}.bin", pts)
    if pts.shape[0] == 0:  # an empty block of a dask array
        empty = np.empty((0, 3))
        return {"lo": np.full(3, np.inf), "hi": np.full(3, -np.inf), "n": 0, "sample": empty, "rec_dtype": rec_dtype}
    mask = _sample_mask(start, pts.shape[0], stride)
    # Column by column: min(axis=0) over rows of three is 8x slower (40 ms a million points).
    return {
        "lo": np.array([pts[:, d].min() for d in range(3)]),
        "hi": np.array([pts[:, d].max() for d in range(3)]),
        "n": pts.shape[0],
        "sample": pts[mask],
        "rec_dtype": rec_dtype,
    }


def _scatter_task(ref: Any, start: int, c: int, tiling: Tiling, workdir: str) -> NDArray[np.int64]:
    """Route one chunk and write it sorted by tile; returns the per-tile (own, all) counts."""
    _keep_freed_memory()
    cached = Path(workdir) / "xyz" / f"c{c:06d}.bin"
    if isinstance(ref, tuple) and cached.exists():
        pts = _load_raw(cached, np.float64).reshape(-1, 3)
        pts -= tiling.centre
        cached.unlink()
    else:
        pts = _load_chunk(ref, tiling.centre)
    pid, tile, own = _route(tiling, pts)  # sorted by tile, then point
    rec = np.empty(len(pid), dtype=_SCATTER_DTYPE)
    rec["xyz"] = pts[pid]
    rec["gidx"] = start + pid
    rec["owner"] = own[pid]
    mult = np.bincount(pid, minlength=pts.shape[0])
    is_own = own[pid] == tile
    rec["flags"] = np.where(is_own, _OWN, 0) | np.where(is_own & (mult[pid] > 1), _SHARED, 0)
    offsets = np.searchsorted(tile, np.arange(tiling.n_tiles + 1)).astype(np.int64)
    folder = Path(workdir) / "scatter"
    _save_raw(folder / f"c{c:06d}.bin", rec)
    _save_raw(folder / f"c{c:06d}.off", offsets)
    counts = np.stack([np.bincount(own, minlength=tiling.n_tiles), np.diff(offsets)])
    return counts.astype(np.int64)


def _record_dtype(geo: Any, full: bool) -> np.dtype[Any]:
    if full:
        fields: list[tuple[Any, ...]] = [("gidx", "<i8"), ("unit", "<i4")]
        for name in ("normals", "mean_curvature", "gaussian_curvature", "principal_curvatures", "principal_directions"):
            a = np.asarray(getattr(geo, name))
            fields.append((name, a.dtype.str, a.shape[1:]) if a.ndim > 1 else (name, a.dtype.str))
        for f in dataclasses.fields(geo.quality):
            a = np.asarray(getattr(geo.quality, f.name))
            fields.append((f"q_{f.name}", a.dtype.str))
        return np.dtype(fields)
    return np.dtype(
        [
            ("gidx", "<i8"),
            ("unit", "<i4"),
            ("normals", "<f4", (3,)),
            ("mean_curvature", "<f4"),
            ("gaussian_curvature", "<f4"),
            ("principal_curvatures", "<f4", (2,)),
            ("q_confidence", "<f4"),
        ]
    )


_ALLOCATOR_SET = False


_LIBC: list[Any] = []
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters
_GLIBC_FIRST_MMAP_THRESHOLD = 128 << 10


def _worker_glibc() -> Any:
    """glibc's handle (``mallopt``, ``malloc_trim``; loaded once) where the allocator may be set:
    in a worker process, with ``KEEP_FREED_BYTES``; else None (the caller's own process, which a
    threads cluster runs the tasks in, or another C library)."""
    if not KEEP_FREED_BYTES or multiprocessing.current_process().name == "MainProcess":
        return None
    if not _LIBC:
        import ctypes

        try:
            libc: Any = ctypes.CDLL("libc.so.6")
            libc.mallopt, libc.malloc_trim  # noqa: B018 (both must exist)
        except (OSError, AttributeError):
            libc = None
        _LIBC.append(libc)
    return _LIBC[0]


def _set_thresholds(libc: Any, trim: int, mmap: int) -> None:
    import ctypes

    libc.mallopt(_M_TRIM_THRESHOLD, ctypes.c_int(trim))
    libc.mallopt(_M_MMAP_THRESHOLD, ctypes.c_int(mmap))


def _keep_freed_memory() -> None:
    """Set the allocator of this worker process once (``KEEP_FREED_BYTES``)."""
    global _ALLOCATOR_SET
    if _ALLOCATOR_SET:
        return
    _ALLOCATOR_SET = True
    libc = _worker_glibc()
    if libc is not None:
        _set_thresholds(libc, KEEP_FREED_BYTES, KEEP_FREED_BYTES)


def _release_freed_memory() -> None:
    """Give the freed memory of this worker process back to the system (glibc's ``malloc_trim``)
    at the end of a tile's fit: the heap keeps what a fit frees for the fit's own later arrays, but
    not from one tile to the next, whose arenas' retained peaks would add up (the 10^8-point
    stream's workers peaked at 1.64 and 1.73 GB without this)."""
    libc = _worker_glibc() if _ALLOCATOR_SET else None
    if libc is not None:
        import ctypes

        libc.malloc_trim(ctypes.c_size_t(0))


def _restore_allocator() -> None:
    """Undo ``_keep_freed_memory`` in this worker process: Dask's setting again (its
    ``MALLOC_TRIM_THRESHOLD_``, glibc's first mapping threshold of 128 KiB) and what the heap kept
    given back. Run on the workers of a cluster the caller brought, at the end of each call."""
    global _ALLOCATOR_SET
    if not _ALLOCATOR_SET:
        return
    _ALLOCATOR_SET = False
    libc = _worker_glibc()
    if libc is None:
        return
    try:
        trim = int(os.environ.get("MALLOC_TRIM_THRESHOLD_", _GLIBC_FIRST_MMAP_THRESHOLD))
    except ValueError:
        trim = _GLIBC_FIRST_MMAP_THRESHOLD
    _set_thresholds(libc, trim, _GLIBC_FIRST_MMAP_THRESHOLD)
    import ctypes

    libc.malloc_trim(ctypes.c_size_t(0))


def _restore_workers(client: Any) -> None:
    """``_restore_allocator`` on every worker of the caller's cluster (best effort: a worker that
    is gone has nothing to restore)."""
    with contextlib.suppress(Exception):
        client.run(_restore_allocator)


def _maybe_die(t: int) -> None:
    marker = os.environ.get(_SEAM_FAULT_ENV)
    if not marker or t != 0 or multiprocessing.current_process().name == "MainProcess":
        return
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.close(fd)
    # A worker dying mid-task as the OOM killer ends it: the nanny restarts it, the scheduler retries.
    os.kill(os.getpid(), signal.SIGKILL)


def _unit_samples(gidx: NDArray[np.int64], labels: NDArray[Any], n_units: int, k: int) -> NDArray[np.int64]:
    """Positions of the winding-number samples of every unit: its own points with the ``k``
    smallest hashes of their global numbers (``_splitmix``). A bottom-k sketch: the union over the
    units of a component holds the component's own bottom-k, whatever the tiles, and the hash
    spreads the samples evenly over it."""
    if len(gidx) == 0 or n_units == 0:
        return np.zeros(0, dtype=np.int64)
    h = _splitmix(gidx)
    lab = np.asarray(labels, dtype=np.int64)
    count = np.bincount(lab, minlength=n_units)
    # Only points whose hash lies in the lowest 4k / count of its range are sorted (about 4k per
    # unit), and all of a unit's points where that leaves it short.
    frac = np.minimum(1.0, 4.0 * k / np.maximum(count, 1))
    top = np.array([np.iinfo(np.uint64).max if f >= 1.0 else np.uint64(f * 2.0**64) for f in frac], dtype=np.uint64)
    cand = h <= (top[0] if n_units == 1 else top[lab])
    short = np.bincount(lab[cand], minlength=n_units) < np.minimum(count, k)
    cand |= short[lab]
    idx = np.flatnonzero(cand)
    idx = idx[np.lexsort((h[idx], lab[idx]))]
    first = np.searchsorted(lab[idx], np.arange(n_units))
    rank = np.arange(len(idx)) - first[lab[idx]]
    return np.asarray(idx[rank < k], dtype=np.int64)


def _signs_defaults() -> dict[str, Any]:
    """The core's sign tree (``_core.defaults()["signs"]``: its neighbours ``k`` and segment ``cut``)."""
    from . import _core

    return dict(_core.defaults()["signs"])


def _pair_sums(
    ua: NDArray[np.int64], ub: NDArray[np.int64], w: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """The sum of ``w`` per unordered pair ``(ua, ub)``: the pairs ``(lo, hi)`` in ascending order
    and their sums."""
    m = int(max(ua.max(initial=0), ub.max(initial=0))) + 1
    key, inv = np.unique(np.minimum(ua, ub) * m + np.maximum(ua, ub), return_inverse=True)
    sums = np.bincount(inv, weights=w, minlength=len(key)).astype(np.float64)
    return (key // m).astype(np.int64), (key % m).astype(np.int64), sums


class _ParityForest:
    """A union-find over ``n`` items that keeps each item's sign relative to its root (parity 1:
    turned), with path compression; the callers choose which root goes under which."""

    def __init__(self, n: int) -> None:
        self.parent = np.arange(n)
        self.parity = np.zeros(n, dtype=np.int8)

    def find(self, x: int) -> tuple[int, int]:
        parent, parity = self.parent, self.parity
        p = 0
        path = []
        while parent[x] != x:
            path.append(x)
            p ^= int(parity[x])
            x = int(parent[x])
        acc = p
        for y in path:
            py = int(parity[y])
            parent[y] = x
            parity[y] = acc
            acc ^= py
        return x, p

    def attach(self, child: int, root: int, parity: int) -> None:
        """Put root ``child`` under root ``root`` with relative sign ``parity``."""
        self.parent[child] = root
        self.parity[child] = parity

    def roots(self) -> tuple[NDArray[np.int64], NDArray[np.int8]]:
        """Every item's root and parity to it (pointer jumping, all items at once)."""
        root = np.arange(len(self.parent))
        par = np.zeros(len(self.parent), dtype=np.int8)
        while True:
            up = self.parent[root]
            moving = up != root
            if not moving.any():
                return root, par
            par[moving] ^= self.parity[root[moving]]
            root = np.where(moving, up, root)


def _sign_units(
    pts: NDArray[np.float64], nrm: NDArray[np.float64], comp: NDArray[np.int64], t: int
) -> tuple[NDArray[np.int64], int, NDArray[np.bool_], NDArray[np.float64]]:
    """Split a tile's units of signs redone point by point into segments (docs/architecture.md,
    Scale-out, step 4): its ``k``-nearest-neighbour edges that cost at most the core's cut (``1 -
    |n_i . n_j|`` plus the edge's elevation out of the tangent planes) and whose oriented normals
    agree join points into segments, each consistent on its own; segments under
    ``MIN_UNIT_POINTS`` join their strongest neighbour. Returns the units, their number, the points
    to flip (a small segment taken into its neighbour the other way round) and the agreement of
    every pair of units over the other edges, as rows ``(t, unit, t, unit, sum w)`` of the tile
    graph (``w = n_i . n_j``, weighted down to 0 at an elevation of ``SIGN_VOTE_ELEVATION``: an edge
    across the gap of a thin part does not vote).

    Why: a tile's tree of signs cannot go round a limb that the tile's bounds cut, and one wrong
    costly edge inside it left half of a tile of the man's vertices inward, a unit wrong inside
    that the tile graph could not mend (15 % inward against the single call's 8 %)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(pts)
    o = _signs_defaults()
    k = min(int(o["k"]), n - 1)
    if k < 1:
        return np.asarray(comp, dtype=np.int64), int(comp.max(initial=-1)) + 1, np.zeros(n, bool), np.zeros((0, 5))
    nrm = np.nan_to_num(np.asarray(nrm, dtype=np.float64))
    _, nb = cKDTree(pts).query(pts, k=k + 1)
    i = np.repeat(np.arange(n, dtype=np.int64), k)
    j = np.asarray(nb[:, 1:], dtype=np.int64).ravel()
    ok = (j < n) & (j != i)
    lo_, hi_ = np.minimum(i[ok], j[ok]), np.maximum(i[ok], j[ok])
    key = np.unique(lo_ * n + hi_)
    a, b = key // n, key % n
    e = pts[b] - pts[a]
    e /= np.maximum(np.linalg.norm(e, axis=1), 1e-300)[:, None]
    dot = np.einsum("ij,ij->i", nrm[a], nrm[b])
    elev = np.maximum(np.abs(np.einsum("ij,ij->i", nrm[a], e)), np.abs(np.einsum("ij,ij->i", nrm[b], e)))
    same = comp[a] == comp[b]
    join = same & (dot > 0) & (1.0 - np.abs(dot) + elev <= float(o["cut"]))
    graph = coo_matrix((np.ones(int(join.sum())), (a[join], b[join])), shape=(n, n))
    _, seg = connected_components(graph, directed=False)
    seg = seg.astype(np.int64)
    w = dot * np.clip(1.0 - elev / SIGN_VOTE_ELEVATION, 0.0, 1.0)
    # An edge that does not vote keeps, with a weight below any vote's, the relative sign the
    # tile's tree gave its points: a coarse thin tube's segments are its lines along the tube, and
    # the edges round it are all steep (without this each line was a component of its own).
    w = np.where(w != 0, w, TREE_SIGN_WEIGHT)
    cross = same & (seg[a] != seg[b])

    sa, sb, sw = _pair_sums(seg[a[cross]], seg[b[cross]], w[cross])
    # Small segments join their neighbours, strongest agreement first (ties by segment number), with
    # a parity union-find: a segment joined the other way round is flipped.
    n_seg = int(seg.max(initial=-1)) + 1
    forest = _ParityForest(n_seg)
    size = np.bincount(seg, minlength=n_seg)
    for q in np.lexsort((sb, sa, -np.abs(sw))):
        ra, pa = forest.find(int(sa[q]))
        rb, pb = forest.find(int(sb[q]))
        if ra == rb or min(size[ra], size[rb]) >= MIN_UNIT_POINTS:
            continue
        if size[ra] < size[rb] or (size[ra] == size[rb] and ra > rb):
            ra, rb, pa, pb = rb, ra, pb, pa
        forest.attach(rb, ra, pa ^ pb ^ (0 if sw[q] >= 0 else 1))
        size[ra] += size[rb]
    root, par = forest.roots()
    _, unit_of_seg = np.unique(root, return_inverse=True)
    unit = unit_of_seg[seg].astype(np.int64)
    flip = par[seg] == 1
    s_pt = np.where(flip, -1.0, 1.0)
    between = same & (unit[a] != unit[b])
    ua, ub, uw = _pair_sums(unit[a[between]], unit[b[between]], (w * s_pt[a] * s_pt[b])[between])
    links = np.empty((len(ua), 5))
    links[:, 0], links[:, 1], links[:, 2], links[:, 3], links[:, 4] = t, ua, t, ub, uw
    return unit, int(unit.max(initial=-1)) + 1, flip, links


@dataclasses.dataclass(frozen=True)
class _RayDiscs:
    """The whole cloud's tangent discs (``centres``, ``normals``, ``radius``, ``gap``: the core's
    ``RayDiscs``) and the side the tiles orient to (one object, so that ``client.scatter`` sends it
    whole)."""

    discs: tuple[NDArray[np.float64], ...]
    orient: str


@dataclasses.dataclass
class _Whole:
    """The own points of every tile of a small cloud (``WHOLE_RAYS_BELOW``), gathered on the
    client in global point order: their tile (position in the summaries), unit, coordinates,
    normals as the tiles signed them and noise; the distances to their nearest and 6th nearest
    points (``near``) when first asked for (a clean cloud of one component needs neither), kept
    when the tiles are fitted again (their points do not move)."""

    tile: NDArray[np.int64]
    unit: NDArray[np.int64]
    x: NDArray[np.float64]
    n: NDArray[np.float64]
    noise: NDArray[np.float64]
    _near: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    @classmethod
    def of(cls, summaries: Sequence[dict[str, Any]], before: _Whole | None = None) -> _Whole:
        """From the summaries; ``before``: the same tiles' first fits, whose distances stand."""
        gidx = np.concatenate([s["own_gidx"] for s in summaries])
        order = np.argsort(gidx, kind="stable")
        tile = np.concatenate([np.full(len(s["own_gidx"]), i, dtype=np.int64) for i, s in enumerate(summaries)])
        return cls(
            tile=tile[order],
            unit=np.concatenate([s["own_units"] for s in summaries]).astype(np.int64)[order],
            x=np.concatenate([s["own_points"] for s in summaries]).astype(np.float64)[order],
            n=np.nan_to_num(np.concatenate([s["own_normals"] for s in summaries]).astype(np.float64))[order],
            noise=np.nan_to_num(np.concatenate([s["own_noise"] for s in summaries]).astype(np.float64), posinf=0.0)[
                order
            ],
            _near=None if before is None else before.near(),
        )

    def near(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The distance of every point to its nearest and to its 6th nearest other point."""
        if self._near is None:
            from scipy.spatial import cKDTree

            k = min(7, len(self.x))
            d, _ = cKDTree(self.x).query(self.x, k=k)
            d = d.reshape(len(self.x), k)
            self._near = (d[:, min(1, k - 1)], d[:, k - 1])
        return self._near

    @property
    def h(self) -> NDArray[np.float64]:
        return self.near()[0]

    @property
    def r6(self) -> NDArray[np.float64]:
        return self.near()[1]

    def discs(self) -> tuple[NDArray[np.float64], ...]:
        """The tangent discs of the whole cloud as the single process's rays see them: the points
        with their fitted normals, radius the distance to the 6th nearest point, and hits within
        ``max(h / 2, 3 noise)`` of each other one crossing."""
        return (
            np.ascontiguousarray(self.x),
            np.ascontiguousarray(self.n),
            np.ascontiguousarray(self.r6),
            np.maximum(0.5 * self.h, 3.0 * self.noise),
        )

    def oriented(self, signed: Sequence[NDArray[np.int64]]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Every point's normal signed as its unit is (``signed``: ``±(component + 1)`` per unit of
        every tile) and its component."""
        s_pt = np.empty(len(self.x), dtype=np.int64)
        for t in range(len(signed)):
            at = np.flatnonzero(self.tile == t)
            s_pt[at] = np.asarray(signed[t])[self.unit[at]]
        return self.n * np.sign(s_pt).astype(np.float64)[:, None], np.abs(s_pt) - 1

    def sides(
        self, signed: Sequence[NDArray[np.int64]], n_comp: int, n_threads: Any
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per component of the tile graph (units signed ``signed``, as ``_orient_units`` gives
        them): the mean outwardness of its oriented normals at evenly spread samples and its
        signed volume, as the single process's ``reorient`` computes them
        (``src/patch/reorient.rs``, step 4: areas ``pi r6^2 / 7``, test points ``max(2 h, 3
        noise)`` to either side, ``winding_terms / N`` samples a component, 16 to 256). NaN
        outwardness: fewer than 8 points."""
        from . import _core

        o = _core.defaults()["winding"]
        nrm, comp = self.oriented(signed)
        area = np.pi * self.r6 * self.r6 / 7.0
        count = np.bincount(comp, minlength=n_comp)
        take = int(np.clip(int(float(o["terms"]) / max(len(self.x), 1)), 16, int(o["samples"])))
        by = np.argsort(comp, kind="stable")
        first = np.searchsorted(comp[by], np.arange(n_comp + 1))
        side = np.full(n_comp, np.nan)
        at: list[NDArray[np.int64]] = []
        for c in range(n_comp):
            m = by[first[c] : first[c + 1]]
            if len(m) >= 8:
                t = min(len(m), take)
                at.append(m[(np.arange(t) * len(m)) // t])
        if at:
            idx = np.concatenate(at)
            e = np.maximum(2.0 * self.h[idx], 3.0 * self.noise[idx])[:, None]
            q = np.stack([self.x[idx] - e * nrm[idx], self.x[idx] + e * nrm[idx]], axis=1).reshape(-1, 3)
            w = _core.winding_numbers(
                self.x, nrm, area, np.ascontiguousarray(q), np.repeat(0.5 * e[:, 0], 2), n_threads
            )
            out = w[0::2] + w[1::2]
            tested = comp[idx]
            seen = np.unique(tested)
            side[seen] = (
                np.bincount(tested, weights=out, minlength=n_comp)[seen] / np.bincount(tested, minlength=n_comp)[seen]
            )
        sums = np.stack([np.bincount(comp, weights=self.x[:, d], minlength=n_comp) for d in range(3)], axis=1)
        cen = np.asarray(sums, dtype=np.float64) / np.maximum(count, 1)[:, None]
        volume = np.bincount(
            comp, weights=np.einsum("ij,ij->i", self.x - cen[comp], nrm) * self.h * self.h, minlength=n_comp
        )
        return side, np.asarray(volume, dtype=np.float64)


def _tile_outputs(
    rec: NDArray[Any],
    own: NDArray[np.bool_],
    pts: NDArray[np.float64],
    geo: Any,
    labels: NDArray[np.int64],
    n_units: int,
    full: bool,
    starts: Sequence[int],
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[np.float64], NDArray[np.int64], dict[str, Any]]:
    """A fitted tile's records: its own points' geometry, the normals at its halo points and at its
    own points that other tiles' halos hold, the orientation sums of its units, where each input
    chunk's points start in the own records, and the own points' coordinates, normals, spacings and
    area-weighted normals (``x``, ``n``, ``h``, ``an``: columns, as ``_wind_records`` takes them).

    The scatter files are sorted by tile and then by global point number, and a tile reads them in
    chunk order, so ``rec`` is in ascending global order already; every record below keeps it
    (the assembly and the edges rely on it)."""
    gidx = rec["gidx"]
    if len(gidx) > 1 and not bool((gidx[1:] > gidx[:-1]).all()):
        raise RuntimeError("a tile's points are not in ascending global order (a scatter file is corrupt)")
    dtype = _record_dtype(geo, full)
    out = np.empty(int(own.sum()), dtype=dtype)
    # (np.compress, not boolean indexing: 4x faster on the (N, 3) arrays.)
    out["gidx"] = np.compress(own, gidx)
    out["unit"] = lab = np.compress(own, labels)
    for name in dtype.names or ():
        if name.startswith("q_"):
            out[name] = np.compress(own, getattr(geo.quality, name[2:]), axis=0)
        elif name not in ("gidx", "unit"):
            out[name] = np.compress(own, np.asarray(getattr(geo, name)), axis=0)
    # The orientation sums of every unit over its own points: count, sum of x, and the signed-volume
    # terms sum a (x . n) and sum a n with a = spacing^2 (then sum a, sum |x|^2), so that the client can form
    # sum a (x - c) . n for any centroid c (as the core does per component: docs/architecture.md, Orientation).
    x = np.compress(own, pts, axis=0)
    nrm = np.compress(own, geo.normals, axis=0)
    np.copyto(nrm, 0.0, where=np.isnan(nrm))  # (a point without geometry adds nothing)
    h = np.compress(own, geo.quality.spacing)
    np.copyto(h, 0.0, where=~np.isfinite(h))
    area = h * h
    an = nrm * area[:, None]
    xn = area * np.einsum("ij,ij->i", x, nrm)
    # Also sum a and sum |x|^2: how far the signed volume can be trusted (`_volume_side`).
    x2 = np.einsum("ij,ij->i", x, x)
    sums = np.zeros((n_units, 10))
    if n_units == 1:  # the usual tile of a clean cloud: plain sums
        # (einsum sums the columns of rows of three 4-8x faster than sum(axis=0))
        sums[0] = [len(lab), *np.einsum("ij->j", x), xn.sum(), *np.einsum("ij->j", an), area.sum(), x2.sum()]
    else:
        sums[:, 8] = np.bincount(lab, weights=area, minlength=n_units)
        sums[:, 9] = np.bincount(lab, weights=x2, minlength=n_units)
        sums[:, 0] = np.bincount(lab, minlength=n_units)
        for d in range(3):
            sums[:, 1 + d] = np.bincount(lab, weights=np.ascontiguousarray(x[:, d]), minlength=n_units)
            sums[:, 5 + d] = np.bincount(lab, weights=np.ascontiguousarray(an[:, d]), minlength=n_units)
        sums[:, 4] = np.bincount(lab, weights=xn, minlength=n_units)
    own_arrays = {"x": x, "n": nrm, "h": h, "an": an}
    # Normals at the shared points, for the agreement of neighbouring tiles.
    halo = ~own
    hrec = np.empty(int(halo.sum()), dtype=_HALO_DTYPE)
    hrec["gidx"], hrec["owner"], hrec["unit"], hrec["n"] = (
        np.compress(halo, gidx),
        np.compress(halo, rec["owner"]),
        np.compress(halo, labels),
        np.compress(halo, geo.normals, axis=0),
    )
    shared = (rec["flags"] & _SHARED) > 0
    brec = np.empty(int(shared.sum()), dtype=_SHARED_DTYPE)
    brec["gidx"], brec["unit"], brec["n"] = (
        np.compress(shared, gidx),
        np.compress(shared, labels),
        np.compress(shared, geo.normals, axis=0),
    )
    chunk_offsets = np.append(np.searchsorted(out["gidx"], np.asarray(starts, dtype=np.int64)), len(out))
    return out, hrec, brec, sums, chunk_offsets.astype(np.int64), own_arrays


def _fit_task(
    t: int,
    chunks: Sequence[int],
    tiling: Tiling,
    workdir: str,
    options: dict[str, Any],
    full: bool,
    starts: Sequence[int],
    whole: bool = False,
    wind: bool = False,
    point_signs: bool | None = None,
    rays: Any = None,
    gather: bool = False,
) -> dict[str, Any]:
    """Fit tile ``t`` with its halo; write its own points' records, its halo's and its shared
    points' normals, and where ``wind`` asks for the outward test over the tile graph the
    winding-number records of its own points; return the orientation sums of its units (and their
    winding-number samples), and the counts of its own points for the cloud-wide rule of point
    signs (``"signs"``, None where the tile is clean). ``whole``: the tile is the whole cloud, and
    an outward test is asked for. ``point_signs``: that rule's verdict over the whole cloud (a
    refit of a tile whose own verdict went the other way). ``rays``: the whole cloud's discs
    (``_RayDiscs``) and the side to orient to, for a refit whose signs are redone point by point;
    ``gather``: the summary carries the tile's own points, normals and noise for them."""
    _keep_freed_memory()
    folder = Path(workdir)
    done = folder / "fit" / f"t{t:06d}.summary"
    if done.exists():  # a retry after the worker died between writing and reporting: the same result
        cached = dict(_load_pickle(done))
        if cached.get("point_signs") == point_signs and cached.get("rays") == (rays is not None):
            return cached
    _maybe_die(t)
    t_start = time.process_time()
    parts = []
    for c in chunks:
        off = _load_raw(folder / "scatter" / f"c{c:06d}.off", np.int64)
        if off[t + 1] > off[t]:
            parts.append(_load_raw(folder / "scatter" / f"c{c:06d}.bin", _SCATTER_DTYPE, int(off[t]), int(off[t + 1])))
    rec = np.concatenate(parts) if parts else np.empty(0, dtype=_SCATTER_DTYPE)
    own = (rec["flags"] & _OWN) > 0
    n_own = int(own.sum())
    if n_own < MIN_TILE_POINTS and tiling.n_tiles > 1:
        box = tiling.boxes[t] + tiling.centre
        raise ValueError(
            f"tile {t} (box {np.round(box[0], 6).tolist()} .. {np.round(box[1], 6).tolist()}) holds {n_own} points, "
            f"fewer than the {MIN_TILE_POINTS} a tile needs; use a larger tile_points"
        )
    from .geometry import estimate_geometry as _estimate

    pts = np.ascontiguousarray(rec["xyz"])
    t_read = time.process_time()
    # A cloud of one tile is oriented as the single process orients it (its rays decide the side
    # of each stretch of signs: coarse meshes). A tile of several, whose surfaces its bounds cut
    # open, only propagates its signs: its rays leak at the cuts (a noisy ellipsoid cut into 8
    # tiles came out 4.5 % inward with them, 0.02 % without) and the tile graph decides the side.
    from .geometry import _TILE

    tile_ctx: dict[str, Any] = {"own": own, "point_signs": point_signs}
    if rays is not None:
        tile_ctx["rays"], tile_ctx["rays_orient"] = rays.discs, rays.orient
    token = _TILE.set(tile_ctx)
    try:
        geo = _estimate(pts, **{**options, "orient": "outward" if whole else "consistent"})
    finally:
        _TILE.reset(token)
    t_fit = time.process_time()
    # Orientation units: the components over which the fit propagated its signs (Quality.component),
    # split into their segments where the signs were redone point by point (`_sign_units`).
    labels, n_units = geo.quality.component, geo.n_components
    links = np.zeros((0, 5))
    # (A tile whose rays were cast among the whole cloud's discs has its segments turned by them
    # as the single process's are: its components stay whole.)
    # (A tile of a cloud whose rays were cast among the whole cloud's discs, and most of whose
    # points kept the fine scale, had its segments turned by them as the single process's are:
    # its components stay whole. Where noise took most points to the wide fits the units still
    # split: their votes mend the isolated wrong signs that noise leaves.)
    split = rays is None or not tile_ctx.get("mostly_fine", False)
    if tiling.n_tiles > 1 and not whole and tile_ctx.get("redone") and split:
        from .geometry import _flipped

        labels, n_units, flip, links = _sign_units(pts, geo.normals, np.asarray(labels, dtype=np.int64), t)
        if flip.any():
            geo = _flipped(geo, flip)
    t_units = time.process_time()
    out, hrec, brec, sums, chunk_offsets, own_arrays = _tile_outputs(rec, own, pts, geo, labels, n_units, full, starts)
    summary: dict[str, Any] = {
        "tile": t,
        "n_own": n_own,
        "n_fit": int(pts.shape[0]),
        "n_units": n_units,
        "n_patches": int(geo.n_patches),
        "sums": sums,
        "chunk_offsets": chunk_offsets,
        "dtype": out.dtype,
        "signs": tile_ctx.get("stats"),
        "links": links,
        "point_signs": point_signs,
        "rays": rays is not None,
        "redone": bool(tile_ctx.get("redone")),
        # CPU seconds of the worker (one thread): robust to other load on the machine.
        "cpu": {"read": t_read - t_start, "fit": t_fit - t_read, "units": t_units - t_fit},
    }
    if gather:
        summary["own_points"] = own_arrays["x"]
        summary["own_normals"] = own_arrays["n"]
        summary["own_noise"] = np.compress(own, geo.quality.noise)
        summary["own_gidx"], summary["own_units"] = out["gidx"], out["unit"]
    if wind:
        summary["centre"], summary["samples"] = _wind_records(
            folder / "fit" / f"t{t:06d}.wind", own, geo, out, own_arrays
        )
    _save_raw(folder / "fit" / f"t{t:06d}.bin", out)
    _save_raw(folder / "fit" / f"t{t:06d}.halo", hrec)
    _save_raw(folder / "fit" / f"t{t:06d}.shared", brec)
    summary["cpu"]["write"] = time.process_time() - t_units
    _save_pickle(done, summary)  # last: its presence says the tile is complete
    del geo, rec, pts, out, hrec, brec, own_arrays, parts
    _release_freed_memory()
    return summary


def _winding() -> dict[str, Any]:
    """The winding-number test's defaults (the core's: samples per component, terms, margin)."""
    from . import _core

    return dict(_core.defaults()["winding"])


def _wind_records(
    path: Path, own: NDArray[np.bool_], geo: Any, out: NDArray[Any], own_arrays: dict[str, Any]
) -> tuple[NDArray[np.float64], NDArray[Any]]:
    """Write a tile's own points for the winding number (float32 rows: the coordinates relative
    to the returned centre, then the normal times the point's area; then the units as int32) and
    return that centre and the tile's units' winding-number samples (``_SAMPLE_DTYPE``).

    As the single process's sign check (docs/architecture.md, Orientation): a point's area is a
    hexagonal packing at its nearest-neighbour distance ``h``, and a sample's test points lie
    ``max(2 h, 3 noise)`` to either side of it."""
    x, nrm, h = own_arrays["x"], own_arrays["n"], own_arrays["h"]
    m = len(x)
    # (Any point of the tile will do as the origin of its float32 coordinates: x.min(axis=0) of
    # an (M, 3) array costs 30 ms a million points.)
    centre = np.array(x[0]) if m else np.zeros(3)
    buf = np.empty(7 * m, dtype=np.int32)
    rows = buf[: 6 * m].view(np.float32).reshape(m, 6)
    np.subtract(x, centre, out=rows[:, :3], casting="same_kind")
    rows[:, 3:] = own_arrays["an"]  # spacing^2 n, times the hexagon's factor at the task
    unit = buf[6 * m :]
    unit[:] = out["unit"]
    _save_raw(path, buf)
    n_units = int(unit.max(initial=-1)) + 1
    at = _unit_samples(out["gidx"], unit, n_units, int(_winding()["samples"]))
    noise = np.nan_to_num(np.compress(own, geo.quality.noise)[at], posinf=0.0)
    smp = np.empty(len(at), dtype=_SAMPLE_DTYPE)
    smp["gidx"], smp["unit"] = out["gidx"][at], unit[at]
    smp["hash"] = _splitmix(smp["gidx"])
    smp["x"], smp["n"] = x[at], nrm[at]
    smp["e"] = np.maximum(2.0 * h[at], 3.0 * noise)
    return centre, smp


def _wind_task(
    t: int,
    workdir: str,
    signed: NDArray[np.int64],
    centre: NDArray[np.float64],
    queries: dict[int, Any],
    n_threads: Any,
) -> dict[int, NDArray[np.float64]]:
    """Tile ``t``'s part of every component's winding number at that component's test points:
    ``queries`` maps a component to its test points and skip radii; ``signed`` holds the tile's
    unit signs relative to their components' roots, as ``±(component + 1)``."""
    _keep_freed_memory()
    from . import _core

    raw = _load_raw(Path(workdir) / "fit" / f"t{t:06d}.wind", np.int32)
    m_pts = raw.size // 7
    rows = raw[: 6 * m_pts].view(np.float32).reshape(m_pts, 6)
    sg = signed[raw[6 * m_pts :]]
    comp = np.abs(sg) - 1
    one = len(comp) > 0 and comp.min() == comp.max()  # the usual tile: one component
    order = np.arange(len(comp)) if one else np.argsort(comp, kind="stable")
    by = comp[order]
    out: dict[int, NDArray[np.float64]] = {}
    for c, (q, skip) in queries.items():
        m = order[np.searchsorted(by, c, "left") : np.searchsorted(by, c, "right")]
        # (All rows where the tile's own points are all this component's. A component the tile
        # holds only in its halo has no own points here: it adds nothing.)
        part = rows if one and len(m) == m_pts else rows[m]
        x = part[:, :3].astype(np.float64) + centre
        an = part[:, 3:].astype(np.float64) * (_HEXAGON * np.sign(sg[m]).astype(np.float64))[:, None]
        out[c] = _core.winding_numbers(x, an, np.ones(len(m)), q, skip, n_threads)
    return out


def _edges_task(t: int, workdir: str) -> NDArray[np.float64]:
    """Agreement of tile ``t``'s normals at its halo points with their owners' normals: rows
    ``(t, unit, owner, owner's unit, sum of n_t . n_owner)``."""
    _keep_freed_memory()
    folder = Path(workdir) / "fit"
    hrec = _load_raw(folder / f"t{t:06d}.halo", _HALO_DTYPE)
    rows = []
    for b in np.unique(hrec["owner"]):
        mine = hrec[hrec["owner"] == b]
        theirs = _load_raw(folder / f"t{int(b):06d}.shared", _SHARED_DTYPE)
        pos = np.searchsorted(theirs["gidx"], mine["gidx"])
        pos = np.minimum(pos, max(len(theirs) - 1, 0))
        hit = (len(theirs) > 0) & (theirs["gidx"][pos] == mine["gidx"]) if len(theirs) else np.zeros(len(mine), bool)
        if not np.any(hit):
            continue
        m, th = mine[hit], theirs[pos[hit]]
        dots = np.nan_to_num(np.einsum("ij,ij->i", m["n"].astype(np.float64), th["n"].astype(np.float64)))
        key = m["unit"].astype(np.int64) * (1 << 31) + th["unit"].astype(np.int64)
        uk, inv = np.unique(key, return_inverse=True)
        w = np.bincount(inv, weights=dots)
        for kk, ww in zip(uk, w):
            rows.append((t, kk >> 31, int(b), kk & ((1 << 31) - 1), ww))
    return np.array(rows, dtype=np.float64).reshape(-1, 5)


def _flip_records(rec: NDArray[Any], flip: NDArray[np.bool_]) -> None:
    """Reverse the normals where ``flip``: H and the principal curvatures change sign, and k1, k2
    (and their directions) swap places; K is unchanged."""
    if not flip.any():
        return
    rec["normals"][flip] *= -1
    rec["mean_curvature"][flip] *= -1
    k = rec["principal_curvatures"]
    k[flip] = -k[flip][:, ::-1]
    if "principal_directions" in (rec.dtype.names or ()):
        d = rec["principal_directions"]
        d[flip] = d[flip][:, ::-1]


def _assemble_task(
    c: int,
    start: int,
    count: int,
    tiles: Sequence[int],
    workdir: str,
    unit_sign: dict[int, NDArray[np.int64]],
    patch_offset: dict[int, int],
) -> NDArray[Any]:
    """Chunk ``c``'s records in input order, every tile's unit signs applied.

    Each tile's records are in ascending point order, so they go straight to their rows (no sort);
    a point that no tile or two tiles delivered is an error."""
    _keep_freed_memory()
    folder = Path(workdir) / "fit"
    out: NDArray[Any] | None = None
    filled = np.zeros(count, dtype=bool)
    for t in tiles:
        summ = dict(_load_pickle(folder / f"t{t:06d}.summary"))
        a, b = int(summ["chunk_offsets"][c]), int(summ["chunk_offsets"][c + 1])
        if b <= a:
            continue
        rec = _load_raw(folder / f"t{t:06d}.bin", summ["dtype"], a, b)
        signed = unit_sign[t][rec["unit"]]
        _flip_records(rec, signed < 0)
        if "q_component" in (rec.dtype.names or ()):
            rec["q_component"] = np.abs(signed) - 1
        if "q_patch_index" in (rec.dtype.names or ()):
            rec["q_patch_index"] += patch_offset[t]
        rows = rec["gidx"] - start
        if rows[0] < 0 or rows[-1] >= count or filled[rows].any():
            raise RuntimeError(
                f"chunk {c}: tile {t} delivers points outside the chunk or twice (a corrupt tile output)"
            )
        if out is None:
            out = np.empty(count, dtype=rec.dtype)
        out[rows] = rec
        filled[rows] = True
    if out is None or not filled.all():
        raise RuntimeError(
            f"chunk {c}: assembled {int(filled.sum())} of its {count} points (a tile's output is missing)"
        )
    return out


# --------------------------------------------------------------------------------------------------
# the orientation over the tile graph (client side: small arrays)
# --------------------------------------------------------------------------------------------------


def _orient_units(n_units: Sequence[int], edges: NDArray[np.float64]) -> tuple[list[NDArray[np.int64]], int, int]:
    """Per unit of every tile its sign relative to its component's root times the component's
    number plus one (``±(c + 1)``, a component of the tile graph); the number of components and of
    conflicting edges. The side of each component is decided after (``_turned``)."""
    base = np.concatenate([[0], np.cumsum(n_units)]).astype(np.int64)
    total = int(base[-1])
    # Sum the agreement per unordered pair of units (both tiles' views of their shared points).
    a = base[edges[:, 0].astype(np.int64)] + edges[:, 1].astype(np.int64)
    b = base[edges[:, 2].astype(np.int64)] + edges[:, 3].astype(np.int64)
    ea, eb, w = _pair_sums(a, b, edges[:, 4])
    # Maximum spanning forest by |agreement| (Kruskal, ties by unit numbers: deterministic), with a
    # union-find that tracks each unit's sign relative to its root.
    forest = _ParityForest(total)
    conflicts = 0
    for e in np.lexsort((eb, ea, -np.abs(w))):
        if w[e] == 0:
            continue
        want = 0 if w[e] > 0 else 1
        ra, pa = forest.find(int(ea[e]))
        rb, pb = forest.find(int(eb[e]))
        if ra == rb:
            conflicts += int((pa ^ pb) != want)
            continue
        if ra < rb:
            ra, rb, pa, pb = rb, ra, pb, pa
        forest.attach(ra, rb, pa ^ pb ^ want)
    roots, par = forest.roots()
    sign = np.where(par == 1, -1, 1).astype(np.int8)
    comp_ids, comp = np.unique(roots, return_inverse=True)
    # One array per tile: its units' signs times their global component numbers plus one.
    signed = sign.astype(np.int64) * (comp.astype(np.int64) + 1)
    return [signed[base[t] : base[t + 1]] for t in range(len(n_units))], int(len(comp_ids)), conflicts


def _turned(
    sign: NDArray[np.int8],
    comp: NDArray[np.int64],
    volume: NDArray[np.float64],
    mode: str,
    side: NDArray[np.float64],
) -> NDArray[np.int8]:
    """The units' signs (``sign``, in components ``comp``) with every component turned outward
    (or inward): by its mean winding-number outwardness ``side`` where that is clear (at least the
    core's margin), else by its signed ``volume``, as the core does per component
    (docs/architecture.md, Orientation)."""
    clear = np.abs(np.nan_to_num(side)) >= float(_winding()["margin"])
    outward_now = np.where(clear, side > 0, volume > 0)
    turn = outward_now == (mode == "inward")
    return np.where(turn[comp], -sign, sign).astype(np.int8)


#: The signed volume decides a component's side without the winding number where
#: ``|3 V| >= _VOLUME_CLEAR * A * R`` (A its area, R its RMS radius about its centroid). Measured
#: with the exact normals and the areas spacing^2 at 2e5 points: 1 for a sphere, 0.89 for the
#: ellipsoid (2, 1, 1.5), 0.51 for the torus (1, 0.4), 0.11 for a lens (the ellipsoid (3, 1,
#: 0.094)); a torus (1, 0.0012) whose tube is 2.5 spacings thick gives 0.03 with the wrong sign
#: (exact: 0.0018): its inner and outer sides' terms cancel to 1 part in 800, and the areas per
#: point decide (all of its normals came out inward on the volume alone).
_VOLUME_CLEAR = 0.2


def _volume_side(
    sign: NDArray[np.int8], comp: NDArray[np.int64], sums: Sequence[NDArray[np.float64]], k: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per component (``comp`` of the units, ``k`` components, units signed ``sign``): the signed
    volume ``sum a (x - c) . n`` about its centroid ``c`` (3 V > 0 when outward) and ``|3 V| / (A R)``."""
    s = np.concatenate(sums) if sums else np.zeros((0, 10))
    count = np.bincount(comp, weights=s[:, 0], minlength=k)
    sx = np.stack([np.bincount(comp, weights=s[:, 1 + d], minlength=k) for d in range(3)], axis=1)
    cen = sx / np.maximum(count, 1.0)[:, None]
    # sum over units of s_u (sum a x.n - c . sum a n): the signed volume, 3 V > 0 when outward.
    vol_u = sign * (s[:, 4] - np.einsum("ij,ij->i", cen[comp], s[:, 5:8]))
    volume = np.bincount(comp, weights=vol_u, minlength=k)
    area = np.bincount(comp, weights=s[:, 8], minlength=k)
    r2 = np.bincount(comp, weights=s[:, 9], minlength=k) / np.maximum(count, 1.0) - np.einsum("ij,ij->i", cen, cen)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.abs(volume) / (area * np.sqrt(np.maximum(r2, 0.0)))
    return np.asarray(volume, dtype=np.float64), np.nan_to_num(np.asarray(ratio, dtype=np.float64), nan=0.0, posinf=0.0)


def _winding_sides(
    run: _Run, summaries: list[dict[str, Any]], signed: list[NDArray[np.int64]], ratio: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Each component's mean winding-number outwardness at its samples (NaN where it has fewer
    than 8 points or its signed volume is clear: ``ratio``, ``_volume_side``'s, at least
    ``_VOLUME_CLEAR``), for the normals signed as ``signed`` (relative to the components' roots).

    The samples are the component's points of the smallest hashes (the union of its units'
    sketches), as many as the core's budget gives a cloud of the component's size; the winding
    number at their test points is summed tile by tile in tile order (the *wind* stage), so it
    does not depend on the workers."""
    w = _winding()
    n_comp = len(ratio)
    count = np.zeros(n_comp)
    parts = []
    for s, sg in zip(summaries, signed):
        np.add.at(count, np.abs(sg) - 1, s["sums"][:, 0])
        smp = s["samples"]
        parts.append((np.abs(sg[smp["unit"]]) - 1, smp))
    comp = np.concatenate([c for c, _ in parts]) if parts else np.zeros(0, dtype=np.int64)
    smp = np.concatenate([m for _, m in parts]) if parts else np.empty(0, dtype=_SAMPLE_DTYPE)
    order = np.lexsort((smp["gidx"], smp["hash"], comp))
    comp, smp = comp[order], smp[order]
    tested: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    for c in range(n_comp):
        if count[c] < 8 or ratio[c] >= _VOLUME_CLEAR:  # too small, or the volume is clear
            continue
        take = int(np.clip(int(float(w["terms"]) / count[c]), 16, int(w["samples"])))
        lo = int(np.searchsorted(comp, c, "left"))
        m = smp[lo : min(lo + take, int(np.searchsorted(comp, c, "right")))]
        e = m["e"][:, None]
        # The two test points of every sample, below and above it, and their skip radii.
        q = np.stack([m["x"] - e * m["n"], m["x"] + e * m["n"]], axis=1).reshape(-1, 3)
        tested[c] = (np.ascontiguousarray(q), np.repeat(0.5 * m["e"], 2))
    side = np.full(n_comp, np.nan)
    if not tested:
        return side
    present = [set((np.abs(sg) - 1).tolist()) & tested.keys() for sg in signed]
    use = [i for i, p in enumerate(present) if p]
    parts_w = run.map(
        "wind",
        _wind_task,
        [summaries[i]["tile"] for i in use],
        [run.workdir] * len(use),
        [signed[i] for i in use],
        [summaries[i]["centre"] for i in use],
        [{c: tested[c] for c in sorted(present[i])} for i in use],
        [run.options.get("n_threads")] * len(use),
    )
    total = {c: np.zeros(len(q)) for c, (q, _) in tested.items()}
    for part in parts_w:  # in tile order
        for c, v in part.items():
            total[c] += v
    for c, v in total.items():
        side[c] = float(np.mean(v[0::2] + v[1::2]))
    return side


# --------------------------------------------------------------------------------------------------
# the driver
# --------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _client_for(client: Any, workers: int | str | None, processes: bool) -> Iterator[Any]:
    try:
        import distributed
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("lbspline_rs.dask needs dask and distributed: pip install 'lbspline_rs[dask]'") from exc
    if client is not None:
        try:
            yield client
        finally:
            _restore_workers(client)
        return
    if isinstance(workers, str):  # a scheduler address
        with distributed.Client(workers) as c:
            try:
                yield c
            finally:
                _restore_workers(c)
        return
    with local_client(workers, processes) as c:
        yield c


@contextlib.contextmanager
def local_client(workers: int | None = None, processes: bool = True) -> Iterator[Any]:
    """The client of the ``LocalCluster`` that :func:`estimate_geometry` and
    :func:`estimate_geometry_file` start when given no client: ``workers`` single-threaded workers
    (default: one per core), in processes or threads, no dashboard, with :data:`CLUSTER_CONFIG`.
    Closed (cluster and all) when the block ends."""
    import dask
    import distributed

    n = workers or max(1, os.cpu_count() or 1)
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"workers: expected a positive number of workers, got {workers!r}")
    # Read when the scheduler, the nannies and the workers start (a nanny hands its copy to the
    # worker processes it spawns), so the settings need to hold only while the cluster starts.
    with dask.config.set(CLUSTER_CONFIG):
        cluster = distributed.LocalCluster(
            n_workers=n, threads_per_worker=1, processes=processes, dashboard_address=None, silence_logs=40
        )
    with cluster, distributed.Client(cluster) as c:
        yield c


def _support(options: dict[str, Any]) -> int:
    """Points in the widest support the options can use (the halo must hold it)."""
    from . import _core

    _D = _core.defaults()["estimate_geometry"]
    fixed = int(options.get("core_size", _D["core_size"])) + int(options.get("overlap", _D["overlap"]))
    refit = int(options.get("refit_overlap", _D["refit_overlap"]))
    wide = WIDEST_SUPPORT if options.get("scale", "auto") == "auto" else 0
    return max(fixed, refit, wide)


def _fit_options(options: dict[str, Any]) -> tuple[dict[str, Any], Any]:
    from .geometry import estimate_geometry as _estimate

    allowed = set(inspect.signature(_estimate).parameters) - {"points"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise TypeError(
            f"estimate_geometry: unexpected option(s) {unknown}; the options are those of lbspline_rs.estimate_geometry"
        )
    opts = dict(options)
    orient = opts.pop("orient", "outward")
    # The workers run one task per thread: one thread per fit (results do not depend on it).
    opts.setdefault("n_threads", 1)
    return opts, orient


def _orient_mode(orient: Any, n: int) -> tuple[str, NDArray[np.float64] | None]:
    if orient is None:
        return "consistent", None
    if isinstance(orient, str):
        if orient not in ("outward", "inward", "consistent"):
            raise ValueError(
                f"orient: expected 'outward', 'inward', 'consistent', a (3,) viewpoint or (N, 3) normals, got {orient!r}"
            )
        return orient, None
    arr = as_float_array(orient, "orient")
    if arr.shape == (3,):
        return "viewpoint", arr
    if arr.shape == (n, 3):
        return "reference", arr
    raise ValueError(
        f"orient: expected 'outward', 'inward', 'consistent', a (3,) viewpoint or ({n}, 3) normals, got shape {arr.shape}"
    )


@dataclass
class _Run:
    """What the stages of one run share (client side)."""

    client: Any
    workdir: str
    refs: list[Any]
    starts: list[int]
    counts: list[int]
    tile_points: int
    halo: float | None
    options: dict[str, Any]
    mode: str
    full: bool
    retries: int
    progress: bool
    log: Callable[[str], None]
    tag: str = dataclasses.field(default_factory=lambda: uuid.uuid4().hex[:8])
    rec_dtype: Any = None
    timings: dict[str, float] = dataclasses.field(default_factory=dict)
    #: Scattered inputs by future key: (value, broadcast), to scatter again if a worker's death
    #: loses them (scattered data has no task to recompute it from).
    scattered: dict[str, tuple[Any, bool]] = dataclasses.field(default_factory=dict)

    def scatter(self, value: Any, broadcast: bool = False) -> Any:
        """``client.scatter`` of one value (a key of its own), remembered for :meth:`map`'s retries."""
        fut = self.client.scatter(value, broadcast=broadcast, hash=False)
        self.scattered[fut.key] = (value, broadcast)
        return fut

    def _rescattered(self, arg: Any, fresh: dict[str, Any]) -> Any:
        """``arg``, or a new future of the same value where ``arg`` is a scattered input that was lost."""
        key = getattr(arg, "key", None)
        if key not in self.scattered or getattr(arg, "status", "finished") == "finished":
            return arg
        if key not in fresh:
            value, broadcast = self.scattered[key]
            fresh[key] = self.scatter(value, broadcast)
        return fresh[key]

    def map(self, stage: str, fn: Callable[..., Any], *iterables: Sequence[Any], **kw: Any) -> list[Any]:
        """``fn`` over the items of ``iterables`` on the cluster, results in order.

        Dask retries a task whose worker died (``retries``). A death can also lose the only copy of
        an input this run scattered, and the scheduler then cancels the tasks that need it
        (``FutureCancelledError``): those tasks are submitted again, with the lost inputs scattered
        again, up to ``retries`` times. Every task writes its outputs atomically, so a rerun
        replaces them whole.
        """
        from concurrent.futures import CancelledError  # distributed's FutureCancelledError is one

        t0 = time.perf_counter()
        items = list(zip(*iterables))
        out: list[Any] = [None] * len(items)
        todo = list(range(len(items)))
        for attempt in range(self.retries + 1):
            suffix = f"-r{attempt}" if attempt else ""
            futs = [
                self.client.submit(
                    fn,
                    *items[i],
                    key=f"lbspline-{stage}-{self.tag}-{i}{suffix}",
                    retries=self.retries,
                    pure=False,
                    **kw,
                )
                for i in todo
            ]
            if self.progress:
                from distributed import progress

                print(f"lbspline dask: {stage} ({len(futs)} tasks)", flush=True)
                progress(futs)
                print(flush=True)
            try:
                for i, r in zip(todo, self.client.gather(futs)):
                    out[i] = r
                break
            except CancelledError as exc:
                if attempt == self.retries:
                    raise RuntimeError(
                        f"lbspline dask: stage {stage!r}: the cluster cancelled its tasks {attempt + 1} times "
                        f"(last: {exc}); workers are dying: check their memory limit and logs, or raise retries"
                    ) from exc
                for i, f in zip(todo, futs):
                    if f.status == "finished":
                        out[i] = f.result()
                todo = [i for i, f in zip(todo, futs) if f.status != "finished"]
                self.log(f"stage {stage}: {len(todo)} cancelled task(s) submitted again ({exc})")
                fresh: dict[str, Any] = {}
                for i in todo:
                    items[i] = tuple(self._rescattered(a, fresh) for a in items[i])
        self.timings[stage] = self.timings.get(stage, 0.0) + time.perf_counter() - t0
        return out


def _prepare(run: _Run) -> tuple[Tiling, list[dict[str, Any]], list[NDArray[np.int64]], dict[str, Any]]:
    """Survey, plan, scatter, fit and orient; returns the tiling, tile summaries, unit signs, stats."""
    n = int(sum(run.counts))
    if n == 0:
        raise ValueError("points: the cloud is empty")
    stride = max(1, n // SAMPLE_POINTS)
    surveys = run.map(
        "survey",
        _survey_task,
        run.refs,
        run.starts,
        [stride] * len(run.refs),
        [run.workdir] * len(run.refs),
        list(range(len(run.refs))),
    )
    run.rec_dtype = surveys[0]["rec_dtype"]
    lo = np.min([s["lo"] for s in surveys], axis=0)
    hi = np.max([s["hi"] for s in surveys], axis=0)
    centre = 0.5 * (lo + hi)
    sample = np.concatenate([s["sample"] for s in surveys]) - centre
    if sample.shape[0] < 8:
        sample = np.concatenate([_load_chunk(r) for r in run.refs])[: 8 * stride : stride] - centre
    t0 = time.perf_counter()
    halo = run.halo if run.halo is not None else halo_width(sample, n, support=_support(run.options))
    tiling = plan_tiles(sample, n, lo - centre, hi - centre, tile_points=run.tile_points, halo=halo, centre=centre)
    run.timings["plan"] = time.perf_counter() - t0
    run.log(
        f"{n} points in {len(run.refs)} chunks -> {tiling.n_tiles} tiles; spacing {tiling.spacing:.4g}, halo {tiling.halo:.4g}"
    )
    tiling_f = run.scatter(tiling, broadcast=True)
    counts = run.map(
        "scatter",
        _scatter_task,
        run.refs,
        run.starts,
        list(range(len(run.refs))),
        [tiling_f] * len(run.refs),
        [run.workdir] * len(run.refs),
    )
    per_tile = np.sum(counts, axis=0)  # (2, T): own and all
    tiles = [t for t in range(tiling.n_tiles) if per_tile[1, t] > 0]
    small = [t for t in tiles if per_tile[0, t] < MIN_TILE_POINTS]
    if small and len(tiles) > 1:
        t = small[0]
        box = tiling.boxes[t] + centre
        raise ValueError(
            f"tile_points: tile {t} (box {np.round(box[0], 6).tolist()} .. {np.round(box[1], 6).tolist()}) holds "
            f"{int(per_tile[0, t])} points, fewer than the {MIN_TILE_POINTS} a tile needs; use a larger tile_points"
        )
    chunk_lists = [[c for c in range(len(run.refs)) if counts[c][1, t] > 0] for t in tiles]
    sided = run.mode in ("outward", "inward")

    # A small cloud cut into tiles: the tiles that redo their signs cast their rays among all its
    # points' discs (fitted again once all are fitted).
    gather = sided and len(tiles) > 1 and n <= WHOLE_RAYS_BELOW
    rays_f: Any = None

    def fit(stage: str, which: list[int], point_signs: Sequence[bool | None]) -> list[dict[str, Any]]:
        k = len(which)
        return run.map(
            stage,
            _fit_task,
            [tiles[i] for i in which],
            [chunk_lists[i] for i in which],
            [tiling_f] * k,
            [run.workdir] * k,
            [run.options] * k,
            [run.full] * k,
            [run.starts] * k,
            [sided and len(tiles) == 1] * k,
            [sided and len(tiles) > 1] * k,
            list(point_signs),
            [rays_f] * k,
            [gather] * k,
        )

    summaries = fit("fit", list(range(len(tiles))), [None] * len(tiles))
    # The cloud-wide rule of point signs (lbspline_rs.geometry) over the rough tiles' counts: a tile
    # whose own verdict went the other way is fitted again with the cloud's.
    rough = [i for i, sm in enumerate(summaries) if sm.get("signs") is not None]
    if len(tiles) > 1 and rough:
        from .geometry import _point_signs_rule

        c = {k: sum(int(summaries[i]["signs"][k]) for i in rough) for k in ("n_own", "n_fine", "n_valid", "n_above")}
        verdict = _point_signs_rule(c["n_own"], c["n_fine"], c["n_valid"], c["n_above"])
        again = [i for i in rough if bool(summaries[i]["signs"]["redo"]) != verdict]
        if again:
            run.log(f"{len(again)} tile(s) fitted again with the cloud's rule of point signs ({verdict})")
            for i, sm in zip(again, fit("refit", again, [verdict] * len(again))):
                summaries[i] = sm
    redone = [i for i, sm in enumerate(summaries) if sm.get("redone")]
    if gather and redone:
        run.log(
            f"{len(redone)} tile(s) redo their signs point by point: fitted again, rays among the {n} points' discs"
        )
        first = _Whole.of(summaries)
        rays_f = run.scatter(_RayDiscs(first.discs(), run.mode), broadcast=True)
        for i, sm in zip(redone, fit("rays", redone, [summaries[i]["point_signs"] for i in redone])):
            summaries[i] = sm
        whole: _Whole | None = _Whole.of(summaries, before=first)
    else:
        whole = _Whole.of(summaries) if gather else None
    for sm in summaries:  # (the gathered points are no longer needed)
        for key in ("own_points", "own_normals", "own_noise", "own_gidx", "own_units"):
            sm.pop(key, None)
    edges = run.map("edges", _edges_task, tiles, [run.workdir] * len(tiles))
    # Tile numbers -> positions in `tiles` for the orientation.
    pos = {t: i for i, t in enumerate(tiles)}
    # The tiles' views of each other's points, and the agreement between the units within a tile.
    edges = [*edges, *(s["links"] for s in summaries if len(s.get("links", ())))]
    e = np.concatenate(edges) if edges else np.zeros((0, 5))
    if len(e):
        e[:, 0] = [pos[int(x)] for x in e[:, 0]]
        e[:, 2] = [pos[int(x)] for x in e[:, 2]]
    mode = run.mode
    t0 = time.perf_counter()
    signs, n_comp, conflicts = _orient_units([s["n_units"] for s in summaries], e)
    side = None
    if mode == "inward" and len(tiles) == 1:  # the one tile was oriented outward (`_fit_task`)
        signs = [-sg for sg in signs]
    elif mode in ("outward", "inward") and len(tiles) > 1:
        flat = np.concatenate(signs)
        unit_sign, unit_comp = np.sign(flat).astype(np.int8), np.abs(flat) - 1
        volume, ratio = _volume_side(unit_sign, unit_comp, [s["sums"] for s in summaries], n_comp)
        run.timings["orient"] = time.perf_counter() - t0
        if whole is not None and redone:
            # The tiles' rays turned their segments among the whole cloud's discs. Each
            # component's side is then the single process's last step: its winding number where
            # that is clear, else its signed volume, over the whole cloud's points with the core's
            # weights (the rays' own verdict on a component does not stand: hippo1's said inward).
            side, volume = whole.sides(signs, n_comp, run.options.get("n_threads"))
        else:
            side = _winding_sides(run, summaries, signs, ratio)
        t0 = time.perf_counter()
        flat = _turned(unit_sign, unit_comp, volume, mode, side).astype(np.int64) * np.abs(flat)
        if whole is not None:
            # Components inside others (a cavity's wall), as the single process turns them.
            from .geometry import _OTHER_COMPONENT_POINTS, _nested_flips

            bounds_ = np.cumsum([0] + [len(sg) for sg in signs])
            now = [flat[bounds_[i] : bounds_[i + 1]] for i in range(len(signs))]
            nrm, comp = whole.oriented(now)
            if int((np.bincount(comp) >= _OTHER_COMPONENT_POINTS).sum()) >= 2:
                nested = _nested_flips(
                    whole.x, nrm, whole.h, comp, mode == "outward", run.options.get("n_threads"), r6=whole.r6
                )
                if nested is not None:
                    flat = np.where(nested[np.abs(flat) - 1], -flat, flat)
        bounds = np.cumsum([0] + [len(sg) for sg in signs])
        signs = [flat[bounds[i] : bounds[i + 1]] for i in range(len(signs))]
    run.timings["orient"] = run.timings.get("orient", 0.0) + time.perf_counter() - t0
    n_fit = sum(s["n_fit"] for s in summaries)
    stats = {
        "n_points": n,
        "n_chunks": len(run.refs),
        "n_tiles": len(tiles),
        "halo": tiling.halo,
        "spacing": tiling.spacing,
        "halo_fraction": n_fit / n - 1.0,
        "n_components": n_comp,
        "orientation_conflicts": conflicts,
        # Per component: the mean winding-number outwardness (NaN: not tested; under the margin
        # the signed volume decided).
        "outwardness": [] if side is None else side.tolist(),
        "n_patches": sum(s["n_patches"] for s in summaries),
        "tiles": tiles,
        "fit_cpu_seconds": {k: float(sum(s["cpu"][k] for s in summaries)) for k in ("read", "fit", "units", "write")},
    }
    run.log(
        f"fitted {len(tiles)} tiles, halo fraction {stats['halo_fraction']:.1%}; {n_comp} component(s), "
        f"{conflicts} conflicting tile agreement(s)"
    )
    return tiling, summaries, signs, stats


def _assemble_args(
    run: _Run, summaries: list[dict[str, Any]], signs: list[NDArray[np.int64]]
) -> tuple[list[list[int]], dict[int, NDArray[np.int64]], dict[int, int]]:
    tiles = [s["tile"] for s in summaries]
    per_chunk = [
        [s["tile"] for s in summaries if s["chunk_offsets"][c + 1] > s["chunk_offsets"][c]]
        for c in range(len(run.refs))
    ]
    unit_sign = {t: sg for t, sg in zip(tiles, signs)}
    offs = np.concatenate([[0], np.cumsum([s["n_patches"] for s in summaries])]).astype(np.int64)
    return per_chunk, unit_sign, {t: int(offs[i]) for i, t in enumerate(tiles)}


def _apply_point_rule(rec: NDArray[Any], mode: str, ref: Any, pts: NDArray[np.float64] | None) -> None:
    """Viewpoint and reference-normal orientation are per point: each normal is turned towards the
    viewpoint, or to the side of its reference normal."""
    if mode == "viewpoint" and pts is not None:
        d = np.einsum("ij,ij->i", rec["normals"].astype(np.float64), np.asarray(ref)[None, :] - pts)
        _flip_records(rec, d < 0)
    elif mode == "reference":
        d = np.einsum("ij,ij->i", rec["normals"].astype(np.float64), np.asarray(ref, dtype=np.float64))
        _flip_records(rec, d < 0)


def _geometry_from(rec: NDArray[Any], n_patches: int, n_components: int) -> Any:
    from .geometry import Geometry, Quality

    qf = [f.name for f in dataclasses.fields(Quality)]
    return Geometry(
        normals=np.ascontiguousarray(rec["normals"]),
        mean_curvature=np.ascontiguousarray(rec["mean_curvature"]),
        gaussian_curvature=np.ascontiguousarray(rec["gaussian_curvature"]),
        principal_curvatures=np.ascontiguousarray(rec["principal_curvatures"]),
        principal_directions=np.ascontiguousarray(rec["principal_directions"]),
        quality=Quality(**{f: np.ascontiguousarray(rec[f"q_{f}"]) for f in qf}),
        n_patches=n_patches,
        n_components=n_components,
    )


_KEEP: list[str] = []


@atexit.register
def _cleanup() -> None:  # pragma: no cover - runs at exit
    for d in _KEEP:
        shutil.rmtree(d, ignore_errors=True)


def _chunking(n: int, chunk_points: int) -> list[tuple[int, int]]:
    step = max(1, int(chunk_points))
    return [(a, min(step, n - a)) for a in range(0, n, step)]


def estimate_geometry(
    points: Any,
    *,
    client: Any = None,
    workers: int | str | None = None,
    processes: bool = True,
    tile_points: int = DEFAULT_TILE_POINTS,
    halo: float | None = None,
    chunk_points: int = DEFAULT_CHUNK_POINTS,
    workdir: str | os.PathLike[str] | None = None,
    retries: int = 2,
    progress: bool = False,
    verbose: bool = False,
    **options: Any,
) -> Any:
    """:func:`lbspline_rs.estimate_geometry` on spatial tiles with halos, run by Dask.

    Parameters
    ----------
    points : (N, 3) numpy or dask array
        The cloud. A dask array is chunked along its rows (any chunks) and never gathered on the
        client; its blocks are computed once and held by the workers during the call.
    client : distributed.Client, optional
        The cluster to run on. Without one a ``LocalCluster`` of ``workers`` single-threaded workers
        (default: one per core) is started for the call and closed after it.
    workers : int or str, optional
        Workers of the LocalCluster, or a scheduler address to connect to.
    processes : bool
        LocalCluster workers as processes (default) or threads.
    tile_points : int
        Largest own-point count of a tile (default 1e6; a tile holds between half and all of it).
    halo : float, optional
        Halo width in length units (default :func:`halo_width`: twice the radius of the widest
        patch support, estimated from a sample's spacing).
    chunk_points : int
        Rows per chunk of a numpy input (a dask input keeps its own chunks).
    workdir : path, optional
        Scratch folder for the tiles (on storage every worker sees: a shared file system for
        a multi-machine cluster). Default: a temporary folder, removed after the call for numpy
        input and at interpreter exit for dask input (whose results are read from it lazily).
    retries : int
        Retries of a task whose worker died.
    progress, verbose : bool
        Dask's progress bar per stage; one line per stage on standard output.
    **options :
        Those of :func:`lbspline_rs.estimate_geometry` (``orient`` included: 'outward', 'inward',
        'consistent', a viewpoint, or (N, 3) reference normals for numpy input). ``n_threads``
        defaults to 1: the workers run one fit per thread.

    Returns
    -------
    Geometry
        The same fields as :func:`lbspline_rs.estimate_geometry`: numpy arrays for numpy input, dask
        arrays (chunked like the input) for dask input. ``quality.patch_index`` numbers the patches
        of all tiles; ``n_components`` counts the components of the tile graph.
    """
    try:
        import dask.array as da
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("lbspline_rs.dask needs dask and distributed: pip install 'lbspline_rs[dask]'") from exc
    lazy = isinstance(points, da.Array)
    if lazy:
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f"points: expected a dask array of shape (N, 3), got {points.shape}")
        arr = points.rechunk({1: 3})
        n = int(arr.shape[0])
        sizes = [int(s) for s in arr.chunks[0]]
        starts = [int(x) for x in np.concatenate([[0], np.cumsum(sizes)[:-1]])]
    else:
        pts = as_points(points, "points")
        n = pts.shape[0]
        spans = _chunking(n, chunk_points)
        starts, sizes = [a for a, _ in spans], [b for _, b in spans]
    fit_opts, orient = _fit_options(options)
    mode, ref = _orient_mode(orient, n)
    if mode == "reference" and lazy:
        raise ValueError(
            "orient: reference normals need numpy input (a dask input takes 'outward', 'inward', 'consistent' or a viewpoint)"
        )
    own_dir = workdir is None
    wd = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="lbspline-dask-"))
    wd.mkdir(parents=True, exist_ok=True)
    log = print if verbose else (lambda _s: None)
    try:
        with _client_for(client, workers, processes) as cl:
            if lazy:
                refs = cl.compute(list(arr.to_delayed().ravel()))
            else:
                # hash=False: a key of its own per call (equal data scattered by an earlier call may
                # still be being released under the hashed key).
                refs = [cl.scatter(np.ascontiguousarray(pts[a : a + b]), hash=False) for a, b in zip(starts, sizes)]
            run = _Run(
                cl, str(wd), refs, starts, sizes, tile_points, halo, fit_opts, mode, True, retries, progress, log
            )
            if not lazy:  # (views of the caller's array: nothing copied to keep them)
                run.scattered.update({f.key: (pts[a : a + b], False) for f, a, b in zip(refs, starts, sizes)})
            tiling, summaries, signs, stats = _prepare(run)
            per_chunk, unit_sign, patch_offset = _assemble_args(run, summaries, signs)
            records = run.map(
                "assemble",
                _assemble_task,
                list(range(len(refs))),
                starts,
                sizes,
                per_chunk,
                [str(wd)] * len(refs),
                [unit_sign] * len(refs),
                [patch_offset] * len(refs),
            )
            if lazy:
                out_dir = wd / "out"
                for c, rec in enumerate(records):
                    _apply_point_rule(
                        rec,
                        mode,
                        None if ref is None else ref - tiling.centre,
                        _load_chunk(refs[c].result(), tiling.centre) if mode == "viewpoint" else None,
                    )
                    _save_raw(out_dir / f"c{c:06d}.bin", rec)
                geo = _lazy_geometry(out_dir, records, stats)
                if own_dir:
                    _KEEP.append(str(wd))
                    own_dir = False
                return geo
            rec = np.concatenate(records)
            _apply_point_rule(rec, mode, ref, pts)
            return _geometry_from(rec, stats["n_patches"], stats["n_components"])
    finally:
        if own_dir:
            shutil.rmtree(wd, ignore_errors=True)


def _lazy_geometry(out_dir: Path, records: list[NDArray[Any]], stats: dict[str, Any]) -> Any:
    import dask
    import dask.array as da

    from .geometry import Geometry, Quality

    dtype = records[0].dtype
    paths = [str(out_dir / f"c{c:06d}.bin") for c in range(len(records))]
    sizes = [len(r) for r in records]

    def column(name: str) -> Any:
        sub = dtype[name]
        shape_tail = sub.shape
        base = sub.base if sub.shape else sub

        def load(p: str) -> NDArray[Any]:
            return np.ascontiguousarray(_load_raw(Path(p), dtype)[name])

        blocks = [
            da.from_delayed(dask.delayed(load)(p), shape=(m, *shape_tail), dtype=base) for p, m in zip(paths, sizes)
        ]
        return da.concatenate(blocks, axis=0)

    qf = [f.name for f in dataclasses.fields(Quality)]
    return Geometry(
        normals=column("normals"),
        mean_curvature=column("mean_curvature"),
        gaussian_curvature=column("gaussian_curvature"),
        principal_curvatures=column("principal_curvatures"),
        principal_directions=column("principal_directions"),
        quality=Quality(**{f: column(f"q_{f}") for f in qf}),
        n_patches=stats["n_patches"],
        n_components=stats["n_components"],
    )


#: Extra dimensions written to LAS/LAZ output and columns of Zarr/Parquet output (float32): the
#: normal, H, K, principal curvatures and the fit's confidence (Quality.confidence). The one list
#: is :data:`lbspline_rs.io.GEOMETRY_FIELDS`.
LAS_FIELDS = GEOMETRY_FIELDS


def _las_values(rec: NDArray[Any]) -> dict[str, NDArray[Any]]:
    from .io import geometry_values

    return dict(
        geometry_values(
            rec["normals"],
            rec["mean_curvature"],
            rec["gaussian_curvature"],
            rec["principal_curvatures"],
            rec["q_confidence"],
        )
    )


def _las_out_task(
    rec: NDArray[Any], ref: Any, cached: tuple[str, Any] | None, mode: str, ref_vec: Any, centre: Any
) -> Any:
    """The output chunk as a structured array of the output file's point format (the input's
    record with the extra dimensions), or the plain values for a non-LAS input."""
    _keep_freed_memory()
    from .io import read_las_chunk

    pts = None
    record = None
    if cached is not None and mode != "viewpoint" and Path(cached[0]).exists():
        values = _las_values(rec)
        return _load_raw(Path(cached[0]), cached[1]), values, None
    if isinstance(ref, tuple) and ref[0] == "las":
        _, path, start, count, c = ref
        pts, record = read_las_chunk(path, start, count, offset=centre, chunk=c)
    elif mode == "viewpoint":
        pts = _load_chunk(ref, centre)
    _apply_point_rule(rec, mode, None if ref_vec is None else np.asarray(ref_vec) - centre, pts)
    values = _las_values(rec)
    if record is None:
        return None, values, _load_chunk(ref)
    # The raw structured array: laspy's record objects do not survive pickling between processes.
    return np.asarray(record.array), values, None


def _known_extension(path: Path, name: str, extra: tuple[str, ...] = (), *, write: bool = False) -> str:
    from .io import READ_EXTENSIONS, WRITE_EXTENSIONS

    allowed = (WRITE_EXTENSIONS if write else READ_EXTENSIONS) + extra
    ext = path.suffix.lower()
    if ext not in allowed:
        raise ValueError(
            f"{name}: unknown file extension {ext or '(none)'!r} for {str(path)!r}; expected one of {', '.join(allowed)}"
        )
    return ext


def _table_schema(header: Any) -> dict[str, Any]:
    """Column dtypes of a Zarr/Parquet output: those :func:`lbspline_rs.io.table_columns` gives
    the chunks, from an empty record of the input's point format (no points read)."""
    from . import io as lio

    attrs = None if header is None else lio.las_attributes(lio.las_record(None, header))
    values = {k: np.zeros(1, dtype=np.float32) for k in GEOMETRY_FIELDS}
    return {k: v.dtype for k, v in lio.table_columns(np.zeros((1, 3)), attrs, values).items()}


def _table_chunk_task(out: Any, writer: Any, c: int, source: str | None) -> int:
    """Write output chunk ``c`` into the Zarr/Parquet store: the file's coordinates, every LAS
    dimension of a LAS/LAZ input, the geometry (io.TableWriter: atomic per chunk)."""
    _keep_freed_memory()
    from . import io as lio

    record, values, pts = out
    attrs = None
    if record is not None:
        assert source is not None  # a record comes from a LAS/LAZ input only
        rec = lio.las_record(record, lio.las_info(source)[1])
        pts = np.column_stack([np.asarray(rec.x), np.asarray(rec.y), np.asarray(rec.z)])
        attrs = lio.las_attributes(rec)
    writer.write_chunk(c, lio.table_columns(pts, attrs, values))
    return c


def estimate_geometry_file(
    source: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    client: Any = None,
    workers: int | str | None = None,
    processes: bool = True,
    tile_points: int = DEFAULT_TILE_POINTS,
    halo: float | None = None,
    chunk_points: int = DEFAULT_CHUNK_POINTS,
    workdir: str | os.PathLike[str] | None = None,
    retries: int = 2,
    progress: bool = False,
    verbose: bool = False,
    **options: Any,
) -> dict[str, Any]:
    """File to file: read ``source`` in chunks, fit its tiles on Dask, write the geometry to ``output``.

    Parameters
    ----------
    source : path
        ``.las``/``.laz`` (read chunk by chunk with every attribute kept), ``.npy`` (memory-mapped
        chunks) or any format of :func:`lbspline_rs.io.read_points` (read whole on the client).
    output : path
        ``.las``/``.laz``: the input's points with all their attributes (or the bare points for other
        inputs) plus float32 extra dimensions ``nx ny nz H K k1 k2 quality``, written chunk by chunk in
        input order and renamed into place at the end. A folder (a path without an extension, or an
        existing folder): one LAZ file per chunk, ``<stem>_<chunk:06d>.laz``, written by the workers
        in parallel (no single writer bounds the throughput). Any other extension of
        :func:`lbspline_rs.io.write_points` gathers the results on the client (small clouds).
        ``.zarr`` / ``.parquet``: a Zarr store or a Parquet dataset (a folder of one
        ``part-<chunk:06d>.parquet`` per chunk), written chunk by chunk by the workers
        (:class:`lbspline_rs.io.TableWriter`: each chunk atomic, the store moved into place when
        complete). Its columns: ``x y z`` (float64, the file's coordinates as given, not de-meaned),
        every point dimension of a LAS/LAZ input (in laspy's dtypes, bit fields unpacked), and the
        float32 geometry ``nx ny nz H K k1 k2 quality`` (:data:`LAS_FIELDS`). Needs ``zarr`` or
        ``pyarrow`` (extras ``lbspline_rs[zarr]``, ``lbspline_rs[parquet]``).
    workdir : path, optional
        Scratch folder (default: a temporary folder beside ``output``, removed at the end); a
        multi-machine cluster needs one on a shared file system.
    Other parameters as :func:`estimate_geometry`.

    Returns
    -------
    dict
        ``output``, point, chunk and tile counts, halo width and fraction, components, orientation
        conflicts, each component's mean winding-number outwardness (``outwardness``: NaN where
        its signed volume was clear or it has under 8 points) and the seconds of each stage.
    """
    from . import io as lio

    src, dst = Path(source), Path(output)
    table = dst.suffix.lower() in TABLE_EXTENSIONS
    folder = dst if not table and (dst.suffix == "" or dst.is_dir()) else None
    ext = _known_extension(src, "source")
    if table:
        out_ext = lio.check_table_path(dst, "output").suffix.lower()
    else:
        out_ext = ".laz" if folder is not None else _known_extension(dst, "output", TABLE_EXTENSIONS, write=True)
    if not src.is_file():
        raise FileNotFoundError(f"source: no such file {str(src)!r}")
    header = None
    if ext in (".las", ".laz"):
        n, header = lio.las_info(src)
        refs: list[Any] = [("las", str(src), a, b, c) for c, (a, b) in enumerate(_chunking(n, chunk_points))]
    elif ext == ".npy":
        arr = np.load(src, mmap_mode="r")
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"{src.name}: expected an (N, 3) array, got shape {arr.shape}")
        n = int(arr.shape[0])
        refs = [("npy", str(src), a, b, c) for c, (a, b) in enumerate(_chunking(n, chunk_points))]
    else:
        pts_all, _ = lio.read_points(src)
        n = pts_all.shape[0]
        refs = [np.ascontiguousarray(pts_all[a : a + b]) for a, b in _chunking(n, chunk_points)]
    spans = _chunking(n, chunk_points)
    starts, sizes = [a for a, _ in spans], [b for _, b in spans]
    fit_opts, orient = _fit_options(options)
    mode, ref_vec = _orient_mode(orient, n)
    if mode == "reference":
        raise ValueError("orient: reference normals are not taken by the file form (use a viewpoint or a sign rule)")
    # A store is started (and its libraries imported) before any work: a bad output fails at once.
    writer = (
        lio.TableWriter.create(dst, _table_schema(header), n, chunk_points, attrs={"source": src.name})
        if table
        else None
    )
    own_dir = workdir is None
    scratch_parent = dst.parent if dst.parent.exists() else None
    wd = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix=f".{dst.name}.", dir=scratch_parent))
    wd.mkdir(parents=True, exist_ok=True)
    log = print if verbose else (lambda _s: None)
    t_start = time.perf_counter()
    try:
        with _client_for(client, workers, processes) as cl:
            run = _Run(cl, str(wd), [], starts, sizes, tile_points, halo, fit_opts, mode, False, retries, progress, log)
            run.refs = [run.scatter(r) if isinstance(r, np.ndarray) else r for r in refs]
            refs_f = run.refs
            tiling, summaries, signs, stats = _prepare(run)
            per_chunk, unit_sign, patch_offset = _assemble_args(run, summaries, signs)
            t0 = time.perf_counter()
            if out_ext in (".las", ".laz") or writer is not None:
                _write_las_stream(
                    run, dst, header, per_chunk, unit_sign, patch_offset, mode, ref_vec, tiling, folder, writer
                )
            else:
                records = run.map(
                    "assemble",
                    _assemble_task,
                    list(range(len(refs))),
                    starts,
                    sizes,
                    per_chunk,
                    [str(wd)] * len(refs),
                    [unit_sign] * len(refs),
                    [patch_offset] * len(refs),
                )
                rec = np.concatenate(records)
                pts = np.concatenate([_load_chunk(cl.gather(r) if not isinstance(r, tuple) else r) for r in refs_f])
                _apply_point_rule(rec, mode, ref_vec, pts)
                v = _las_values(rec)
                lio.write_points(dst, pts, rec["normals"], **{k: v[k] for k in ("H", "K", "k1", "k2", "quality")})
            run.timings["write"] = time.perf_counter() - t0
    finally:
        if writer is not None:
            writer.abort()  # nothing left to remove after a commit
        if own_dir:
            shutil.rmtree(wd, ignore_errors=True)
    stats.pop("tiles", None)
    return {"output": str(dst), **stats, "seconds": time.perf_counter() - t_start, "timings": dict(run.timings)}


def _bounds(tiling: Tiling) -> NDArray[np.float64]:
    """The cloud's bounding corners in its own coordinates (a header's offsets and scales)."""
    return np.stack([tiling.lo, tiling.hi]) + tiling.centre


def _chunk_file_task(out: Any, path: str, source: str | None, bounds: NDArray[np.float64]) -> str:
    """Write one output chunk as its own LAZ file (the input's header and records when the input
    is LAS/LAZ), atomically: the workers write the output in parallel, no client in the way."""
    _keep_freed_memory()
    from . import io as lio

    record, values, pts = out
    header = lio.las_info(source)[1] if source is not None else lio.las_header_for(bounds)
    with lio.LasExtraWriter(path, header, list(LAS_FIELDS)) as w:
        if record is not None:
            w.write(record, values)
        else:
            w.write(None, values, points=pts)
    return path


def _write_las_stream(
    run: _Run,
    dst: Path,
    header: Any,
    per_chunk: list[list[int]],
    unit_sign: dict[int, NDArray[np.int64]],
    patch_offset: dict[int, int],
    mode: str,
    ref_vec: Any,
    tiling: Tiling,
    folder: Path | None = None,
    writer: Any = None,
) -> None:
    """Assemble the chunks on the workers, a few ahead of the writer, and append them in order:
    the client holds at most ``window`` chunks (bounded memory whatever the cloud's size). With a
    ``folder``, every chunk goes to its own LAZ file there, written by the workers; with a
    ``writer`` (io.TableWriter), every chunk goes into the Zarr/Parquet store, written by the
    workers, and the store is committed when all are written."""
    from . import io as lio

    cl = run.client
    window = 2 * max(1, len(cl.scheduler_info().get("workers", {})) or 1)
    n_chunks = len(run.refs)
    lw = None
    pending: dict[int, Any] = {}

    def submit(c: int) -> Any:
        rec = cl.submit(
            _assemble_task,
            c,
            run.starts[c],
            run.counts[c],
            per_chunk[c],
            run.workdir,
            unit_sign,
            patch_offset,
            key=f"lbspline-assemble-{run.tag}-{c}",
            retries=run.retries,
            pure=False,
        )
        cached = (
            (str(Path(run.workdir) / "xyz" / f"c{c:06d}.rec"), run.rec_dtype) if run.rec_dtype is not None else None
        )
        return cl.submit(
            _las_out_task,
            rec,
            run.refs[c],
            cached,
            mode,
            ref_vec,
            tiling.centre,
            key=f"lbspline-lasout-{run.tag}-{c}",
            retries=run.retries,
            pure=False,
        )

    if folder is not None or writer is not None:
        # One file (or store chunk) per chunk, written by the workers (docs/architecture.md, Scale-out).
        source = run.refs[0][1] if isinstance(run.refs[0], tuple) and run.refs[0][0] == "las" else None
        stem = Path(source).stem if source is not None else "cloud"
        if writer is not None:
            writer_f = cl.scatter(writer, broadcast=True, hash=False)
            futs = [
                cl.submit(
                    _table_chunk_task,
                    submit(c),
                    writer_f,
                    c,
                    source,
                    key=f"lbspline-tablechunk-{run.tag}-{c}",
                    retries=run.retries,
                    pure=False,
                )
                for c in range(n_chunks)
            ]
        else:
            assert folder is not None
            futs = [
                cl.submit(
                    _chunk_file_task,
                    submit(c),
                    str(folder / f"{stem}_{c:06d}.laz"),
                    source,
                    _bounds(tiling),
                    key=f"lbspline-chunkfile-{run.tag}-{c}",
                    retries=run.retries,
                    pure=False,
                )
                for c in range(n_chunks)
            ]
        if run.progress:
            from distributed import progress

            print(f"lbspline dask: write ({n_chunks} {'chunks' if writer is not None else 'files'})", flush=True)
            progress(futs)
            print(flush=True)
        cl.gather(futs)
        if writer is not None:
            writer.commit()
        return
    nxt = 0
    try:
        for c in range(n_chunks):
            while nxt < n_chunks and nxt < c + window:
                pending[nxt] = submit(nxt)
                nxt += 1
            record, values, pts = pending.pop(c).result()
            if lw is None:
                template = header if header is not None else lio.las_header_for(_bounds(tiling))
                lw = lio.LasExtraWriter(dst, template, list(LAS_FIELDS))
            if record is not None:
                lw.write(record, values)
            else:
                lw.write(None, values, points=pts)
            if run.progress and (c + 1) % max(1, n_chunks // 20) == 0:
                print(f"lbspline dask: wrote {c + 1}/{n_chunks} chunks", flush=True)
    except BaseException:
        if lw is not None:
            lw.abort()
        raise
    assert lw is not None
    lw.close()
