"""Speed of two builds of the package, alternated in one run (the refactor guard of issue 17).

Usage: ``python benchmarks/bench_builds.py OLD_DIR NEW_DIR [--rounds 3]``

``OLD_DIR`` and ``NEW_DIR`` each hold an importable ``lbspline_rs`` package (for example an unpacked
release wheel). Every measurement runs in a fresh subprocess with that directory first on the path,
and the builds alternate (old, new, old, new, ...), since this machine's speed drifts within minutes.
Measured per round:

- ``estimate_geometry`` on the built-in sphere of 10^6 points (best of 2 calls);
- one in-place Evolver step on the sphere at N = 4890 and 10^5 (``bench_evolver.py``'s settings:
  ``dt = 1e-3 * min(1, 4890 / N)``, no substeps; best of 3 rounds of 5 steps after a warm-up step).

Prints each build's best and median over the rounds and the ratio new / old of the bests, and writes
them with the date and machine to ``benchmarks/results/bench_builds.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, record  # noqa: E402

CHILD = r"""
import json, sys, time
import numpy as np
import lbspline_rs as lb
out = {"module": lb.__file__}
pts = lb.shapes.sphere(1_000_000).points
best = float("inf")
for _ in range(2):
    t = time.perf_counter()
    lb.estimate_geometry(pts)
    best = min(best, time.perf_counter() - t)
out["geometry_1e6_s"] = best
for n in (4890, 100_000):
    ev = lb.Evolver(lb.shapes.sphere(n).points, dt=1e-3 * min(1.0, 4890 / n), stability=0)
    ev.step()
    steps = []
    for _ in range(3):
        t = time.perf_counter()
        ev.step(5)
        steps.append((time.perf_counter() - t) / 5)
    out[f"step_{n}_s"] = min(steps)
print(json.dumps(out))
"""

KEYS = ("geometry_1e6_s", "step_4890_s", "step_100000_s")


def measure(path: Path) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(path))
    done = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    row = json.loads(done.stdout.strip().splitlines()[-1])
    if not str(row["module"]).startswith(str(path)):
        raise SystemExit(f"{path}: imported {row['module']} instead of the build under test")
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    runs: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    for r in range(args.rounds):
        for name in ("old", "new") if r % 2 == 0 else ("new", "old"):
            row = measure(getattr(args, name).resolve())
            runs[name].append(row)
            print(f"round {r + 1} {name}: " + ", ".join(f"{k} {row[k]:.4f}" for k in KEYS), flush=True)
    summary = {}
    print(f"\n# Two builds alternated — {machine()}\n")
    print("| measurement | old best (median) | new best (median) | new / old (best) |")
    print("|---|---|---|---|")
    for k in KEYS:
        old = [row[k] for row in runs["old"]]
        new = [row[k] for row in runs["new"]]
        summary[k] = {
            "old_best": min(old),
            "old_median": statistics.median(old),
            "new_best": min(new),
            "new_median": statistics.median(new),
            "ratio_best": min(new) / min(old),
        }
        s = summary[k]
        print(
            f"| {k} | {s['old_best']:.4f} ({s['old_median']:.4f}) | {s['new_best']:.4f} ({s['new_median']:.4f}) "
            f"| {s['ratio_best']:.3f} |"
        )
    path = record("bench_builds", {"old": str(args.old), "new": str(args.new), "runs": runs, "summary": summary})
    print(f"recorded in {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
