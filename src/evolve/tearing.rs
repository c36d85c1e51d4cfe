//! A torn cloud under mean curvature flow (docs/architecture.md, Singularities of the flow). MCF
//! only ever shrinks a surface's area (`dA/dt = -int H^2 dA`), so a state whose patched surface
//! is much larger than the least area the flow has reached did not follow the flow: points flew
//! apart (a thin part past its collapse, a resampling of a part the patches no longer hold), and
//! the patches that hold them now span the gaps between them.
//!
//! The area is the one the surface operators integrate (`crate::operators::area::patch_areas`).
//! Every state of an MCF step is measured against the least area reached so far
//! (`Stats::least_area`, checkpointed): after the motion, and before density control or the
//! thinning of a collapsing part puts its new patches in place. The measure itself wanders on a
//! hard start, whose patches fit the coarse parts badly: on the dino's vertices it rose to 1.24
//! times the least area within its first 2e-4 and came back, and then a resampling doubled it,
//! after which the motion took it to 20 times (BENCHMARKS.md, "A torn cloud's area").

use crate::error::{LbError, LbResult};
use crate::geometry::Vec3;
use crate::operators::area::patch_areas;
use crate::patch::Patch;

/// A state of MCF whose area exceeds this multiple of the least area reached is torn: above the
/// wandering of a hard start's measure (1.24 on the dino), below what a tear does at once (2.0 on
/// the dino, and 4.5 to 12 in one motion after it).
pub const TORN_AREA: f64 = 1.5;

/// Quadrature cells per parameter direction of the check's area (6 x 6 Gauss points each; the
/// surface operators' weights take 4): a check to a few per cent needs less.
pub const AREA_CELLS: usize = 2;

/// A state after a motion is measured where the step carried some point farther than this many
/// mean spacings, and after every [`AREA_EVERY`]-th step: smaller moves tilt a patch's surface by
/// about as much per spacing, which changes its area by a few per cent, not by half, while the
/// points that tear a cloud fly many spacings (the dino's). Measured at every step, the check
/// cost 5 times an explicit step of the 4890-point sphere (0.05 against 0.01 s: the patches'
/// blending functions and their quadrature). Resamplings are always measured (their new patches
/// cost more than the check). Both rules depend only on the state and the step number, so a
/// checkpoint continues as the run would.
pub const MOVED_SPACINGS: f64 = 0.5;

/// Steps of MCF between measurements of a slow flow's area, which keep the least area current.
pub const AREA_EVERY: u64 = 16;

/// Whether a point moved from `before` to `after` by more than [`MOVED_SPACINGS`] `spacing`s
/// (a non-finite move counts).
pub fn moved_far(before: &[Vec3], after: &[Vec3], spacing: f64) -> bool {
    let bound = MOVED_SPACINGS * spacing;
    let bound2 = bound * bound;
    before.len() != after.len()
        || before
            .iter()
            .zip(after)
            .any(|(a, b)| !(crate::geometry::distance2(a, b) <= bound2))
}

/// Places named in the error, at most, and core points of the current state per place.
const PLACES: usize = 3;
const NAMED: usize = 8;

/// Every patch's share of the area of the patched surface.
pub fn areas<P: AsRef<Patch> + Sync>(patches: &[P]) -> Vec<f64> {
    let patches: Vec<&Patch> = patches.iter().map(|p| p.as_ref()).collect();
    patch_areas(&patches, AREA_CELLS)
}

/// Take the area `shares` of a state of MCF reached from `time` by `event` (its `patches` over
/// its `points`) against the least area reached, `least` (0: none yet, and then this one is the
/// first), lowering `least` where the state passes. A state whose area is more than
/// [`TORN_AREA`] times `least` is refused (shares that are not finite count for nothing): the
/// error names the patches with the most area per point (where the points flew apart) by place,
/// and by their core points where `indexed` (the state's points are the ones the caller keeps on
/// failure).
pub fn check<P: AsRef<Patch>>(
    least: &mut f64,
    patches: &[P],
    points: &[Vec3],
    shares: &[f64],
    time: f64,
    event: &str,
    indexed: bool,
) -> LbResult<()> {
    // A patch whose support degenerates (no radius left: a patch of a part thinned to a point)
    // has no share to measure; the dino's vertices have such patches in states that go on well.
    let a: f64 = shares.iter().filter(|s| s.is_finite()).sum();
    if !(a > 0.0) {
        return Ok(()); // nothing measured
    }
    if *least == 0.0 {
        *least = a;
        return Ok(());
    }
    if a <= TORN_AREA * *least {
        *least = least.min(a);
        return Ok(());
    }
    // Patches by area per core point (ties by index): where the points flew apart.
    let mut order: Vec<(f64, usize)> = shares
        .iter()
        .zip(patches)
        .enumerate()
        .filter(|(_, (s, _))| s.is_finite())
        .map(|(k, (s, p))| (s / p.as_ref().n_core.max(1) as f64, k))
        .collect();
    order.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    let mut places = Vec::new();
    let mut named: Vec<String> = Vec::new();
    for &(_, k) in order.iter().take(PLACES) {
        let p = patches[k].as_ref();
        let Some(&i) = p.members.first() else {
            continue;
        };
        let x = points[i as usize];
        places.push(format!("({:.4}, {:.4}, {:.4})", x[0], x[1], x[2]));
        if indexed {
            named.extend(
                p.members[..p.n_core]
                    .iter()
                    .take(NAMED.saturating_sub(named.len()))
                    .map(|i| i.to_string()),
            );
        }
    }
    let points_named = if named.is_empty() {
        String::new()
    } else {
        format!(" (points {}, ...)", named.join(", "))
    };
    Err(LbError::Numerical(format!(
        "the cloud tore at t = {time:.6}: {event} left the area of its patched surface at {a:.4e}, \
         {:.2} times the least area it had reached ({:.4e}), most near {}{points_named}, under \
         mean curvature flow, which only ever shrinks it. Points flew apart there (a thin part \
         past its collapse, or a patch that no longer holds its part of the surface); the last \
         good state is kept",
        a / *least,
        *least,
        places.join(", "),
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolve::state::{Evolver, Integrator};
    use crate::evolve::tests::options;
    use crate::geometry::fibonacci_sphere;

    fn sphere() -> Evolver {
        Evolver::new(
            fibonacci_sphere(1200, 1.0),
            options(1e-3, Integrator::Euler),
        )
        .unwrap()
    }

    /// The check's coarse quadrature gives the sphere's area to well within its tolerance.
    #[test]
    fn the_check_measures_the_sphere_s_area() {
        let ev = sphere();
        let a: f64 = areas(&ev.patches).iter().sum();
        let exact = 4.0 * std::f64::consts::PI;
        assert!((a / exact - 1.0).abs() < 1e-3, "{a} vs {exact}");
    }

    /// The first state sets the least area; shrinking lowers it and growth within the bound
    /// keeps it; growth beyond it, or an area no longer finite, is refused, naming the patch with
    /// the most area per point first.
    #[test]
    fn the_least_area_ratchets_and_growth_beyond_it_is_refused() {
        let ev = sphere();
        let shares = areas(&ev.patches);
        let total: f64 = shares.iter().sum();
        let mut least = 0.0;
        let go = |least: &mut f64, s: &[f64]| {
            check(
                least,
                &ev.patches,
                &ev.points,
                s,
                0.25,
                "the step's motion",
                true,
            )
        };
        go(&mut least, &shares).unwrap();
        assert_eq!(least, total);
        let shrunk: Vec<f64> = shares.iter().map(|a| 0.8 * a).collect();
        go(&mut least, &shrunk).unwrap();
        assert!((least / (0.8 * total) - 1.0).abs() < 1e-12);
        let mut grown = shrunk.clone();
        let k = shares.len() / 2;
        grown[k] += 0.4 * least; // 1.4 times: within the bound, the least area kept
        go(&mut least, &grown).unwrap();
        assert!((least / (0.8 * total) - 1.0).abs() < 1e-12);
        grown[k] += 0.2 * least; // 1.6 times
        let e = go(&mut least, &grown).unwrap_err().to_string();
        let p: &Patch = ev.patches[k].as_ref();
        let x = ev.points[p.members[0] as usize];
        assert!(
            e.contains("at t = 0.250000") && e.contains("tore") && e.contains("1.60 times"),
            "{e}"
        );
        assert!(
            e.contains(&format!(
                "most near ({:.4}, {:.4}, {:.4})",
                x[0], x[1], x[2]
            )) && e.contains(&format!("(points {}, ", p.members[0])),
            "the grown patch is named first: {e}"
        );
        // A share that cannot be measured counts for nothing, either way.
        let mut nan = grown.clone();
        nan[k] = f64::NAN;
        go(&mut least, &nan).unwrap();
        let rest: f64 = nan.iter().filter(|s| s.is_finite()).sum();
        assert_eq!(least, rest.min(0.8 * total));
        let mut unset = 0.0;
        go(&mut unset, &[f64::NAN; 3]).unwrap();
        assert_eq!(unset, 0.0, "nothing measured sets nothing");
    }
}
