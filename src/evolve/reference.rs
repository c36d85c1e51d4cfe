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

/// The normals of a core patch's members turning more than this far (45°) from their mean mark
/// its points of an uneven start as under-resolved: a patch's worth of points spans more than an
/// eighth of a turn. There the start's close and wide pairs are its resolution (a mesh's
/// vertices crowd where the shape is fine: the hand's fingers, the cow's tail), and removal and
/// insertion keep to each point's own start spacing ([`start_spacing`]). Elsewhere they are
/// sampling noise, thinned at the first event as the global rule does: a random sphere keeping
/// its close pairs took its explicit steps semi-implicitly (89 of 100 at `dt = 1e-3`) and
/// re-patched 67 times to t = 0.1, against 13 with them thinned (r = 0.77434, exact 0.77460).
/// Over 38 nearest neighbours
/// (with `estimate_geometry`'s normals) a random unit sphere of 2000 points turns at most 20°,
/// the random ellipsoid (2, 1, 1.5) 37°, while 93 % of the hand's and the cow's vertices turn
/// 40° or more, 81 % of the camel's, all of the dino's, 29 % of the diplodocus' and 24 % of the
/// bear's (an even start: not used). Curvature times spacing, tried first, failed where it is
/// needed: on a randomly sampled thin torus the patches' curvatures ran from a fifth to 7 times
/// the exact one.
pub const UNDER_RESOLVED_COS: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// Every point's own spacing at the start as a multiple of the mean: its nearest-neighbour
/// distance where the start is uneven (`scale`, its [`reference_scale`], not all 1) and the point
/// under-resolved ([`UNDER_RESOLVED_COS`]), else its reference scale (all 1 on an even start).
/// Density control removes a point only below `d_min` times the smaller of this and its
/// reference scale, and inserts only above `d_max` times the larger, so that no event happens
/// there before the flow has moved a point as far from its own start spacing as `d_min` and
/// `d_max` allow: with the patch's spacing alone the first event (step 1) thinned what the start
/// had closer than that, with no motion to call for it (89 of the hand's 1197 vertices, 404 of
/// the cow's 2903; figures: BENCHMARKS.md, "Density control: no events from the start").
/// Clamping the reference scale itself to this spacing was tried first and dropped: relaxation
/// then set off insertions between close pairs (a random sphere grew from 2000 to 2611 points
/// while it shrank).
pub fn start_spacing(ev: &Evolver, scale: &[f64]) -> Vec<f64> {
    if scale.iter().all(|&s| s == 1.0) {
        return vec![1.0; scale.len()];
    }
    let h = ev.spacing;
    let Ok(geometry) = ev.geometry() else {
        return scale.to_vec();
    };
    // Per patch: whether its members' normals turn past UNDER_RESOLVED_COS from their mean.
    let coarse: Vec<bool> = ev
        .patches
        .par_iter()
        .map(|p| {
            let mut mean = [0.0; 3];
            for &m in &p.members {
                let n = geometry[m as usize].normal;
                (0..3).for_each(|d| mean[d] += n[d]);
            }
            let len = crate::geometry::norm(&mean);
            !(len > 0.0)
                || p.members.iter().any(|&m| {
                    let n = geometry[m as usize].normal;
                    !(crate::geometry::dot(&n, &mean) / len >= UNDER_RESOLVED_COS)
                })
        })
        .collect();
    nearest_in_patches(ev)
        .iter()
        .zip(scale)
        .zip(&ev.core_of)
        .map(|((&(d, _), &s), &k)| {
            let r = d / h;
            if r.is_finite() && r > 0.0 && coarse[k as usize] {
                r
            } else {
                s
            }
        })
        .collect()
}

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
