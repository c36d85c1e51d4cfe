"""Cost of one reaction–diffusion step (``lb.fields.ReactionDiffusion``, IMEX SBDF2) with the implicit
diffusion solved in Rust (``_core.shifted_solve``: Jacobi-preconditioned BiCGSTAB, GIL released)
against the scipy solvers it replaced (SuperLU factor once for static surfaces, scipy BiCGSTAB each
step for moving ones; reproduced here), same surfaces, same run.

Cases: the tumour kinetics (γ = 30, a = 0.1, b = 0.9, D_u = 1, D_w = 10, Δt = 10⁻³) on

- a static unit sphere, N = 4890;
- a sphere moving under mean curvature flow (scale 0.01, SSP-RK3, N = 1806): the operators and the
  matrices change every step.

Prints the seconds per step, the seconds spent in the diffusion solves, and the largest difference of
the two solutions after the run.

Usage: ``python benchmarks/bench_reaction_diffusion.py [--steps 30] [--out benchmarks/results_operators.md]``
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

sys.path.insert(0, str(Path(__file__).parent))
import lbspline_rs as lb  # noqa: E402
from _common import machine, record  # noqa: E402
from lbspline_rs.fields import ReactionDiffusion  # noqa: E402

A, B, GAMMA = 0.1, 0.9, 30.0
U0, W0 = A + B, B / (A + B) ** 2


def kinetics(t: float, f: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    u, w = f["u"], f["w"]
    return {"u": GAMMA * (A - u + u * u * w), "w": GAMMA * (B - u * u * w)}


def scipy_solver(rd: ReactionDiffusion, ops: Any, alpha: float, coef: float) -> Callable[[np.ndarray], np.ndarray]:
    """The solver ReactionDiffusion used before (fields.py up to commit 2e9c99f)."""
    n, a = ops.n_points, ops.area
    total = float(a.sum())
    c = np.asarray(ops.laplacian.T @ a)
    mat = (alpha * sp.identity(n, format="csr") - coef * ops.laplacian).tocsr()
    k = coef / total
    if rd.evolver is None:
        lu = sla.splu(mat.tocsc())
        b1 = lu.solve(np.ones(n))
        denom = 1.0 + k * float(c @ b1)

        def direct(y: np.ndarray) -> np.ndarray:
            x = lu.solve(y)
            return np.asarray(x - b1 * (k * float(c @ x) / denom))

        return direct
    op = sla.LinearOperator((n, n), matvec=lambda x: mat @ x + k * float(c @ x), dtype=np.float64)
    inv_diag = 1.0 / mat.diagonal()
    pre = sla.LinearOperator((n, n), matvec=lambda x: inv_diag * x, dtype=np.float64)

    def solve(y: np.ndarray) -> np.ndarray:
        x, info = sla.bicgstab(op, y, x0=y / alpha, rtol=1e-13, atol=0.0, maxiter=5000, M=pre)
        assert info == 0
        return np.asarray(x)

    return solve


def run_case(moving: bool, n: int, steps: int, backend: str) -> tuple[float, float, np.ndarray]:
    p = lb.shapes.sphere(n).points
    rng = np.random.default_rng(1)
    init = {"u": U0 + 0.01 * rng.standard_normal(n), "w": W0}
    if moving:
        ev = lb.Evolver(p, dt=1e-3, velocity=lb.flows.MeanCurvatureFlow(0.01), integrator="ssprk3", density=None)
        rd = ReactionDiffusion(ev, {"u": 1.0, "w": 10.0}, kinetics, initial=init)
    else:
        rd = ReactionDiffusion(p, {"u": 1.0, "w": 10.0}, kinetics, dt=1e-3, initial=init)
    spent = [0.0]
    native = rd._solver
    cache: dict[tuple[float, float], Callable[[np.ndarray], np.ndarray]] = {}
    cache_of: list[Any] = [None]

    def scipy_rows(ops: Any, alpha: float, coefs: tuple[float, ...]) -> Callable[[np.ndarray], np.ndarray]:
        if cache_of[0] is not ops:
            cache.clear()
            cache_of[0] = ops
        for coef in coefs:
            if (alpha, coef) not in cache:
                cache[(alpha, coef)] = scipy_solver(rd, ops, alpha, coef)
        return lambda y: np.stack([cache[(alpha, coef)](row) for coef, row in zip(coefs, y)])

    build = native if backend == "rust" else scipy_rows

    def timed_solver(ops: Any, alpha: float, coefs: tuple[float, ...]) -> Callable[[np.ndarray], np.ndarray]:
        t0 = time.perf_counter()
        f = build(ops, alpha, coefs)
        spent[0] += time.perf_counter() - t0

        def solve(y: np.ndarray) -> np.ndarray:
            t1 = time.perf_counter()
            out = f(y)
            spent[0] += time.perf_counter() - t1
            return out

        return solve

    rd._solver = timed_solver  # type: ignore[method-assign]
    rd.step(2)  # warm-up (first step is backward Euler)
    spent[0] = 0.0
    start = time.perf_counter()
    rd.step(steps)
    return (time.perf_counter() - start) / steps, spent[0] / steps, rd.fields["u"].copy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results_operators.md")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    when = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    rows = []
    for label, moving, n in (("static sphere", False, 4890), ("sphere under MCF", True, 1806)):
        res = {b: run_case(moving, n, args.steps, b) for b in ("scipy", "rust")}
        diff = float(np.abs(res["scipy"][2] - res["rust"][2]).max())
        rows.append((label, n, res["scipy"][:2], res["rust"][:2], diff))
    load1 = os.getloadavg()[0]
    lines = [
        "",
        "## Reaction–diffusion step: Rust solves against scipy",
        "",
        f"Measured {when} on {machine()}, by `python benchmarks/bench_reaction_diffusion.py --steps {args.steps}`;"
        f" 1-minute load average {load0:.1f} before and {load1:.1f} after. Tumour kinetics, D_u = 1, D_w = 10,"
        " Δt = 10⁻³, SBDF2; seconds per step after two warm-up steps; the solve column includes building the"
        " solver (scipy: SuperLU factor once on a static surface).",
        "",
        "| surface | N | scipy s / step | scipy solves s / step | Rust s / step | Rust solves s / step |"
        " step ratio scipy / Rust | solve ratio | max |u_scipy − u_rust| |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, n, (ss, sv), (rs, rv), diff in rows:
        lines.append(
            f"| {label} | {n} | {ss:.4f} | {sv:.4f} | {rs:.4f} | {rv:.4f} | {ss / rs:.2f} | {sv / rv:.2f} |"
            f" {diff:.1e} |"
        )
    lines.append("")
    with open(args.out, "a") as fh:
        fh.write("\n".join(lines))
    record(
        "bench_reaction_diffusion",
        {
            "when": when,
            "load": [load0, load1],
            "steps": args.steps,
            "rows": [
                {
                    "surface": r[0],
                    "n": r[1],
                    "scipy_s_per_step": r[2][0],
                    "scipy_solve_s_per_step": r[2][1],
                    "rust_s_per_step": r[3][0],
                    "rust_solve_s_per_step": r[3][1],
                    "max_diff_u": r[4],
                }
                for r in rows
            ],
        },
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
