//! Bindings of the static geometry (`lbspline_rs.geometry.estimate_geometry` wraps this).

use numpy::{
    IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

use super::convert::{array, points3, vec1, vec2, view1, view2};
use super::errors::IntoPyResult;
use super::pool::{in_pool, make_pool};
use crate::geometry::{PointGeometry, Vec3};
use crate::linalg::reduce::{bounds, moments};
use crate::patch::blend::Blend;
use crate::patch::coarse::CoarseRefit;
use crate::patch::confidence::{flags, Inputs};
use crate::patch::crease::Crease;
use crate::patch::facets::{self, Facets};
use crate::patch::fit::{FitMode, FitOptions};
use crate::patch::knn::KnnTree;
use crate::patch::reorient::{RayDiscs, Reorient};
use crate::patch::{estimate, Evaluation, GeometryResult, Options, Orientation, Weighting};

fn rows3(data: Vec<f64>) -> Vec<Vec3> {
    data.par_chunks_exact(3)
        .with_min_len(4096)
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

/// An oriented cloud's `points` and `normals` as rows, or `None` unless both have shape (N, 3).
fn oriented_rows(
    points: &PyReadonlyArray2<'_, f64>,
    normals: &PyReadonlyArray2<'_, f64>,
) -> Option<(Vec<Vec3>, Vec<Vec3>)> {
    let (p, n) = (points3(points)?, points3(normals)?);
    (n.len() == p.len()).then_some((p, n))
}

/// The result as flat row-major arrays, filled in parallel without the GIL.
struct Flat {
    normals: Vec<f64>,
    mean: Vec<f64>,
    gaussian: Vec<f64>,
    k12: Vec<f64>,
    dirs: Vec<f64>,
    patch: Vec<i64>,
    kappa: Vec<f64>,
    residual: Vec<f64>,
    least_squares: Vec<bool>,
    swept: Vec<bool>,
    refinements: Vec<i64>,
    ok: Vec<bool>,
    pointwise: Vec<bool>,
    crease: Vec<bool>,
    two_sheets: Vec<bool>,
}

/// `out[i * W..(i + 1) * W] = f(&src[i])` in parallel.
fn fill<S: Sync, T: Copy + Default + Send, const W: usize>(
    src: &[S],
    f: impl Fn(&S) -> [T; W] + Sync,
) -> Vec<T> {
    let mut out = vec![T::default(); W * src.len()];
    out.par_chunks_mut(W * 4096)
        .zip(src.par_chunks(4096))
        .for_each(|(d, s)| {
            for (d, s) in d.chunks_exact_mut(W).zip(s) {
                d.copy_from_slice(&f(s));
            }
        });
    out
}

impl Flat {
    fn new(r: &GeometryResult) -> Flat {
        let (g, q) = (&r.geometry[..], &r.quality[..]);
        Flat {
            normals: fill(g, |g| g.normal),
            mean: fill(g, |g| [g.mean]),
            gaussian: fill(g, |g| [g.gaussian]),
            k12: fill(g, |g| [g.k1, g.k2]),
            dirs: fill(g, |g| {
                [g.d1[0], g.d1[1], g.d1[2], g.d2[0], g.d2[1], g.d2[2]]
            }),
            patch: fill(q, |x| [x.patch as i64]),
            kappa: fill(q, |x| [x.kappa]),
            residual: fill(q, |x| [x.residual]),
            least_squares: fill(q, |x| [x.least_squares]),
            swept: fill(q, |x| [x.swept]),
            refinements: fill(q, |x| [x.refinements as i64]),
            ok: fill(q, |x| [x.ok]),
            pointwise: fill(q, |x| [x.pointwise]),
            crease: fill(q, |x| [x.crease]),
            two_sheets: fill(q, |x| [x.two_sheets]),
        }
    }
}

/// Per-point geometry of an `(N, 3)` cloud; returns a dict of arrays (see the Python wrapper).
#[pyfunction]
#[pyo3(signature = (points, core_size, overlap, degree, n_ctrl, mode, weights, sigma, evaluate, refine_tol, max_refine, orient, viewpoint, reference, sweep_above, sweep_steps, sigma_min_tol, kappa_max, refit_above, refit_residual, refit_overlap, refit_sigma, sign_check, n_threads=None))]
#[allow(clippy::too_many_arguments)]
fn estimate_geometry<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    core_size: usize,
    overlap: usize,
    degree: usize,
    n_ctrl: usize,
    mode: &str,
    weights: &str,
    sigma: f64,
    evaluate: &str,
    refine_tol: f64,
    max_refine: usize,
    orient: &str,
    viewpoint: Option<PyReadonlyArray1<'py, f64>>,
    reference: Option<PyReadonlyArray2<'py, f64>>,
    sweep_above: Option<f64>,
    sweep_steps: usize,
    sigma_min_tol: f64,
    kappa_max: f64,
    refit_above: Option<f64>,
    refit_residual: f64,
    refit_overlap: usize,
    refit_sigma: f64,
    sign_check: Option<(usize, f64)>,
    n_threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let pool = make_pool(n_threads)?;
    let Some(pts) = points3(&points) else {
        return Err(PyValueError::new_err(format!(
            "points: expected an (N, 3) array, got {} columns",
            points.shape()[1]
        )));
    };
    let mode = match mode {
        "lsq" => FitMode::LeastSquares,
        "square" => FitMode::Square,
        "auto" => FitMode::Auto,
        other => {
            return Err(PyValueError::new_err(format!(
                "mode: expected 'lsq', 'square' or 'auto', got {other:?}"
            )))
        }
    };
    let weights = match weights {
        "gaussian" => Weighting::Gaussian { sigma },
        "uniform" => Weighting::Uniform,
        other => {
            return Err(PyValueError::new_err(format!(
                "weights: expected 'gaussian' or 'uniform', got {other:?}"
            )))
        }
    };
    let evaluation = match evaluate {
        "patch" => Evaluation::Patch,
        "point" => Evaluation::Point,
        other => {
            return Err(PyValueError::new_err(format!(
                "evaluate: expected 'patch' or 'point', got {other:?}"
            )))
        }
    };
    let orientation = match orient {
        "outward" => Orientation::Outward,
        "inward" => Orientation::Inward,
        "consistent" => Orientation::Consistent,
        "viewpoint" => {
            let v = viewpoint.map(|v| vec1(&v)).unwrap_or_default();
            if v.len() != 3 {
                return Err(PyValueError::new_err(
                    "orient: a viewpoint needs 3 coordinates",
                ));
            }
            Orientation::Viewpoint([v[0], v[1], v[2]])
        }
        "reference" => {
            let r = reference
                .ok_or_else(|| PyValueError::new_err("orient: reference normals missing"))?;
            let Some(rows) = points3(&r) else {
                return Err(PyValueError::new_err(format!(
                    "orient: reference normals must have 3 columns, got {}",
                    r.shape()[1]
                )));
            };
            Orientation::Reference(rows)
        }
        other => {
            return Err(PyValueError::new_err(format!(
                "orient: unknown orientation {other:?}"
            )))
        }
    };
    let o = Options {
        core_size,
        overlap,
        fit: FitOptions {
            degree,
            n_ctrl,
            mode,
            sweep_above: sweep_above.unwrap_or_else(|| FitOptions::default_sweep_above(mode)),
            sweep_steps,
            sigma_min_tol,
            kappa_max,
        },
        weights,
        evaluation,
        refine_tol,
        max_refine,
        orientation,
        coarse: refit_above.map(|above| CoarseRefit {
            above,
            residual: refit_residual,
            overlap: refit_overlap,
            sigma: refit_sigma,
            ..CoarseRefit::default()
        }),
        crease: Some(Crease::default()),
        sign_check,
    };
    let (res, flat) = py
        .detach(|| {
            in_pool(&pool, || {
                estimate(&pts, &o).map(|r| {
                    let f = Flat::new(&r);
                    (r, f)
                })
            })
        })
        .py_err()?;
    let n = pts.len();
    let out = PyDict::new(py);
    out.set_item("normals", array(py, flat.normals, &[n, 3])?)?;
    out.set_item("mean_curvature", array(py, flat.mean, &[n])?)?;
    out.set_item("gaussian_curvature", array(py, flat.gaussian, &[n])?)?;
    out.set_item("principal_curvatures", array(py, flat.k12, &[n, 2])?)?;
    out.set_item("principal_directions", array(py, flat.dirs, &[n, 2, 3])?)?;
    out.set_item("patch_index", array(py, flat.patch, &[n])?)?;
    out.set_item("condition_number", array(py, flat.kappa, &[n])?)?;
    out.set_item("residual", array(py, flat.residual, &[n])?)?;
    out.set_item("least_squares", array(py, flat.least_squares, &[n])?)?;
    out.set_item("swept", array(py, flat.swept, &[n])?)?;
    out.set_item("refinements", array(py, flat.refinements, &[n])?)?;
    out.set_item("ok", array(py, flat.ok, &[n])?)?;
    out.set_item("pointwise", array(py, flat.pointwise, &[n])?)?;
    out.set_item("crease", array(py, flat.crease, &[n])?)?;
    out.set_item("two_sheets", array(py, flat.two_sheets, &[n])?)?;
    // (The result's own vectors become the arrays: no copies.)
    let GeometryResult {
        one_sided,
        smoothed,
        spacing,
        component,
        sign_check,
        n_patches,
        n_components,
        ..
    } = res;
    out.set_item("one_sided", array(py, one_sided, &[n])?)?;
    let flat_smoothed: Vec<f64> = smoothed.iter().flatten().copied().collect();
    out.set_item(
        "smoothed_normals",
        array(py, flat_smoothed, &[smoothed.len(), 3])?,
    )?;
    out.set_item("spacing", array(py, spacing, &[n])?)?;
    out.set_item("component", array(py, component, &[n])?)?;
    // (disagree, mean outwardness, ray votes outward minus inward, ray votes), as check_signs.
    out.set_item(
        "sign_check",
        sign_check.map(|c| (c.disagree, c.outwardness, c.outward, c.votes)),
    )?;
    out.set_item("n_patches", n_patches)?;
    out.set_item("n_components", n_components)?;
    Ok(out)
}

/// `reorient`'s result: flips, replaced normals' mask, replacement normals, components.
type Signs<'py> = (
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyAny>,
    Bound<'py, PyArray1<u32>>,
);

/// Point-level orientation (`crate::patch::reorient`): which points to flip, which normals were
/// replaced by their PCA plane's (a fine fit gone wild), those normals, oriented (NaN rows
/// elsewhere), and every point's connected component in the neighbour graph (numbered by their
/// lowest point). `orient` is 'outward', 'inward' or 'consistent'. `rays`: the discs that the
/// rays count crossings with, `(centres, normals, radius, gap)` of shapes (M, 3), (M, 3), (M,),
/// (M,), where they are not the points' own (a tile among the whole cloud's discs: `RayDiscs`).
#[pyfunction]
#[pyo3(signature = (points, normals, noise, substitute, orient, n_threads, rays=None))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn reorient<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    normals: PyReadonlyArray2<'py, f64>,
    noise: PyReadonlyArray1<'py, f64>,
    substitute: PyReadonlyArray1<'py, bool>,
    orient: &str,
    n_threads: Option<usize>,
    rays: Option<(
        PyReadonlyArray2<'py, f64>,
        PyReadonlyArray2<'py, f64>,
        PyReadonlyArray1<'py, f64>,
        PyReadonlyArray1<'py, f64>,
    )>,
) -> PyResult<Signs<'py>> {
    let pool = make_pool(n_threads)?;
    let noise = vec1(&noise);
    let substitute: Vec<bool> = substitute.as_array().iter().copied().collect();
    let Some((pts, nrm)) = oriented_rows(&points, &normals)
        .filter(|(p, _)| noise.len() == p.len() && substitute.len() == p.len())
    else {
        return Err(PyValueError::new_err(
            "reorient: expected points and normals of shape (N, 3), noise and substitute of shape (N,)",
        ));
    };
    let outward = match orient {
        "outward" => Some(true),
        "inward" => Some(false),
        "consistent" => None,
        other => {
            return Err(PyValueError::new_err(format!(
                "orient: expected 'outward', 'inward' or 'consistent', got {other:?}"
            )))
        }
    };
    let discs = match &rays {
        None => None,
        Some((c, n, r, g)) => {
            let (radius, gap) = (vec1(r), vec1(g));
            match oriented_rows(c, n)
                .filter(|(c, _)| radius.len() == c.len() && gap.len() == c.len())
            {
                Some((c, n)) if !c.is_empty() => Some((c, n, radius, gap)),
                _ => {
                    return Err(PyValueError::new_err(
                        "rays: expected (centres, normals, radius, gap) of shapes (M, 3), (M, 3), (M,), (M,) with M > 0",
                    ))
                }
            }
        }
    };
    let signs = py.detach(|| {
        in_pool(&pool, || {
            let discs = discs.as_ref().map(|(c, n, r, g)| RayDiscs {
                centres: c,
                normals: n,
                radius: r,
                gap: g,
            });
            crate::patch::reorient::reorient(
                &pts,
                &nrm,
                &noise,
                &substitute,
                outward,
                &Reorient::default(),
                discs.as_ref(),
            )
        })
    });
    let replaced: Vec<bool> = signs.replaced.iter().map(|r| r.is_some()).collect();
    let normals: Vec<f64> = signs
        .replaced
        .iter()
        .flat_map(|r| r.unwrap_or([f64::NAN; 3]))
        .collect();
    let n = pts.len();
    Ok((
        signs.flip.into_pyarray(py),
        replaced.into_pyarray(py),
        array(py, normals, &[n, 3])?,
        signs.component.into_pyarray(py),
    ))
}

/// `crate::patch::vote::vote`: which points the sign vote of their own sheet's neighbours turns
/// (a noisy cloud's isolated sign errors; docs/architecture.md, Orientation, step 4).
#[pyfunction]
#[pyo3(signature = (points, normals, n_threads))]
fn vote_signs<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    normals: PyReadonlyArray2<'py, f64>,
    n_threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<bool>>> {
    let pool = make_pool(n_threads)?;
    let Some((pts, nrm)) = oriented_rows(&points, &normals) else {
        return Err(PyValueError::new_err(
            "vote_signs: expected points and normals of the same shape (N, 3)",
        ));
    };
    let turned = py.detach(|| {
        in_pool(&pool, || {
            crate::patch::vote::vote(&pts, &nrm, &crate::patch::vote::SignVote::default())
        })
    });
    Ok(turned.into_pyarray(py))
}

/// `crate::patch::reorient::check_signs`: (disagree, mean outwardness, ray votes outward minus
/// inward, ray votes) at about `sample` points,
/// with `spacing` each point's nearest-neighbour distance.
#[pyfunction]
#[pyo3(signature = (points, normals, spacing, sample, n_threads))]
fn check_signs<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    normals: PyReadonlyArray2<'py, f64>,
    spacing: PyReadonlyArray1<'py, f64>,
    sample: usize,
    n_threads: Option<usize>,
) -> PyResult<(bool, f64, i64, u64)> {
    let pool = make_pool(n_threads)?;
    let spacing = vec1(&spacing);
    let Some((pts, nrm)) =
        oriented_rows(&points, &normals).filter(|(p, _)| spacing.len() == p.len())
    else {
        return Err(PyValueError::new_err(
            "check_signs: expected points and normals of shape (N, 3) and spacing of shape (N,)",
        ));
    };
    let c = py.detach(|| {
        in_pool(&pool, || {
            crate::patch::reorient::check_signs(&pts, &nrm, &spacing, sample)
        })
    });
    Ok((c.disagree, c.outwardness, c.outward, c.votes))
}

/// `crate::patch::winding::winding_many`: the generalized winding number of the oriented points
/// (`normals`, `area` per point) at each row of `queries`, skipping points closer than `skip`
/// to it (the scale-out's outward test, tile by tile: docs/architecture.md, Scale-out).
#[pyfunction]
#[pyo3(signature = (points, normals, area, queries, skip, n_threads))]
fn winding_numbers<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    normals: PyReadonlyArray2<'py, f64>,
    area: PyReadonlyArray1<'py, f64>,
    queries: PyReadonlyArray2<'py, f64>,
    skip: PyReadonlyArray1<'py, f64>,
    n_threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pool = make_pool(n_threads)?;
    let (q, qc) = vec2(&queries);
    let (area, skip) = (vec1(&area), vec1(&skip));
    let Some((pts, nrm)) = oriented_rows(&points, &normals).filter(|(p, _)| area.len() == p.len())
    else {
        return Err(PyValueError::new_err(
            "winding_numbers: expected points and normals of shape (N, 3) and area of shape (N,)",
        ));
    };
    if qc != 3 || skip.len() * 3 != q.len() {
        return Err(PyValueError::new_err(
            "winding_numbers: expected queries of shape (Q, 3) and skip of shape (Q,)",
        ));
    }
    let qs: Vec<(Vec3, f64)> = rows3(q)
        .into_iter()
        .zip(skip.iter().map(|s| s * s))
        .collect();
    let w = py.detach(|| {
        in_pool(&pool, || {
            crate::patch::winding::winding_many(&pts, &nrm, &area, &qs)
        })
    });
    Ok(w.into_pyarray(py))
}

/// The distance from every point to its `k`-th nearest other point (the areas of the winding
/// number as the core's point signs take them, `pi r6^2 / 7`: `geometry._nested_flips`).
#[pyfunction]
#[pyo3(signature = (points, k, n_threads))]
fn neighbour_distances<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    k: usize,
    n_threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pool = make_pool(n_threads)?;
    let Some(pts) = points3(&points).filter(|_| k > 0) else {
        return Err(PyValueError::new_err(
            "neighbour_distances: expected points of shape (N, 3) and k >= 1",
        ));
    };
    let d = py.detach(|| {
        in_pool(&pool, || {
            let tree = KnnTree::new(&pts);
            (0..pts.len())
                .into_par_iter()
                .with_min_len(1024)
                .map_init(
                    || (Vec::new(), Vec::new()),
                    |(best, out), i| {
                        tree.nearest_into(&pts[i], k + 1, best, out);
                        // (`best` holds the point itself first, at distance 0, where it is unique.)
                        best.get(k.min(best.len().saturating_sub(1)))
                            .map_or(0.0, |b| b.0.sqrt())
                    },
                )
                .collect::<Vec<f64>>()
        })
    });
    Ok(d.into_pyarray(py))
}

/// `blend_geometry`'s result: normals, H, K, principal curvatures and directions (the given
/// values where a point is not blended).
type Blended<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
);

/// The flat per-point geometry arguments of `blend_geometry` and `facet_geometry`: points,
/// normals, H, K, principal curvatures and directions, and the number of points `n`.
type GeometryArgs = (
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
    usize,
);

type Rows<'a, 'py> = (
    &'a PyReadonlyArray2<'py, f64>,
    &'a PyReadonlyArray2<'py, f64>,
    &'a PyReadonlyArray1<'py, f64>,
    &'a PyReadonlyArray1<'py, f64>,
);

/// `(points, normals, mean_curvature, gaussian_curvature)`, then the principal curvatures and
/// directions, as flat arrays; `None` when their shapes disagree.
fn geometry_args(
    (points, normals, mean_curvature, gaussian_curvature): Rows<'_, '_>,
    principal_curvatures: &PyReadonlyArray2<'_, f64>,
    principal_directions: &PyReadonlyArray3<'_, f64>,
) -> Option<GeometryArgs> {
    let (p, pc) = vec2(points);
    let (nv, nc) = vec2(normals);
    let (hv, gv) = (vec1(mean_curvature), vec1(gaussian_curvature));
    let (kv, kc) = vec2(principal_curvatures);
    let dv: Vec<f64> = principal_directions.as_array().iter().copied().collect();
    let dirs_shape = principal_directions.as_array().shape().to_vec();
    let n = p.len() / 3;
    let ok = pc == 3
        && nc == 3
        && kc == 2
        && nv.len() == p.len()
        && hv.len() == n
        && gv.len() == n
        && kv.len() == 2 * n
        && dirs_shape == [n, 2, 3];
    ok.then_some((p, nv, hv, gv, kv, dv, n))
}

/// `crate::patch::blend::blend`: every wide-scale point's geometry (`core[i]` > 0: its scale's core
/// size; 0 at the fine scale) as the mean of its nearest wide-scale neighbours' first-order
/// predictions.
#[pyfunction]
#[pyo3(signature = (points, normals, mean_curvature, gaussian_curvature, principal_curvatures, principal_directions, core, n_threads))]
#[allow(clippy::too_many_arguments)]
fn blend_geometry<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    normals: PyReadonlyArray2<'py, f64>,
    mean_curvature: PyReadonlyArray1<'py, f64>,
    gaussian_curvature: PyReadonlyArray1<'py, f64>,
    principal_curvatures: PyReadonlyArray2<'py, f64>,
    principal_directions: PyReadonlyArray3<'py, f64>,
    core: PyReadonlyArray1<'py, u32>,
    n_threads: Option<usize>,
) -> PyResult<Blended<'py>> {
    let pool = make_pool(n_threads)?;
    let core: Vec<u32> = core.as_array().iter().copied().collect();
    let args = (&points, &normals, &mean_curvature, &gaussian_curvature);
    let Some((p, nv, hv, gv, kv, dv, n)) =
        geometry_args(args, &principal_curvatures, &principal_directions)
            .filter(|a| core.len() == a.6)
    else {
        return Err(PyValueError::new_err(
            "blend_geometry: expected points and normals of shape (N, 3), mean and Gaussian \
             curvature (N,), principal curvatures (N, 2), principal directions (N, 2, 3) and core (N,)",
        ));
    };
    let pts = rows3(p);
    let out = py.detach(|| {
        in_pool(&pool, || {
            let geometry = geometry_rows(&nv, &hv, &gv, &kv, &dv);
            let blended = crate::patch::blend::blend(&pts, &geometry, &core, &Blend::default());
            let out: Vec<PointGeometry> = blended
                .par_iter()
                .zip(&geometry)
                .map(|(g, own)| g.unwrap_or(*own))
                .collect();
            flat_geometry(&out)
        })
    });
    geometry_arrays(py, out, n)
}

/// Per-point geometry from flat arrays: normals (3 per point), H, K, principal curvatures (2)
/// and directions (6).
fn geometry_rows(nv: &[f64], hv: &[f64], gv: &[f64], kv: &[f64], dv: &[f64]) -> Vec<PointGeometry> {
    (0..hv.len())
        .into_par_iter()
        .with_min_len(4096)
        .map(|i| PointGeometry {
            normal: [nv[3 * i], nv[3 * i + 1], nv[3 * i + 2]],
            mean: hv[i],
            gaussian: gv[i],
            k1: kv[2 * i],
            k2: kv[2 * i + 1],
            d1: [dv[6 * i], dv[6 * i + 1], dv[6 * i + 2]],
            d2: [dv[6 * i + 3], dv[6 * i + 4], dv[6 * i + 5]],
        })
        .collect()
}

type FlatGeometry = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

fn flat_geometry(out: &[PointGeometry]) -> FlatGeometry {
    (
        fill(out, |g| g.normal),
        fill(out, |g| [g.mean]),
        fill(out, |g| [g.gaussian]),
        fill(out, |g| [g.k1, g.k2]),
        fill(out, |g| {
            [g.d1[0], g.d1[1], g.d1[2], g.d2[0], g.d2[1], g.d2[2]]
        }),
    )
}

fn geometry_arrays<'py>(py: Python<'py>, f: FlatGeometry, n: usize) -> PyResult<Blended<'py>> {
    let (normals, mean, gaussian, k12, dirs) = f;
    Ok((
        array(py, normals, &[n, 3])?,
        array(py, mean, &[n])?,
        array(py, gaussian, &[n])?,
        array(py, k12, &[n, 2])?,
        array(py, dirs, &[n, 2, 3])?,
    ))
}

/// `crate::patch::facets`: on a faceted cloud (one sampled on flat facets, such as a mesh
/// resampled on its triangles), every `eligible` point's geometry from a second-order jet over its
/// nearest points on the same smooth sheet, and the points per jet (0 where a point keeps its
/// fit; `straddling`: the points on a crease that kept a fit across it); `None` when the cloud is not
/// faceted.
#[pyfunction]
#[pyo3(signature = (points, normals, mean_curvature, gaussian_curvature, principal_curvatures, principal_directions, spacing, eligible, straddling, n_threads))]
#[allow(clippy::too_many_arguments)]
fn facet_geometry<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    normals: PyReadonlyArray2<'py, f64>,
    mean_curvature: PyReadonlyArray1<'py, f64>,
    gaussian_curvature: PyReadonlyArray1<'py, f64>,
    principal_curvatures: PyReadonlyArray2<'py, f64>,
    principal_directions: PyReadonlyArray3<'py, f64>,
    spacing: PyReadonlyArray1<'py, f64>,
    eligible: PyReadonlyArray1<'py, bool>,
    straddling: PyReadonlyArray1<'py, bool>,
    n_threads: Option<usize>,
) -> PyResult<Option<(Blended<'py>, Bound<'py, PyAny>)>> {
    let pool = make_pool(n_threads)?;
    let h = vec1(&spacing);
    let eligible: Vec<bool> = eligible.as_array().iter().copied().collect();
    let straddling: Vec<bool> = straddling.as_array().iter().copied().collect();
    let args = (&points, &normals, &mean_curvature, &gaussian_curvature);
    let Some((p, nv, hv, gv, kv, dv, n)) =
        geometry_args(args, &principal_curvatures, &principal_directions)
            .filter(|a| [h.len(), eligible.len(), straddling.len()] == [a.6; 3])
    else {
        return Err(PyValueError::new_err(
            "facet_geometry: expected points and normals of shape (N, 3), mean and Gaussian \
             curvature (N,), principal curvatures (N, 2), principal directions (N, 2, 3), spacing, \
             eligible and straddling (N,)",
        ));
    };
    let pts = rows3(p);
    let got = py.detach(|| {
        in_pool(&pool, || {
            let o = Facets::default();
            let tree = KnnTree::new(&pts);
            let geometry = geometry_rows(&nv, &hv, &gv, &kv, &dv);
            if !facets::is_faceted(&pts, &tree, &geometry, &h, &o) {
                return None;
            }
            let jets = facets::smooth(&pts, &tree, &geometry, &h, &eligible, &straddling, &o);
            let support: Vec<u32> = jets
                .iter()
                .map(|g| if g.is_some() { o.k as u32 } else { 0 })
                .collect();
            let out: Vec<PointGeometry> = jets
                .par_iter()
                .zip(&geometry)
                .map(|(g, own)| g.unwrap_or(*own))
                .collect();
            Some((flat_geometry(&out), support))
        })
    });
    match got {
        None => Ok(None),
        Some((f, support)) => Ok(Some((
            geometry_arrays(py, f, n)?,
            support.into_pyarray(py).into_any(),
        ))),
    }
}

/// Bounds, mean, largest centred coordinate and scaled scatter matrix of an `(N, 3)` cloud of
/// finite points (`_validate.as_cloud`): `(lo, hi, mean, size, scatter)`; with `scatter=False`
/// (`_validate.far_offset`) only the first pass runs, and `size` and `scatter` are `None`.
#[pyfunction]
#[pyo3(signature = (points, n_threads=None, scatter=true))]
#[allow(clippy::type_complexity)]
fn cloud_moments(
    py: Python<'_>,
    points: PyReadonlyArray2<'_, f64>,
    n_threads: Option<usize>,
    scatter: bool,
) -> PyResult<(
    [f64; 3],
    [f64; 3],
    [f64; 3],
    Option<f64>,
    Option<[[f64; 3]; 3]>,
)> {
    let pool = make_pool(n_threads)?;
    let (xyz, cols) = view2(&points);
    if cols != 3 || xyz.is_empty() {
        return Err(PyValueError::new_err(
            "points: expected a non-empty (N, 3) array",
        ));
    }
    if !xyz.iter().all(|v| v.is_finite()) {
        return Err(PyValueError::new_err("points: coordinates must be finite"));
    }
    Ok(py.detach(|| {
        in_pool(&pool, || {
            if scatter {
                let m = moments(&xyz);
                (m.lo, m.hi, m.mean, Some(m.size), Some(m.scatter))
            } else {
                let b = bounds(&xyz);
                (b.lo, b.hi, b.mean, None, None)
            }
        })
    }))
}

/// `quality_flags`' result: curvature outliers and confidences.
type Flags<'py> = (Bound<'py, PyArray1<bool>>, Bound<'py, PyArray1<f64>>);

/// `(curvature_outlier, confidence)` of a finished estimate (`geometry._flagged`;
/// [`crate::patch::confidence::flags`]).
#[pyfunction]
#[pyo3(signature = (principal_curvatures, spacing, noise, condition, ok, crease, one_sided, wild, n_threads=None))]
#[allow(clippy::too_many_arguments)]
fn quality_flags<'py>(
    py: Python<'py>,
    principal_curvatures: PyReadonlyArray2<'py, f64>,
    spacing: PyReadonlyArray1<'py, f64>,
    noise: PyReadonlyArray1<'py, f64>,
    condition: PyReadonlyArray1<'py, f64>,
    ok: PyReadonlyArray1<'py, bool>,
    crease: PyReadonlyArray1<'py, bool>,
    one_sided: PyReadonlyArray1<'py, bool>,
    wild: Option<PyReadonlyArray1<'py, bool>>,
    n_threads: Option<usize>,
) -> PyResult<Flags<'py>> {
    let pool = make_pool(n_threads)?;
    let n = spacing.len();
    let (k12, kc) = view2(&principal_curvatures);
    let lens = [
        noise.len(),
        condition.len(),
        ok.len(),
        crease.len(),
        one_sided.len(),
    ];
    if kc != 2
        || k12.len() != 2 * n
        || lens.iter().any(|&l| l != n)
        || wild.as_ref().is_some_and(|w| w.len() != n)
    {
        return Err(PyValueError::new_err(
            "quality_flags: expected (N, 2) principal curvatures and N values of every other array",
        ));
    }
    let (h, e, c) = (view1(&spacing), view1(&noise), view1(&condition));
    let (okv, cr, os) = (view1(&ok), view1(&crease), view1(&one_sided));
    let w = wild.as_ref().map(view1);
    let (outlier, conf) = py.detach(|| {
        in_pool(&pool, || {
            flags(&Inputs {
                k12: &k12,
                spacing: &h,
                noise: &e,
                condition: &c,
                ok: &okv,
                crease: &cr,
                one_sided: &os,
                wild: w.as_deref(),
            })
        })
    });
    Ok((outlier.into_pyarray(py), conf.into_pyarray(py)))
}

/// The linear key `x + 1.618.. y + 2.414.. z` of every row of an `(N, 3)` array
/// (`_validate.first_occurrences`: equal rows give equal keys), in one parallel pass; numpy's
/// column arithmetic made five fresh arrays of `N` values (~40 ms on 10^6 points).
#[pyfunction]
#[pyo3(signature = (points, n_threads=None))]
fn row_keys<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    n_threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    const PHI: f64 = 1.618_033_988_749_895;
    const SILVER: f64 = 2.414_213_562_373_095;
    let pool = make_pool(n_threads)?;
    let (xyz, cols) = view2(&points);
    if cols != 3 {
        return Err(PyValueError::new_err("points: expected an (N, 3) array"));
    }
    let keys: Vec<f64> = py.detach(|| {
        in_pool(&pool, || {
            xyz.par_chunks_exact(3)
                .with_min_len(4096)
                .map(|p| p[0] + p[1] * PHI + p[2] * SILVER)
                .collect()
        })
    });
    Ok(keys.into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(row_keys, m)?)?;
    m.add_function(wrap_pyfunction!(cloud_moments, m)?)?;
    m.add_function(wrap_pyfunction!(quality_flags, m)?)?;
    m.add_function(wrap_pyfunction!(blend_geometry, m)?)?;
    m.add_function(wrap_pyfunction!(check_signs, m)?)?;
    m.add_function(wrap_pyfunction!(estimate_geometry, m)?)?;
    m.add_function(wrap_pyfunction!(facet_geometry, m)?)?;
    m.add_function(wrap_pyfunction!(reorient, m)?)?;
    m.add_function(wrap_pyfunction!(vote_signs, m)?)?;
    m.add_function(wrap_pyfunction!(winding_numbers, m)?)?;
    m.add_function(wrap_pyfunction!(neighbour_distances, m)?)?;
    Ok(())
}
