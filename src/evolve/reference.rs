//! Every point's reference spacing for density control (paper section 3.6; the uneven starts of
//! docs/architecture.md, Data flow of a time step): the per-core nearest-neighbour measure that
//! density control reads each step, and the start's local spacing that it holds each point to.

use rayon::prelude::*;

use super::state::Evolver;
use crate::geometry::Vec3;
use crate::patch::knn::nearest_among;

/// Nearest neighbour of every point among its core patch's members (section 3.6's per-core
/// density measure): the cloud's nearest neighbour whenever that lies in the patch, which it does
/// for points inside their patch's member ball (a test checks every point of evolved clouds); a
/// few contiguous distances per point instead of a kd-tree over the whole cloud every step.
pub fn nearest_in_patches(ev: &Evolver) -> Vec<(f64, u32)> {
    let total: usize = ev.patches.iter().map(|p| p.n_core).sum();
    let mut cores = vec![(f64::INFINITY, 0u32); total];
    let slots = super::stage::split_by(&mut cores, ev.patches.iter().map(|p| p.n_core));
    ev.patches
        .par_iter()
        .zip(slots)
        .with_min_len(8)
        .for_each_init(Vec::new, |members: &mut Vec<Vec3>, (p, slot)| {
            members.clear();
            members.extend(p.members.iter().map(|&m| ev.points[m as usize]));
            nearest_among(&p.members, |b| members[b], slot);
        });
    super::stage::gather_cores(ev, &cores)
}

/// Local-to-mean spacing ratios within which a start counts as even (every point's reference
/// scale 1: one global spacing, as in paper section 3.6), about 4/3 either way. Each core patch's
/// mean spacing over the mean, lowest and highest: the Fibonacci sphere 0.98–1.02 (4890 points),
/// spheres jittered by 25 % of the spacing 0.91–1.08 (uniform) and 0.82–1.12 (Gaussian), the
/// paper's ellipsoid 0.84–1.10, the bear's vertices 0.79–1.23: those runs keep the global rule
/// bit for bit. Real meshes' vertices are denser where the shape is finer (the hand 0.66–2.00,
/// the cow 0.33–2.29), and with one global `d_min` the first step thinned 15 % of the hand's
/// points and evened the rest until its fingers' patches tore (t = 0.0007; figures:
/// BENCHMARKS.md, "Density control on uneven starts"). Uniformly random samples reach 0.6–1.5 at
/// 2000–20000 points and take the local rule, which holds them as the global one did (a random
/// unit sphere of 2000 points under MCF to t = 0.1: r = 0.77454 either way).
pub const EVEN_BAND: (f64, f64) = (0.75, 1.33);

/// Every point's reference spacing as a multiple of the mean (`ev.spacing`): on an even start
/// (every core patch's mean nearest-neighbour distance over its members within [`EVEN_BAND`] of
/// the mean) all 1, otherwise its core patch's ratio (a patch's worth of points, so that the
/// sampling's point-to-point jitter averages out). Density control removes and inserts against
/// `d_min s_i` and `d_max s_i` and relaxes against the same local spacing, so the start's density
/// is what it holds.
pub fn reference_scale(ev: &Evolver) -> Vec<f64> {
    let n = ev.points.len();
    if ev.options.density.is_none() {
        return vec![1.0; n];
    }
    let near = nearest_in_patches(ev);
    let h = ev.spacing;
    let local: Vec<f64> = ev
        .patches
        .iter()
        .map(|p| {
            let sum: f64 = p.members.iter().map(|&m| near[m as usize].0).sum();
            let r = sum / p.members.len().max(1) as f64 / h;
            if r.is_finite() && r > 0.0 {
                r
            } else {
                1.0
            }
        })
        .collect();
    if local
        .iter()
        .all(|r| (EVEN_BAND.0..=EVEN_BAND.1).contains(r))
    {
        return vec![1.0; n];
    }
    ev.core_of.iter().map(|&k| local[k as usize]).collect()
}
