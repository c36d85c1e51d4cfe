"""Reproduce the paper's figure "l2-norm error of normals and mean curvature vs core size m_c"
(section 4) for N in {948, 1806, 2964, 3816, 4890} on the sphere, the ellipsoid (2, 1, 1.5) and the
torus (1, 0.3), and compare the fit settings (weights, degree) at the defaults.

    python examples/accuracy_study.py [--out out/accuracy]

Writes accuracy.csv (one row per shape, N, setting and core size) and accuracy.png. Errors: RMS and
max of the normal angle (radians) and of the relative error of H; K relative to H^2.
"""

from __future__ import annotations

import argparse
import csv
import pathlib

import lbspline_rs as lb
import numpy as np
from lbspline_rs import shapes

NS = (948, 1806, 2964, 3816, 4890)
CORES = (2, 4, 6, 8, 12, 16, 24)
SETTINGS = {  # name -> estimate_geometry keywords
    "default (deg 4, gaussian)": {},
    "deg 4, unweighted": {"weights": None},
    "deg 3, gaussian": {"degree": 3, "overlap": 20},
    "deg 3, unweighted": {"degree": 3, "overlap": 20, "weights": None},
    "deg 3, square + sweep": {"degree": 3, "overlap": 20, "mode": "square", "sweep_above": 0.0},
    "deg 3, square, no sweep": {"degree": 3, "overlap": 20, "mode": "square", "sweep_above": np.inf},
}


def make(name: str, n: int) -> shapes.Shape:
    if name == "sphere":
        return shapes.sphere(n)
    if name == "ellipsoid":
        return shapes.ellipsoid(n, 2.0, 1.0, 1.5)
    return shapes.torus(n, 1.0, 0.3)


def errors(s: shapes.Shape, geo: lb.Geometry) -> dict[str, float]:
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", geo.normals, s.normals), -1, 1))
    h = (geo.mean_curvature - s.mean_curvature) / np.abs(s.mean_curvature)
    k = (geo.gaussian_curvature - s.gaussian_curvature) / s.mean_curvature**2
    return {
        "normal_rms": float(np.sqrt(np.mean(ang**2))),
        "normal_max": float(ang.max()),
        "H_rms": float(np.sqrt(np.mean(h**2))),
        "H_max": float(np.abs(h).max()),
        "K_rms": float(np.sqrt(np.mean(k**2))),
        "median_kappa": float(np.median(geo.quality.condition_number)),
        "mean_core": float(len(geo) / geo.n_patches),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="out/accuracy")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in ("sphere", "ellipsoid", "torus"):
        for n in NS:
            s = make(name, n)
            for mc in CORES:  # the paper's figure: default fit, varying core size
                rows.append(
                    {
                        "shape": name,
                        "N": n,
                        "setting": "default (deg 4, gaussian)",
                        "core_size": mc,
                        **errors(s, lb.estimate_geometry(s.points, core_size=mc)),
                    }
                )
            for setting, kw in SETTINGS.items():
                if setting.startswith("default"):
                    continue
                rows.append(
                    {
                        "shape": name,
                        "N": n,
                        "setting": setting,
                        "core_size": 8,
                        **errors(s, lb.estimate_geometry(s.points, **kw)),
                    }
                )
            print(name, n, "done", flush=True)
    with open(out / "accuracy.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    for j, name in enumerate(("sphere", "ellipsoid", "torus")):
        for n in NS:
            sel = [r for r in rows if r["shape"] == name and r["N"] == n and r["setting"].startswith("default")]
            mc = [r["core_size"] for r in sel]
            axes[0, j].semilogy(mc, [r["normal_rms"] for r in sel], "o-", label=f"N={n}")
            axes[1, j].semilogy(mc, [r["H_rms"] for r in sel], "o-", label=f"N={n}")
        axes[0, j].set_title(f"{name}: normal angle RMS")
        axes[1, j].set_title(f"{name}: H relative RMS")
        axes[1, j].set_xlabel("core size $m_c$")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("lbspline_rs defaults (degree 4, Gaussian-weighted least squares, overlap 30, sigma 0.35)")
    fig.savefig(out / "accuracy.png", dpi=120)

    # Summary at N = 4890, core size 6, and convergence orders of the default.
    print(
        f"\n{'shape':10s} {'setting':28s} {'normal rms':>11s} {'normal max':>11s} {'H rms':>10s} {'H max':>10s} {'K rms':>10s}"
    )
    for r in rows:
        if r["N"] == 4890 and r["core_size"] == 8:
            print(
                f"{r['shape']:10s} {r['setting']:28s} {r['normal_rms']:11.2e} {r['normal_max']:11.2e} "
                f"{r['H_rms']:10.2e} {r['H_max']:10.2e} {r['K_rms']:10.2e}"
            )
    h = 1 / np.sqrt(np.array(NS, float))
    for name in ("sphere", "ellipsoid", "torus"):
        sel = [r for r in rows if r["shape"] == name and r["core_size"] == 8 and r["setting"].startswith("default")]
        pn = np.polyfit(np.log(h), np.log([r["normal_rms"] for r in sel]), 1)[0]
        ph = np.polyfit(np.log(h), np.log([r["H_rms"] for r in sel]), 1)[0]
        print(f"order {name:10s} normals {pn:5.2f}  H {ph:5.2f}")


if __name__ == "__main__":
    main()
