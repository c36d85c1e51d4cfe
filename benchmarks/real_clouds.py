"""Normals and curvature on noisy and real clouds (issue 18): every target of the issue, one script.

Usage::

    python benchmarks/real_clouds.py                       # every part, BENCHMARKS.md updated
    python benchmarks/real_clouds.py --only noise,speed    # some parts (merged into the last JSON)
    python benchmarks/real_clouds.py --report-only         # rewrite BENCHMARKS.md from the JSON

``--data DIR`` is the ``data`` folder of Debian's ``libcgal-demo`` package (default: ``$LBSPLINE_CGAL_DATA``
or ``/tmp/cgal/data/data``): ``apt-get download libcgal-demo``, ``dpkg -x`` it and untar
``usr/share/doc/libcgal-dev/data.tar.gz``. The parts that need it are skipped with a note without it.

Parts (``--only``, comma separated; default all):

``noise``
    Gaussian noise of 0.125 %, 0.6 % and 1.2 % of the bounding-box diagonal (PCPNet's levels) on
    ``lb.shapes.ellipsoid(n, 2, 1, 1.5)`` and ``lb.shapes.torus(n, 1, 0.3)``. RMS normal angle (degrees,
    **sign ignored** for everyone: the angle to the nearer of +-n) and relative RMS error of |H| against the
    exact values, for our defaults and, at k in {16, 32, 64, 112, 256}: a quadratic osculating jet (numpy,
    ``lbspline_rs.analysis.osculating_jet``; normals and H), Open3D PCA (normals) and CGAL
    ``jet_estimate_normals`` (normals; the bindings expose no jet curvature). Best fixed-k peer normals =
    the best of all 15 normal rows, best jet |H| = the best of the 5 numpy jets. Targets: ours <= 1.1x and
    <= 1.5x of them at every noise level.
``clean``
    Exact samples, N = 4890, of the sphere, ellipsoid and torus (compare_peers.py's accuracy metric:
    normal angle RMS in radians, |H - H_exact| / |H_exact| RMS) against the figures issue 18 records
    (target: no worse than 1.5x).
``hard``
    The synthetic hard cases of issue 18 (generators as in tests/test_hard_cases.py, plus a cube): a thin
    torus (tube of 2-3 spacings), a hollow ball (a cavity inside), a plate 1.5 spacings thick, a cube, a
    capped cylinder and a 10:1 density gradient. Fraction inward (target 0) and median / p95 angle at
    least 2 spacings from sharp edges; peers beside ours.
``badinput``
    NaN, inf, fewer points than one patch, a collinear cloud, a flat plane, coordinates offset by 10^6 and
    more than half outliers, each in its own process: a one-line error (not a panic) or a result that
    meets the case's rule (see ``part_badinput``).
``meshes``
    The development set's meshes: the vertices (duplicates merged) against the mesh's area-weighted vertex
    normals, made outward per connected component by the signed volume where the mesh is closed and
    consistently oriented (open meshes: the file's own face orientation). Median / p95 angle (sign
    ignored), fraction against the reference, time: ours against Open3D (PCA k = 16 +
    ``orient_normals_consistent_tangent_plane(16)``) and CGAL (``jet_estimate_normals(18)`` +
    ``mst_orient_normals(18)``). Their propagation leaves the global sign open: theirs is counted with the
    better global sign, ours as it comes (outward by construction). On open meshes everyone gets the
    better global sign (outward is not defined there). Targets: inward <= the better peer on every closed
    shape, 0 on the dense ones (bear, diplodocus); median <= best peer and p95 <= 1.2x best peer on the
    dense ones.
``cad``
    The flat faces of couplingdown, anchor and pinion: the vertices whose incident faces are all within 1
    degree of each other, against that face normal; median / p95 (from the ``meshes`` normals). Target:
    median <= CGAL jet's and <= best peer, p95 <= 1.2x best peer.
``points``
    Point sets kitten.xyz, building.ply, hippo1.ply (normals in the file: the reference), radar.xyz (no
    normals: agreement with the peers only). The file's normals count as oriented when fewer than 0.5 %
    of the 8-nearest-neighbour pairs disagree in sign by more than 90 degrees; then they are made outward
    by the sign of sum (p - c) . n (a discrete divergence-theorem volume) and the fraction against them is
    reported; otherwise only angles (sign ignored). hippo1: the range of H, and how many points
    ``quality`` flags (``curvature_outlier``, ``confidence < 0.5``, ``not ok``), and the range of the
    unflagged H. kitten is dense: the dense targets apply.
``resampled``
    Dense resamplings of the meshes: ``--resample`` points (default 50000) uniform by area on the
    triangles (seed 0), reference = Phong-blended vertex normals (barycentric blend of the outward
    area-weighted vertex normals, normalized); clean and with Gaussian noise of 0.2 % of the bounding-box
    diagonal. Median / p95 / fraction against the reference, ours against Open3D and CGAL as in
    ``meshes``. Targets: median <= best peer, p95 <= 1.2x best peer, inward 0 or <= the better peer.
``speed``
    10^6 points of ``lb.shapes.ellipsoid(n, 2, 1, 1.5)``, clean and with 0.6 % noise: our full geometry
    (defaults) against Open3D ``estimate_normals`` (KNN 16), medians of ``SPEED_ROUNDS`` interleaved
    rounds after a warm-up call of each on a sample, and, separately,
    ``orient_normals_consistent_tangent_plane(16)`` (one run), in the same run. Targets: ours <= 1.0x
    (clean) and <= 2.0x (noisy) of Open3D's normals-only time.

Writes ``benchmarks/results/real_clouds.json`` (parts not run now are kept from the previous file, each
with its own time stamp and commit, unless ``--fresh``), prints a pass/fail summary per target (also in
the JSON), and rewrites the generated block of the "Real clouds (issue 18)" section of BENCHMARKS.md
(``--no-markdown`` to leave it alone).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import lbspline_rs as lb  # noqa: E402
import peers  # noqa: E402
from _common import RESULTS, machine, write_generated_block  # noqa: E402
from lbspline_rs.analysis import osculating_jet  # noqa: E402


def core_built() -> str | None:
    """When the core's shared library file was last written (UTC): it is rebuilt in place."""
    core = getattr(getattr(lb, "_core", None), "__file__", None)
    if not core or not os.path.exists(core):
        return None
    when = dt.datetime.fromtimestamp(os.path.getmtime(core), dt.timezone.utc)
    if when.year < 2000:  # a wheel's files unpacked as they are: the zip format's epoch, not a build
        return f"unknown (file time {when:%Y-%m-%d}: an unpacked wheel)"
    return when.strftime("%Y-%m-%d %H:%M:%S UTC")


#: The build this process loaded (parts run in child processes load the file as it is then).
CORE_LOADED = core_built()
LEVELS = (0.00125, 0.006, 0.012)
JET_K = (16, 32, 64, 112, 256)
PARTS = ("noise", "clean", "hard", "badinput", "meshes", "cad", "points", "resampled", "speed")
CLOSED_MESHES = (
    "bear",
    "man",
    "diplodocus",
    "dino",
    "camel",
    "elephant",
    "hand",
    "cow",
    "elk",
    "couplingdown",
    "anchor",
    "pinion",
)
OPEN_MESHES = ("lion-head", "mushroom")
MESHES = CLOSED_MESHES + OPEN_MESHES
DENSE = ("bear", "diplodocus", "kitten")
CAD = ("couplingdown", "anchor", "pinion")
POINT_SETS = ("kitten.xyz", "building.ply", "hippo1.ply", "radar.xyz")
#: Issue 18's clean figures at N = 4890 (normal angle RMS in radians, H relative error RMS).
CLEAN_BASELINE = {
    "sphere": (6.4e-7, 1.6e-5),
    "ellipsoid": (5.9e-5, 1.0e-3),
    "torus": (4.9e-5, 6.3e-4),
}
PEER_LABEL = {"open3d": "Open3D", "cgal": "CGAL jet"}
BENCH_MD = HERE.parent / "BENCHMARKS.md"


# ------------------------------------------------------------------------------------------ helpers


def angles(n: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Angle in degrees between the lines of ``n`` and ``ref`` (sign ignored); NaN normals give 90."""
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    c = np.abs(np.einsum("ij,ij->i", n, ref))
    return np.degrees(np.arccos(np.clip(np.nan_to_num(c, nan=0.0), 0.0, 1.0)))


def against(n: np.ndarray, ref: np.ndarray) -> float:
    """Fraction of normals pointing against the reference (NaN counts as against)."""
    return float(np.mean(~(np.einsum("ij,ij->i", n, ref) > 0)))


def against_free(n: np.ndarray, ref: np.ndarray) -> float:
    """The fraction against the reference with the better global sign (NaN counts as against both)."""
    d = np.einsum("ij,ij->i", n, ref)
    return float(min(np.mean(~(d > 0)), np.mean(~(d < 0))))


def h_rel(h: np.ndarray, exact: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.abs(h) - np.abs(exact)) ** 2) / np.mean(exact**2)))


def stats(n: np.ndarray, ref: np.ndarray, seconds: float | None = None, free_sign: bool = False) -> dict:
    a = angles(n, ref)
    w = against(n, ref)
    out = {
        "median_deg": float(np.median(a)),
        "p95_deg": float(np.quantile(a, 0.95)),
        "against_reference": against_free(n, ref) if free_sign else w,
    }
    if free_sign:
        out["against_as_is"] = w
    if seconds is not None:
        out["seconds"] = seconds
    return out


def level_label(level: float, suffix: str = "") -> str:
    return "clean" if not level else f"{level * 100:.1f} %{suffix}"


def timed(fn, *args, **kw):
    t = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t


def default_data() -> Path | None:
    for p in (os.environ.get("LBSPLINE_CGAL_DATA"), "/tmp/cgal/data/data"):
        if p and (Path(p) / "meshes").is_dir():
            return Path(p)
    return None


def git_state() -> str:
    """Short commit, plus '+dirty' when the library or the core differ from it."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "src", "python/lbspline_rs"],
            capture_output=True,
            text=True,
            cwd=HERE.parent,
        )
        return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except OSError:
        return "unknown"


# --------------------------------------------------------------------------------------------- meshes


@dataclass
class Mesh:
    name: str
    vertices: np.ndarray
    faces: np.ndarray  # triangles (fans of the file's polygons), indices into ``vertices``
    closed: bool  # every edge shared by exactly two triangles
    consistent: bool  # every directed edge once: the faces agree on a side
    flipped: int  # connected components turned over to make them outward

    @property
    def face_normals(self) -> np.ndarray:
        """Area-weighted (twice the area) face normals."""
        v, f = self.vertices, self.faces
        return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])

    @property
    def vertex_normals(self) -> np.ndarray:
        """Area-weighted vertex normals (unit)."""
        vn = np.zeros_like(self.vertices)
        fn = self.face_normals
        for j in range(3):
            np.add.at(vn, self.faces[:, j], fn)
        return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)

    @property
    def diagonal(self) -> float:
        return float(np.linalg.norm(self.vertices.max(0) - self.vertices.min(0)))


def _off_rows(text: str) -> list[list[str]]:
    rows = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            rows.append(line.split())
    return rows


def read_mesh(path: Path) -> Mesh:
    """An OFF mesh (OFF, COFF, NOFF, ...: colours and normals after the coordinates are ignored, per
    vertex and per face), exact duplicate vertices merged, polygons fanned into triangles, degenerate
    triangles dropped, and, where it is closed and consistently oriented, each connected component turned
    outward by its signed volume."""
    rows = _off_rows(path.read_text())
    i = 0
    head = rows[0]
    if head[0].isalpha() or head[0].upper().endswith("OFF"):
        head = head[1:]
        i = 1
    if len(head) < 2:
        head = rows[i]
        i += 1
    nv, nf = int(head[0]), int(head[1])
    if len(rows) < i + nv + nf:
        raise ValueError(f"{path.name}: {nv} vertices and {nf} faces announced, {len(rows) - i} rows found")
    try:
        v = np.array([r[:3] for r in rows[i : i + nv]], dtype=float)
    except ValueError as exc:
        raise ValueError(f"{path.name}: a vertex row is not three numbers ({exc})") from None
    tris = []
    for j, r in enumerate(rows[i + nv : i + nv + nf]):
        k = int(r[0])
        f = [int(t) for t in r[1 : 1 + k]]
        if len(f) != k:
            raise ValueError(f"{path.name}: face {j} announces {k} vertices, has {len(f)}")
        tris += [(f[0], f[q], f[q + 1]) for q in range(1, k - 1)]
    faces = np.array(tris, dtype=np.int64).reshape(-1, 3)
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    # topology and orientation on the file's own vertices (copies at one position stay apart, as in
    # diplodocus's pinches, so that merging them does not make the surface look non-manifold)
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    closed = bool(np.all(counts == 2))
    consistent = np.unique(directed, axis=0).shape[0] == directed.shape[0]
    flipped = 0
    if closed and consistent:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        graph = coo_matrix((np.ones(len(directed)), (directed[:, 0], directed[:, 1])), shape=(nv, nv))
        _, label = connected_components(graph, directed=False)
        fl = label[faces[:, 0]]
        vol = np.einsum("ij,ij->i", v[faces[:, 0]], np.cross(v[faces[:, 1]], v[faces[:, 2]]))
        bad = np.flatnonzero(np.bincount(fl, weights=vol) < 0)
        flip = np.isin(fl, bad)
        faces[flip] = faces[flip][:, [0, 2, 1]]
        flipped = int(bad.size)
    # merge exact duplicates, keeping the order of first occurrence
    u, first, inv = np.unique(v, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    v = u[order]
    faces = rank[np.asarray(inv).ravel()[faces]]
    return Mesh(path.stem, v, faces, closed, bool(consistent), flipped)


def read_off(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (duplicates merged) and area-weighted vertex normals (outward) of an OFF mesh."""
    m = read_mesh(path)
    return m.vertices, m.vertex_normals


def flat_vertices(m: Mesh, tol_deg: float = 1.0) -> np.ndarray:
    """Mask of the vertices whose incident faces are all within ``tol_deg`` of each other."""
    fn = m.face_normals
    fn = fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    inc = [[] for _ in range(len(m.vertices))]
    for fi, f in enumerate(m.faces):
        for q in f:
            inc[q].append(fi)
    cos = np.cos(np.radians(tol_deg))
    out = np.zeros(len(m.vertices), dtype=bool)
    for q, fs in enumerate(inc):
        if fs:
            nn = fn[fs]
            out[q] = bool(np.min(nn @ nn.T) >= cos)
    return out


def resample(m: Mesh, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` points uniform by area on the triangles, their Phong-blended (outward) normals and the
    index of the triangle of each."""
    rng = np.random.default_rng(seed)
    area = np.linalg.norm(m.face_normals, axis=1)
    fid = rng.choice(len(m.faces), size=count, p=area / area.sum())
    f = m.faces[fid]
    s, r = np.sqrt(rng.random(count)), rng.random(count)
    b = np.stack([1 - s, s * (1 - r), s * r], axis=1)
    v, vn = m.vertices, m.vertex_normals
    pts = np.einsum("ij,ijk->ik", b, v[f])
    ref = np.einsum("ij,ijk->ik", b, vn[f])
    return pts, ref / np.linalg.norm(ref, axis=1, keepdims=True), fid


def flat_samples(m: Mesh, pts: np.ndarray, fid: np.ndarray, tol_deg: float = 1.0, reach: float = 2.0) -> np.ndarray:
    """Mask of the samples on a flat face away from its edges: every sample within ``reach`` spacings
    (spacing ``sqrt(area / count)``) lies on a triangle within ``tol_deg`` of the sample's own."""
    from scipy.spatial import cKDTree

    fn = m.face_normals
    area = np.linalg.norm(fn, axis=1)
    fn = fn / np.maximum(area[:, None], 1e-300)
    h = np.sqrt(0.5 * area.sum() / len(pts))
    near = cKDTree(pts).query_ball_point(pts, reach * h)
    cos = np.cos(np.radians(tol_deg))
    own = fn[fid]
    return np.array([bool(np.all(fn[fid[nb]] @ own[i] >= cos)) for i, nb in enumerate(near)])


# ---------------------------------------------------------------------------------------------- peers


def open3d_oriented(points: np.ndarray, k: int = 16) -> np.ndarray:
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points)))
    pcd.estimate_normals(search_param=o3d.geometry.KDTreeSearchParamKNN(knn=k))
    pcd.orient_normals_consistent_tangent_plane(k)
    return np.asarray(pcd.normals, dtype=np.float64)


def _cgal_dump(ps) -> np.ndarray:
    fd, tmp = tempfile.mkstemp(suffix=".ply")
    os.close(fd)
    try:
        ps.write(tmp)
        return peers._read_binary_ply_doubles(tmp)
    finally:
        os.unlink(tmp)


#: Points that CGAL's last ``cgal_oriented`` call left unoriented (fraction).
cgal_unoriented = {"fraction": 0.0}


def cgal_oriented(points: np.ndarray, k: int = 18) -> np.ndarray:
    """CGAL jet normals oriented by ``mst_orient_normals``. Points the MST does not reach (CGAL removes
    them from the point set) keep their unoriented jet normal; their share is left in
    ``cgal_unoriented``."""
    from CGAL import CGAL_Point_set_processing_3 as psp
    from CGAL.CGAL_Point_set_3 import Point_set_3
    from scipy.spatial import cKDTree

    pts = np.ascontiguousarray(points, dtype=np.float64)
    ps = Point_set_3()
    ps.insert_range(pts.ravel())
    ps.add_normal_map()
    psp.jet_estimate_normals(ps, k)
    jet = _cgal_dump(ps)
    psp.mst_orient_normals(ps, k)
    oriented = _cgal_dump(ps)
    # both dumps keep the coordinates as given; map them back to the input rows
    out = np.full_like(pts, np.nan)
    tree = cKDTree(pts)
    _, j = tree.query(jet[:, :3])
    out[j] = jet[:, 3:6]
    _, j = tree.query(oriented[:, :3])
    out[j] = oriented[:, 3:6]
    cgal_unoriented["fraction"] = 1.0 - len(oriented) / len(pts)
    return out


PEERS = {"open3d": open3d_oriented, "cgal": cgal_oriented}


def run_all(points: np.ndarray, ref: np.ndarray | None, free_sign_ours: bool = False) -> tuple[dict, dict]:
    """(stats per tool, normals per tool): ours (defaults) and the oriented peers on ``points``."""
    g, t = timed(lb.estimate_geometry, points)
    normals = {"ours": g.normals}
    row = {"ours": stats(g.normals, ref, t, free_sign_ours) if ref is not None else {"seconds": t}}
    row["ours"]["components"] = int(g.n_components)
    for peer, fn in PEERS.items():
        try:
            n, t = timed(fn, points)
        except ImportError as exc:
            row[peer] = {"error": f"not installed ({exc})"}
            continue
        except Exception as exc:  # a peer failing is a result, not a crash
            row[peer] = {"error": f"{type(exc).__name__}: {exc}"}
            continue
        normals[peer] = n
        row[peer] = stats(n, ref, t, free_sign=True) if ref is not None else {"seconds": t}
        if peer == "cgal":
            row[peer]["unoriented"] = cgal_unoriented["fraction"]
    return row, normals


def _fmt(r: dict) -> str:
    if "error" in r:
        return r["error"]
    u = f", {100 * r['unoriented']:.0f} % unoriented" if r.get("unoriented", 0) > 0 else ""
    return f"{r['median_deg']:.2f} / {r['p95_deg']:.1f} / {r['against_reference']:.3f} ({r['seconds']:.2f} s{u})"


def _print_row(label: str, row: dict) -> None:
    print(f"  {label}: " + "; ".join(f"{t} {_fmt(row[t])}" for t in ("ours", *PEERS) if t in row), flush=True)


# ---------------------------------------------------------------------------------------------- parts


def part_noise(n: int) -> dict:
    rows = []
    rng = np.random.default_rng(0)
    for name, s in (("ellipsoid", lb.shapes.ellipsoid(n, 2, 1, 1.5)), ("torus", lb.shapes.torus(n, 1, 0.3))):
        diag = float(np.linalg.norm(s.points.max(0) - s.points.min(0)))
        for level in (0.0, *LEVELS):
            pts = s.points + rng.normal(scale=level * diag, size=s.points.shape)
            row: dict = {"shape": name, "noise": level}
            g, t = timed(lb.estimate_geometry, pts)
            row["ours"] = {
                "normal_rms_deg": float(np.sqrt(np.mean(angles(g.normals, s.normals) ** 2))),
                "h_rel": h_rel(g.mean_curvature, s.mean_curvature),
                "seconds": t,
                "inward": against(g.normals, s.normals),
            }
            try:
                gf = lb.estimate_geometry(pts, scale="fixed")
                row["ours_fixed"] = {
                    "normal_rms_deg": float(np.sqrt(np.mean(angles(gf.normals, s.normals) ** 2))),
                    "h_rel": h_rel(gf.mean_curvature, s.mean_curvature),
                }
            except TypeError:
                pass
            peer_rows = {}
            for k in JET_K:
                nj, hj = osculating_jet(pts, k)
                peer_rows[f"jet k{k}"] = {
                    "normal_rms_deg": float(np.sqrt(np.mean(angles(nj, s.normals) ** 2))),
                    "h_rel": h_rel(hj, s.mean_curvature),
                }
                for label, fn in (("Open3D PCA", peers.normals_open3d), ("CGAL jet", peers.normals_cgal_jet)):
                    try:
                        nn = fn(pts, k)
                    except Exception as exc:
                        row.setdefault("errors", []).append(f"{label} k{k}: {exc}")
                        continue
                    peer_rows[f"{label} k{k}"] = {"normal_rms_deg": float(np.sqrt(np.mean(angles(nn, s.normals) ** 2)))}
            row["peers"] = peer_rows
            bn = min(peer_rows, key=lambda p: peer_rows[p]["normal_rms_deg"])
            bh = min((p for p in peer_rows if "h_rel" in peer_rows[p]), key=lambda p: peer_rows[p]["h_rel"])
            row["best_normal"] = {"tool": bn, "value": peer_rows[bn]["normal_rms_deg"]}
            row["best_h"] = {"tool": bh, "value": peer_rows[bh]["h_rel"]}
            row["normal_ratio"] = row["ours"]["normal_rms_deg"] / row["best_normal"]["value"]
            row["h_ratio"] = row["ours"]["h_rel"] / row["best_h"]["value"]
            rows.append(row)
            o = row["ours"]
            print(
                f"  {name} {level * 100:.3f}%: ours {o['normal_rms_deg']:.3f} deg / {o['h_rel']:.3f} ({o['seconds']:.2f} s); "
                f"best normals {row['best_normal']['value']:.3f} ({bn}), best |H| {row['best_h']['value']:.3f} ({bh}); "
                f"ratios {row['normal_ratio']:.2f} / {row['h_ratio']:.2f}",
                flush=True,
            )
    return {"n": n, "rows": rows}


def part_clean(n: int = 4890) -> dict:
    rows = []
    for name, s in (
        ("sphere", lb.shapes.sphere(n)),
        ("ellipsoid", lb.shapes.ellipsoid(n, 2, 1, 1.5)),
        ("torus", lb.shapes.torus(n, 1, 0.3)),
    ):
        g = lb.estimate_geometry(s.points)
        cos = np.clip(np.einsum("ij,ij->i", g.normals, s.normals), -1, 1)
        nrm = float(np.sqrt(np.mean(np.arccos(cos) ** 2)))
        h = float(np.sqrt(np.mean(((g.mean_curvature - s.mean_curvature) / s.mean_curvature) ** 2)))
        b = CLEAN_BASELINE[name]
        rows.append({"shape": name, "n": n, "normal_rms_rad": nrm, "h_rel_rms": h, "baseline": list(b)})
        print(f"  {name} N={n}: normals {nrm:.2e} rad ({nrm / b[0]:.2f}x), H {h:.2e} ({h / b[1]:.2f}x)", flush=True)
    return {"rows": rows}


_mesh_cache: dict[str, tuple[Mesh, dict, dict]] = {}


#: Nearest vertices a reference normal is compared with (``reference_unclear``).
UNCLEAR_NEIGHBOURS = 8


def reference_unclear(points: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Mask of the vertices whose reference normal is more than 90 degrees from the reference normal
    of one of their ``UNCLEAR_NEIGHBOURS`` nearest vertices."""
    from scipy.spatial import cKDTree

    _, nb = cKDTree(points).query(points, UNCLEAR_NEIGHBOURS + 1)
    return np.einsum("ij,ikj->ik", ref, ref[nb[:, 1:]]).min(axis=1) < 0


def mesh_run(data: Path, name: str) -> tuple[Mesh, dict, dict] | None:
    """(mesh, stats row, normals) of the development mesh ``name``, computed once per process."""
    if name not in _mesh_cache:
        path = data / "meshes" / f"{name}.off"
        if not path.is_file():
            return None
        m = read_mesh(path)
        is_open = not (m.closed and m.consistent)
        row, normals = run_all(m.vertices, m.vertex_normals, free_sign_ours=is_open)
        row.update(mesh=name, points=int(len(m.vertices)), closed=m.closed, consistent=m.consistent, flipped=m.flipped)
        # A diagnostic beside the targets (which count every vertex): where a vertex normal turns by
        # more than 90 degrees against one of its nearest vertices' (a crease, a spike, a sheet a few
        # vertices thick), "inward" means little; the inward fraction where the reference is clear.
        unclear = reference_unclear(m.vertices, m.vertex_normals)
        row["reference_unclear"] = int(unclear.sum())
        for tool, n in normals.items():
            if tool in row and "error" not in row[tool]:
                d = np.einsum("ij,ij->i", n, m.vertex_normals)
                if (is_open or tool != "ours") and np.mean(~(d < 0)) < np.mean(~(d > 0)):
                    d = -d  # (the better global sign over every vertex, as the row's own figures)
                row[tool]["against_where_clear"] = float(np.mean(~(d[~unclear] > 0)))
        _mesh_cache[name] = (m, row, normals)
    return _mesh_cache[name]


def part_meshes(data: Path) -> dict:
    rows, notes = [], []
    for name in MESHES:
        try:
            got = mesh_run(data, name)
        except (ValueError, IndexError) as exc:
            notes.append(f"{name}: skipped ({exc})")
            print(f"  {name}: skipped ({exc})", flush=True)
            continue
        if got is None:
            notes.append(f"{name}: not in {data / 'meshes'}")
            continue
        row = got[1]
        rows.append(row)
        kind = "closed" if row["closed"] else "open"
        _print_row(f"{name} ({row['points']}, {kind}{'' if row['consistent'] else ', inconsistent'})", row)
        print(
            f"    reference unclear at {row['reference_unclear']} vertices; inward where clear: "
            + "; ".join(
                f"{t} {100 * row[t]['against_where_clear']:.3f} %"
                for t in ("ours", *PEERS)
                if t in row and "against_where_clear" in row[t]
            ),
            flush=True,
        )
    return {"rows": rows, "notes": notes}


def part_cad(data: Path, count: int) -> dict:
    """Flat faces of the CAD meshes: the mesh vertices whose incident faces are coplanar (few: most
    vertices of these meshes lie on feature lines), and the clean dense resampling's points on a flat
    face at least two spacings from its edges, against the exact face normal."""
    rows = []
    for name in CAD:
        got = mesh_run(data, name)
        if got is None:
            continue
        m, _, normals = got
        flat = flat_vertices(m)
        ref = m.vertex_normals[flat]
        row: dict = {"mesh": name, "points": int(len(m.vertices)), "flat_points": int(flat.sum())}
        row["vertices"] = {t: stats(n[flat], ref) for t, n in normals.items()} if flat.any() else {}
        m, pts, _, fid, _, normals = resample_run(data, name, count, 0.0)
        flat = flat_samples(m, pts, fid)
        fn = m.face_normals[fid[flat]]
        ref = fn / np.linalg.norm(fn, axis=1, keepdims=True)
        row.update(samples=int(len(pts)), flat_samples=int(flat.sum()))
        for tool, n in normals.items():
            row[tool] = stats(n[flat], ref)
        rows.append(row)
        v = row["vertices"]
        print(
            f"  {name} flat samples {row['flat_samples']}/{count}: "
            + "; ".join(f"{t} {row[t]['median_deg']:.3f} / {row[t]['p95_deg']:.2f}" for t in normals)
            + f"; flat vertices {row['flat_points']}/{row['points']}"
            + "".join(f"; {t} {v[t]['median_deg']:.3f} / {v[t]['p95_deg']:.2f}" for t in v),
            flush=True,
        )
    return {"rows": rows}


def read_points(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    if path.suffix == ".ply":
        from plyfile import PlyData

        vx = PlyData.read(str(path))["vertex"].data
        p = np.stack([vx["x"], vx["y"], vx["z"]], axis=1).astype(np.float64)
        names = vx.dtype.names or ()
        n = np.stack([vx["nx"], vx["ny"], vx["nz"]], axis=1).astype(np.float64) if "nx" in names else None
    else:
        a = np.loadtxt(path, ndmin=2)
        p, n = a[:, :3], (a[:, 3:6] if a.shape[1] >= 6 else None)
    if n is not None:
        n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return p, n


def orientation_of(p: np.ndarray, n: np.ndarray) -> dict:
    """Whether file normals are consistently oriented, and their global side."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(p).query(p, k=9)
    d = np.einsum("ij,ikj->ik", n, n[idx[:, 1:]])
    flips = float(np.mean(d < 0))
    side = float(np.sum(np.einsum("ij,ij->i", p - p.mean(0), n)))
    return {"neighbour_sign_flips": flips, "oriented": flips < 0.005, "outward_sign": 1 if side >= 0 else -1}


def part_points(data: Path) -> dict:
    rows = []
    for fname in POINT_SETS:
        path = data / "points_3" / fname
        if not path.is_file():
            continue
        p, n = read_points(path)
        # exact duplicates would make the peers' neighbourhoods degenerate alike; keep first copies
        _, first = np.unique(p, axis=0, return_index=True)
        keep = np.sort(first)
        p = p[keep]
        n = None if n is None else n[keep]
        row: dict = {"set": fname, "points": int(len(p)), "file_normals": n is not None}
        ref = None
        if n is not None:
            o = orientation_of(p, n)
            row["file_orientation"] = o
            ref = n * o["outward_sign"] if o["oriented"] else n
        # without oriented file normals the fraction against them means nothing: sign-free for all
        free = ref is None or not row.get("file_orientation", {}).get("oriented", False)
        res, normals = run_all(p, ref, free_sign_ours=free)
        if ref is not None and free:
            for t in res:
                res[t].pop("against_reference", None)
                res[t].pop("against_as_is", None)
        row.update(res)
        if ref is None:
            for t in PEERS:
                if t in normals:
                    row[f"ours_vs_{t}"] = stats(normals["ours"], normals[t])
        if fname.startswith("hippo1"):
            g = lb.estimate_geometry(p)
            q, h = g.quality, g.mean_curvature
            flag = np.asarray(getattr(q, "curvature_outlier", np.zeros(len(p), bool)), bool)
            conf = np.asarray(getattr(q, "confidence", np.ones(len(p))), float)
            bad = flag | (conf < 0.5) | ~np.asarray(q.ok, bool)
            diag = float(np.linalg.norm(p.max(0) - p.min(0)))
            fin = np.isfinite(h)
            row["curvature"] = {
                "diagonal": diag,
                "h_min": float(np.min(h[fin])),
                "h_max": float(np.max(h[fin])),
                "h_q01": float(np.quantile(h[fin], 0.01)),
                "h_q99": float(np.quantile(h[fin], 0.99)),
                "curvature_outlier": int(flag.sum()),
                "confidence_below_half": int((conf < 0.5).sum()),
                "not_ok": int((~np.asarray(q.ok, bool)).sum()),
                "flagged_any": int(bad.sum()),
                "unflagged_h_min": float(np.min(h[~bad & fin])) if np.any(~bad & fin) else None,
                "unflagged_h_max": float(np.max(h[~bad & fin])) if np.any(~bad & fin) else None,
            }
            c = row["curvature"]
            print(
                f"  hippo1 H {c['h_min']:.4g} .. {c['h_max']:.4g} (1-99 % {c['h_q01']:.3g} .. {c['h_q99']:.3g}, "
                f"diag {diag:.3g}); flagged: outlier {c['curvature_outlier']}, confidence<0.5 "
                f"{c['confidence_below_half']}, not ok {c['not_ok']}; unflagged H {c['unflagged_h_min']} .. "
                f"{c['unflagged_h_max']}",
                flush=True,
            )
        o = row.get("file_orientation")
        label = f"{fname} ({row['points']}"
        label += ", no normals" if o is None else f", file normals {'oriented' if o['oriented'] else 'unoriented'}"
        if o is None:
            cells = [f"ours vs {t} {_cell(row[f'ours_vs_{t}'], False)}" for t in PEERS if f"ours_vs_{t}" in row]
        else:
            cells = [
                f"{t} {_fmt(row[t])}" if "against_reference" in row[t] else f"{t} {_cell(row[t])}"
                for t in ("ours", *PEERS)
                if t in row
            ]
        print(f"  {label}): " + "; ".join(cells), flush=True)
        rows.append(row)
    return {"rows": rows}


_resample_cache: dict[tuple[str, float], tuple] = {}


def resample_run(data: Path, name: str, count: int, level: float) -> tuple | None:
    """(mesh, points, reference, triangle per point, stats row, normals) of one dense resampling."""
    key = (name, level)
    if key not in _resample_cache:
        path = data / "meshes" / f"{name}.off"
        if not path.is_file():
            return None
        m = read_mesh(path)
        is_open = not (m.closed and m.consistent)
        pts, ref, fid = resample(m, count)
        if level:
            pts = pts + np.random.default_rng(1).normal(scale=level * m.diagonal, size=pts.shape)
        row, normals = run_all(pts, ref, free_sign_ours=is_open)
        row.update(mesh=name, points=count, noise=level, closed=not is_open)
        _resample_cache[key] = (m, pts, ref, fid, row, normals)
    return _resample_cache[key]


def part_resampled(data: Path, count: int, noise: float = 0.002) -> dict:
    rows = []
    for name in MESHES:
        for level in (0.0, noise):
            got = resample_run(data, name, count, level)
            if got is None:
                continue
            rows.append(got[4])
            _print_row(f"{name} {count} {level_label(level)}", got[4])
    return {"count": count, "noise": noise, "rows": rows}


#: Interleaved rounds of the speed part (Open3D, ours, Open3D, ours, ...): the 2 shared cores' speed
#: moves by tens of percent within minutes (the same clean 10^6-point estimate took 1.5 to 2.6 s on
#: 2026-12-25), so the figures are medians over rounds that see the same load.
SPEED_ROUNDS = 3


def part_speed(n: int, rounds: int = SPEED_ROUNDS) -> dict:
    import open3d as o3d

    s = lb.shapes.ellipsoid(n, 2, 1, 1.5)
    diag = float(np.linalg.norm(s.points.max(0) - s.points.min(0)))
    rows = []
    # A first call of each on a small sample (thread pools, the pages of a first call).
    warm = np.ascontiguousarray(s.points[:: max(1, n // 20000)])
    lb.estimate_geometry(warm)
    o3d.geometry.PointCloud(o3d.utility.Vector3dVector(warm)).estimate_normals(
        search_param=o3d.geometry.KDTreeSearchParamKNN(knn=16)
    )
    for level in (0.0, 0.006):
        pts = s.points + np.random.default_rng(2).normal(scale=level * diag, size=s.points.shape) if level else s.points
        pts = np.ascontiguousarray(pts)

        def o3d_normals(pts: np.ndarray = pts) -> tuple[object, float]:
            pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
            _, t = timed(pcd.estimate_normals, search_param=o3d.geometry.KDTreeSearchParamKNN(knn=16))
            return pcd, t

        # Open3D and ours in turn, so that both see the load of the shared cores alike.
        load = [os.getloadavg()[0]]
        est, ours_runs = [], []
        for _ in range(max(1, rounds)):
            pcd, t = o3d_normals()
            est.append(t)
            _, t = timed(lb.estimate_geometry, pts)
            ours_runs.append(t)
        load.append(os.getloadavg()[0])
        try:
            _, orient = timed(pcd.orient_normals_consistent_tangent_plane, 16)
        except Exception as exc:  # Open3D failing is a result
            orient = None
            print(f"  Open3D orientation failed: {exc}")
        ours = float(np.median(ours_runs))
        row = {
            "noise": level,
            "n": n,
            "ours_s": ours,
            "open3d_normals_s": float(np.median(est)),
            "open3d_orient_s": orient,
        }
        row.update(open3d_normals_runs=est, ours_runs=ours_runs, rounds=len(est), load=load)
        row["ratio"] = ours / row["open3d_normals_s"]
        row["round_ratios"] = [a / b for a, b in zip(ours_runs, est)]
        rows.append(row)
        print(
            f"  {n} points, noise {level * 100:.1f} %: ours {ours:.2f} s, Open3D normals {row['open3d_normals_s']:.2f} s "
            f"(medians of {len(est)} rounds; + orientation {orient if orient is None else round(orient, 2)} s); ratio "
            f"{row['ratio']:.2f} (rounds {', '.join(f'{r:.2f}' for r in row['round_ratios'])})",
            flush=True,
        )
    return {"rows": rows}


# ------------------------------------------------------------------------------ synthetic hard cases


def thin_torus() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Torus (1, 0.03), 8000 points: a tube of 2-3 spacings' radius (as tests/test_hard_cases.py)."""
    s = lb.shapes.torus(8000, 1.0, 0.03)
    return s.points, s.normals, np.full(len(s.points), np.inf)


def capped_cylinder() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radius 1, height 2: a grid on the side and sunflower discs on the caps (as
    tests/test_hard_cases.py); exact normals and each point's distance to the nearest sharp edge."""
    t = np.arange(80) / 80 * 2 * np.pi
    z = (np.arange(40) + 0.5) / 40 * 2 - 1
    tt, zz = (a.ravel() for a in np.meshgrid(t, z))
    m = 1200
    i = np.arange(m) + 0.5
    r, a = np.sqrt(i / m) * 0.98, i * np.pi * (3 - np.sqrt(5))
    disc = np.c_[r * np.cos(a), r * np.sin(a)]
    points = np.vstack([np.c_[np.cos(tt), np.sin(tt), zz], np.c_[disc, np.ones(m)], np.c_[disc, -np.ones(m)]])
    normals = np.vstack(
        [np.c_[np.cos(tt), np.sin(tt), 0 * zz], np.tile([0, 0, 1.0], (m, 1)), np.tile([0, 0, -1.0], (m, 1))]
    )
    return points, normals, np.concatenate([1 - np.abs(zz), 1 - r, 1 - r])


def cube(m: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cube [-1, 1]^3, an m x m cell-centred grid per face; exact normals, distance to the edges."""
    t = (np.arange(m) + 0.5) / m * 2 - 1
    u, v = (a.ravel() for a in np.meshgrid(t, t))
    pts, nrm = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = np.empty((u.size, 3))
            p[:, axis] = sign
            p[:, (axis + 1) % 3], p[:, (axis + 2) % 3] = u, v
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    edge = np.tile(1 - np.maximum(np.abs(u), np.abs(v)), 6)
    return np.vstack(pts), np.vstack(nrm), edge


def graded_sphere(n: int = 20000, ratio: float = 10.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A Fibonacci sphere ``ratio`` times denser at the north pole than at the south pole, evenly
    graded (as tests/test_hard_cases.py)."""
    c = (ratio - 1) / 2
    s = (np.arange(n) + 0.5) / n
    z = 1 - 2 * (s + c * s * s) / (1 + c)
    r = np.sqrt(1 - z * z)
    a = np.pi * (1 + 5**0.5) * np.arange(n)
    p = np.c_[r * np.cos(a), r * np.sin(a), z]
    return p, p.copy(), np.full(n, np.inf)


def thin_plate(n: int = 50) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two parallel sheets 1.5 spacings apart joined by a rim (a plate; as tests/test_hard_cases.py).
    The rim's points have no exact normal (NaN: left out of the angles, counted by the inward test as
    nothing)."""
    h = 2.0 / n
    t = (np.arange(n) + 0.5) / n * 2 - 1
    u, v = (a.ravel() for a in np.meshgrid(t, t))
    faces = np.vstack([np.c_[u, v, np.full_like(u, 0.75 * h)], np.c_[u, v, np.full_like(u, -0.75 * h)]])
    s = (np.arange(4 * n) + 0.5) / (4 * n) * 8
    side, f = (s // 2).astype(int), s % 2 - 1
    rim_xy = np.select(
        [side[:, None] == 0, side[:, None] == 1, side[:, None] == 2],
        [np.c_[np.ones_like(f), f], np.c_[-f, np.ones_like(f)], np.c_[-np.ones_like(f), -f]],
        np.c_[f, -np.ones_like(f)],
    )
    points = np.vstack([faces, np.c_[rim_xy, np.zeros_like(f)]])
    exact = np.vstack(
        [np.tile([0, 0, 1.0], (u.size, 1)), np.tile([0, 0, -1.0], (u.size, 1)), np.full((f.size, 3), np.nan)]
    )
    return points, exact, np.r_[np.full(2 * u.size, np.inf), np.zeros(f.size)]


def hollow_ball(n: int = 12000, inner: float = 0.6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A solid ellipsoid (1.3, 1, 0.9) with an ellipsoidal cavity (the outer surface scaled by
    ``inner``), points uniform in direction (as tests/test_orientation.py): the exact outward normals
    of the solid point into the cavity on its wall."""
    rng = np.random.default_rng(0)
    a = np.array([1.3, 1.0, 0.9])
    parts, normals = [], []
    for m, r, side in ((n, 1.0, 1.0), (int(n * inner**2), inner, -1.0)):
        u = rng.normal(size=(m, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        parts.append(r * u * a)
        g = u / a
        normals.append(side * g / np.linalg.norm(g, axis=1)[:, None])
    pts = np.vstack(parts)
    return pts, np.vstack(normals), np.full(len(pts), np.inf)


HARD = {
    "thin torus (1, 0.03)": thin_torus,
    "hollow ball (a cavity inside)": hollow_ball,
    "two sheets 1.5 spacings apart": thin_plate,
    "cube": cube,
    "capped cylinder": capped_cylinder,
    "10:1 density gradient": graded_sphere,
}


def part_hard() -> dict:
    """Issue 18's synthetic hard cases: inward fraction (target 0), and the angles (sign ignored) on
    the points at least 2 spacings from a sharp edge; peers beside ours."""
    rows = []
    for name, gen in HARD.items():
        pts, exact, edge = gen()
        known = np.all(np.isfinite(exact), axis=1)
        row, normals = run_all(pts, np.where(known[:, None], exact, 0.0))
        g = lb.estimate_geometry(pts)
        h = float(np.median(g.quality.spacing))
        far = known & (edge > 2 * h)
        for tool, n in normals.items():
            d = np.einsum("ij,ij->i", n[known], exact[known])
            w = float(np.mean(~(d > 0)))
            row[tool]["against_reference"] = w if tool == "ours" else min(w, float(np.mean(~(d < 0))))
            a = angles(n[far], exact[far])
            row[tool].update(median_deg=float(np.median(a)), p95_deg=float(np.quantile(a, 0.95)))
            row[tool].pop("against_as_is", None)
        row.update(case=name, points=int(len(pts)), away_from_edges=int(far.sum()))
        rows.append(row)
        _print_row(name, row)
    return {"rows": rows}


BAD_CASE = r"""
import json, sys
import numpy as np
import lbspline_rs as lb
case = sys.argv[1]
s = lb.shapes.sphere(4000)
p = s.points.copy()
extra = {}
if case == "nan":
    p[17, 1] = np.nan
elif case == "inf":
    p[3, 2] = np.inf
elif case == "fewer points than one patch":
    p = p[:12]
elif case == "collinear":
    p = np.c_[np.linspace(0, 1, 500), 2 * np.linspace(0, 1, 500), -np.linspace(0, 1, 500)]
elif case == "flat plane":
    t = np.linspace(-1, 1, 60)
    u, v = (a.ravel() for a in np.meshgrid(t, t))
    p = np.c_[u, v, np.zeros_like(u)]
elif case == "offset 1e6":
    p = p + 1e6
elif case == "more than half outliers":
    rng = np.random.default_rng(0)
    p = np.vstack([p, rng.uniform(-1.5, 1.5, size=(5000, 3))])
try:
    g = lb.estimate_geometry(p)
except BaseException as exc:
    if isinstance(exc, KeyboardInterrupt):
        raise
    print(json.dumps({"outcome": "error", "type": type(exc).__name__, "message": str(exc)}))
    sys.exit(0)
out = {"outcome": "ok", "finite_normals": float(np.mean(np.isfinite(g.normals).all(1)))}
q = g.quality
flag = ~np.asarray(q.ok, bool)
for f in ("curvature_outlier",):
    flag = flag | np.asarray(getattr(q, f, np.zeros(len(p), bool)), bool)
flag = flag | (np.asarray(getattr(q, "confidence", np.ones(len(p))), float) < 0.5)
if case == "flat plane":
    out["max_normal_z_deviation"] = float(np.max(1 - np.abs(g.normals[:, 2])))
    out["max_abs_h"] = float(np.nanmax(np.abs(g.mean_curvature)))
elif case == "offset 1e6":
    g0 = lb.estimate_geometry(s.points)
    c = np.clip(np.einsum("ij,ij->i", g.normals, g0.normals), -1, 1)
    out["max_normal_change_deg"] = float(np.degrees(np.arccos(c)).max())
    out["max_h_change"] = float(np.max(np.abs(g.mean_curvature - g0.mean_curvature)))
elif case == "more than half outliers":
    out["outliers_flagged"] = float(np.mean(flag[4000:]))
    out["inliers_flagged"] = float(np.mean(flag[:4000]))
print(json.dumps(out))
"""

BAD_CASES = (
    "nan",
    "inf",
    "fewer points than one patch",
    "collinear",
    "flat plane",
    "offset 1e6",
    "more than half outliers",
)


def part_badinput() -> dict:
    """Issue 18's bad inputs, each in its own process (a Rust panic or an abort is then a result): a
    clear error (one line, not a panic), or a result that meets the case's rule (plane: normals +-z
    to 1e-9 and |H| < 1e-6; offset 1e6: normals within 1e-3 degrees and H within 1e-3 of the cloud at
    the origin; outliers: at least 90 % of the outliers flagged by ``quality``: not ``ok``,
    ``curvature_outlier`` or ``confidence`` < 0.5)."""
    rows = []
    for case in BAD_CASES:
        r = subprocess.run([sys.executable, "-c", BAD_CASE, case], capture_output=True, text=True, timeout=600)
        last = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
        try:
            out = json.loads(last)
        except json.JSONDecodeError:
            out = {"outcome": "crash", "returncode": r.returncode, "stderr": r.stderr.strip()[-300:]}
        if out["outcome"] == "error":
            ok = out["type"] != "PanicException" and "\n" not in out["message"].strip() and bool(out["message"])
        elif out["outcome"] == "ok":
            if case == "flat plane":
                ok = out["max_normal_z_deviation"] < 1e-9 and out["max_abs_h"] < 1e-6
            elif case == "offset 1e6":
                ok = out["max_normal_change_deg"] < 1e-3 and out["max_h_change"] < 1e-3
            elif case == "more than half outliers":
                ok = out["outliers_flagged"] >= 0.9
            else:
                ok = False  # NaN, inf, too few and collinear clouds must be refused
        else:
            ok = False
        out.update(case=case, pass_=bool(ok))
        rows.append(out)
        detail = {k: v for k, v in out.items() if k not in ("case", "pass_")}
        print(f"  {case}: {'pass' if ok else 'FAIL'} {detail}", flush=True)
    return {"rows": rows}


# -------------------------------------------------------------------------------------------- targets


def _best(row: dict, key: str) -> tuple[float, str]:
    vals = [(row[p][key], p) for p in PEERS if p in row and key in row[p]]
    return min(vals) if vals else (float("nan"), "-")


#: Angles below this many degrees count as equal in the angle targets: the OFF files print 6 significant
#: digits, so an exactly planar face is planar only to about 1e-6 of the size, a few thousandths of a
#: degree over a sample spacing.
ANGLE_FLOOR = 0.01


def _t(target: str, part: str, ours: float, peer: float, limit: float, note: str = "", floor: float = 0.0) -> dict:
    ok = bool(ours <= max(limit, floor))
    return {"target": target, "part": part, "ours": ours, "peer": peer, "limit": limit, "pass": ok, "note": note}


def targets(res: dict) -> list[dict]:
    out: list[dict] = []
    for row in res.get("noise", {}).get("rows", []):
        if row["noise"] == 0:
            continue
        lab = f"{row['shape']} {row['noise'] * 100:.3g} %"
        bn, bh = row["best_normal"], row["best_h"]
        out.append(
            _t(
                f"noise normals {lab}",
                "noise",
                row["ours"]["normal_rms_deg"],
                bn["value"],
                1.1 * bn["value"],
                note=bn["tool"],
            )
        )
        out.append(
            _t(f"noise |H| {lab}", "noise", row["ours"]["h_rel"], bh["value"], 1.5 * bh["value"], note=bh["tool"])
        )
    for row in res.get("clean", {}).get("rows", []):
        b = row["baseline"]
        out.append(_t(f"clean normals {row['shape']} N={row['n']}", "clean", row["normal_rms_rad"], b[0], 1.5 * b[0]))
        out.append(_t(f"clean H {row['shape']} N={row['n']}", "clean", row["h_rel_rms"], b[1], 1.5 * b[1]))
    for row in res.get("hard", {}).get("rows", []):
        bi, bip = _best(row, "against_reference")
        out.append(
            _t(
                f"inward {row['case']}",
                "hard",
                row["ours"]["against_reference"],
                bi,
                0.0,
                note=PEER_LABEL.get(bip, bip),
            )
        )
    for row in res.get("badinput", {}).get("rows", []):
        out.append(
            {
                "target": f"bad input: {row['case']}",
                "part": "badinput",
                "ours": float(row["pass_"]),
                "peer": float("nan"),
                "limit": 1.0,
                "pass": row["pass_"],
                "note": row["outcome"],
            }
        )
    for row in res.get("meshes", {}).get("rows", []):
        name, o = row["mesh"], row["ours"]
        closed = row["closed"] and row["consistent"]
        bi, bip = _best(row, "against_reference")
        if closed:
            lim = 0.0 if name in DENSE else bi
            out.append(_t(f"inward {name}", "meshes", o["against_reference"], bi, lim, note=PEER_LABEL.get(bip, bip)))
        if name in DENSE:
            bm, bmp = _best(row, "median_deg")
            bp, bpp = _best(row, "p95_deg")
            out.append(
                _t(
                    f"median {name}",
                    "meshes",
                    o["median_deg"],
                    bm,
                    bm,
                    note=PEER_LABEL.get(bmp, bmp),
                    floor=ANGLE_FLOOR,
                )
            )
            out.append(
                _t(
                    f"p95 {name}",
                    "meshes",
                    o["p95_deg"],
                    bp,
                    1.2 * bp,
                    note=PEER_LABEL.get(bpp, bpp),
                    floor=ANGLE_FLOOR,
                )
            )
    for row in res.get("cad", {}).get("rows", []):
        for where, r in (("samples", row), ("vertices", row.get("vertices", {}))):
            if "ours" not in r:
                continue
            name, o = row["mesh"], r["ours"]
            bm, bmp = _best(r, "median_deg")
            bp, bpp = _best(r, "p95_deg")
            cg = r.get("cgal", {}).get("median_deg", float("nan"))
            lim = min(bm, cg)
            out.append(
                _t(
                    f"CAD flat {where} median {name}",
                    "cad",
                    o["median_deg"],
                    bm,
                    lim,
                    note=PEER_LABEL.get(bmp, bmp),
                    floor=ANGLE_FLOOR,
                )
            )
            out.append(
                _t(
                    f"CAD flat {where} p95 {name}",
                    "cad",
                    o["p95_deg"],
                    bp,
                    1.2 * bp,
                    note=PEER_LABEL.get(bpp, bpp),
                    floor=ANGLE_FLOOR,
                )
            )
    for row in res.get("points", {}).get("rows", []):
        name = row["set"].split(".")[0]
        if name in DENSE and "median_deg" in row["ours"]:
            o = row["ours"]
            bm, bmp = _best(row, "median_deg")
            bp, bpp = _best(row, "p95_deg")
            out.append(
                _t(
                    f"median {name}",
                    "points",
                    o["median_deg"],
                    bm,
                    bm,
                    note=PEER_LABEL.get(bmp, bmp),
                    floor=ANGLE_FLOOR,
                )
            )
            out.append(
                _t(
                    f"p95 {name}",
                    "points",
                    o["p95_deg"],
                    bp,
                    1.2 * bp,
                    note=PEER_LABEL.get(bpp, bpp),
                    floor=ANGLE_FLOOR,
                )
            )
            if "against_reference" in o:
                bi, bip = _best(row, "against_reference")
                out.append(_t(f"inward {name}", "points", o["against_reference"], bi, 0.0, note="file normals"))
    for row in res.get("resampled", {}).get("rows", []):
        o = row["ours"]
        lab = f"{row['mesh']} {level_label(row['noise'])}"
        bm, bmp = _best(row, "median_deg")
        bp, bpp = _best(row, "p95_deg")
        bi, bip = _best(row, "against_reference")
        out.append(
            _t(
                f"resampled median {lab}",
                "resampled",
                o["median_deg"],
                bm,
                bm,
                note=PEER_LABEL.get(bmp, bmp),
                floor=ANGLE_FLOOR,
            )
        )
        out.append(
            _t(
                f"resampled p95 {lab}",
                "resampled",
                o["p95_deg"],
                bp,
                1.2 * bp,
                note=PEER_LABEL.get(bpp, bpp),
                floor=ANGLE_FLOOR,
            )
        )
        lim = max(0.0, bi) if np.isfinite(bi) else 0.0
        open_note = "" if row["closed"] else "open: better global sign for all"
        out.append(_t(f"resampled inward {lab}", "resampled", o["against_reference"], bi, lim, note=open_note))
    for row in res.get("speed", {}).get("rows", []):
        lim = 1.0 if row["noise"] == 0 else 2.0
        lab = "clean" if row["noise"] == 0 else f"{row['noise'] * 100:.1f} % noise"
        out.append(
            _t(
                f"speed {row['n']} points {lab} (seconds)",
                "speed",
                row["ours_s"],
                row["open3d_normals_s"],
                lim * row["open3d_normals_s"],
                note=f"Open3D normals only; ratio {row['ratio']:.2f}, target {lim:.0f}x",
            )
        )
    return out


def print_summary(tg: list[dict]) -> None:
    print("\n# targets")
    for t in tg:
        print(
            f"  {'PASS' if t['pass'] else 'FAIL'}  {t['target']}: ours {t['ours']:.4g}, peer {t['peer']:.4g}"
            f" {('(' + t['note'] + ')') if t['note'] else ''}, limit {t['limit']:.4g}"
        )
    by: dict[str, list[int]] = {}
    for t in tg:
        by.setdefault(t["part"], [0, 0])
        by[t["part"]][0] += t["pass"]
        by[t["part"]][1] += 1
    print("  met: " + ", ".join(f"{p} {a}/{b}" for p, (a, b) in by.items()))


# ------------------------------------------------------------------------------------------- markdown


def _table(header: list[str], body: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" for _ in header) + "|",
        *("| " + " | ".join(r) + " |" for r in body),
    ]


def _cell(r: dict | None, against_: bool = True) -> str:
    if not r:
        return "–"
    if "error" in r:
        return "failed"
    s = f"{r['median_deg']:.3g} / {r['p95_deg']:.3g}"
    if against_ and "against_reference" in r:
        s += f" / {100 * r['against_reference']:.2g} %"
        if r.get("unoriented", 0) > 0:
            s += f" ({100 * r['unoriented']:.0f} % unoriented)"
    return s


def _yes(ok: bool) -> str:
    return "yes" if ok else "**no**"


def markdown(res: dict, where: str = "`benchmarks/results/real_clouds.json`") -> str:
    tg = res.get("targets", [])
    passes = {t["target"]: t["pass"] for t in tg}
    commits = {res[p].get("commit") for p in PARTS if p in res}
    commit = commits.pop() if len(commits) == 1 else res.get("commit", "?")
    out = [
        f"`{res['command']}` — {res['machine']}; lbspline_rs at {commit}, Open3D "
        f"{res.get('versions', {}).get('open3d', '?')}, CGAL {res.get('versions', {}).get('cgal', '?')}; core "
        f"built {res.get('versions', {}).get('core_built', '?')} (the build this run loaded). "
        "The parts and when they ran (UTC; 1-minute load average before–after, the 2 cores are shared):",
        "",
    ]
    same = len({res[p].get("commit") for p in PARTS if p in res}) <= 1
    out += [
        "; ".join(
            f"{p} {res[p]['utc']}{'' if same else ' at ' + res[p].get('commit', '?')} (load "
            f"{res[p]['load'][0]:.1f}–{res[p]['load'][1]:.1f},"
            f" {res[p]['seconds']:.0f} s)"
            for p in PARTS
            if p in res
        )
        + ".",
        "",
    ]
    by: dict[str, list[int]] = {}
    for t in tg:
        by.setdefault(t["part"], [0, 0])
        by[t["part"]][0] += t["pass"]
        by[t["part"]][1] += 1
    out += [
        f"**Targets met** (the full list with figures: `targets` in {where}): "
        + ", ".join(f"{p} {a} of {b}" for p, (a, b) in by.items())
        + ".",
        "",
    ]
    if "noise" in res:
        nz = res["noise"]
        out += [
            f"**Noise** (N = {nz['n']}; RMS normal angle in degrees, sign ignored for every tool, / relative RMS "
            "error of |H|). Best peer normals: the best of Open3D PCA, CGAL jet and a numpy quadratic jet at "
            "k = 16 … 256; best |H|: the best numpy jet (the CGAL bindings have no jet curvature). Targets: "
            "≤ 1.1× and ≤ 1.5×.",
            "",
        ]
        body = []
        for r in nz["rows"]:
            lab = f"{r['shape']} {r['noise'] * 100:.3g} %"
            met = (
                "—"
                if r["noise"] == 0
                else _yes(passes.get(f"noise normals {lab}", False))
                + " / "
                + _yes(passes.get(f"noise |H| {lab}", False))
            )
            body.append(
                [
                    r["shape"],
                    f"{r['noise'] * 100:.3g} %",
                    f"{r['ours']['normal_rms_deg']:.3g}° / {r['ours']['h_rel']:.2g}",
                    f"{r['best_normal']['value']:.3g}° ({r['best_normal']['tool']})",
                    f"{r['best_h']['value']:.2g} ({r['best_h']['tool']})",
                    f"{r['normal_ratio']:.2f} / {r['h_ratio']:.2f}",
                    met,
                ]
            )
        out += _table(["shape", "noise", "ours", "best peer normals", "best jet abs(H)", "ratios", "met"], body) + [""]
    if "clean" in res:
        body = [
            [
                r["shape"],
                f"{r['normal_rms_rad']:.2g} ({r['normal_rms_rad'] / r['baseline'][0]:.2f}×)",
                f"{r['h_rel_rms']:.2g} ({r['h_rel_rms'] / r['baseline'][1]:.2f}×)",
                _yes(passes.get(f"clean normals {r['shape']} N={r['n']}", False))
                + " / "
                + _yes(passes.get(f"clean H {r['shape']} N={r['n']}", False)),
            ]
            for r in res["clean"]["rows"]
        ]
        out += [
            "**Clean, N = 4890** (normal angle RMS in radians, relative H error RMS; in brackets against issue 18's "
            "recorded figures, target ≤ 1.5×):",
            "",
            *_table(["shape", "normals", "H", "met"], body),
            "",
        ]
    if "hard" in res:
        body = [
            [
                f"{r['case']} ({r['points']}; {r['away_from_edges']} away from edges)",
                _cell(r["ours"]),
                _cell(r.get("open3d")),
                _cell(r.get("cgal")),
                _yes(passes.get(f"inward {r['case']}", False)),
            ]
            for r in res["hard"]["rows"]
        ]
        out += [
            "**Synthetic hard cases** (exact normals): median / p95 angle (degrees, sign ignored) on the points at "
            "least 2 spacings from a sharp edge / fraction inward on all points with an exact normal (the plate's "
            "rim has none). Peers as in the meshes table, with their better global sign. Met: no inward normal.",
            "",
            *_table(["case (points)", "ours", "Open3D", "CGAL jet", "met"], body),
            "",
        ]
    if "badinput" in res:
        body = []
        for r in res["badinput"]["rows"]:
            if r["outcome"] == "error":
                what = f"{r['type']}: {r['message'][:110]}"
            elif r["outcome"] == "ok":
                what = ", ".join(f"{k} {v:.3g}" for k, v in r.items() if isinstance(v, float))
            else:
                what = f"process ended with {r.get('returncode')}"
            body.append([r["case"], r["outcome"], what.replace("|", "/"), _yes(r["pass_"])])
        out += [
            "**Bad input** (each in its own process): refused with a one-line error (not a panic), or a result that "
            "meets the case's rule (plane: normals ±z to 1e-9, |H| < 1e-6; offset 10⁶: normals within 1e-3° and H "
            "within 1e-3 of the cloud at the origin; outliers: ≥ 90 % of them flagged by `quality`).",
            "",
            *_table(["case", "outcome", "detail", "met"], body),
            "",
        ]
    if "meshes" in res:
        body = []
        for r in res["meshes"]["rows"]:
            name = r["mesh"]
            met = [
                _yes(passes[k])
                for k in (f"inward {name}", f"median {name}", f"p95 {name}")
                if k in passes and any(t["target"] == k and t["part"] == "meshes" for t in tg)
            ]
            kind = "" if r["closed"] and r["consistent"] else ", open"
            body.append(
                [
                    f"{name} ({r['points']}{kind})",
                    _cell(r["ours"]) + f" ({r['ours']['seconds']:.2f} s)",
                    _cell(r.get("open3d")),
                    _cell(r.get("cgal")),
                    " / ".join(met) if met else "—",
                ]
            )
        out += [
            "**Development meshes** (vertices against the area-weighted vertex normals made outward): median / p95 "
            "angle (degrees, sign ignored) / fraction against the reference. Peers (Open3D PCA k16 + "
            "`orient_normals_consistent_tangent_plane(16)`, CGAL `jet_estimate_normals(18)` + "
            "`mst_orient_normals(18)`) with their better global sign; ours as it comes, except on the open meshes "
            "(better sign for all). Met: inward (≤ better peer on closed shapes, 0 on the dense) / median / p95 "
            "(dense shapes only).",
            "",
            *_table(["mesh (points)", "ours (time)", "Open3D", "CGAL jet", "met"], body),
            "",
        ]
        clear = [
            f"{r['mesh']} {r['reference_unclear']} ("
            + ", ".join(
                f"{lab} {100 * r[t]['against_where_clear']:.2f} %"
                for t, lab in (("ours", "ours"), ("open3d", "Open3D"), ("cgal", "CGAL"))
                if "against_where_clear" in r.get(t, {})
            )
            + ")"
            for r in res["meshes"]["rows"]
            if "reference_unclear" in r
        ]
        if clear:
            out += [
                "Diagnostic (not a target): vertices whose reference normal turns by more than 90° against one of "
                f"its {UNCLEAR_NEIGHBOURS} nearest vertices' (creases, spikes, parts a few vertices thick), and the "
                "inward fraction at the other vertices: " + "; ".join(clear) + ".",
                "",
            ]
    if "cad" in res:
        body = []
        for r in res["cad"]["rows"]:
            for where, c, lab in (
                ("samples", r, f"{r['mesh']}: {r['flat_samples']} of {r['samples']} samples"),
                ("vertices", r.get("vertices", {}), f"{r['mesh']}: {r['flat_points']} of {r['points']} vertices"),
            ):
                if "ours" not in c:
                    body.append([lab, "–", "–", "–", "—"])
                    continue
                met = " / ".join(
                    _yes(passes.get(f"CAD flat {where} {k} {r['mesh']}", False)) for k in ("median", "p95")
                )
                body.append(
                    [lab, _cell(c["ours"], False), _cell(c.get("open3d"), False), _cell(c.get("cgal"), False), met]
                )
        out += [
            "**CAD flat faces**, against the exact face normal: median / p95 angle (degrees) on the points of the "
            "clean dense resampling (below) that lie on a flat face at least 2 spacings from its edges (every "
            "sample within 2 spacings on a triangle within 1° of the point's own), and on the mesh vertices whose "
            "incident faces are all within 1° of each other (couplingdown and anchor have none: their vertices "
            "all lie on feature lines). Met: median ≤ CGAL jet's and the best peer's / p95 ≤ 1.2× best peer.",
            "",
            *_table(["points", "ours", "Open3D", "CGAL jet", "met"], body),
            "",
        ]
    if "points" in res:
        body, extra = [], []
        for r in res["points"]["rows"]:
            o = r.get("file_orientation")
            ref = "none" if o is None else ("oriented" if o["oriented"] else "unoriented")
            if o is not None:
                ref += f" ({100 * o['neighbour_sign_flips']:.1f} % flips)"
            name = r["set"].split(".")[0]
            met = [_yes(passes[k]) for k in (f"inward {name}", f"median {name}", f"p95 {name}") if k in passes]
            if o is None:
                cells = [f"vs ours {_cell(r.get(f'ours_vs_{t}'), False)}" for t in PEERS]
                body.append([f"{r['set']} ({r['points']})", ref, f"{r['ours']['seconds']:.2f} s", *cells, "—"])
            else:
                body.append(
                    [
                        f"{r['set']} ({r['points']})",
                        ref,
                        _cell(r["ours"]),
                        _cell(r.get("open3d")),
                        _cell(r.get("cgal")),
                        " / ".join(met) if met else "—",
                    ]
                )
            if "curvature" in r:
                c = r["curvature"]
                extra.append(
                    f"hippo1 (diagonal {c['diagonal']:.3g}): H from {c['h_min']:.4g} to {c['h_max']:.4g} (1st–99th "
                    f"percentile {c['h_q01']:.3g} to {c['h_q99']:.3g}); `quality` flags {c['flagged_any']} of "
                    f"{r['points']} points (`curvature_outlier` {c['curvature_outlier']}, `confidence` < 0.5 "
                    f"{c['confidence_below_half']}, not `ok` {c['not_ok']}); the unflagged H range from "
                    f"{c['unflagged_h_min']:.4g} to {c['unflagged_h_max']:.4g}."
                )
        out += [
            "**Point sets** against the file's normals (median / p95 / fraction against, the last only where the "
            "file's normals are oriented: fewer than 0.5 % sign flips between 8-nearest neighbours; made outward "
            "by the sign of Σ (p − c)·n). radar has no normals: the angles between ours and each peer.",
            "",
            *_table(["set (points)", "file normals", "ours", "Open3D", "CGAL jet", "met"], body),
            "",
            *extra,
            "",
        ]
    if "resampled" in res:
        rs = res["resampled"]
        body = []
        for r in rs["rows"]:
            lab = f"{r['mesh']} {level_label(r['noise'])}"
            body.append(
                [
                    lab + ("" if r["closed"] else " (open)"),
                    _cell(r["ours"]),
                    _cell(r.get("open3d")),
                    _cell(r.get("cgal")),
                    " / ".join(_yes(passes.get(f"resampled {k} {lab}", False)) for k in ("median", "p95", "inward")),
                ]
            )
        out += [
            f"**Dense resamplings** ({rs['count']} points uniform by area, seed 0; reference: Phong-blended outward "
            f"vertex normals; noise {rs['noise'] * 100:.1f} % of the diagonal): median / p95 / fraction against. "
            "Met: median ≤ best peer / p95 ≤ 1.2× best peer / inward ≤ better peer (0 where the peers reach 0).",
            "",
            *_table(["mesh", "ours", "Open3D", "CGAL jet", "met"], body),
            "",
        ]
    if "speed" in res:
        body = [
            [
                f"{r['n']:,}".replace(",", " ") + " " + level_label(r["noise"], " noise"),
                f"{r['ours_s']:.2f} s",
                f"{r['open3d_normals_s']:.2f} s",
                "–" if r["open3d_orient_s"] is None else f"{r['open3d_orient_s']:.1f} s",
                f"{r['ratio']:.2f} (≤ {1.0 if not r['noise'] else 2.0:.0f})"
                + (f" [{', '.join(f'{x:.2f}' for x in r['round_ratios'])}]" if "round_ratios" in r else ""),
                _yes(r["ratio"] <= (1.0 if not r["noise"] else 2.0)),
                "–" if "load" not in r else f"{r['load'][0]:.1f}–{r['load'][1]:.1f}",
            ]
            for r in res["speed"]["rows"]
        ]
        out += [
            "**Speed** (ellipsoid (2, 1, 1.5); ours: full geometry, defaults; Open3D: `estimate_normals` KNN 16; "
            "medians of interleaved rounds (Open3D, ours, Open3D, ours, ...; the rounds' own ratios in brackets) "
            "after a warm-up call of each on a 20000-point sample; Open3D's orientation separately, one run; 1-minute load around each "
            "cloud):",
            "",
            *_table(["cloud", "ours", "Open3D normals", "Open3D orientation", "ratio", "met", "load"], body),
            "",
        ]
    if res.get("notes"):
        out += ["Notes: " + "; ".join(res["notes"]) + ".", ""]
    return "\n".join(out).rstrip() + "\n"


def write_markdown(res: dict, path: Path = BENCH_MD) -> None:
    """Replace the generated block of the "Real clouds (issue 18)" section (create it at its start)."""
    head = "## Real clouds (issue 18)\n"
    write_generated_block(path, "real_clouds.py", markdown(res), head, head + "\n")


# ------------------------------------------------------------------------------------------------ run


def versions() -> dict:
    out = {"lbspline_rs": getattr(lb, "__version__", "?")}
    if CORE_LOADED:
        out["core_built"] = CORE_LOADED
    try:
        import open3d

        out["open3d"] = open3d.__version__
    except ImportError:
        pass
    try:
        import CGAL

        out["cgal"] = getattr(CGAL, "__version__", "installed")
    except ImportError:
        pass
    return out


def run(parts: list[str], data: Path | None, n: int = 20000, resample_n: int = 50000, speed_n: int = 1_000_000) -> dict:
    """The given parts; a dict part -> result (each with utc, commit, load and seconds), plus notes."""
    res: dict = {"notes": []}
    commit = git_state()
    for p in parts:
        if p in ("meshes", "cad", "points", "resampled") and data is None:
            res["notes"].append(f"{p}: skipped (no CGAL data folder; see --data)")
            print(f"# {p}: skipped, no CGAL data", flush=True)
            continue
        print(f"# {p}", flush=True)
        load0, t0 = os.getloadavg()[0], time.perf_counter()
        try:
            if p == "noise":
                out = part_noise(n)
            elif p == "clean":
                out = part_clean()
            elif p == "hard":
                out = part_hard()
            elif p == "badinput":
                out = part_badinput()
            elif p == "meshes":
                out = part_meshes(data)
            elif p == "cad":
                out = part_cad(data, resample_n)
            elif p == "points":
                out = part_points(data)
            elif p == "resampled":
                out = part_resampled(data, resample_n)
            elif p == "speed":
                out = part_speed(speed_n)
            else:
                raise ValueError(p)
        except Exception as exc:  # a part that fails (the core changing under it) must not end the run
            traceback.print_exc()
            res["notes"].append(f"{p}: failed ({type(exc).__name__}: {exc}); the previous figures are kept")
            continue
        if p == "badinput" and core_built() != CORE_LOADED:
            res["notes"].append(f"badinput ran on the core built {core_built()} (its own processes)")
        out.update(
            utc=dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M"),
            commit=commit,
            load=[load0, os.getloadavg()[0]],
            seconds=time.perf_counter() - t0,
        )
        res[p] = out
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=",".join(PARTS), help=f"comma-separated parts of {', '.join(PARTS)}")
    ap.add_argument("--n", type=int, default=20000, help="points of the noise clouds")
    ap.add_argument("--resample", type=int, default=50000, help="points per dense resampling")
    ap.add_argument("--speed-n", type=int, default=1_000_000)
    ap.add_argument("--data", type=Path, default=None, help="the data folder of libcgal-demo")
    ap.add_argument("--fresh", action="store_true", help="do not keep the parts not run now from the last JSON")
    ap.add_argument("--no-markdown", action="store_true", help="leave BENCHMARKS.md alone")
    ap.add_argument("--report-only", action="store_true", help="rewrite the summary and BENCHMARKS.md from the JSON")
    ap.add_argument("--out", type=Path, default=RESULTS / "real_clouds.json")
    ap.add_argument("--markdown", type=Path, default=BENCH_MD, help="the file whose generated block is rewritten")
    args = ap.parse_args(argv)
    old = json.loads(args.out.read_text()) if args.out.is_file() else {}
    if old and "parts" not in old:  # the layout before every part had its own stamp
        old = {}
    if args.report_only:
        res = old
    else:
        parts = [p.strip() for p in args.only.split(",") if p.strip()]
        bad = [p for p in parts if p not in PARTS]
        if bad:
            ap.error(f"unknown parts {bad}; choose from {PARTS}")
        data = args.data or default_data()
        print(f"# real_clouds — {machine()}, data {data}, lbspline_rs {git_state()}\n", flush=True)
        new = run(parts, data, args.n, args.resample, args.speed_n)
        cmd = "python benchmarks/real_clouds.py " + " ".join(argv if argv is not None else sys.argv[1:])
        keep = {} if args.fresh else old
        res = {
            **{p: keep[p] for p in PARTS if p in keep},
            **{p: new[p] for p in PARTS if p in new},
            "notes": new["notes"],
            "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": machine(),
            "commit": git_state(),
            "versions": versions(),
            "command": cmd.strip(),
            "parts": [p for p in PARTS if p in new or p in keep],
        }
        if keep and set(parts) != set(PARTS):
            res["command"] = f"{keep.get('command', '?')}; then {cmd.strip()}"
    res["targets"] = targets(res)
    print_summary(res["targets"])
    args.out.parent.mkdir(exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1, default=float) + "\n")
    print(f"recorded in {args.out}")
    if not args.no_markdown:
        write_markdown(res, args.markdown)
        print(f"updated {args.markdown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
