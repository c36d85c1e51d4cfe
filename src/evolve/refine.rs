//! Keeping each control net honest after a move: the interpolation error (eq.
//! interpolation_error) against the patch's data and, above the tolerance, Gauss–Seidel on the
//! weighted normal equations warm-started from the moved net.

use rayon::prelude::*;

use super::state::{Evolver, EvolvingPatch, Solver};
use crate::geometry::Vec3;
use crate::linalg::gauss_seidel;
use crate::patch::Patch;
use crate::simd::prefetch_starts;

/// Outcome of [`restore`] over all patches.
#[derive(Debug, Clone, Copy, Default)]
pub struct RestoreReport {
    pub patches_refined: u64,
    pub sweeps: u64,
    pub max_error_before: f64,
    /// Largest post-solve (fit) error: how far the data are from any surface of the patch's space.
    pub max_error_after: f64,
}

/// Everything a patch caches from its knots and member parameters: the Cholesky factor of its
/// normal matrix and the basis where the stages evaluate it. Call after any change of either.
pub fn prepare(p: &mut EvolvingPatch) -> crate::error::LbResult<()> {
    p.patch.factorize();
    rebase(p)
}

/// The stages' caches of a patch whose factor is current: no projector yet, the bases at the
/// core parameters and on the Greville grid.
pub fn rebase(p: &mut EvolvingPatch) -> crate::error::LbResult<()> {
    p.projector = None;
    (p.stage_basis, p.greville_basis) = super::stage::stage_bases(p)?;
    Ok(())
}

/// Solve `(A + eps I) P = B + eps P_current` with the cached factor, one coordinate at a time.
fn direct_solve(p: &mut Patch) -> bool {
    let Some((l, eps)) = p.factor.as_ref() else {
        return false;
    };
    let n = p.normal.n;
    let mut x = vec![0.0; n];
    for d in 0..3 {
        for (i, xi) in x.iter_mut().enumerate() {
            *xi = p.normal.b[i * 3 + d] + eps * p.surface.c[i * 3 + d];
        }
        crate::linalg::cholesky::solve(l, n, &mut x);
        for (i, &xi) in x.iter().enumerate() {
            p.surface.c[i * 3 + d] = xi;
        }
    }
    true
}

/// Pull every patch whose interpolation error exceeds its post-fit error by more than `tol`
/// (absolute length) back to its data. With the direct solver and `cache_projectors`, each patch
/// keeps its least-squares projection for the next stages (`crate::patch::projector`). With `nearest`
/// (one slot per core point, patch by patch) the nearest member of every core point is measured
/// on the way, as density control's `nearest_in_patches` would.
pub fn restore(
    points: &[Vec3],
    patches: &mut [EvolvingPatch],
    tol: f64,
    solver: Solver,
    max_sweeps: usize,
    cache_projectors: bool,
    nearest: Option<&mut [(f64, u32)]>,
) -> RestoreReport {
    // The arrays of each patch's restoration, fetched while the patches before it are restored.
    let ahead: Vec<_> = patches.iter().map(EvolvingPatch::restore_starts).collect();
    let mut slots: Vec<Option<&mut [(f64, u32)]>> = match nearest {
        Some(buf) => super::stage::split_by(buf, patches.iter().map(|p| p.n_core))
            .into_iter()
            .map(Some)
            .collect(),
        None => (0..patches.len()).map(|_| None).collect(),
    };
    let reports: Vec<(bool, u64, f64, f64)> = patches
        .par_iter_mut()
        .zip(slots.par_iter_mut())
        .enumerate()
        .with_min_len(8)
        .map_init(Vec::new, |scratch, (k, (p, slot))| {
            let nearest = slot.take();
            if let Some(next) = ahead.get(k + 2) {
                prefetch_starts(next);
            }
            if solver == Solver::Direct && cache_projectors && p.projector.is_none() {
                p.projector = crate::patch::projector::Projector::new(p);
            }
            if let Some(projector) = &p.projector {
                let threshold = p.fit_error + tol;
                let r = projector.restore(
                    &mut p.patch.surface.c,
                    points,
                    &p.patch.members,
                    threshold,
                    nearest,
                    scratch,
                );
                return match r.after {
                    Some(after) => {
                        p.fit_error = after;
                        (true, 1, r.before, after)
                    }
                    None => (false, 0, r.before, p.fit_error),
                };
            }
            let p = &mut p.patch;
            let targets: Vec<f64> = p.members.iter().flat_map(|&m| points[m as usize]).collect();
            if let Some(out) = nearest {
                let at = |b: usize| [targets[3 * b], targets[3 * b + 1], targets[3 * b + 2]];
                crate::patch::knn::nearest_among(&p.members, at, out);
            }
            let err = p.interpolation_error(&targets);
            if err <= p.fit_error + tol {
                return (false, 0, err, p.fit_error);
            }
            p.normal.set_rhs(&p.design, &p.weights, &targets);
            let sweeps = match solver {
                Solver::Direct if direct_solve(p) => 1,
                _ => {
                    gauss_seidel(&p.normal, &mut p.surface.c, 1e-3 * tol, max_sweeps).sweeps as u64
                }
            };
            p.fit_error = p.interpolation_error(&targets);
            (true, sweeps, err, p.fit_error)
        })
        .collect();
    let mut out = RestoreReport::default();
    for (refined, sweeps, err, after) in reports {
        out.patches_refined += refined as u64;
        out.sweeps += sweeps;
        out.max_error_before = out.max_error_before.max(err);
        out.max_error_after = out.max_error_after.max(after);
    }
    out
}

/// The patch whose fit error grew most over its first fit's, that counted up to `cap`:
/// `(fit_error - min(start_error, cap), fit_error, start_error)`; a NaN error is the worst.
pub fn worst_growth(patches: &[EvolvingPatch], cap: f64) -> (f64, f64, f64) {
    let mut worst = (f64::NEG_INFINITY, 0.0, 0.0);
    for p in patches {
        let growth = p.fit_error - p.start_error.min(cap);
        if growth.is_nan() || (!worst.0.is_nan() && growth > worst.0) {
            worst = (growth, p.fit_error, p.start_error);
        }
    }
    worst
}

impl Evolver {
    /// Move the data points to `points` (same count) and re-solve every net, keeping the patches
    /// and the Lagrangian parameters (used for linearisations of the flow operator).
    pub fn set_positions(&mut self, points: Vec<Vec3>) -> crate::error::LbResult<()> {
        if points.len() != self.points.len() {
            return Err(crate::error::LbError::invalid(
                "points",
                format!(
                    "expected {} points (the evolver's current count), got {}",
                    self.points.len(),
                    points.len()
                ),
            ));
        }
        if let Some(i) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(crate::error::LbError::invalid(
                "points",
                format!("coordinates must be finite, row {i} is {:?}", points[i]),
            ));
        }
        self.points = points;
        let pts = &self.points;
        self.patches.par_iter_mut().for_each(|p| {
            let p = &mut p.patch;
            let targets: Vec<f64> = p.members.iter().flat_map(|&m| pts[m as usize]).collect();
            p.normal.set_rhs(&p.design, &p.weights, &targets);
            if !direct_solve(p) {
                gauss_seidel(&p.normal, &mut p.surface.c, 0.0, 10_000);
            }
            p.fit_error = p.interpolation_error(&targets);
        });
        Ok(())
    }

    /// Absolute interpolation tolerance.
    pub fn interp_tolerance(&self) -> f64 {
        self.options.interp_tol * self.spacing
    }
}
