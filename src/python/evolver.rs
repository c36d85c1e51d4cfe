//! Binding of the Rust evolver: `_core.Evolver`. The public `lbspline_rs.Evolver` wraps it
//! (argument checks, velocity laws, run loop, progress, checkpoints).

use std::collections::HashMap;

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::{array, vec1, vec2};
use super::errors::{to_py, IntoPyResult};
use super::pool::{in_pool, make_pool};
use crate::error::LbError;
use crate::evolve::snapshot::Snapshot;
use crate::evolve::{EvolveOptions, Evolver, Integrator, Law, Solver, StageGeometry, Velocities};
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
    stability: f64,
) -> PyResult<EvolveOptions> {
    let integrator = match integrator {
        "euler" => Integrator::Euler,
        "ssprk3" => Integrator::Ssprk3,
        other => {
            return Err(PyValueError::new_err(format!(
                "integrator: expected 'euler' or 'ssprk3', got {other:?}"
            )))
        }
    };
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
        ..PatchOptions::default()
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
        patch,
        interp_tol,
        deviation_tol,
        gs_max_iter,
        solver,
        density,
        refit_always,
        repatch_below: 1.2,
        stability,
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
    let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
        state
            .get_item(k)?
            .ok_or_else(|| PyValueError::new_err(format!("state: missing {k:?}")))
    };
    let f1 = |k: &str| -> PyResult<Vec<f64>> {
        Ok(vec1(&get(k)?.extract::<PyReadonlyArray1<'_, f64>>()?))
    };
    let i1 = |k: &str| -> PyResult<Vec<usize>> {
        let a: PyReadonlyArray1<'_, i64> = get(k)?.extract()?;
        a.as_array()
            .iter()
            .map(|&x| {
                usize::try_from(x)
                    .map_err(|_| PyValueError::new_err(format!("state: negative entry in {k:?}")))
            })
            .collect()
    };
    let points: PyReadonlyArray2<'_, f64> = get("points")?.extract()?;
    let uv: PyReadonlyArray2<'_, f64> = get("uv")?.extract()?;
    let scalars = f1("scalars")?;
    let st = f1("stats")?;
    if scalars.len() != 5 || st.len() != 9 {
        return Err(PyValueError::new_err("state: malformed scalars or stats"));
    }
    let snap = Snapshot {
        points: points_of(&points, "state")?,
        time: scalars[0],
        step_count: scalars[1] as u64,
        spacing: scalars[2],
        degree: scalars[3] as usize,
        current_spacing: scalars[4],
        member_offsets: i1("member_offsets")?,
        members: i1("members")?.into_iter().map(|m| m as u32).collect(),
        uv: vec2(&uv).0.chunks(2).map(|c| [c[0], c[1]]).collect(),
        weights: f1("weights")?,
        n_core: i1("n_core")?,
        knot_offsets_u: i1("knot_offsets_u")?,
        knots_u: f1("knots_u")?,
        knot_offsets_v: i1("knot_offsets_v")?,
        knots_v: f1("knots_v")?,
        ctrl_offsets: i1("ctrl_offsets")?,
        ctrl: f1("ctrl")?,
        sign: f1("sign")?,
        radius: f1("radius")?,
        fit_error: f1("fit_error")?,
        frame: f1("frame")?,
        map: f1("map")?,
        stats: crate::evolve::Stats {
            gauss_seidel_patches: st[0] as u64,
            gauss_seidel_sweeps: st[1] as u64,
            max_interp_error: st[2],
            knot_insertions: st[3] as u64,
            points_removed: st[4] as u64,
            points_inserted: st[5] as u64,
            repatches: st[6] as u64,
            substeps: st[7] as u64,
            reparameterizations: st[8] as u64,
        },
    };
    Ok(snap)
}

#[pymethods]
impl PyEvolver {
    #[new]
    #[pyo3(signature = (points, dt, velocity, velocity_params=None, integrator="euler", core_size=6, overlap=30, degree=4, n_ctrl=5, sigma=Some(0.5), interp_tol=1e-6, deviation_tol=0.25, gs_max_iter=200, solver="direct", density=None, refit_always=false, stability=0.0, n_threads=None, state=None))]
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
        stability: f64,
        n_threads: Option<usize>,
        state: Option<Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let pool = make_pool(n_threads)?;
        let pts = points_of(&points, "points")?;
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
                .detach(|| in_pool(&pool, || Evolver::new(pts, o)))
                .py_err()?,
        };
        Ok(PyEvolver { inner, law, pool })
    }

    /// Advance `n` steps; `law` is called for external velocity laws as `law(stage) -> speeds`.
    #[pyo3(signature = (n=1, law=None))]
    fn step(&mut self, py: Python<'_>, n: usize, law: Option<Py<PyAny>>) -> PyResult<()> {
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
                            inner.step(&rule, Some(&mut cb))?;
                        }
                        None => inner.step(&rule, None)?,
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
        let s = &self.inner.stats;
        HashMap::from([
            ("gauss_seidel_patches", s.gauss_seidel_patches as f64),
            ("gauss_seidel_sweeps", s.gauss_seidel_sweeps as f64),
            ("max_interp_error", s.max_interp_error),
            ("knot_insertions", s.knot_insertions as f64),
            ("points_removed", s.points_removed as f64),
            ("points_inserted", s.points_inserted as f64),
            ("repatches", s.repatches as f64),
            ("substeps", s.substeps as f64),
            ("reparameterizations", s.reparameterizations as f64),
        ])
    }

    /// Every array and scalar of the exact state (for checkpoints).
    fn get_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.snapshot();
        let d = PyDict::new(py);
        let u = |v: &[usize]| v.iter().map(|&x| x as i64).collect::<Vec<i64>>();
        d.set_item("points", array(py, flat(&s.points), &[s.points.len(), 3])?)?;
        d.set_item(
            "scalars",
            array(
                py,
                vec![
                    s.time,
                    s.step_count as f64,
                    s.spacing,
                    s.degree as f64,
                    s.current_spacing,
                ],
                &[5],
            )?,
        )?;
        d.set_item(
            "member_offsets",
            array(py, u(&s.member_offsets), &[s.member_offsets.len()])?,
        )?;
        d.set_item(
            "members",
            array(
                py,
                s.members.iter().map(|&m| m as i64).collect::<Vec<_>>(),
                &[s.members.len()],
            )?,
        )?;
        d.set_item(
            "uv",
            array(
                py,
                s.uv.iter().flat_map(|q| *q).collect::<Vec<_>>(),
                &[s.uv.len(), 2],
            )?,
        )?;
        d.set_item("weights", array(py, s.weights.clone(), &[s.weights.len()])?)?;
        d.set_item("n_core", array(py, u(&s.n_core), &[s.n_core.len()])?)?;
        d.set_item(
            "knot_offsets_u",
            array(py, u(&s.knot_offsets_u), &[s.knot_offsets_u.len()])?,
        )?;
        d.set_item("knots_u", array(py, s.knots_u.clone(), &[s.knots_u.len()])?)?;
        d.set_item(
            "knot_offsets_v",
            array(py, u(&s.knot_offsets_v), &[s.knot_offsets_v.len()])?,
        )?;
        d.set_item("knots_v", array(py, s.knots_v.clone(), &[s.knots_v.len()])?)?;
        d.set_item(
            "ctrl_offsets",
            array(py, u(&s.ctrl_offsets), &[s.ctrl_offsets.len()])?,
        )?;
        d.set_item("ctrl", array(py, s.ctrl.clone(), &[s.ctrl.len()])?)?;
        d.set_item("sign", array(py, s.sign.clone(), &[s.sign.len()])?)?;
        d.set_item("radius", array(py, s.radius.clone(), &[s.radius.len()])?)?;
        d.set_item(
            "fit_error",
            array(py, s.fit_error.clone(), &[s.fit_error.len()])?,
        )?;
        d.set_item("frame", array(py, s.frame.clone(), &[s.frame.len()])?)?;
        d.set_item("map", array(py, s.map.clone(), &[s.map.len()])?)?;
        let st = &s.stats;
        d.set_item(
            "stats",
            array(
                py,
                vec![
                    st.gauss_seidel_patches as f64,
                    st.gauss_seidel_sweeps as f64,
                    st.max_interp_error,
                    st.knot_insertions as f64,
                    st.points_removed as f64,
                    st.points_inserted as f64,
                    st.repatches as f64,
                    st.substeps as f64,
                    st.reparameterizations as f64,
                ],
                &[9],
            )?,
        )?;
        Ok(d)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEvolver>()
}
