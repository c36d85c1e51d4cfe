//! Linearly implicit mean curvature flow (Dziuk's scheme on the cloud): MCF is `x_t = s Delta_Gamma x`
//! (the mean curvature vector is `Delta_Gamma x = -(k1 + k2) n`), so with `L` the Laplace–Beltrami
//! matrix of the current surface ([`crate::operators`]) a step solves
//! `(I - dt s L) x+ = x` per coordinate (BiCGSTAB, `L` is not symmetric). This removes the
//! explicit `dt ~ h^2` limit; the time error is backward Euler's (first order). (Measured: BDF2
//! with `L` at the extrapolated `2 x - x-` reached 7.8e-3 on the sphere's radius at dt = 1e-2,
//! t = 0.2, against 9.8e-2, but grew a non-uniform mode from t ~ 0.15, so it is not offered.) The patches and parameters are kept; the nets are re-solved to the
//! moved points by [`Evolver::set_positions`].

use super::state::Evolver;
use crate::error::{LbError, LbResult};
use crate::linalg::bicgstab;
use crate::operators::OperatorOptions;

/// Work of one implicit step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImplicitReport {
    /// BiCGSTAB iterations summed over the three coordinates.
    pub iterations: usize,
    pub max_relative_residual: f64,
}

impl Evolver {
    /// One linearly implicit MCF step of length `options.dt` with speed scale `scale`
    /// (`V = -scale (k1 + k2) n`). On error the state is unchanged.
    pub fn step_semi_implicit(&mut self, scale: f64, tol: f64) -> LbResult<ImplicitReport> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(LbError::invalid(
                "scale",
                format!("the MCF scale must be positive and finite, got {scale}"),
            ));
        }
        let dt = self.options.dt;
        let o = OperatorOptions {
            area_cells: 0,
            ..OperatorOptions::default()
        };
        let lap = self.surface_operators(&o)?.laplacian;
        let a = lap.shifted(1.0, -dt * scale)?;
        let mut next = self.points.clone();
        let mut report = ImplicitReport::default();
        for d in 0..3 {
            let b: Vec<f64> = self.points.iter().map(|x| x[d]).collect();
            // Start from x itself (the solution moves by O(dt)).
            let mut x = b.clone();
            let rep = bicgstab(&a, &b, &mut x, tol, 2000).map_err(|e| {
                LbError::Numerical(format!(
                    "the implicit step's linear solve failed at t = {:.6}: {e}",
                    self.time
                ))
            })?;
            report.iterations += rep.iterations;
            report.max_relative_residual = report.max_relative_residual.max(rep.relative_residual);
            for (p, v) in next.iter_mut().zip(x) {
                p[d] = v;
            }
        }
        if let Some(i) = next.iter().position(|x| !x.iter().all(|v| v.is_finite())) {
            return Err(LbError::Numerical(format!(
                "point {i} is no longer finite after the implicit step at t = {:.6}",
                self.time
            )));
        }
        // Validation only can fail here, before anything changes.
        self.set_positions(next)?;
        self.time += dt;
        self.step_count += 1;
        if self.options.density.is_some() {
            super::density::control(self)?;
        }
        Ok(report)
    }
}
