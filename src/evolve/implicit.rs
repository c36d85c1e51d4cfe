//! Linearly implicit mean curvature flow (Dziuk's scheme on the cloud): MCF is `x_t = s Delta_Gamma x`
//! (the mean curvature vector is `Delta_Gamma x = -(k1 + k2) n`), so with `L(x)` the Laplace–Beltrami
//! matrix of the surface through `x` ([`crate::operators`]) the linearly implicit Euler step
//! `E_h(x)` solves `(I - h s L(x)) x+ = x` per coordinate (BiCGSTAB, `L` is not symmetric). This
//! removes the explicit `dt ~ h^2` limit.
//!
//! Order 1 is that step, `x+ = E_dt(x)` (backward Euler's time error). Order 2 is its Richardson
//! extrapolation (the linearly implicit Euler step has an asymptotic error expansion in `h`, the
//! basis of extrapolation codes such as LIMEX): `f = E_dt(x)`, `m = E_dt/2(E_dt/2(x))`, and
//! `x+ = f + (I - dt s L(x))^-1 2 (m - f)`. The correction `2 (m - f) = O(dt^2)` is smoothed by the
//! full step's own matrix: that changes the local error by `O(dt^3)` only, so the order stays 2,
//! and damps the stiff modes as backward Euler does. (On the sphere, plain extrapolation
//! `2 m - f`, and BDF2 with `L` at the extrapolated `2 x - x-`, grow a non-uniform mode and tear
//! the cloud, while the smoothed correction keeps it round; figures: BENCHMARKS.md, "Rust core
//! comments".) On a sphere of radius r, `L(x) x = -2 x / r^2`, so both orders map r by
//! closed-form recursions ([`sphere_recursion`]), an exact reference for the spatial error.
//!
//! The patches and parameters are kept; the nets are re-solved to the moved points by
//! [`Evolver::set_positions`] (for the half step's matrix, and then put back, so a failed step
//! leaves the state unchanged).

use super::state::Evolver;
use crate::error::{LbError, LbResult};
use crate::geometry::Vec3;
use crate::linalg::{bicgstab, CsrMatrix, SolveReport};
use crate::operators::{FitCache, OperatorOptions};
use rayon::prelude::*;

/// Work of one implicit step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImplicitReport {
    /// BiCGSTAB iterations summed over all solves (three coordinates each).
    pub iterations: usize,
    pub max_relative_residual: f64,
}

/// The radius after one step of order `order` from a sphere of radius `r` (`L x = -2 x / r^2`).
pub fn sphere_recursion(r: f64, dt: f64, scale: f64, order: u8) -> f64 {
    let euler = |r: f64, h: f64| r / (1.0 + 2.0 * h * scale / (r * r));
    let full = euler(r, dt);
    if order == 1 {
        return full;
    }
    let mid = euler(euler(r, 0.5 * dt), 0.5 * dt);
    full + 2.0 * (mid - full) / (1.0 + 2.0 * dt * scale / (r * r))
}

/// The Laplace–Beltrami matrix of `ev`'s surface; a failure names the time and what it means
/// for the flow (on the hand, fingers thinned until a patch's points lay on a line).
fn laplacian(ev: &Evolver, cache: Option<&mut Option<FitCache>>) -> LbResult<CsrMatrix> {
    ev.laplacian_reusing(&OperatorOptions::default(), cache)
        .map_err(|e| match e {
            LbError::Numerical(msg) => LbError::Numerical(format!(
                "the implicit step at t = {:.6} could not build the Laplace-Beltrami matrix: {msg}. \
                 A patch whose points no longer span a surface is a thin part thinned to a line \
                 (a singularity of the flow is near there) or a torn cloud. The last good state is kept",
                ev.time
            )),
            other => other,
        })
}

/// Solve `a y = b` per coordinate, starting from `guess` or else from `b` (the solution moves by
/// O(dt)); the three solves run in parallel, each exactly as it would alone. The residual is
/// brought to `tol` relative to `reference` (the positions; `b` itself if `None`): a small
/// correction added to positions needs the positions' absolute accuracy, not its own relative one.
/// The report's residuals are relative to the same reference.
fn solve3(
    a: &CsrMatrix,
    b: &[Vec3],
    guess: Option<&[Vec3]>,
    reference: Option<&[Vec3]>,
    tol: f64,
    time: f64,
    rep: &mut ImplicitReport,
) -> LbResult<Vec<Vec3>> {
    let norm = |v: &[Vec3], d: usize| v.iter().map(|x| x[d] * x[d]).sum::<f64>().sqrt();
    let solved: Vec<(Vec<f64>, f64, SolveReport)> = (0..3)
        .into_par_iter()
        .map(|d| {
            let rhs: Vec<f64> = b.iter().map(|x| x[d]).collect();
            let mut x = match guess {
                Some(g) => g.iter().map(|x| x[d]).collect(),
                None => rhs.clone(),
            };
            // `ratio` = |b| / |reference|: the solver's own tolerance is relative to |b|.
            let (ratio, own_tol) = match reference.map(|r| (norm(b, d), norm(r, d))) {
                Some((nb, nr)) if nb > 0.0 && nr > 0.0 => {
                    let ratio = nb / nr;
                    (ratio, (tol / ratio).min(RELATIVE_TOL_CAP))
                }
                _ => (1.0, tol),
            };
            let r = bicgstab(a, &rhs, &mut x, own_tol, 2000).map_err(|e| {
                LbError::Numerical(format!(
                    "the implicit step's linear solve failed at t = {time:.6}: {e}"
                ))
            })?;
            Ok((x, ratio, r))
        })
        .collect::<LbResult<_>>()?;
    let mut out = vec![[0.0; 3]; b.len()];
    for (d, (x, ratio, r)) in solved.into_iter().enumerate() {
        rep.iterations += r.iterations;
        rep.max_relative_residual = rep.max_relative_residual.max(r.relative_residual * ratio);
        for (p, v) in out.iter_mut().zip(x) {
            p[d] = v;
        }
    }
    Ok(out)
}

/// The loosest relative tolerance [`solve3`] gives a solve whose right side is small against its
/// reference: the correction is still solved to three digits of its own.
const RELATIVE_TOL_CAP: f64 = 1e-3;

/// Mean curvature flow keeps a closed surface inside its convex hull (the avoidance principle), so
/// inside the bounding box of the state before the step: points of `next` farther than
/// `ESCAPE_SPACINGS` spacings outside it mean that the step diverged (a growing mode of the
/// Laplacian, or a cloud that is not a closed surface), and the step is refused with the points
/// named, before anything changes.
fn escaped(before: &[Vec3], next: &[Vec3], spacing: f64, t: f64) -> LbResult<()> {
    let slack = ESCAPE_SPACINGS * spacing;
    let out = super::bounds::outside(before, next, slack);
    if out.is_empty() || !(slack.is_finite()) {
        return Ok(());
    }
    let far = out.iter().map(|e| e.1).fold(0.0, f64::max);
    let names: Vec<String> = out.iter().take(8).map(|e| e.0.to_string()).collect();
    Err(LbError::Numerical(format!(
        "the implicit step at t = {t:.6} moved {} point(s) out of the surface's bounding box (points {}{}, \
         up to {far:.3e} out, {:.1} spacings): mean curvature flow never leaves it, so the step diverged. \
         The last good state is kept; try a smaller dt, or check that the cloud samples a closed surface",
        out.len(),
        names.join(", "),
        if out.len() > 8 { ", ..." } else { "" },
        far / spacing
    )))
}

/// Spacings outside the bounding box from which [`escaped`] refuses a step. The discrete flow
/// stayed inside the box on the sphere (2000 points), ellipsoid (2000) and torus (3000, before its
/// pinch at t ~ 0.045) at dt = 1e-3 and 1e-2, both semi-implicit orders (measured 2026-12-18).
const ESCAPE_SPACINGS: f64 = 1.0;

impl Evolver {
    /// The Laplace–Beltrami matrix of the surface through `points` on the current patches and
    /// parameters: the nets are re-solved to `points` and then the moving parts put back, so that
    /// the state is as before (bit for bit: a net's re-solve starts from the current one, paper eq.
    /// gauss_seidel_update). Cheaper than re-solving a copy of the whole state.
    fn laplacian_at(
        &mut self,
        points: Vec<Vec3>,
        cache: &mut Option<FitCache>,
    ) -> LbResult<CsrMatrix> {
        let saved = super::stage::Moving::save(self);
        let lap = self
            .set_positions(points)
            .and_then(|()| laplacian(self, Some(cache)));
        saved.restore(self);
        lap
    }

    /// One linearly implicit MCF step of length `options.dt` with speed scale `scale`
    /// (`V = -scale (k1 + k2) n`), of time order `order` (1: linearly implicit Euler, 2: its
    /// smoothed Richardson extrapolation, see the module notes). An error before the motion
    /// leaves the state unchanged; through `Evolver::step` any error does.
    pub fn step_semi_implicit(
        &mut self,
        scale: f64,
        tol: f64,
        order: u8,
    ) -> LbResult<ImplicitReport> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(LbError::invalid(
                "scale",
                format!("the MCF scale must be positive and finite, got {scale}"),
            ));
        }
        if !(order == 1 || order == 2) {
            return Err(LbError::invalid(
                "order",
                format!("must be 1 or 2, got {order}"),
            ));
        }
        let (dt, t) = (self.options.dt, self.time);
        let mut report = ImplicitReport::default();
        let normals = self.facing_normals()?;
        let facing = super::collapse::facing_pairs(&self.points, &normals, &mut self.neighbours);
        // Order 2 builds a second matrix at the half step, on the same patches: it takes this
        // one's per-point fits over (`FitCache`), which saves a third of its cost.
        let mut cache = None;
        if self.area_check {
            self.seed_least_area();
        }
        let lap = laplacian(self, (order == 2).then_some(&mut cache))?;
        let full_matrix = lap.shifted(1.0, -dt * scale)?;
        let next = if order == 1 {
            solve3(&full_matrix, &self.points, None, None, tol, t, &mut report)?
        } else {
            let half = solve3(
                &lap.shifted(1.0, -0.5 * dt * scale)?,
                &self.points,
                None,
                None,
                tol,
                t,
                &mut report,
            )?;
            // The full step and the second half step both end near `2 half - x` (each is
            // `x + dt L x + O(dt^2)`): a start that saves the solves a third of their iterations.
            let guess: Vec<Vec3> = half
                .iter()
                .zip(&self.points)
                .map(|(h, x)| [2.0 * h[0] - x[0], 2.0 * h[1] - x[1], 2.0 * h[2] - x[2]])
                .collect();
            let full = solve3(
                &full_matrix,
                &self.points,
                Some(&guess),
                None,
                tol,
                t,
                &mut report,
            )?;
            let lap_mid = self.laplacian_at(half.clone(), &mut cache)?;
            let mid = solve3(
                &lap_mid.shifted(1.0, -0.5 * dt * scale)?,
                &half,
                Some(&guess),
                None,
                tol,
                t,
                &mut report,
            )?;
            let corr: Vec<Vec3> = mid
                .iter()
                .zip(&full)
                .map(|(m, f)| {
                    [
                        2.0 * (m[0] - f[0]),
                        2.0 * (m[1] - f[1]),
                        2.0 * (m[2] - f[2]),
                    ]
                })
                .collect();
            let smooth = solve3(
                &full_matrix,
                &corr,
                None,
                Some(&self.points),
                tol,
                t,
                &mut report,
            )?;
            full.iter()
                .zip(&smooth)
                .map(|(f, c)| [f[0] + c[0], f[1] + c[1], f[2] + c[2]])
                .collect()
        };
        if let Some(i) = next.iter().position(|x| !x.iter().all(|v| v.is_finite())) {
            return Err(LbError::Numerical(format!(
                "point {i} is no longer finite after the implicit step at t = {t:.6}"
            )));
        }
        let crossings = super::collapse::crossed(&facing, &normals, &next);
        self.check_crossings(crossings, facing, t, dt)?;
        escaped(&self.points, &next, self.current_spacing, t)?;
        // Validation only can fail here, before anything changes.
        let start = if self.area_check {
            self.points.clone()
        } else {
            Vec::new()
        };
        self.set_positions(next)?;
        // MCF shrinks the area (tearing.rs); a failure leaves the moved state, as below.
        if self.area_check {
            self.check_area(t, &start, self.step_count + 1)?;
        }
        self.time += dt;
        self.step_count += 1;
        // (A failure here leaves the moved state; `Evolver::step` restores the one before.)
        if self.options.density.is_some() && !self.defer_density {
            super::density::control(self)?;
        }
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_out_of_the_box_is_named_and_one_inside_passes() {
        let before: Vec<Vec3> = vec![[0.0; 3], [1.0, 1.0, 1.0], [1.0, 0.0, 0.5]];
        let mut next = before.clone();
        next[1] = [0.9, 0.95, 1.0];
        assert!(escaped(&before, &next, 0.1, 0.0).is_ok());
        next[2] = [1.25, 0.0, 0.5];
        let e = escaped(&before, &next, 0.1, 0.5).unwrap_err().to_string();
        assert!(e.contains("points 2") && e.contains("t = 0.5"), "{e}");
        next[2] = [1.05, 0.0, 0.5]; // within one spacing: the discrete flow's slack
        assert!(escaped(&before, &next, 0.1, 0.0).is_ok());
    }
}
