//! Bindings of the surface operators (`lbspline_rs.operators.surface_operators` wraps them):
//! CSR matrices go out as `(data, indices, indptr)` triples for scipy.sparse.csr_matrix.

use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use super::convert::{array, vec1, vec2};
use super::errors::IntoPyResult;
use super::evolver::PyEvolver;
use super::pool::{in_pool, make_pool};
use crate::geometry::Vec3;
use crate::linalg::{solve_shifted, CsrMatrix};
use crate::operators::{for_cloud, OperatorOptions, SurfaceOperators};
use crate::patch::{Evaluation, Options as PatchOptions, Weighting};

fn csr<'py>(py: Python<'py>, m: &CsrMatrix) -> PyResult<Bound<'py, PyTuple>> {
    let idx = |v: &[usize]| v.iter().map(|&x| x as i64).collect::<Vec<i64>>();
    PyTuple::new(
        py,
        [
            array(py, m.data.clone(), &[m.data.len()])?,
            array(py, idx(&m.indices), &[m.indices.len()])?,
            array(py, idx(&m.indptr), &[m.indptr.len()])?,
        ],
    )
}

fn to_dict<'py>(py: Python<'py>, ops: &SurfaceOperators) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("laplacian", csr(py, &ops.laplacian)?)?;
    let g: Vec<Bound<'py, PyTuple>> = ops
        .gradient
        .iter()
        .map(|m| csr(py, m))
        .collect::<PyResult<_>>()?;
    out.set_item("gradient", g)?;
    out.set_item("area", array(py, ops.area.clone(), &[ops.area.len()])?)?;
    out.set_item("n_patches", ops.n_patches)?;
    Ok(out)
}

fn operator_options(
    evaluate: &str,
    sigma: f64,
    area_cells: usize,
    stabilize: bool,
) -> PyResult<OperatorOptions> {
    let evaluation = match evaluate {
        "patch" => Evaluation::Patch,
        "point" => Evaluation::Point,
        other => {
            return Err(PyValueError::new_err(format!(
                "evaluate: expected 'patch' or 'point', got {other:?}"
            )))
        }
    };
    Ok(OperatorOptions {
        evaluation,
        sigma,
        area_cells,
        stabilize,
    })
}

/// Operators of an `(N, 3)` cloud; returns a dict (see the Python wrapper).
#[pyfunction]
#[pyo3(signature = (points, core_size, overlap, degree, n_ctrl, sigma, evaluate, area_cells, stabilize, n_threads=None, normals=None))]
#[allow(clippy::too_many_arguments)]
fn surface_operators<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    core_size: usize,
    overlap: usize,
    degree: usize,
    n_ctrl: usize,
    sigma: Option<f64>,
    evaluate: &str,
    area_cells: usize,
    stabilize: bool,
    n_threads: Option<usize>,
    normals: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let pool = make_pool(n_threads)?;
    let normals: Option<Vec<Vec3>> = match normals {
        Some(a) => {
            let (data, cols) = vec2(&a);
            if cols != 3 {
                return Err(PyValueError::new_err(format!(
                    "normals: expected an (N, 3) array, got {cols} columns"
                )));
            }
            Some(data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
        }
        None => None,
    };
    let (data, cols) = vec2(&points);
    if cols != 3 {
        return Err(PyValueError::new_err(format!(
            "points: expected an (N, 3) array, got {cols} columns"
        )));
    }
    let pts: Vec<Vec3> = data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let mut p = PatchOptions {
        core_size,
        overlap,
        ..PatchOptions::flow()
    };
    p.fit.degree = degree;
    p.fit.n_ctrl = n_ctrl;
    p.weights = match sigma {
        Some(s) => Weighting::Gaussian { sigma: s },
        None => Weighting::Uniform,
    };
    let mut o = operator_options(evaluate, sigma.unwrap_or(0.3), area_cells, stabilize)?;
    if sigma.is_none() {
        // Unweighted fits: recentring uniform weights changes nothing.
        o.evaluation = Evaluation::Patch;
    }
    let ops = py
        .detach(|| in_pool(&pool, || for_cloud(&pts, normals.as_deref(), &p, &o)))
        .py_err()?;
    to_dict(py, &ops)
}

/// Operators of an Evolver's current state (its patches and nets as they are).
#[pyfunction]
#[pyo3(signature = (evolver, evaluate, sigma, area_cells, stabilize))]
fn evolver_surface_operators<'py>(
    py: Python<'py>,
    evolver: PyRef<'py, PyEvolver>,
    evaluate: &str,
    sigma: f64,
    area_cells: usize,
    stabilize: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let o = operator_options(evaluate, sigma, area_cells, stabilize)?;
    let (ev, pool) = (&evolver.inner, &evolver.pool);
    let ops = py
        .detach(|| in_pool(pool, || ev.surface_operators(&o)))
        .py_err()?;
    to_dict(py, &ops)
}

/// A square CSR matrix from scipy's `(data, indices, indptr)`, checked (no panics on bad input).
fn csr_from_parts(data: Vec<f64>, indices: &[i64], indptr: &[i64]) -> PyResult<CsrMatrix> {
    let bad = |m: String| PyValueError::new_err(format!("matrix: {m}"));
    if indptr.is_empty() {
        return Err(bad("indptr is empty".into()));
    }
    let n = indptr.len() - 1;
    if indptr[0] != 0 || indptr[n] as usize != data.len() || indices.len() != data.len() {
        return Err(bad(format!(
            "inconsistent CSR arrays: indptr runs {}..{}, {} indices, {} values",
            indptr[0],
            indptr[n],
            indices.len(),
            data.len()
        )));
    }
    if indptr.windows(2).any(|w| w[1] < w[0]) {
        return Err(bad("indptr must be non-decreasing".into()));
    }
    if let Some(&c) = indices.iter().find(|&&c| c < 0 || c as usize >= n) {
        return Err(bad(format!(
            "column index {c} out of range for a {n}x{n} matrix"
        )));
    }
    Ok(CsrMatrix {
        n_rows: n,
        n_cols: n,
        indptr: indptr.iter().map(|&v| v as usize).collect(),
        indices: indices.iter().map(|&v| v as usize).collect(),
        data,
    })
}

/// Solve `(alpha I - coefs[k] (L + u v^T)) x_k = b_k` for each row `b_k` of `rhs` (`L` square CSR
/// given as scipy's `(data, indices, indptr)` with int64 indices; `rank_one = (u, v)` optional).
/// BiCGSTAB with Jacobi preconditioning, the rows in parallel with the GIL released; identical
/// for any thread count. Returns `(solutions (m, N), largest iteration count, largest residual)`;
/// `tol` and `max_iter` default to `linalg::SHIFTED_TOL` and `SHIFTED_MAX_ITER`.
#[pyfunction]
#[pyo3(signature = (data, indices, indptr, alpha, coefs, rhs, rank_one=None, x0=None, tol=None, max_iter=None))]
#[allow(clippy::too_many_arguments)]
fn shifted_solve<'py>(
    py: Python<'py>,
    data: PyReadonlyArray1<'py, f64>,
    indices: PyReadonlyArray1<'py, i64>,
    indptr: PyReadonlyArray1<'py, i64>,
    alpha: f64,
    coefs: Vec<f64>,
    rhs: PyReadonlyArray2<'py, f64>,
    rank_one: Option<(PyReadonlyArray1<'py, f64>, PyReadonlyArray1<'py, f64>)>,
    x0: Option<PyReadonlyArray2<'py, f64>>,
    tol: Option<f64>,
    max_iter: Option<usize>,
) -> PyResult<(Bound<'py, PyAny>, usize, f64)> {
    let tol = tol.unwrap_or(crate::linalg::SHIFTED_TOL);
    let max_iter = max_iter.unwrap_or(crate::linalg::SHIFTED_MAX_ITER);
    let l = csr_from_parts(vec1(&data), indices.as_slice()?, indptr.as_slice()?)?;
    let n = l.n_rows;
    let rows = |a: &PyReadonlyArray2<'py, f64>, name: &str| -> PyResult<Vec<Vec<f64>>> {
        let (flat, cols) = vec2(a);
        if cols != n {
            return Err(PyValueError::new_err(format!(
                "{name}: expected rows of {n} values (the matrix size), got {cols}"
            )));
        }
        Ok(flat.chunks_exact(n.max(1)).map(|c| c.to_vec()).collect())
    };
    let b = rows(&rhs, "rhs")?;
    let x0 = x0.map(|a| rows(&a, "x0")).transpose()?;
    let uv = rank_one.map(|(u, v)| (vec1(&u), vec1(&v)));
    let (x, rep) = py
        .detach(|| {
            solve_shifted(
                &l,
                alpha,
                &coefs,
                uv.as_ref().map(|(u, v)| (u.as_slice(), v.as_slice())),
                &b,
                x0.as_deref(),
                tol,
                max_iter,
            )
        })
        .py_err()?;
    let m = x.len();
    let flat: Vec<f64> = x.into_iter().flatten().collect();
    Ok((
        array(py, flat, &[m, n])?.into_any(),
        rep.iterations,
        rep.relative_residual,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(shifted_solve, m)?)?;
    m.add_function(wrap_pyfunction!(surface_operators, m)?)?;
    m.add_function(wrap_pyfunction!(evolver_surface_operators, m)?)?;
    Ok(())
}
