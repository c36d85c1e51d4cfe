//! Re-parameterizing a patch when its fixed (Lagrangian) parameters no longer suit its points.
//! The members keep the `(u, v)` of construction while the surface deforms; on an anisotropic
//! flow (the ellipsoid rounding off) the points drift within the patch until its spline space no
//! longer holds them: on the ellipsoid (2, 1, 1.5) the post-solve fit error of one patch grew to
//! a large fraction of the spacing, while refitting every step ran on (figures: BENCHMARKS.md,
//! "Rust core comments"). The measured indicator is that fit error: above `REPARAMETERIZE_AT`
//! times the spacing the patch is rebuilt from its members' current positions (new frame,
//! parameters and net; same members, so the core/overlap bookkeeping is untouched), counted in
//! `stats.reparameterizations`.

use rayon::prelude::*;

use super::stage::core_geometry;
use super::state::Evolver;
use super::state::EvolvingPatch;
use crate::error::LbResult;
use crate::geometry::Vec3;
use crate::patch::Patch;

/// Fit error, relative to the point spacing, above which a patch is re-parameterized (well below
/// the fit error that the ellipsoid's degrading patch reached; figures: BENCHMARKS.md, "Rust core
/// comments").
pub const REPARAMETERIZE_AT: f64 = 0.02;

/// Rebuild every patch whose fit error exceeds the indicator; returns how many.
pub fn reparameterize_where_needed(ev: &mut Evolver) -> LbResult<u64> {
    let bound = REPARAMETERIZE_AT * ev.current_spacing.min(ev.spacing);
    if !ev.patches.iter().any(|p| !(p.fit_error <= bound)) {
        return Ok(0);
    }
    let opts = ev.options.patch.clone();
    let points = &ev.points;
    let rebuilt: Vec<LbResult<Option<super::state::EvolvingPatch>>> = ev
        .patches
        .par_iter()
        .map(|p| {
            if p.fit_error <= bound {
                return Ok(None);
            }
            let normals: Vec<Vec3> = core_geometry(p)?.iter().map(|g| g.normal).collect();
            let core = &p.members[..p.n_core];
            let mean = super::redistribute::centroid(
                &core.iter().map(|&m| points[m as usize]).collect::<Vec<_>>(),
            );
            let dist = |m: &u32| {
                let x = points[*m as usize];
                crate::geometry::distance2(&x, &mean)
            };
            let center = *core
                .iter()
                .min_by(|a, b| dist(a).total_cmp(&dist(b)))
                .unwrap_or(&p.members[0]);
            let mut q = Patch::build(points, p.members.clone(), p.n_core, center, &opts)?;
            q.sign = q.sign_against(&normals);
            let mut q = EvolvingPatch::new(q)?;
            q.start_error = p.start_error;
            Ok(Some(q))
        })
        .collect();
    let mut count = 0;
    for (p, r) in ev.patches.iter_mut().zip(rebuilt) {
        if let Some(q) = r? {
            *p = q;
            count += 1;
        }
    }
    ev.stats.reparameterizations += count;
    Ok(count)
}
