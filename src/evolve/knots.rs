//! Knot insertion on the evolving nets (paper section 3.4, Definition "Greville-based deviation
//! approximation"): where `max_ij |P_ij - S(u_i^G, v_j^G)|` exceeds `deviation_tol` times the
//! patch's current size, a knot is inserted at the Greville abscissae of the worst control point
//! (Boehm's eq. refined_control_point: the surface is unchanged) and the patch's design, normal
//! equations and cached bases are rebuilt for the larger net. The members keep their parameters.

use rayon::prelude::*;

use super::state::{Evolver, EvolvingPatch};
use crate::bspline::insert_knot_surface;
use crate::error::LbResult;
use crate::patch::refine::insertion_at_greville;

/// At most this many knots are added per direction beyond the initial net: the patch's data
/// (core + overlap) must keep determining the control points.
pub const MAX_EXTRA_KNOTS: usize = 2;

/// Greville deviation of a 3-D net and the control point `(i, j)` where it is largest.
pub fn greville_deviation(p: &EvolvingPatch) -> (f64, usize, usize) {
    let mut s = vec![0.0; p.greville_basis.rows() * 3];
    if p.surface
        .grid_derivatives(&p.greville_basis, 0, &mut s)
        .is_err()
    {
        return (f64::NAN, 0, 0);
    }
    let nv = p.surface.tv.n_coef();
    let mut best = (0.0, 0, 0);
    for (k, (x, c)) in s
        .chunks_exact(3)
        .zip(p.surface.c.chunks_exact(3))
        .enumerate()
    {
        let d = ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2) + (x[2] - c[2]).powi(2)).sqrt();
        if d > best.0 {
            best = (d, k / nv, k % nv);
        }
    }
    best
}

/// One insertion in every patch whose deviation exceeds `deviation_tol * radius * scale`
/// (`scale`: current over initial spacing, so that the test follows the patch as it shrinks or
/// grows). Returns the number of insertions.
pub fn insert_where_deviating(ev: &mut Evolver) -> LbResult<u64> {
    let scale = ev.current_spacing / ev.spacing;
    let tol = ev.options.deviation_tol;
    if tol.is_infinite() {
        return Ok(0);
    }
    let n_ctrl = ev.options.patch.fit.n_ctrl;
    let opts = ev.options.patch.clone();
    let points = &ev.points;
    let inserted: Vec<LbResult<bool>> = ev
        .patches
        .par_iter_mut()
        .with_min_len(8)
        .map(|p| {
            let (dev, i, j) = greville_deviation(p);
            let room = p.surface.tu.n_coef() < n_ctrl + MAX_EXTRA_KNOTS
                || p.surface.tv.n_coef() < n_ctrl + MAX_EXTRA_KNOTS;
            if !(dev > tol * p.radius * scale) || !room {
                return Ok(false);
            }
            let Some(dir) = insertion_at_greville(&p.surface, i, j) else {
                return Ok(false);
            };
            let dir = limit_to_room(dir, p, n_ctrl + MAX_EXTRA_KNOTS);
            let Some(dir) = dir else {
                return Ok(false);
            };
            p.surface = insert_knot_surface(&p.surface, dir)?;
            p.patch.refresh(points, &opts)?;
            super::refine::rebase(p)?;
            Ok(true)
        })
        .collect();
    let mut count = 0;
    for r in inserted {
        count += r? as u64;
    }
    ev.stats.knot_insertions += count;
    Ok(count)
}

/// Drop the direction(s) whose net already has `cap` control points.
fn limit_to_room(
    dir: crate::bspline::SurfaceDirection,
    p: &EvolvingPatch,
    cap: usize,
) -> Option<crate::bspline::SurfaceDirection> {
    use crate::bspline::SurfaceDirection::*;
    let (room_u, room_v) = (p.surface.tu.n_coef() < cap, p.surface.tv.n_coef() < cap);
    match dir {
        Both(u, v) if room_u && room_v => Some(Both(u, v)),
        Both(u, _) | U(u) if room_u => Some(U(u)),
        Both(_, v) | V(v) if room_v => Some(V(v)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::super::state::Integrator;
    use super::super::tests::{fibonacci_sphere, options};
    use super::*;

    #[test]
    fn insertion_keeps_every_surface_and_counts() {
        let mut o = options(1e-3, Integrator::Euler);
        o.density = None;
        o.deviation_tol = 1e-6; // every patch deviates by more than this
        let mut ev = Evolver::new(fibonacci_sphere(600, 1.0), o).unwrap();
        let before = ev.geometry().unwrap();
        let n = insert_where_deviating(&mut ev).unwrap();
        assert_eq!(n as usize, ev.patches.len());
        assert_eq!(ev.stats.knot_insertions, n);
        let after = ev.geometry().unwrap();
        for (a, b) in before.iter().zip(&after) {
            assert!((a.mean - b.mean).abs() < 1e-9 * a.mean.abs());
            for d in 0..3 {
                assert!((a.normal[d] - b.normal[d]).abs() < 1e-10);
            }
        }
        // The net grows by one control point per direction, up to the cap.
        for _ in 0..2 * MAX_EXTRA_KNOTS {
            insert_where_deviating(&mut ev).unwrap();
        }
        let cap = ev.options.patch.fit.n_ctrl + MAX_EXTRA_KNOTS;
        for p in &ev.patches {
            assert!(p.surface.tu.n_coef() <= cap && p.surface.tv.n_coef() <= cap);
        }
        // and the evolution goes on from the refined nets.
        let law = super::super::law::Law::MeanCurvature { scale: 1.0 };
        ev.step(&law, None).unwrap();
    }
}
