//! Bindings of the B-spline layer (`lbspline_rs.bspline` wraps these with docs and shape handling).

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

use super::convert::{array, vec1, vec2, vec3};
use super::errors::IntoPyResult;
use crate::bspline::{
    derivative_orders, greville_abscissae, insert_knot_curve, insert_knot_surface, BasisTable,
    Curve, KnotVector, SurfaceDesign, SurfaceDirection, TensorSurface,
};

fn knots(t: &PyReadonlyArray1<'_, f64>, k: usize) -> PyResult<KnotVector> {
    KnotVector::new(vec1(t), k).py_err()
}

/// Open uniform (clamped) knot vector for `n` coefficients of degree `k` on `[a, b]`.
#[pyfunction]
#[pyo3(signature = (n, k, a, b))]
fn open_uniform_knots<'py>(
    py: Python<'py>,
    n: usize,
    k: usize,
    a: f64,
    b: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let kv = KnotVector::open_uniform(n, k, a, b).py_err()?;
    let t = kv.knots().to_vec();
    let len = t.len();
    array(py, t, &[len])
}

/// Uniform periodic knot vector for `n` coefficients of degree `k` with base interval `[a, b]`.
#[pyfunction]
#[pyo3(signature = (n, k, a, b))]
fn periodic_knots<'py>(
    py: Python<'py>,
    n: usize,
    k: usize,
    a: f64,
    b: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let kv = KnotVector::periodic_uniform(n, k, a, b).py_err()?;
    let t = kv.knots().to_vec();
    let len = t.len();
    array(py, t, &[len])
}

/// Validate a knot vector of degree `k`; raises ValueError naming `t` or `k`.
#[pyfunction]
fn validate_knots(t: PyReadonlyArray1<'_, f64>, k: usize) -> PyResult<()> {
    knots(&t, k).map(|_| ())
}

/// Knot span index `i` with `t[i] <= x < t[i+1]` for every `x` (the last span at `x = t[n]`).
#[pyfunction]
fn find_span<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    k: usize,
    x: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let kv = knots(&t, k)?;
    let x = vec1(&x);
    let spans = py.detach(|| -> Result<Vec<i64>, crate::LbError> {
        for (i, &xi) in x.iter().enumerate() {
            kv.check_parameter(xi, "x", i)?;
        }
        Ok(x.iter().map(|&xi| kv.find_span(xi) as i64).collect())
    });
    let spans = spans.py_err()?;
    let m = spans.len();
    array(py, spans, &[m])
}

/// Non-zero basis functions and derivatives `0..=nu` at every `x`: `(spans (M,), values (M, nu+1, k+1))`.
#[pyfunction]
#[pyo3(signature = (t, k, x, nu))]
fn basis<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    k: usize,
    x: PyReadonlyArray1<'py, f64>,
    nu: usize,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let kv = knots(&t, k)?;
    let x = vec1(&x);
    let table = py
        .detach(|| BasisTable::evaluate(&kv, &x, nu, "x"))
        .py_err()?;
    let m = table.spans.len();
    let spans: Vec<i64> = table.spans.iter().map(|&s| s as i64).collect();
    Ok((
        array(py, spans, &[m])?,
        array(py, table.values, &[m, nu + 1, k + 1])?,
    ))
}

/// Dense design matrix `(M, n)` of derivative order `nu` (scipy's `BSpline.design_matrix`).
#[pyfunction]
#[pyo3(signature = (x, t, k, nu))]
fn design_matrix<'py>(
    py: Python<'py>,
    x: PyReadonlyArray1<'py, f64>,
    t: PyReadonlyArray1<'py, f64>,
    k: usize,
    nu: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let kv = knots(&t, k)?;
    let x = vec1(&x);
    let n = kv.n_coef();
    let dense = py
        .detach(|| BasisTable::evaluate(&kv, &x, nu, "x").map(|tab| tab.dense(n, nu)))
        .py_err()?;
    array(py, dense, &[x.len(), n])
}

/// Greville abscissae `(n,)` of the knot vector.
#[pyfunction]
fn greville<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    k: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let kv = knots(&t, k)?;
    let g = greville_abscissae(&kv);
    let n = g.len();
    array(py, g, &[n])
}

/// Derivative `nu` of the curve with coefficients `c (n, d)` at every `x`: `(M, d)`.
#[pyfunction]
#[pyo3(signature = (t, c, k, x, nu))]
fn curve_evaluate<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    c: PyReadonlyArray2<'py, f64>,
    k: usize,
    x: PyReadonlyArray1<'py, f64>,
    nu: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let (c, dim) = vec2(&c);
    let curve = Curve::new(knots(&t, k)?, c, dim).py_err()?;
    let x = vec1(&x);
    let out = py.detach(|| curve.evaluate(&x, nu)).py_err()?;
    array(py, out, &[x.len(), dim])
}

/// Insert knot `x` `m` times into a curve: returns `(t_new, c_new)`.
#[pyfunction]
#[pyo3(signature = (t, c, k, x, m))]
fn insert_knot<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    c: PyReadonlyArray2<'py, f64>,
    k: usize,
    x: f64,
    m: usize,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let (c, dim) = vec2(&c);
    let curve = Curve::new(knots(&t, k)?, c, dim).py_err()?;
    let refined = insert_knot_curve(&curve, x, m).py_err()?;
    let t = refined.t.knots().to_vec();
    let (nt, n) = (t.len(), refined.t.n_coef());
    Ok((array(py, t, &[nt])?, array(py, refined.c, &[n, dim])?))
}

fn surface(
    tu: &PyReadonlyArray1<'_, f64>,
    tv: &PyReadonlyArray1<'_, f64>,
    c: &PyReadonlyArray3<'_, f64>,
    p: usize,
    q: usize,
) -> PyResult<TensorSurface> {
    let (data, shape) = vec3(c);
    let (tu, tv) = design(tu, tv, p, q)?;
    if shape[0] != tu.n_coef() || shape[1] != tv.n_coef() {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "c: expected shape ({}, {}, dim) from the knot vectors, got {:?}",
            tu.n_coef(),
            tv.n_coef(),
            shape
        )));
    }
    TensorSurface::new(tu, tv, data, shape[2]).py_err()
}

/// Rename the argument in a knot-vector error (`t` -> `tu`, ...) so the message names the user's argument.
fn rename(err: crate::LbError, from_t: &str, to_t: &str, from_k: &str, to_k: &str) -> PyErr {
    let err = match err {
        crate::LbError::InvalidArgument { name, message } if name == from_t => {
            crate::LbError::invalid(to_t, message)
        }
        crate::LbError::InvalidArgument { name, message } if name == from_k => {
            crate::LbError::invalid(to_k, message)
        }
        other => other,
    };
    super::errors::to_py(err)
}

/// Derivative `(du, dv)` of a tensor-product surface at every `(u, v)`: `(M, d)`.
#[pyfunction]
#[pyo3(signature = (tu, tv, c, p, q, u, v, du, dv))]
#[allow(clippy::too_many_arguments)]
fn surface_evaluate<'py>(
    py: Python<'py>,
    tu: PyReadonlyArray1<'py, f64>,
    tv: PyReadonlyArray1<'py, f64>,
    c: PyReadonlyArray3<'py, f64>,
    p: usize,
    q: usize,
    u: PyReadonlyArray1<'py, f64>,
    v: PyReadonlyArray1<'py, f64>,
    du: usize,
    dv: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let s = surface(&tu, &tv, &c, p, q)?;
    let (u, v) = (vec1(&u), vec1(&v));
    let out = py.detach(|| s.evaluate(&u, &v, du, dv)).py_err()?;
    array(py, out, &[u.len(), s.dim])
}

/// All partial derivatives of total order `<= order` at every `(u, v)`: `(M, n_terms, d)`, terms
/// ordered S, S_u, S_v, S_uu, S_uv, S_vv, ...
#[pyfunction]
#[pyo3(signature = (tu, tv, c, p, q, u, v, order))]
#[allow(clippy::too_many_arguments)]
fn surface_derivatives<'py>(
    py: Python<'py>,
    tu: PyReadonlyArray1<'py, f64>,
    tv: PyReadonlyArray1<'py, f64>,
    c: PyReadonlyArray3<'py, f64>,
    p: usize,
    q: usize,
    u: PyReadonlyArray1<'py, f64>,
    v: PyReadonlyArray1<'py, f64>,
    order: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let s = surface(&tu, &tv, &c, p, q)?;
    let (u, v) = (vec1(&u), vec1(&v));
    let out = py.detach(|| s.derivatives(&u, &v, order)).py_err()?;
    array(py, out, &[u.len(), derivative_orders(order).len(), s.dim])
}

/// The knot vectors `tu` (degree `p`) and `tv` (degree `q`); errors name `tu`/`tv`/`p`/`q`.
fn design(
    tu: &PyReadonlyArray1<'_, f64>,
    tv: &PyReadonlyArray1<'_, f64>,
    p: usize,
    q: usize,
) -> PyResult<(KnotVector, KnotVector)> {
    let tu = KnotVector::new(vec1(tu), p).map_err(|e| rename(e, "t", "tu", "k", "p"))?;
    let tv = KnotVector::new(vec1(tv), q).map_err(|e| rename(e, "t", "tv", "k", "q"))?;
    Ok((tu, tv))
}

/// Dense tensor-product design matrix `(M, n_u * n_v)`, column `i * n_v + j`.
#[pyfunction]
#[pyo3(signature = (u, v, tu, tv, p, q, du, dv))]
#[allow(clippy::too_many_arguments)]
fn surface_design_matrix<'py>(
    py: Python<'py>,
    u: PyReadonlyArray1<'py, f64>,
    v: PyReadonlyArray1<'py, f64>,
    tu: PyReadonlyArray1<'py, f64>,
    tv: PyReadonlyArray1<'py, f64>,
    p: usize,
    q: usize,
    du: usize,
    dv: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let (tu, tv) = design(&tu, &tv, p, q)?;
    let (u, v) = (vec1(&u), vec1(&v));
    let d = py
        .detach(|| SurfaceDesign::new(&tu, &tv, &u, &v, du, dv))
        .py_err()?;
    let cols = d.n_u * d.n_v;
    array(py, d.dense(), &[u.len(), cols])
}

/// Compact tensor-product design matrix: `(spans (M, 2), values (M, (p+1)*(q+1)))`.
#[pyfunction]
#[pyo3(signature = (u, v, tu, tv, p, q, du, dv))]
#[allow(clippy::too_many_arguments)]
fn surface_design_compact<'py>(
    py: Python<'py>,
    u: PyReadonlyArray1<'py, f64>,
    v: PyReadonlyArray1<'py, f64>,
    tu: PyReadonlyArray1<'py, f64>,
    tv: PyReadonlyArray1<'py, f64>,
    p: usize,
    q: usize,
    du: usize,
    dv: usize,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let (tu, tv) = design(&tu, &tv, p, q)?;
    let (u, v) = (vec1(&u), vec1(&v));
    let d = py
        .detach(|| SurfaceDesign::new(&tu, &tv, &u, &v, du, dv))
        .py_err()?;
    let m = d.rows();
    let spans: Vec<i64> = d
        .spans
        .iter()
        .flat_map(|&(a, b)| [a as i64, b as i64])
        .collect();
    Ok((
        array(py, spans, &[m, 2])?,
        array(py, d.values, &[m, (p + 1) * (q + 1)])?,
    ))
}

/// Insert a knot along u, v or both into a surface: returns `(tu, tv, c)`.
#[pyfunction]
#[pyo3(signature = (tu, tv, c, p, q, u=None, v=None))]
#[allow(clippy::too_many_arguments)]
fn surface_insert_knot<'py>(
    py: Python<'py>,
    tu: PyReadonlyArray1<'py, f64>,
    tv: PyReadonlyArray1<'py, f64>,
    c: PyReadonlyArray3<'py, f64>,
    p: usize,
    q: usize,
    u: Option<f64>,
    v: Option<f64>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let s = surface(&tu, &tv, &c, p, q)?;
    let direction = match (u, v) {
        (Some(u), Some(v)) => SurfaceDirection::Both(u, v),
        (Some(u), None) => SurfaceDirection::U(u),
        (None, Some(v)) => SurfaceDirection::V(v),
        (None, None) => {
            return Err(pyo3::exceptions::PyValueError::new_err(
                "u, v: give at least one of u and v",
            ))
        }
    };
    let r = insert_knot_surface(&s, direction).py_err()?;
    let (nu, nv) = r.shape();
    let (tu, tv) = (r.tu.knots().to_vec(), r.tv.knots().to_vec());
    let (lu, lv) = (tu.len(), tv.len());
    Ok((
        array(py, tu, &[lu])?,
        array(py, tv, &[lv])?,
        array(py, r.c, &[nu, nv, r.dim])?,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(open_uniform_knots, m)?)?;
    m.add_function(wrap_pyfunction!(periodic_knots, m)?)?;
    m.add_function(wrap_pyfunction!(validate_knots, m)?)?;
    m.add_function(wrap_pyfunction!(find_span, m)?)?;
    m.add_function(wrap_pyfunction!(basis, m)?)?;
    m.add_function(wrap_pyfunction!(design_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(greville, m)?)?;
    m.add_function(wrap_pyfunction!(curve_evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(insert_knot, m)?)?;
    m.add_function(wrap_pyfunction!(surface_evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(surface_derivatives, m)?)?;
    m.add_function(wrap_pyfunction!(surface_design_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(surface_design_compact, m)?)?;
    m.add_function(wrap_pyfunction!(surface_insert_knot, m)?)?;
    Ok(())
}
