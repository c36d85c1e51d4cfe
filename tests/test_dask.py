"""lbspline_rs.dask (issue 20): tiles with halos on a LocalCluster against the exact geometry of the
built-in shapes and against the single-process call.

Sizes are CI-sized (2 cores): 2e5 points in >= 8 tiles; the whole file runs in about a minute."""

from __future__ import annotations

from pathlib import Path

import lbspline_rs as lb
import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
da = pytest.importorskip("dask.array")
pytest.importorskip("scipy")
lbd = pytest.importorskip("lbspline_rs.dask")

N = 200_000
TILE = 25_000  # 8 tiles of the 2e5 points
TORUS = lb.shapes.torus(N, 1.0, 0.4)


@pytest.fixture(scope="module")
def client():
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster,
        distributed.Client(cluster) as c,
    ):
        yield c


@pytest.fixture(scope="module")
def single():
    return lb.estimate_geometry(TORUS.points, n_threads=2)


@pytest.fixture(scope="module")
def tiled(client):
    return lbd.estimate_geometry(TORUS.points, client=client, tile_points=TILE, chunk_points=60_000)


def _tiling(points: np.ndarray) -> lbd.Tiling:
    """The tiling the call used (it depends only on the data and tile_points)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    return lbd.plan_tiles(points - centre, len(points), lo - centre, hi - centre, tile_points=TILE, halo=0.0)


def _normal_error(geo, exact) -> np.ndarray:
    dots = np.einsum("ij,ij->i", geo.normals, exact.normals)
    return np.arccos(np.clip(np.abs(dots), 0.0, 1.0))


def test_seams_are_as_accurate_as_the_interior(tiled, single) -> None:
    tiling = _tiling(TORUS.points)
    assert tiling.n_tiles >= 8
    spacing = float(np.median(single.quality.spacing))
    d = tiling.seam_distance(TORUS.points - 0.5 * (TORUS.points.min(axis=0) + TORUS.points.max(axis=0)))
    seam, interior = d < 2 * spacing, d > 30 * spacing
    assert seam.sum() > 5000 and interior.sum() > 50_000
    h_err = np.abs(tiled.mean_curvature - TORUS.mean_curvature)
    n_err = _normal_error(tiled, TORUS)
    # Issue 20, point 2: the seam points' error at most 1.5 times the interior's ...
    assert h_err[seam].mean() <= 1.5 * h_err[interior].mean()
    assert n_err[seam].mean() <= 1.5 * n_err[interior].mean()
    # ... and the overall accuracy within 5 % of the single-process call.
    h1 = np.abs(single.mean_curvature - TORUS.mean_curvature)
    assert h_err.mean() <= 1.05 * h1.mean()
    assert n_err.mean() <= 1.05 * _normal_error(single, TORUS).mean()
    k_err = np.abs(tiled.gaussian_curvature - TORUS.gaussian_curvature)
    assert k_err.mean() <= 1.05 * np.abs(single.gaussian_curvature - TORUS.gaussian_curvature).mean()


def test_no_flip_at_a_seam_and_the_inward_fraction_of_the_single_call(tiled, single) -> None:
    inward = np.einsum("ij,ij->i", tiled.normals, TORUS.normals) < 0
    inward1 = np.einsum("ij,ij->i", single.normals, TORUS.normals) < 0
    assert inward.mean() == inward1.mean() == 0.0
    assert np.all(tiled.mean_curvature[TORUS.mean_curvature > 0.5] > 0)  # outer equator: H > 0 outward
    assert tiled.n_components == 1 and np.all(tiled.quality.component == 0)
    # The fields are those of the single call, and every point has them.
    assert len(tiled) == N and np.all(np.isfinite(tiled.normals)) and np.all(tiled.quality.ok)
    # n_patches counts every patch fitted, those of the halos included; the indices never clash.
    assert len(np.unique(tiled.quality.patch_index)) <= tiled.n_patches
    assert tiled.quality.patch_index.max() < tiled.n_patches


def test_two_shapes_cut_by_the_tiles_are_each_outward(client) -> None:
    sphere = lb.shapes.sphere(60_000, 1.0, center=(-1.6, 0.0, 0.0))
    ell = lb.shapes.ellipsoid(60_000, 1.2, 0.8, 0.6)
    pts = np.concatenate([sphere.points, ell.points + [1.6, 0.0, 0.0]])
    exact = np.concatenate([sphere.normals, ell.normals])
    geo = lbd.estimate_geometry(pts, client=client, tile_points=12_000)
    assert geo.n_components == 2
    # The tile graph's components reach the points: one number per shape, whatever the tiles.
    comp = geo.quality.component
    assert len(np.unique(comp[:60_000])) == len(np.unique(comp[60_000:])) == 1 and comp[0] != comp[-1]
    assert set(np.unique(comp)) == {0, 1}
    assert np.all(np.einsum("ij,ij->i", geo.normals, exact) > 0)
    inward = lbd.estimate_geometry(pts, client=client, tile_points=12_000, orient="inward")
    assert np.all(np.einsum("ij,ij->i", inward.normals, exact) < 0)
    np.testing.assert_allclose(inward.mean_curvature, -geo.mean_curvature)
    np.testing.assert_allclose(inward.principal_curvatures, -geo.principal_curvatures[:, ::-1])


def test_a_thin_torus_cut_by_the_tiles_is_turned_outward_as_the_single_call(client) -> None:
    # A tube 2.5 spacings thick: its signed volume is the difference of terms about 800 times
    # larger (the inner and outer sides' R cos v), so the areas per point decide it; the winding
    # number over the tile graph tells the side (before: all 2e5 normals inward, the single call none).
    r = 6.25 * 4 * np.pi**2 / N
    s = lb.shapes.torus(N, 1.0, r)
    geo = lbd.estimate_geometry(s.points, client=client, tile_points=TILE)
    one = lb.estimate_geometry(s.points, n_threads=2)
    tube = r / float(np.median(one.quality.spacing))
    assert 2.0 < tube < 3.0
    inward = np.mean(np.einsum("ij,ij->i", geo.normals, s.normals) < 0)
    assert inward == np.mean(np.einsum("ij,ij->i", one.normals, s.normals) < 0) == 0.0
    assert geo.n_components == 1


def test_a_cloud_wide_rule_near_its_threshold_follows_the_whole_cloud(client) -> None:
    # Noise of 1.2 % of the diagonal leaves a median noise of about 3.0 spacings, the threshold
    # above which the signs stay the wide fits' (below, they are redone point by point). Over the
    # whole torus it is 3.007; each tile's own median went the other way in 7 of the 8 tiles, and
    # one tile's signs came out 24 % inconsistent (3.19 % of the normals inward against the single
    # call's 0.136 %). The tiles now take the whole cloud's verdict from their summed counts.
    s = lb.shapes.torus(N, 1.0, 0.3)
    diag = float(np.linalg.norm(s.points.max(axis=0) - s.points.min(axis=0)))
    pts = s.points + np.random.default_rng(0).normal(0.0, 0.012 * diag, s.points.shape)
    one = lb.estimate_geometry(pts, n_threads=2)
    depth = float(np.nanmedian(one.quality.noise / one.quality.spacing))
    assert 2.9 < depth < 3.1  # the case this test is about: the rule's threshold
    geo = lbd.estimate_geometry(pts, client=client, tile_points=TILE)
    inward = np.mean(np.einsum("ij,ij->i", geo.normals, s.normals) < 0)
    inward1 = np.mean(np.einsum("ij,ij->i", one.normals, s.normals) < 0)
    # Noisy normals differ point by point; the single call itself gives 0.11-0.20 % on such clouds
    # under permutations of its input (BENCHMARKS.md, "Cloud-wide rules over tiles").
    assert inward <= 2.0 * inward1


def test_winding_samples_of_a_component_do_not_depend_on_its_units() -> None:
    # Each unit's bottom-k sketch (its k points of the smallest hashes); merged over the units of a
    # component, the smallest k of the union are the component's own, however it was cut.
    rng = np.random.default_rng(3)
    gidx = np.sort(rng.choice(10**9, size=20_000, replace=False))
    comp = rng.integers(0, 3, size=gidx.size)
    k = 64
    direct = {c: np.sort(lbd._splitmix(gidx[comp == c]))[:k] for c in range(3)}
    for n_tiles in (2, 5):
        tile = rng.integers(0, n_tiles, size=gidx.size)
        merged: dict[int, list[int]] = {c: [] for c in range(3)}
        for t in range(n_tiles):
            m = tile == t
            # the tile's units: its parts of the components, numbered in its own order
            lab_of = {c: u for u, c in enumerate(rng.permutation(3))}
            labels = np.array([lab_of[c] for c in comp[m]])
            at = lbd._unit_samples(gidx[m], labels, 3, k)
            assert np.all(np.bincount(labels[at], minlength=3) == np.minimum(np.bincount(labels, minlength=3), k))
            for i in at:
                merged[int(comp[m][i])].append(int(lbd._splitmix(gidx[m][i : i + 1])[0]))
        for c in range(3):
            np.testing.assert_array_equal(np.sort(np.array(merged[c], dtype=np.uint64))[:k], direct[c])


def _signed_after_units(pts: np.ndarray, nrm: np.ndarray) -> tuple[np.ndarray, int]:
    """A tile's normals after `_sign_units` and the tile graph over its links alone (one tile whose
    signs all came from one component), and the number of units."""
    comp = np.zeros(len(pts), dtype=np.int64)
    unit, n_units, flip, links = lbd._sign_units(pts, nrm, comp, 0)
    signed, _, _ = lbd._orient_units([n_units], links)
    s = np.sign(signed[0][unit]) * np.where(flip, -1.0, 1.0)
    return nrm * s[:, None], n_units


@pytest.mark.parametrize("cap_points", [20, 300])
def test_a_stretch_of_wrong_signs_inside_a_tile_is_mended_by_its_units(cap_points: int) -> None:
    # A tile's tree of signs that crossed one costly edge the wrong way leaves a stretch of its
    # points turned (the man's vertices in 6 tiles: half a tile inward). Its units split there, so
    # the agreement over the stretch's rim turns it back: a large stretch as a unit of its own in
    # the tile graph, a small one (under MIN_UNIT_POINTS) joined to its neighbour and flipped.
    sph = lb.shapes.sphere(3000)
    exact = sph.normals
    near_pole = np.argsort(-sph.points[:, 2])[:cap_points]
    nrm = exact.copy()
    nrm[near_pole] *= -1
    out, n_units = _signed_after_units(sph.points, nrm)
    dots = np.einsum("ij,ij->i", out, exact)
    assert np.all(dots > 0) or np.all(dots < 0)
    assert n_units == (2 if cap_points >= lbd.MIN_UNIT_POINTS else 1)


def test_a_coarse_thin_tube_in_tiles_keeps_the_signs_its_tiles_gave_it(client) -> None:
    # A torus of 1000 x 8 grid points, tube radius 0.05: its signs are redone point by point,
    # and the segments of each tile's sign tree are the 8 lines along the tube (the edges round it
    # turn by 45 degrees and are too steep to vote). The edges that do not vote keep the tile's
    # relative signs: without that each line became a component of its own, turned on its own,
    # and 75 % of the normals came out inward.
    u = 2 * np.pi * np.arange(1000) / 1000
    v = 2 * np.pi * (np.arange(8) + 0.5) / 8
    uu, vv = (a.ravel() for a in np.meshgrid(u, v, indexing="ij"))
    ring = 1.0 + 0.05 * np.cos(vv)
    pts = np.column_stack([ring * np.cos(uu), ring * np.sin(uu), 0.05 * np.sin(vv)])
    exact = np.column_stack([np.cos(vv) * np.cos(uu), np.cos(vv) * np.sin(uu), np.sin(vv)])
    single = lb.estimate_geometry(pts)
    tiled = lbd.estimate_geometry(pts, client=client, tile_points=2700)
    assert np.all(np.einsum("ij,ij->i", single.normals, exact) > 0)
    assert np.all(np.einsum("ij,ij->i", tiled.normals, exact) > 0)


def test_the_faces_of_a_thin_plate_are_not_joined_across_its_gap() -> None:
    # Two parallel sheets 0.6 spacings apart with opposite (outward) normals: the edges across the
    # gap run along the normals and do not vote, so neither face is turned to agree with the other.
    g = np.linspace(0.0, 1.0, 40)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    h = g[1] - g[0]
    top = np.column_stack([x, y, np.full_like(x, 0.3 * h)])
    bottom = np.column_stack([x + 0.5 * h, y + 0.5 * h, np.full_like(x, -0.3 * h)])
    pts = np.vstack([top, bottom])
    exact = np.vstack([np.tile([0.0, 0.0, 1.0], (len(x), 1)), np.tile([0.0, 0.0, -1.0], (len(x), 1))])
    out, n_units = _signed_after_units(pts, exact)
    assert n_units == 2
    dots = np.einsum("ij,ij->i", out, exact)
    assert np.all(dots > 0) or np.all(dots < 0)


def test_a_component_a_tile_holds_only_in_its_halo_adds_nothing_to_its_winding_number(tmp_path: Path) -> None:
    # A tile whose own points all belong to one component can hold another only in its halo (a
    # coarse mesh cut into small tiles: the man's 17 495 vertices in tiles of 2915). That unit has
    # no own points here, so the tile adds nothing to that component's winding number; before, the
    # wind stage took all the tile's rows for it and failed ("operands could not be broadcast").
    s = lb.shapes.sphere(400, 1.0)
    m = len(s.points)
    centre = s.points[0].copy()
    area = np.full(m, 4.0 * np.pi / m)
    buf = np.empty(7 * m, dtype=np.int32)
    rows = buf[: 6 * m].view(np.float32).reshape(m, 6)
    rows[:, :3] = s.points - centre
    rows[:, 3:] = s.normals * (area / lbd._HEXAGON)[:, None]
    buf[6 * m :] = 0  # every own point is unit 0
    (tmp_path / "fit").mkdir()
    buf.tofile(tmp_path / "fit" / "t000003.wind")
    signed = np.array([1, 2])  # unit 0: component 0; unit 1 (halo only): component 1
    q = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 3.0]])
    skip = np.full(2, 1e-3)
    out = lbd._wind_task(
        3, str(tmp_path), signed, np.asarray(centre, dtype=np.float64), {0: (q, skip), 1: (q, skip)}, 1
    )
    np.testing.assert_array_equal(out[1], np.zeros(2))
    # Component 0 gets the sphere's winding number: 1 inside, 0 outside (to its quadrature).
    x = rows[:, :3].astype(np.float64) + centre
    d = x[None, :, :] - q[:, None, :]
    an = rows[:, 3:].astype(np.float64) * lbd._HEXAGON
    direct = np.einsum("qij,ij->q", d / np.linalg.norm(d, axis=2, keepdims=True) ** 3, an) / (4.0 * np.pi)
    np.testing.assert_allclose(out[0], direct, rtol=1e-9, atol=1e-12)
    assert abs(out[0][0] - 1.0) < 0.02 and abs(out[0][1]) < 0.02


def _fresh_array_faults() -> int:
    """Page faults of 256 arrays of 256 KiB allocated, filled and freed, in the calling process."""
    import resource

    a = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    xs = [np.ones(1 << 15) for _ in range(256)]
    del xs
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - a


def _faults_of_fresh_arrays() -> tuple[int, int]:
    """``_fresh_array_faults`` (the second of two rounds) before and after ``_keep_freed_memory``."""
    _fresh_array_faults()
    before = _fresh_array_faults()
    lbd._keep_freed_memory()
    _fresh_array_faults()
    return before, _fresh_array_faults()


def test_worker_processes_reuse_freed_memory_instead_of_faulting_it_in_again() -> None:
    # Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which also fixes glibc's mapping
    # threshold at 128 KiB: every array above it is mapped afresh and faulted in page by page (the
    # 10^7-point benchmark's workers: 3e6 faults, 18 s of system time). After the first task's
    # setting, freed arrays are reused (BENCHMARKS.md, "The workers keep their freed memory").
    with (
        distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl,
        distributed.Client(cl) as c,
    ):
        before, after = c.submit(_faults_of_fresh_arrays, pure=False).result()
    assert before >= 256 * 64  # a fault per 4 KiB page of every array
    assert after < 1000


def _allocator_state() -> tuple[bool, int]:
    """Whether this worker process holds the kept-memory setting, and ``_fresh_array_faults`` (the
    second of two rounds) as it stands."""
    _fresh_array_faults()
    return lbd._ALLOCATOR_SET, _fresh_array_faults()


def test_a_cluster_the_caller_brought_gets_dasks_allocator_back() -> None:
    # The setting is the call's, not the caller's workers': after the call they map and give back
    # freed arrays as Dask set them up (every 256 KiB array faulted in afresh).
    s = lb.shapes.sphere(8000, 1.0)
    with (
        distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl,
        distributed.Client(cl) as c,
    ):
        geo = lbd.estimate_geometry(s.points, client=c, tile_points=4000)
        assert np.all(np.einsum("ij,ij->i", geo.normals, s.normals) > 0)
        (state,) = c.run(_allocator_state).values()
    kept, faults = state
    assert not kept
    assert faults >= 256 * 64


def _quiet_state(dask_worker) -> tuple[float, bool]:
    return dask_worker._tick_interval, "profile" in dask_worker.periodic_callbacks


def test_the_cluster_a_call_starts_runs_with_quiet_event_loops() -> None:
    # At Dask's defaults every process of an idle 2-worker cluster wakes every 20 ms (the tick) and
    # the workers sample their threads every 10 ms: 2.5 CPU-s in 20 s, against 0.47 with
    # CLUSTER_CONFIG (BENCHMARKS.md, "A quieter cluster"). The worker processes read the settings
    # when they start, after the call's dask.config.set has ended in the client.
    import dask
    from dask.utils import parse_timedelta

    tick = parse_timedelta(lbd.CLUSTER_CONFIG["distributed.admin.tick.interval"])
    assert tick > parse_timedelta(dask.config.get("distributed.admin.tick.interval"))  # not the default
    with lbd._client_for(None, 1, True) as c:
        (worker,) = c.run(_quiet_state).values()
        scheduler_tick = c.run_on_scheduler(lambda dask_scheduler: dask_scheduler._tick_interval)
        geo = lbd.estimate_geometry(lb.shapes.sphere(4000, 1.0).points, client=c, tile_points=4000)
    assert worker == (tick, False)
    assert scheduler_tick == tick
    assert geo.normals.shape == (4000, 3)
    with pytest.raises(ValueError, match="workers"):
        with lbd.local_client(-1):
            pass


def test_viewpoint_and_reference_normals_are_per_point(client) -> None:
    s = lb.shapes.sphere(30_000)
    view = lbd.estimate_geometry(s.points, client=client, tile_points=5_000, orient=(0.0, 0.0, 0.0))
    assert np.all(np.einsum("ij,ij->i", view.normals, s.normals) < 0)
    ref = lbd.estimate_geometry(s.points, client=client, tile_points=5_000, orient=s.normals)
    assert np.all(np.einsum("ij,ij->i", ref.normals, s.normals) > 0)


def test_results_do_not_depend_on_the_worker_count(tiled) -> None:
    one = lbd.estimate_geometry(TORUS.points, workers=1, processes=False, tile_points=TILE, chunk_points=60_000)
    for name in ("normals", "mean_curvature", "gaussian_curvature", "principal_curvatures", "principal_directions"):
        np.testing.assert_array_equal(getattr(one, name), getattr(tiled, name), err_msg=name)
    np.testing.assert_array_equal(one.quality.patch_index, tiled.quality.patch_index)
    # Nor on the chunking of the input.
    other = lbd.estimate_geometry(TORUS.points, workers=1, processes=False, tile_points=TILE, chunk_points=33_333)
    np.testing.assert_array_equal(other.normals, tiled.normals)


def test_processes_dask_array_and_a_dying_worker(tiled, tmp_path: Path, monkeypatch) -> None:
    marker = tmp_path / "died"
    monkeypatch.setenv("LBSPLINE_DASK_FAULT_ONCE", str(marker))  # the first fit of tile 0 kills its worker
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as c,
    ):
        geo = lbd.estimate_geometry(
            da.from_array(TORUS.points, chunks=(50_000, 3)), client=c, tile_points=TILE, workdir=tmp_path / "work"
        )
        assert isinstance(geo.normals, da.Array) and geo.normals.chunks[0] == (50_000,) * 4
        normals = geo.normals.compute()
        h = geo.mean_curvature.compute()
    assert marker.exists()  # a worker died in the middle of a tile, and the task was retried
    np.testing.assert_array_equal(normals, tiled.normals)
    np.testing.assert_array_equal(h, tiled.mean_curvature)
    # Each tile's output written once: one file per tile, no temporary files left.
    fit = tmp_path / "work" / "fit"
    assert len(list(fit.glob("t*.summary"))) == _tiling(TORUS.points).n_tiles
    assert not list(fit.glob(".*"))


def _total(x: np.ndarray, k: int) -> float:
    return float(x.sum()) + k


def test_a_lost_scattered_input_is_scattered_again_and_its_tasks_rerun(client, tmp_path: Path) -> None:
    # A worker's death can lose every copy of a scattered input (it has no task to recompute it),
    # and the scheduler then cancels the tasks that need it: the stage submits them again with
    # the input scattered again, instead of failing the whole call.
    said: list[str] = []
    run = lbd._Run(client, str(tmp_path), [], [], [], TILE, None, {}, "consistent", True, 2, False, said.append)
    value = np.arange(10.0)
    fut = run.scatter(value, broadcast=True)
    client.cancel(fut)  # as a death that takes the last copy
    assert run.map("total", _total, [fut] * 3, [0, 1, 2]) == [45.0, 46.0, 47.0]
    assert len(said) == 1 and "3 cancelled task(s) submitted again" in said[0]
    # Without a copy to scatter again the stage fails with a message that says what to check.
    other = client.scatter(value, hash=False)
    client.cancel(other)
    with pytest.raises(RuntimeError, match="cancelled its tasks 3 times.*memory limit"):
        run.map("total", _total, [other], [0])


def _georeferenced_scan(laspy, points: np.ndarray, folder: Path, return_numbers: bool = False):
    """``points`` x 10 as a georeferenced LAZ (offsets 512 km, 5300 km, micrometre grid) with
    per-point attributes to keep; returns the laspy data and the file."""
    n = len(points)
    offset = np.array([512_000.0, 5_300_000.0, 250.0])
    las = laspy.create(point_format=3, file_version="1.2")
    las.header.offsets, las.header.scales = offset, [1e-6] * 3
    las.x, las.y, las.z = (points * 10.0 + offset).T
    las.intensity = np.arange(n) % 65535
    las.classification = (np.arange(n) % 5).astype(np.uint8)
    if return_numbers:
        las.return_number = (np.arange(n) % 3 + 1).astype(np.uint8)
    las.gps_time = np.linspace(0.0, 100.0, n)
    las.red = (np.arange(n) % 65535).astype(np.uint16)
    src = folder / "scan.laz"
    las.write(str(src))
    return las, src


def test_las_file_to_file_keeps_every_attribute(client, tiled, tmp_path: Path) -> None:
    laspy = pytest.importorskip("laspy")
    pytest.importorskip("lazrs")
    las, src = _georeferenced_scan(laspy, TORUS.points, tmp_path)
    out = tmp_path / "geo.laz"
    info = lbd.estimate_geometry_file(src, out, client=client, tile_points=TILE, chunk_points=60_000)
    assert info["n_tiles"] >= 8 and info["n_points"] == N and info["orientation_conflicts"] == 0
    back = laspy.read(str(out))
    for name in las.point_format.dimension_names:
        np.testing.assert_array_equal(np.asarray(back[name]), np.asarray(las[name]), err_msg=name)
    normals = np.column_stack([back.nx, back.ny, back.nz])
    assert np.all(np.einsum("ij,ij->i", normals, TORUS.normals) > 0)
    # The geometry of the 10x scaled torus is H / 10. The scan's micrometre grid is noise of the
    # curvature; the single-process call on the same coordinates sets the accuracy to reach.
    h = np.asarray(back["H"], dtype=np.float64) * 10.0
    one = lb.estimate_geometry(lb.io.read_points(src)[0], n_threads=2)
    h1 = np.asarray(one.mean_curvature) * 10.0
    assert np.abs(h - TORUS.mean_curvature).mean() <= 1.05 * np.abs(h1 - TORUS.mean_curvature).mean()
    assert {"K", "k1", "k2", "quality"} <= set(back.point_format.extra_dimension_names)
    assert not list(tmp_path.glob(".geo.laz*"))  # the scratch folder and temporary file are gone
    # A folder: one LAZ per chunk, written by the workers; together they are the single file.
    lbd.estimate_geometry_file(src, tmp_path / "tiles", client=client, tile_points=TILE, chunk_points=60_000)
    parts = sorted((tmp_path / "tiles").glob("scan_*.laz"))
    assert [p.name for p in parts] == [f"scan_{c:06d}.laz" for c in range(4)]
    joined = [laspy.read(str(p)) for p in parts]
    for name in back.point_format.dimension_names:
        np.testing.assert_array_equal(np.concatenate([np.asarray(j[name]) for j in joined]), np.asarray(back[name]))


def test_truncated_laz_names_the_file_and_the_chunk(client, tmp_path: Path) -> None:
    pts = TORUS.points[:120_000]
    src = lb.io.write_points(tmp_path / "cut.laz", pts)
    raw = src.read_bytes()
    src.write_bytes(raw[: int(len(raw) * 0.6)])
    with pytest.raises(ValueError, match=r"cut\.laz: chunk \d+ \(points \d+\.\.\d+\): not readable"):
        lbd.estimate_geometry_file(src, tmp_path / "o.laz", client=client, tile_points=TILE, chunk_points=20_000)
    assert not (tmp_path / "o.laz").exists()


def test_too_few_points_per_tile_is_a_clear_error(client) -> None:
    with pytest.raises(ValueError, match="tile_points: must be at least 2000"):
        lbd.estimate_geometry(TORUS.points[:5000], client=client, tile_points=100)
    # 5000 points cut into tiles of at most 2000: leaves of ~1250 points.
    with pytest.raises(ValueError, match=r"tile_points: tile \d+ \(box .*\) holds \d+ points, fewer than the 2000"):
        lbd.estimate_geometry(lb.shapes.sphere(5000).points, client=client, tile_points=2000)


def test_bad_options_name_the_argument(client) -> None:
    with pytest.raises(TypeError, match="unexpected option"):
        lbd.estimate_geometry(TORUS.points[:5000], client=client, no_such_option=1)
    with pytest.raises(ValueError, match="orient: expected"):
        lbd.estimate_geometry(TORUS.points[:5000], client=client, orient="sideways")
    with pytest.raises(ValueError, match="points"):
        lbd.estimate_geometry(np.zeros((10, 2)), client=client)


def test_halo_width_is_the_widest_support_radius() -> None:
    # Area per point on the unit sphere is 4 pi / n: a disc of k points has radius sqrt(4 k / n).
    s = lb.shapes.sphere(100_000)
    r = lbd.halo_width(s.points, len(s.points), support=664, factor=1.0)
    assert 0.9 * np.sqrt(4 * 664 / 100_000) < r < 1.3 * np.sqrt(4 * 664 / 100_000)
    # From a 1 % sample (the 7th neighbour stands for the 664th) the 90th percentile is wider, never
    # narrower: the fluctuations of a few neighbours' distance err on the side of a wider halo.
    sub = s.points[lbd._sample_mask(0, len(s.points), 100)]
    assert 0.97 < lbd.halo_width(sub, len(s.points), support=664, factor=1.0) / r < 1.3


def test_cli_streams_a_laz_on_local_workers(tmp_path: Path, capsys) -> None:
    pytest.importorskip("lazrs")
    from lbspline_rs.cli import main

    s = lb.shapes.sphere(30_000)
    src = lb.io.write_points(tmp_path / "in.laz", s.points, intensity=np.arange(30_000) % 100)
    code = main(
        [
            "geometry",
            str(src),
            "-o",
            str(tmp_path / "out.laz"),
            "--workers",
            "2",
            "--tile-points",
            "5000",
            "--chunk-points",
            "10000",
            "--no-progress",
        ]
    )
    assert code == 0
    assert "30000 points in" in capsys.readouterr().out
    pts, fields = lb.io.read_points(tmp_path / "out.laz")
    np.testing.assert_array_equal(fields["intensity"], np.arange(30_000) % 100)
    assert np.all(np.einsum("ij,ij->i", fields["normals"], s.normals) > 0.99)
    np.testing.assert_allclose(fields["H"], 1.0, atol=1e-3)
    # --workers and --scheduler are one choice.
    assert main(["geometry", str(src), "-o", str(tmp_path / "o.laz"), "--workers", "2", "--scheduler", "x"]) == 2


def test_npy_to_laz_and_npz_outputs(client, tmp_path: Path) -> None:
    pytest.importorskip("lazrs")
    s = lb.shapes.sphere(30_000, 2.0)
    np.save(tmp_path / "in.npy", s.points)
    info = lbd.estimate_geometry_file(tmp_path / "in.npy", tmp_path / "o.laz", client=client, tile_points=5000)
    assert info["n_tiles"] >= 4
    pts, fields = lb.io.read_points(tmp_path / "o.laz")
    np.testing.assert_allclose(pts, s.points, atol=1e-8)  # the header's scale keeps 1e-9 of the extent
    assert np.all(np.einsum("ij,ij->i", fields["normals"], s.normals) > 0.99)
    np.testing.assert_allclose(fields["H"], 0.5, atol=1e-3)
    lbd.estimate_geometry_file(tmp_path / "in.npy", tmp_path / "o.npz", client=client, tile_points=5000)
    pts2, fields2 = lb.io.read_points(tmp_path / "o.npz")
    np.testing.assert_array_equal(pts2, s.points)
    np.testing.assert_allclose(fields2["normals"], fields["normals"], atol=1e-6)


def test_a_cloud_smaller_than_a_tile_is_one_fit(client) -> None:
    s = lb.shapes.sphere(1500)
    geo = lbd.estimate_geometry(s.points, client=client)
    # One tile is the single call on the cloud moved to its bounds' centre: equal to the rounding.
    one = lb.estimate_geometry(s.points - 0.5 * (s.points.min(axis=0) + s.points.max(axis=0)), n_threads=1)
    np.testing.assert_array_equal(geo.normals, one.normals)
    np.testing.assert_array_equal(geo.mean_curvature, one.mean_curvature)
    # Inward: the single call's outward normals, turned.
    inward = lbd.estimate_geometry(s.points, client=client, orient="inward")
    np.testing.assert_array_equal(inward.normals, -one.normals)
    # A dask array with an empty block.
    arr = da.concatenate(
        [
            da.from_array(s.points[:700], chunks=(700, 3)),
            da.zeros((0, 3)),
            da.from_array(s.points[700:], chunks=(800, 3)),
        ]
    )
    lazy = lbd.estimate_geometry(arr, client=client)
    np.testing.assert_array_equal(lazy.normals.compute(), one.normals)


@pytest.mark.parametrize("ext", [".zarr", ".parquet"])
def test_file_form_writes_zarr_and_parquet_stores(client, tmp_path: Path, ext: str) -> None:
    """Issue 20, item 4: a column store instead of LAS, written chunk by chunk by the workers; read
    back with zarr / pyarrow, it holds the file's coordinates, every attribute and the geometry of
    the in-memory call, exactly."""
    laspy = pytest.importorskip("laspy")
    pytest.importorskip("lazrs")
    zarr = pytest.importorskip("zarr")
    pq = pytest.importorskip("pyarrow.parquet")
    n, tile = 80_000, 10_000  # 8 tiles
    torus = lb.shapes.torus(n, 1.0, 0.4)
    las, src = _georeferenced_scan(laspy, torus.points, tmp_path, return_numbers=True)
    out = tmp_path / f"geo{ext}"
    info = lbd.estimate_geometry_file(src, out, client=client, tile_points=tile, chunk_points=25_000)
    assert info["n_tiles"] >= 8 and info["n_chunks"] == 4 and info["output"] == str(out)
    if ext == ".zarr":
        group = zarr.open_group(str(out), mode="r")
        back = {k: group[k][:] for k in group.array_keys()}
        assert group["x"].chunks == (25_000,)
    else:
        assert sorted(p.name for p in out.iterdir()) == [f"part-{c:06d}.parquet" for c in range(4)]
        table = pq.read_table(str(out))
        back = {k: table.column(k).to_numpy() for k in table.column_names}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging or scratch left
    whole = laspy.read(str(src))
    # The coordinates as the file gives them (scales and offsets applied, not de-meaned), float64.
    assert back["x"].dtype == np.float64
    np.testing.assert_array_equal(
        np.column_stack([back["x"], back["y"], back["z"]]), np.column_stack([whole.x, whole.y, whole.z])
    )
    for name in whole.point_format.dimension_names:
        if name not in ("X", "Y", "Z"):
            np.testing.assert_array_equal(back[name], np.asarray(whole[name]), err_msg=name)
    # The geometry: the in-memory Dask call on the same coordinates (independent of the chunking),
    # to float32 as in the LAS output.
    ref = lbd.estimate_geometry(lb.io.read_points(src)[0], client=client, tile_points=tile)
    expect = lb.io.geometry_values(
        ref.normals, ref.mean_curvature, ref.gaussian_curvature, ref.principal_curvatures, ref.quality.confidence
    )
    for name in lbd.LAS_FIELDS:
        assert back[name].dtype == np.float32, name
        np.testing.assert_array_equal(back[name], expect[name], err_msg=name)
    assert np.all(np.einsum("ij,ij->i", np.column_stack([back["nx"], back["ny"], back["nz"]]), torus.normals) > 0)


def test_file_form_bad_store_outputs_fail_before_the_fit(client, tmp_path: Path) -> None:
    s = lb.shapes.sphere(5000)
    np.save(tmp_path / "in.npy", s.points)
    with pytest.raises(
        ValueError,
        match=r"output: unknown file extension '\.arrow' for .*o\.arrow'; expected one of .*\.zarr, \.parquet",
    ):
        lbd.estimate_geometry_file(tmp_path / "in.npy", tmp_path / "o.arrow", client=client)
    (tmp_path / "keep.zarr").mkdir()
    (tmp_path / "keep.zarr" / "data.csv").write_text("1,2,3")
    with pytest.raises(FileExistsError, match=r"output: .*keep\.zarr' is a folder that is not a Zarr store"):
        lbd.estimate_geometry_file(tmp_path / "in.npy", tmp_path / "keep.zarr", client=client)
    assert (tmp_path / "keep.zarr" / "data.csv").read_text() == "1,2,3"
    # A .npy input has no attributes: the coordinates and the geometry.
    info = lbd.estimate_geometry_file(tmp_path / "in.npy", tmp_path / "o.parquet", client=client, chunk_points=2000)
    assert info["n_chunks"] == 3
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(str(tmp_path / "o.parquet"))
    assert table.column_names == ["x", "y", "z", *lbd.LAS_FIELDS]
    np.testing.assert_array_equal(np.column_stack([table.column(c).to_numpy() for c in "xyz"]), s.points)


def test_routing_reaches_exactly_the_grown_boxes() -> None:
    """The scatter's routing against brute force: a point goes to every tile whose box grown by the
    halo holds it (lo - h <= x < hi + h on every axis), sorted by tile and then point, and its own
    tile is the one the splits alone give (Tiling.tile_of)."""
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1.0, 1.0, (20_000, 3)) * [3.0, 2.0, 1.0]
    tiling = lbd.plan_tiles(pts, 400_000, pts.min(axis=0), pts.max(axis=0), tile_points=25_000, halo=0.15)
    assert tiling.n_tiles == 16
    pid, tile, own = lbd._route(tiling, pts)
    lo, hi = tiling.boxes[:, 0] - tiling.halo, tiling.boxes[:, 1] + tiling.halo
    inside = np.all((pts[:, None, :] >= lo[None]) & (pts[:, None, :] < hi[None]), axis=2)  # (N, T)
    t_ref, p_ref = np.nonzero(inside.T)  # sorted by tile, then point
    np.testing.assert_array_equal(tile, t_ref)
    np.testing.assert_array_equal(pid, p_ref)
    np.testing.assert_array_equal(own, tiling.tile_of(pts))
    assert 0.1 < len(pid) / len(pts) - 1.0 < 1.0  # the halo holds a real share of the points


def test_store_chunks_written_by_worker_processes(client, tmp_path: Path) -> None:
    """The store's writer travels to worker processes (pickled) and their chunks make the store
    the threads cluster writes."""
    pytest.importorskip("lazrs")
    zarr = pytest.importorskip("zarr")
    s = lb.shapes.ellipsoid(24_000, 1.5, 1.0, 0.7)
    src = lb.io.write_points(
        tmp_path / "e.laz", s.points + [512_000.0, 5_300_000.0, 0.0], intensity=np.arange(24_000) % 9
    )
    opts = {"tile_points": 6_000, "chunk_points": 7_000}
    lbd.estimate_geometry_file(src, tmp_path / "threads.zarr", client=client, **opts)
    lbd.estimate_geometry_file(src, tmp_path / "procs.zarr", workers=2, processes=True, **opts)
    a = zarr.open_group(str(tmp_path / "threads.zarr"), mode="r")
    b = zarr.open_group(str(tmp_path / "procs.zarr"), mode="r")
    assert sorted(a.array_keys()) == sorted(b.array_keys())
    for k in a.array_keys():
        np.testing.assert_array_equal(a[k][:], b[k][:], err_msg=k)
    np.testing.assert_array_equal(b["intensity"][:], np.arange(24_000) % 9)


@pytest.mark.parametrize("noise", [0.05, 0.2])
def test_a_hollow_ball_cut_into_tiles_points_into_its_cavity(client, noise: float) -> None:
    # A shell (a sphere with a spherical cavity), noise of 5 % and 20 % of the spacing: its signs
    # are redone point by point. Each tile's rays are cast among the whole cloud's discs: among
    # its own they leak at the tile's cuts, and the tiles oriented only consistently left the
    # cavity's wall to its own signed volume: the whole wall (26 % of the normals) inward.
    from test_orientation import hollow_ball

    pts, exact = hollow_ball(12_000, 0.6, (1.0, 1.0, 1.0), 1)
    h = np.sqrt(4 * np.pi / 12_000)
    pts = pts + np.random.default_rng(2).normal(scale=noise * h, size=pts.shape)
    single = lb.estimate_geometry(pts)
    assert np.all(np.einsum("ij,ij->i", single.normals, exact) > 0)
    tiled = lbd.estimate_geometry(pts, client=client, tile_points=len(pts) // 8)
    assert len(_tiling_of(pts, len(pts) // 8).boxes) >= 8
    assert np.all(np.einsum("ij,ij->i", tiled.normals, exact) > 0)
    inward = lbd.estimate_geometry(pts, client=client, tile_points=len(pts) // 8, orient="inward")
    assert np.all(np.einsum("ij,ij->i", inward.normals, exact) < 0)
    if noise == 0.2:  # the second fits and the gathered cloud do not depend on the workers
        with (
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as one,
            distributed.Client(one) as c1,
        ):
            alone = lbd.estimate_geometry(pts, client=c1, tile_points=len(pts) // 8)
        assert np.array_equal(alone.normals, tiled.normals, equal_nan=True)


def test_a_clean_hollow_ball_cut_into_tiles_points_into_its_cavity(client) -> None:
    # Clean, the tiles keep their patch signs, and a tile holding only a piece of the cavity's
    # wall gave it the wall's own side (26 % inward). The tile graph's components are tested for
    # lying inside each other over the gathered cloud, as the single call's are.
    from test_orientation import hollow_ball

    pts, exact = hollow_ball(12_000, 0.6, (1.0, 1.0, 1.0), 1)
    tiled = lbd.estimate_geometry(pts, client=client, tile_points=len(pts) // 8)
    assert np.all(np.einsum("ij,ij->i", tiled.normals, exact) > 0)


def _tiling_of(points: np.ndarray, tile_points: int) -> lbd.Tiling:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    return lbd.plan_tiles(points - centre, len(points), lo - centre, hi - centre, tile_points=tile_points, halo=0.0)
