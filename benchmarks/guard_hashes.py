"""Bit-identity guard of the refactor (issue 17): hashes of the library's numbers.

``python benchmarks/guard_hashes.py --write FILE`` records the SHA-256 of every float array below;
``python benchmarks/guard_hashes.py --check FILE`` recomputes them and exits 1 on any difference
(listing which). A move or merge of code must leave every hash unchanged:

- ``estimate_geometry`` normals, H, K (and principal curvatures, quality) on the built-in sphere,
  ellipsoid and torus;
- 50 Evolver steps with ``euler``, ``ssprk3`` and ``semi-implicit`` (points, normals, H, stats);
- ``surface_operators`` matrices (Laplacian, gradient) and area weights, for a cloud ("point" and
  "patch") and for an Evolver's state;
- a save/load round trip of an Evolver, then 5 more steps.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

import lbspline_rs as lb
import numpy as np

_QUALITY_FIELDS = sorted(
    ["patch_index", "condition_number", "residual", "least_squares", "swept", "refinements", "ok", "pointwise"]
)


def _h(*arrays: object) -> str:
    m = hashlib.sha256()
    for a in arrays:
        arr = np.ascontiguousarray(np.asarray(a))
        m.update(str(arr.dtype).encode())
        m.update(str(arr.shape).encode())
        m.update(arr.tobytes())
    return m.hexdigest()[:24]


def _csr(a: object) -> str:
    a = a.tocsr()  # type: ignore[attr-defined]
    a.sort_indices()
    return _h(a.indptr.astype(np.int64), a.indices.astype(np.int64), a.data)


def _ops(ops: lb.SurfaceOperators) -> dict[str, str]:
    return {
        "laplacian": _csr(ops.laplacian),
        "gradient": _h(*[_csr(g) for g in ops.gradient]),
        "area": _h(ops.area),
    }


def _evolver_state(ev: lb.Evolver) -> dict[str, str]:
    stats = ev.stats
    return {
        "points": _h(ev.points),
        "normals": _h(ev.normals),
        "mean_curvature": _h(ev.mean_curvature),
        "time": repr(ev.time),
        "n_points": str(ev.n_points),
        "stats": _h(np.array([float(stats[k]) for k in sorted(stats)])),
    }


def compute() -> dict[str, object]:
    out: dict[str, object] = {}
    clouds = {
        "sphere": lb.shapes.sphere(2000).points,
        "ellipsoid": lb.shapes.ellipsoid(2000, 2.0, 1.0, 1.5).points,
        "torus": lb.shapes.torus(3000, 1.0, 0.3).points,
    }
    for name, pts in clouds.items():
        g = lb.estimate_geometry(pts)
        q = g.quality
        out[f"geometry/{name}"] = {
            "normals": _h(g.normals),
            "H": _h(g.mean_curvature),
            "K": _h(g.gaussian_curvature),
            "principal": _h(g.principal_curvatures, g.principal_directions),
            # The quality fields of the reference (issue 18 added noise and support after it).
            "quality": _h(*[np.asarray(getattr(q, f)) for f in _QUALITY_FIELDS]),
        }
    sphere = lb.shapes.sphere(1200).points
    # 40 semi-implicit steps of 5e-3 end at t = 0.2, before the sphere's extinction at 0.25 (where
    # 50 steps ended with 11 points flung off the surface until the Evolver refused so few points).
    for integrator, dt, steps in (("euler", 1e-3, 50), ("ssprk3", 1e-3, 50), ("semi-implicit", 5e-3, 40)):
        ev = lb.Evolver(sphere, dt=dt, integrator=integrator)
        ev.step(steps)
        out[f"evolver/{integrator}"] = _evolver_state(ev)
    ell = clouds["ellipsoid"]
    for evaluate in ("point", "patch"):
        out[f"operators/cloud/{evaluate}"] = _ops(lb.surface_operators(ell, evaluate=evaluate))
    ev = lb.Evolver(ell, dt=1e-3)
    ev.step(5)
    out["operators/evolver"] = _ops(lb.surface_operators(ev))
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "state.npz"
        ev.save(path)
        back = lb.Evolver.load(path)
        back.step(5)
        out["checkpoint/loaded+5"] = _evolver_state(back)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--check", type=Path)
    args = ap.parse_args()
    now = compute()
    if args.write:
        args.write.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"wrote {len(now)} groups to {args.write}")
        return 0
    ref = json.loads(args.check.read_text())
    bad = []
    for group in sorted(set(ref) | set(now)):
        a, b = ref.get(group, {}), now.get(group, {})
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                bad.append(f"{group}:{key}")
    if bad:
        print("hashes differ:", *bad, sep="\n  ")
        return 1
    print(f"all {sum(len(v) for v in ref.values())} hashes equal ({len(ref)} groups)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
