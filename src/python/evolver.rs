//! Binding of the Rust evolver: `_core.Evolver`. The public `lbspline_rs.Evolver` wraps it
//! (argument checks, velocity laws, run loop, progress, checkpoints).

use std::collections::HashMap;

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::{array, vec1, vec2};
use super::errors::{to_py, IntoPyResult};
use super::pool::{in_pool, make_pool};
use crate::error::LbError;
use crate::evolve::snapshot::{Column, Snapshot};
use crate::evolve::{
    EvolveOptions, Evolver, Integrator, Law, Solver, StageGeometry, Stats, Velocities,
};
use crate::geometry::Vec3;
use crate::patch::{Options as PatchOptions, Weighting};

fn points_of(a: &PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<Vec<Vec3>> {
    let (data, cols) = vec2(a);
    if cols != 3 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (N, 3), got (.., {cols})"
        )));
    }
    Ok(data.chunks(3).map(|c| [c[0], c[1], c[2]]).collect())
}

fn flat(v: &[Vec3]) -> Vec<f64> {
    v.iter().flat_map(|x| x.iter().copied()).collect()
}

/// Four arrays returned together (normals, mean, Gaussian and principal curvatures).
type Arrays4<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
);

/// The evolving cloud (see `lbspline_rs.Evolver` for the documented interface).
#[pyclass(module = "lbspline_rs._core", name = "Evolver")]
pub struct PyEvolver {
    pub(super) inner: Evolver,
    law: Law,
    /// Private rayon pool when `n_threads` is given (results do not depend on it).
    pub(super) pool: Option<rayon::ThreadPool>,
}

#[allow(clippy::too_many_arguments)]
fn options(
    dt: f64,
    integrator: &str,
    core_size: usize,
    overlap: usize,
    degree: usize,
    n_ctrl: usize,
    sigma: Option<f64>,
    interp_tol: f64,
    deviation_tol: f64,
    gs_max_iter: usize,
    solver: &str,
    density: Option<(f64, f64)>,
    refit_always: bool,
    stability: Option<f64>,
) -> PyResult<EvolveOptions> {
    let integrator = Integrator::from_name(integrator).ok_or_else(|| {
        PyValueError::new_err(format!(
            "integrator: expected one of {:?}, got {integrator:?}",
            Integrator::NAMES
        ))
    })?;
    let solver = match solver {
        "direct" => Solver::Direct,
        "gauss-seidel" => Solver::GaussSeidel,
        other => {
            return Err(PyValueError::new_err(format!(
                "solver: expected 'direct' or 'gauss-seidel', got {other:?}"
            )))
        }
    };
    let mut patch = PatchOptions {
        core_size,
        overlap,
        ..PatchOptions::flow()
    };
    patch.fit.degree = degree;
    patch.fit.n_ctrl = n_ctrl;
    patch.weights = match sigma {
        Some(s) => Weighting::Gaussian { sigma: s },
        None => Weighting::Uniform,
    };
    Ok(EvolveOptions {
        dt,
        integrator,
        stability: stability.unwrap_or_else(|| integrator.default_stability(degree)),
        patch,
        interp_tol,
        deviation_tol,
        gs_max_iter,
        solver,
        density,
        refit_always,
        ..EvolveOptions::default()
    })
}

fn law_of(velocity: &str, params: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<Law> {
    let p = params.map(|a| vec1(&a)).unwrap_or_default();
    let need = |n: usize| -> PyResult<()> {
        if p.len() == n {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!(
                "velocity_params: {velocity:?} needs {n} values, got {}",
                p.len()
            )))
        }
    };
    Ok(match velocity {
        "mcf" => {
            need(1)?;
            Law::MeanCurvature { scale: p[0] }
        }
        "translation" => {
            need(3)?;
            Law::Translation([p[0], p[1], p[2]])
        }
        "rotation" => {
            need(6)?;
            Law::Rotation {
                omega: [p[0], p[1], p[2]],
                center: [p[3], p[4], p[5]],
            }
        }
        "external" => Law::External,
        other => {
            return Err(PyValueError::new_err(format!(
                "velocity: unknown law {other:?}"
            )))
        }
    })
}

fn stage_dict<'py>(py: Python<'py>, t: f64, sg: &StageGeometry) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let m = sg.positions.len();
    d.set_item("time", t)?;
    d.set_item("n_points", sg.n_points)?;
    d.set_item("positions", array(py, flat(&sg.positions), &[m, 3])?)?;
    d.set_item("normals", array(py, flat(&sg.normals), &[m, 3])?)?;
    d.set_item("mean_curvature", array(py, sg.mean.clone(), &[m])?)?;
    d.set_item("gaussian_curvature", array(py, sg.gaussian.clone(), &[m])?)?;
    Ok(d)
}

fn velocities_of(obj: &Bound<'_, PyAny>, m: usize) -> Result<Velocities, LbError> {
    let arr: PyReadonlyArray2<'_, f64> = match obj.extract::<PyReadonlyArray1<'_, f64>>() {
        Ok(a) => {
            let v = vec1(&a);
            if v.len() != m {
                return Err(LbError::invalid(
                    "velocity",
                    format!("the law returned {} speeds, expected {m}", v.len()),
                ));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(LbError::Numerical(
                    "the velocity law returned non-finite speeds".into(),
                ));
            }
            return Ok(Velocities::NormalSpeed(v));
        }
        Err(_) => obj.extract().map_err(|_| {
            LbError::invalid(
                "velocity",
                "the law must return float64 arrays of shape (M,) or (M, 3)",
            )
        })?,
    };
    if arr.shape() != [m, 3] {
        return Err(LbError::invalid(
            "velocity",
            format!(
                "the law returned shape {:?}, expected ({m},) or ({m}, 3)",
                arr.shape()
            ),
        ));
    }
    let (data, _) = vec2(&arr);
    if data.iter().any(|x| !x.is_finite()) {
        return Err(LbError::Numerical(
            "the velocity law returned non-finite velocities".into(),
        ));
    }
    Ok(Velocities::Vector(
        data.chunks(3).map(|c| [c[0], c[1], c[2]]).collect(),
    ))
}

/// The exact state written by `get_state()` as a core snapshot.
fn snapshot_of(state: &Bound<'_, PyDict>) -> PyResult<Snapshot> {
    Snapshot::from_columns(|k| {
        let Some(item) = state.get_item(k).ok().flatten() else {
            return Ok(None);
        };
        let wrong = || LbError::invalid("state", format!("{k:?} is not a numeric array"));
        if let Ok(a) = item.extract::<PyReadonlyArrayDyn<'_, f64>>() {
            let shape = a.shape().to_vec();
            return Ok(Some(Column::F64(
                a.as_array().iter().copied().collect(),
                shape,
            )));
        }
        if let Ok(a) = item.extract::<PyReadonlyArrayDyn<'_, i64>>() {
            let shape = a.shape().to_vec();
            return Ok(Some(Column::I64(
                a.as_array().iter().copied().collect(),
                shape,
            )));
        }
        Err(wrong())
    })
    .py_err()
}

#[pymethods]
impl PyEvolver {
    #[new]
    /// Every option is given by the public `lbspline_rs.Evolver`, whose defaults come from
    /// `EvolveOptions::default()` through `_core.defaults()`; `stability=None` is the
    /// integrator's default, `sigma=None` unweighted fits, `density=None` no density control.
    #[pyo3(signature = (points, dt, velocity, velocity_params, integrator, core_size, overlap, degree, n_ctrl, sigma, interp_tol, deviation_tol, gs_max_iter, solver, density, refit_always, stability, n_threads=None, state=None, normals=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        points: PyReadonlyArray2<'_, f64>,
        dt: f64,
        velocity: &str,
        velocity_params: Option<PyReadonlyArray1<'_, f64>>,
        integrator: &str,
        core_size: usize,
        overlap: usize,
        degree: usize,
        n_ctrl: usize,
        sigma: Option<f64>,
        interp_tol: f64,
        deviation_tol: f64,
        gs_max_iter: usize,
        solver: &str,
        density: Option<(f64, f64)>,
        refit_always: bool,
        stability: Option<f64>,
        n_threads: Option<usize>,
        state: Option<Bound<'_, PyDict>>,
        normals: Option<PyReadonlyArray2<'_, f64>>,
    ) -> PyResult<Self> {
        let pool = make_pool(n_threads)?;
        let pts = points_of(&points, "points")?;
        let normals = normals.map(|n| points_of(&n, "normals")).transpose()?;
        let law = law_of(velocity, velocity_params)?;
        let o = options(
            dt,
            integrator,
            core_size,
            overlap,
            degree,
            n_ctrl,
            sigma,
            interp_tol,
            deviation_tol,
            gs_max_iter,
            solver,
            density,
            refit_always,
            stability,
        )?;
        // With `state` (from `get_state()`), restore that exact state instead of building anew;
        // `points` must then be its points.
        let inner = match state {
            Some(state) => {
                let snap = snapshot_of(&state)?;
                if snap.points != pts {
                    return Err(PyValueError::new_err(
                        "state: its points differ from `points`",
                    ));
                }
                Evolver::from_snapshot(snap, o).py_err()?
            }
            None => py
                .detach(|| in_pool(&pool, || Evolver::with_normals(pts, normals, o)))
                .py_err()?,
        };
        Ok(PyEvolver { inner, law, pool })
    }

    /// Advance `n` steps; `law` is called for external velocity laws as `law(stage) -> speeds`.
    /// `dt` replaces the Evolver's step for these steps only.
    #[pyo3(signature = (n, law=None, dt=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        n: usize,
        law: Option<Py<PyAny>>,
        dt: Option<f64>,
    ) -> PyResult<()> {
        let rule = self.law.clone();
        if matches!(rule, Law::External) && law.is_none() {
            return Err(PyValueError::new_err(
                "law: an external velocity law needs a callable",
            ));
        }
        let inner = &mut self.inner;
        let pool = &self.pool;
        // An exception raised by the law itself (KeyboardInterrupt included) is re-raised as it
        // is once the step has been rolled back, not turned into a NumericalError.
        let mut raised: Option<PyErr> = None;
        let slot = &mut raised;
        let result = py.detach(|| {
            in_pool(pool, || {
                for _ in 0..n {
                    match &law {
                        Some(f) => {
                            let mut cb =
                                |t: f64, sg: &StageGeometry| -> Result<Velocities, LbError> {
                                    Python::attach(|py| {
                                        let d = stage_dict(py, t, sg)
                                            .map_err(|e| LbError::Numerical(e.to_string()))?;
                                        let out = f.bind(py).call1((d,)).map_err(|e| {
                                            let msg = format!("the velocity law raised: {e}");
                                            *slot = Some(e);
                                            LbError::Numerical(msg)
                                        })?;
                                        velocities_of(&out, sg.positions.len())
                                    })
                                };
                            match dt {
                                Some(dt) => inner.step_by(dt, &rule, Some(&mut cb))?,
                                None => inner.step(&rule, Some(&mut cb))?,
                            }
                        }
                        None => match dt {
                            Some(dt) => inner.step_by(dt, &rule, None)?,
                            None => inner.step(&rule, None)?,
                        },
                    }
                }
                Ok::<(), LbError>(())
            })
        });
        match (result, raised) {
            (Ok(()), _) => Ok(()),
            (Err(_), Some(err)) => {
                // Python >= 3.11: say where it happened; older versions just re-raise.
                let note = format!(
                    "raised by the velocity law during step {} (t = {}); the Evolver keeps the state before that step",
                    self.inner.step_count + 1,
                    self.inner.time
                );
                let _ = err.value(py).call_method1("add_note", (note,));
                Err(err)
            }
            (Err(e), None) => Err(to_py(e)),
        }
    }

    /// Move the data points (same count) and re-solve every net, keeping patches and parameters.
    fn set_points(&mut self, py: Python<'_>, points: PyReadonlyArray2<'_, f64>) -> PyResult<()> {
        let pts = points_of(&points, "points")?;
        let inner = &mut self.inner;
        let pool = &self.pool;
        py.detach(|| in_pool(pool, || inner.set_positions(pts)))
            .py_err()
    }

    /// Hand per-point scalar fields to the core for the next steps (density control maps them).
    fn set_fields(&mut self, fields: Vec<PyReadonlyArray1<'_, f64>>) -> PyResult<()> {
        let n = self.inner.points.len();
        let mut out = Vec::with_capacity(fields.len());
        for (k, f) in fields.iter().enumerate() {
            let v = vec1(f);
            if v.len() != n {
                return Err(PyValueError::new_err(format!(
                    "fields: field {k} has {} values, expected {n} (one per point)",
                    v.len()
                )));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "fields: field {k} holds non-finite values"
                )));
            }
            out.push(v);
        }
        self.inner.fields = out;
        Ok(())
    }

    /// Run density control after steps taken with ``defer_density`` set (fields held by the core are
    /// mapped onto the new cloud).
    fn control_density(&mut self, py: Python<'_>) -> PyResult<()> {
        let inner = &mut self.inner;
        let pool = &self.pool;
        py.detach(|| in_pool(pool, || inner.control_density()))
            .py_err()
    }

    /// Whether steps leave density control to :meth:`control_density`.
    #[getter]
    fn get_defer_density(&self) -> bool {
        self.inner.defer_density
    }

    #[setter]
    fn set_defer_density(&mut self, value: bool) {
        self.inner.defer_density = value;
    }

    /// Take the fields back (one array per field, in the order given), leaving none in the core.
    fn take_fields<'py>(&mut self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        std::mem::take(&mut self.inner.fields)
            .into_iter()
            .map(|f| {
                let n = f.len();
                array(py, f, &[n])
            })
            .collect()
    }

    /// Spread the points evenly along the surface (shape kept) and rebuild the patches.
    fn redistribute(&mut self, py: Python<'_>) -> PyResult<()> {
        let inner = &mut self.inner;
        let pool = &self.pool;
        py.detach(|| in_pool(pool, || inner.redistribute()))
            .py_err()
    }

    #[getter]
    fn time(&self) -> f64 {
        self.inner.time
    }

    #[getter]
    fn step_count(&self) -> u64 {
        self.inner.step_count
    }

    #[getter]
    fn n_points(&self) -> usize {
        self.inner.points.len()
    }

    #[getter]
    fn n_patches(&self) -> usize {
        self.inner.patches.len()
    }

    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array(py, flat(&self.inner.points), &[self.inner.points.len(), 3])
    }

    #[getter]
    fn patch_index<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<i64> = self.inner.core_of.iter().map(|&c| c as i64).collect();
        let n = v.len();
        array(py, v, &[n])
    }

    /// `(normals (N,3), mean (N,), gaussian (N,), principal (N,2))` of the current state.
    fn geometry<'py>(&self, py: Python<'py>) -> PyResult<Arrays4<'py>> {
        let g = py
            .detach(|| in_pool(&self.pool, || self.inner.geometry()))
            .py_err()?;
        let n = g.len();
        let normals: Vec<f64> = g.iter().flat_map(|x| x.normal).collect();
        let principal: Vec<f64> = g.iter().flat_map(|x| [x.k1, x.k2]).collect();
        Ok((
            array(py, normals, &[n, 3])?,
            array(py, g.iter().map(|x| x.mean).collect(), &[n])?,
            array(py, g.iter().map(|x| x.gaussian).collect(), &[n])?,
            array(py, principal, &[n, 2])?,
        ))
    }

    #[getter]
    fn stats(&self) -> HashMap<&'static str, f64> {
        let mut out: HashMap<&'static str, f64> = Stats::NAMES
            .into_iter()
            .zip(self.inner.stats.values())
            .collect();
        // The mean nearest-neighbour spacing against the initial one (refreshed by every step's
        // density control): the resolution that density control holds.
        out.insert(
            "spacing_ratio",
            self.inner.current_spacing / self.inner.spacing,
        );
        out
    }

    /// Every array and scalar of the exact state (for checkpoints).
    fn get_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, column) in self.inner.snapshot().columns() {
            match column {
                Column::F64(v, shape) => d.set_item(name, array(py, v, &shape)?)?,
                Column::I64(v, shape) => d.set_item(name, array(py, v, &shape)?)?,
            }
        }
        Ok(d)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEvolver>()
}
