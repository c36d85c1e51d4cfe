//! Bindings of the surface operators (`lbspline_rs.operators.surface_operators` wraps them):
//! CSR matrices go out as `(data, indices, indptr)` triples for scipy.sparse.csr_matrix.

use numpy::PyReadonlyArray2;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use super::convert::{array, vec2};
use super::errors::IntoPyResult;
use super::evolver::PyEvolver;
use crate::geometry::Vec3;
use crate::linalg::CsrMatrix;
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

fn operator_options(evaluate: &str, sigma: f64, area_cells: usize) -> PyResult<OperatorOptions> {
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
    })
}

/// Operators of an `(N, 3)` cloud; returns a dict (see the Python wrapper).
#[pyfunction]
#[pyo3(signature = (points, core_size, overlap, degree, n_ctrl, sigma, evaluate="patch", area_cells=4))]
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
) -> PyResult<Bound<'py, PyDict>> {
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
        ..PatchOptions::default()
    };
    p.fit.degree = degree;
    p.fit.n_ctrl = n_ctrl;
    p.weights = match sigma {
        Some(s) => Weighting::Gaussian { sigma: s },
        None => Weighting::Uniform,
    };
    let mut o = operator_options(evaluate, sigma.unwrap_or(0.3), area_cells)?;
    if sigma.is_none() {
        // Unweighted fits: recentring uniform weights changes nothing.
        o.evaluation = Evaluation::Patch;
    }
    let ops = py.detach(|| for_cloud(&pts, &p, &o)).py_err()?;
    to_dict(py, &ops)
}

/// Operators of an Evolver's current state (its patches and nets as they are).
#[pyfunction]
#[pyo3(signature = (evolver, evaluate="patch", sigma=0.3, area_cells=4))]
fn evolver_surface_operators<'py>(
    py: Python<'py>,
    evolver: PyRef<'py, PyEvolver>,
    evaluate: &str,
    sigma: f64,
    area_cells: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let o = operator_options(evaluate, sigma, area_cells)?;
    let ev = &evolver.inner;
    let ops = py.detach(|| ev.surface_operators(&o)).py_err()?;
    to_dict(py, &ops)
}

/// One linearly implicit MCF step of the Evolver (`integrator="semi-implicit"`, Dziuk's scheme).
/// Returns `(BiCGSTAB iterations, largest relative residual)`.
#[pyfunction]
#[pyo3(signature = (evolver, scale, tol=1e-10))]
fn evolver_semi_implicit_step(
    py: Python<'_>,
    mut evolver: PyRefMut<'_, PyEvolver>,
    scale: f64,
    tol: f64,
) -> PyResult<(usize, f64)> {
    if !(tol > 0.0 && tol < 1.0) {
        return Err(PyValueError::new_err(format!(
            "tol: must be in (0, 1), got {tol}"
        )));
    }
    let ev = &mut evolver.inner;
    let rep = py.detach(|| ev.step_semi_implicit(scale, tol)).py_err()?;
    Ok((rep.iterations, rep.max_relative_residual))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(evolver_semi_implicit_step, m)?)?;
    m.add_function(wrap_pyfunction!(surface_operators, m)?)?;
    m.add_function(wrap_pyfunction!(evolver_surface_operators, m)?)?;
    Ok(())
}
