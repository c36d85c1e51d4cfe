//! The public defaults, read from the Rust option structs' `Default` impls (their one home,
//! docs/architecture.md, Defaults): the Python signatures of `estimate_geometry`, `Evolver` and
//! `surface_operators` take their default values from `_core.defaults()`, and the `_core`
//! functions themselves state none.

use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::evolve::{EvolveOptions, Integrator, Solver};
use crate::operators::OperatorOptions;
use crate::patch::{Evaluation, Options as PatchOptions, Orientation, Weighting};

fn sigma_of(w: Weighting) -> Option<f64> {
    match w {
        Weighting::Gaussian { sigma } => Some(sigma),
        Weighting::Uniform => None,
    }
}

fn evaluation_name(e: Evaluation) -> &'static str {
    match e {
        Evaluation::Patch => "patch",
        Evaluation::Point => "point",
    }
}

/// `{"estimate_geometry": {...}, "evolver": {...}, "surface_operators": {...}}` with the public
/// parameter names and values (`None` where the public default is `None`).
#[pyfunction]
fn defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let out = PyDict::new(py);

    let g = PatchOptions::default();
    let d = PyDict::new(py);
    d.set_item("core_size", g.core_size)?;
    d.set_item("overlap", g.overlap)?;
    d.set_item("degree", g.fit.degree)?;
    d.set_item("mode", "lsq")?;
    d.set_item(
        "weights",
        if sigma_of(g.weights).is_some() {
            "gaussian"
        } else {
            "uniform"
        },
    )?;
    d.set_item("sigma", sigma_of(g.weights))?;
    d.set_item("evaluate", evaluation_name(g.evaluation))?;
    d.set_item("refine_tol", g.refine_tol)?;
    d.set_item("max_refine", g.max_refine)?;
    d.set_item(
        "orient",
        match g.orientation {
            Orientation::Outward => "outward",
            _ => unreachable!("the default orientation is outward"),
        },
    )?;
    // By mode (`FitOptions::default_sweep_above`).
    d.set_item("sweep_above", py.None())?;
    d.set_item("sweep_steps", g.fit.sweep_steps)?;
    d.set_item("sigma_min_tol", g.fit.sigma_min_tol)?;
    d.set_item("kappa_max", g.fit.kappa_max)?;
    let c = g
        .coarse
        .expect("the static estimate refits coarse patches by default");
    d.set_item("refit_above", c.above)?;
    d.set_item("refit_residual", c.residual)?;
    d.set_item("refit_overlap", c.overlap)?;
    d.set_item("refit_sigma", c.sigma)?;
    out.set_item("estimate_geometry", d)?;

    let e = EvolveOptions::default();
    let d = PyDict::new(py);
    d.set_item("integrator", e.integrator.name())?;
    d.set_item("core_size", e.patch.core_size)?;
    d.set_item("overlap", e.patch.overlap)?;
    d.set_item("degree", e.patch.fit.degree)?;
    d.set_item("n_ctrl", e.patch.fit.n_ctrl)?;
    d.set_item("sigma", sigma_of(e.patch.weights))?;
    d.set_item("interp_tol", e.interp_tol)?;
    d.set_item(
        "deviation_tol",
        e.deviation_tol.is_finite().then_some(e.deviation_tol),
    )?;
    d.set_item("gs_max_iter", e.gs_max_iter)?;
    d.set_item(
        "solver",
        match e.solver {
            Solver::Direct => "direct",
            Solver::GaussSeidel => "gauss-seidel",
        },
    )?;
    d.set_item("density", "auto")?;
    d.set_item("auto_density", crate::evolve::state::AUTO_DENSITY)?;
    d.set_item("refit", if e.refit_always { "always" } else { "never" })?;
    // By integrator and degree (`Integrator::default_stability`).
    d.set_item("stability", py.None())?;
    d.set_item("integrators", Integrator::NAMES.to_vec())?;
    out.set_item("evolver", d)?;

    let p = PatchOptions::flow();
    let o = OperatorOptions::default();
    let d = PyDict::new(py);
    d.set_item("core_size", p.core_size)?;
    d.set_item("overlap", p.overlap)?;
    d.set_item("degree", p.fit.degree)?;
    d.set_item("sigma", o.sigma)?;
    d.set_item("evaluate", evaluation_name(o.evaluation))?;
    d.set_item("area_cells", o.area_cells)?;
    d.set_item("stabilize", o.stabilize)?;
    out.set_item("surface_operators", d)?;

    // The winding-number outward test of a component (`Reorient`), which the scale-out repeats
    // over the tile graph.
    let r = crate::patch::reorient::Reorient::default();
    let d = PyDict::new(py);
    d.set_item("samples", r.winding_samples)?;
    d.set_item("terms", r.winding_terms)?;
    d.set_item("margin", r.winding_margin)?;
    out.set_item("winding", d)?;
    // The point-by-point sign tree (`Reorient`): its neighbours and the cost above which its
    // edges separate segments; the scale-out splits a tile's units of signs at the same cut.
    let d = PyDict::new(py);
    d.set_item("k", r.k)?;
    d.set_item("cut", r.cut)?;
    out.set_item("signs", d)?;
    Ok(out)
}

/// The default substep factor of an integrator for patches of `degree`
/// (`Integrator::default_stability`).
#[pyfunction]
fn default_stability(integrator: &str, degree: usize) -> PyResult<f64> {
    let i = Integrator::from_name(integrator).ok_or_else(|| {
        pyo3::exceptions::PyValueError::new_err(format!(
            "integrator: expected one of {:?}, got {integrator:?}",
            Integrator::NAMES
        ))
    })?;
    Ok(i.default_stability(degree))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(defaults, m)?)?;
    m.add_function(wrap_pyfunction!(default_stability, m)?)?;
    Ok(())
}
