//! The row limiter of the Laplace–Beltrami matrix (issue 19): where a point's row is unsafe after
//! the hourglass penalty (hourglass.rs), it is blended towards a positive-weight stencil.
//!
//! A fitted row `L_i` is high order but has negative off-diagonal weights. On even samplings their
//! mass stays below the diagonal's (`q_i = sum_{j != i} max(-L_ij, 0) / |L_ii|` is at most 1.05 on
//! the Fibonacci sphere of 4890 points, 1.6 on the built-in torus of 3000), and the spectrum is clean.
//! Where a fit is poor (a patch across a thin part, an uneven or coarse sampling) the row's diagonal
//! turns positive or its negative weights outgrow it (`q_i` of 5–20 on the ellipsoid's bad points,
//! unbounded on real meshes), and the growing modes of the matrix live on those rows (their
//! eigenvectors have an inverse participation ratio of 1–3 there). A row with non-negative
//! off-diagonal weights summing to `-L_ii` cannot carry a growing mode (Gershgorin), so the limiter
//! replaces `L_i` by `(1 - theta_i) L_i + theta_i P_i`, with `theta_i` rising smoothly from 0 at
//! `q_i = LIMIT_FROM` to 1 at `LIMIT_TO`, and `P_i` the positive stencil that is exact for the
//! Laplacian of linear and quadratic functions in the tangent plane as far as non-negative weights
//! allow (a non-negative least-squares fit). Rows of even samplings are untouched, so the operator
//! keeps its order there (docs/architecture.md, Stability).

use crate::geometry::{cross, dot, norm, Vec3};
use crate::patch::frame::Frame;

/// `q_i` up to which a row is kept as fitted: above the largest value on the Fibonacci sphere
/// (1.05 at 4890 points) and the 99th percentile on the built-in torus (1.25 at 3000). With the
/// ramp at 1.75..3.5, jittered and 10:1 uneven spheres kept one growing mode in 5 of 18 draws, on
/// small clusters of rows with `q` of 1.0–2.7 (figures: BENCHMARKS.md, "Stable operators (issue 19)").
pub const LIMIT_FROM: f64 = 1.25;
/// `q_i` from which the row is the positive stencil alone.
pub const LIMIT_TO: f64 = 2.0;
/// Neighbours of the positive stencil: the nearest members on the point's side of the patch.
const STENCIL: usize = 12;
/// Members farther out of the tangent plane than this (sine of the elevation angle) are on another
/// sheet (across a thin part) and are left out of the positive stencil.
const MAX_ELEVATION: f64 = 0.7;
/// Ridge of the non-negative fit, growing with the distance, so that the nearest members carry the
/// stencil when several fits are equally exact.
const RIDGE: f64 = 1e-2;
/// Coordinate-descent sweeps of the non-negative fit (12 unknowns; converged to ~1e-10 long before).
const SWEEPS: usize = 400;

/// Negative-weight ratio `q_i` of a row (`f64::INFINITY` when the diagonal is not negative).
pub fn negative_ratio(row: &[(usize, f64)], diag: usize) -> f64 {
    let mut d = 0.0;
    let mut neg = 0.0;
    for &(j, w) in row {
        if j == diag {
            d += w;
        } else if w < 0.0 {
            neg -= w;
        }
    }
    if d < 0.0 {
        neg / -d
    } else {
        f64::INFINITY
    }
}

/// Blend weight `theta` of a row with ratio `q` (smoothstep from `LIMIT_FROM` to `LIMIT_TO`).
pub fn blend(q: f64) -> f64 {
    smoothstep(q, LIMIT_FROM, LIMIT_TO)
}

/// 0 up to `from`, 1 from `to`, the cubic smoothstep between: the ramp of a limiter's blend (this
/// row limiter's and the area rows', area.rs).
pub fn smoothstep(q: f64, from: f64, to: f64) -> f64 {
    if q <= from {
        return 0.0;
    }
    if q >= to {
        return 1.0;
    }
    let t = (q - from) / (to - from);
    t * t * (3.0 - 2.0 * t)
}

/// Positive stencil at `x` with tangent vectors `su`, `sv`: `(index, weight)` over the candidate
/// neighbours `(index, position)` (the point itself excluded), off-diagonal weights only; empty only
/// without candidates.
///
/// A poor fit can have a poor tangent plane too: when fewer than three candidates lie near it, the
/// PCA plane of the nearest candidates takes its place, and then every candidate is taken. Where
/// the non-negative fit finds no weights at all, the stencil is the umbrella `w_j = 4 / (k r_j^2)`,
/// exact for `|x|^2`.
pub fn positive_stencil(
    x: &Vec3,
    su: &Vec3,
    sv: &Vec3,
    candidates: &[(usize, Vec3)],
) -> Vec<(usize, f64)> {
    let mut near = Vec::new();
    if let Some(frame) = tangent_frame(su, sv) {
        near = in_plane(x, &frame, candidates, MAX_ELEVATION);
    }
    if near.len() < 3 {
        let mut by_distance: Vec<(f64, usize)> = candidates
            .iter()
            .enumerate()
            .map(|(a, &(_, q))| (crate::geometry::distance2(&q, x), a))
            .collect();
        by_distance.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut local: Vec<Vec3> = by_distance
            .iter()
            .take(STENCIL)
            .map(|&(_, a)| candidates[a].1)
            .collect();
        local.push(*x);
        if let Some(f) = Frame::pca(&local) {
            near = in_plane(x, &f.axes, candidates, MAX_ELEVATION);
            if near.len() < 3 {
                near = in_plane(x, &f.axes, candidates, f64::INFINITY);
            }
        }
    }
    if near.is_empty() {
        return Vec::new();
    }
    let h = near.iter().map(|e| e.0).sum::<f64>() / near.len() as f64;
    let k = near.len();
    // Constraints sum_j w_j m(u_j, v_j) = (Delta m)(0) for m = u, v, u^2, v^2, uv, in units of h.
    let rows: Vec<[f64; 5]> = near
        .iter()
        .map(|&(_, _, u, v)| {
            let (u, v) = (u / h, v / h);
            [u, v, u * u, v * v, u * v]
        })
        .collect();
    let target = [0.0, 0.0, 2.0, 2.0, 0.0];
    // Gram matrix Q = C^T C + ridge and right side C^T b of the non-negative least squares.
    let mut q = vec![0.0; k * k];
    let mut rhs = vec![0.0; k];
    for a in 0..k {
        for b in 0..k {
            q[a * k + b] = (0..5).map(|c| rows[a][c] * rows[b][c]).sum();
        }
        let ra = near[a].0 / h;
        q[a * k + a] += RIDGE * (1.0 + ra * ra);
        rhs[a] = (0..5).map(|c| rows[a][c] * target[c]).sum();
    }
    let mut w = vec![0.0; k];
    for _ in 0..SWEEPS {
        for a in 0..k {
            let g: f64 = (0..k).map(|b| q[a * k + b] * w[b]).sum::<f64>() - rhs[a];
            w[a] = (w[a] - g / q[a * k + a]).max(0.0);
        }
    }
    if w.iter().all(|&x| x <= 0.0) {
        // The umbrella: sum_j w_j r_j^2 = 4 = Delta |x|^2.
        for (a, e) in near.iter().enumerate() {
            w[a] = 4.0 * h * h / (k as f64 * e.0 * e.0);
        }
    }
    let scale = 1.0 / (h * h);
    near.iter()
        .zip(w)
        .filter(|(_, w)| *w > 0.0)
        .map(|(e, w)| (e.1, w * scale))
        .collect()
}

/// Orthonormal `[e1, e2, n]` from the surface derivatives (`None` when they are degenerate).
fn tangent_frame(su: &Vec3, sv: &Vec3) -> Option<[Vec3; 3]> {
    let n = cross(su, sv);
    let nn = norm(&n);
    let nu = norm(su);
    if !(nn > 0.0 && nu > 0.0 && nn.is_finite() && nu.is_finite()) {
        return None;
    }
    let n = [n[0] / nn, n[1] / nn, n[2] / nn];
    let e1 = [su[0] / nu, su[1] / nu, su[2] / nu];
    Some([e1, cross(&n, &e1), n])
}

/// `STENCIL` candidates whose offset from `x` rises at most `max_elevation` (sine) out of the plane
/// `axes[0..2]`, balanced round `x`: the nearest `PER_SECTOR` of each of `SECTORS` equal angular
/// sectors of the plane, then the nearest of the rest up to `STENCIL`; `(distance, index, u, v)`,
/// nearest first.
///
/// The nearest alone lie on one side where the density jumps (a coarse point by a 3:1 seam: its
/// twelve nearest were the fine side's), and no non-negative stencil over one side is exact for
/// the linear functions, so the limited rows there missed `Delta x` by a median 130 % (BENCHMARKS.md,
/// "The limiter at a density seam"). Where the nearest already surround the point (`MAX_GAP`)
/// they are the stencil's points.
fn in_plane(
    x: &Vec3,
    axes: &[Vec3; 3],
    candidates: &[(usize, Vec3)],
    max_elevation: f64,
) -> Vec<(f64, usize, f64, f64)> {
    let mut near: Vec<(f64, usize, f64, f64)> = candidates
        .iter()
        .filter_map(|&(j, q)| {
            let d = [q[0] - x[0], q[1] - x[1], q[2] - x[2]];
            let r = norm(&d);
            if !(r > 0.0) || dot(&d, &axes[2]).abs() > max_elevation * r {
                return None;
            }
            Some((r, j, dot(&d, &axes[0]), dot(&d, &axes[1])))
        })
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    if near.len() <= STENCIL || widest_gap(&near[..STENCIL]) <= MAX_GAP {
        near.truncate(STENCIL);
        return near;
    }
    let sector = |u: f64, v: f64| {
        let a = v.atan2(u) + std::f64::consts::PI; // [0, 2 pi]
        ((a / std::f64::consts::TAU * SECTORS as f64) as usize).min(SECTORS - 1)
    };
    let mut count = [0usize; SECTORS];
    let mut take = vec![false; near.len()];
    let mut taken = 0;
    for (a, e) in near.iter().enumerate() {
        let s = sector(e.2, e.3);
        if count[s] < PER_SECTOR {
            count[s] += 1;
            take[a] = true;
            taken += 1;
        }
    }
    for t in take.iter_mut() {
        if taken >= STENCIL {
            break;
        }
        if !*t {
            *t = true;
            taken += 1;
        }
    }
    // The nearest of the balanced set, when the sectors alone gave more than the stencil holds.
    let mut out: Vec<(f64, usize, f64, f64)> = near
        .into_iter()
        .zip(take)
        .filter_map(|(e, t)| t.then_some(e))
        .collect();
    out.truncate(STENCIL);
    out
}

/// Angular sectors of the balanced stencil, and the nearest candidates taken from each.
const SECTORS: usize = 6;
const PER_SECTOR: usize = 2;
/// The nearest `STENCIL` are kept as they are where no angle round the point wider than this
/// (radians, 60 degrees: one sector) is empty of them: they surround it, and nearer points keep
/// the stencil's second-order error smaller (balancing every limited row of the 2000-point
/// ellipsoid raised its worst `Delta x` error from 1.1e-2 to 1.6e-2; keeping the nearest up to a
/// 120-degree gap left rows on the fine side of the 3:1 seam 0.42 off).
const MAX_GAP: f64 = std::f64::consts::FRAC_PI_3;

/// The widest empty angle round the origin between the plane offsets `(u, v)` of `near`.
fn widest_gap(near: &[(f64, usize, f64, f64)]) -> f64 {
    let mut a: Vec<f64> = near.iter().map(|e| e.3.atan2(e.2)).collect();
    a.sort_by(f64::total_cmp);
    let wrap = a
        .first()
        .zip(a.last())
        .map_or(std::f64::consts::TAU, |(lo, hi)| {
            lo + std::f64::consts::TAU - hi
        });
    a.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max)
}

/// Blend `row` (global indices, diagonal `diag`) with the positive stencil `pos` by `theta`, and
/// put the row sum back to zero on the diagonal.
pub fn limit(row: &mut Vec<(usize, f64)>, diag: usize, pos: &[(usize, f64)], theta: f64) {
    for e in row.iter_mut() {
        e.1 *= 1.0 - theta;
    }
    for &(j, w) in pos {
        match row.iter_mut().find(|e| e.0 == j) {
            Some(e) => e.1 += theta * w,
            None => row.push((j, theta * w)),
        }
    }
    let s: f64 = row.iter().filter(|e| e.0 != diag).map(|e| e.1).sum();
    match row.iter_mut().find(|e| e.0 == diag) {
        Some(e) => e.1 = -s,
        None => row.push((diag, -s)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_positive_stencil_is_exact_on_a_square_grid() {
        // The 8 neighbours of a unit grid point: the five-point stencil (weights 1) is exact for
        // the quadratics and non-negative, so the fit must find an exact non-negative stencil.
        let mut c = Vec::new();
        for (j, (a, b)) in [
            (-1, -1),
            (-1, 0),
            (-1, 1),
            (0, -1),
            (0, 1),
            (1, -1),
            (1, 0),
            (1, 1),
        ]
        .into_iter()
        .enumerate()
        {
            c.push((j, [a as f64 * 0.1, b as f64 * 0.1, 0.0]));
        }
        let s = positive_stencil(&[0.0; 3], &[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &c);
        assert!(s.iter().all(|e| e.1 > 0.0));
        // Laplacian of u^2 + 3 v^2 + uv + u is 8 at the origin.
        let f = |p: &Vec3| p[0] * p[0] + 3.0 * p[1] * p[1] + p[0] * p[1] + p[0];
        let lap: f64 = s.iter().map(|&(j, w)| w * (f(&c[j].1) - 0.0)).sum();
        assert!((lap - 8.0).abs() < 8.0 * 1e-2, "{lap}");
    }

    #[test]
    fn a_point_by_a_density_seam_gets_a_stencil_round_it() {
        // Twenty near neighbours on the fine side (v < 0) and six three times farther on the
        // coarse side: the twelve nearest are all fine, and a non-negative stencil over them
        // cannot be exact for v. The balanced choice reaches the coarse side.
        let mut c: Vec<(usize, Vec3)> = (0..20)
            .map(|j| {
                let a = -std::f64::consts::PI * (j as f64 + 0.5) / 20.0;
                let r = 0.1 * (1.0 + 0.02 * j as f64);
                (j, [r * a.cos(), r * a.sin(), 0.0])
            })
            .collect();
        for j in 0..6 {
            let a = std::f64::consts::PI * (j as f64 + 0.5) / 6.0;
            c.push((20 + j, [0.3 * a.cos(), 0.3 * a.sin(), 0.0]));
        }
        let s = positive_stencil(&[0.0; 3], &[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &c);
        assert!(s.iter().any(|e| e.0 >= 20), "no coarse-side point in {s:?}");
        // Exact for u, v and |x|^2 as far as the fit's ridge allows (the nearest twelve alone: two
        // weights, Σ w v = -10).
        let moment = |f: &dyn Fn(&Vec3) -> f64| s.iter().map(|&(j, w)| w * f(&c[j].1)).sum::<f64>();
        let (mu, mv) = (moment(&|p| p[0]), moment(&|p| p[1]));
        let m2 = moment(&|p| p[0] * p[0] + p[1] * p[1]);
        assert!(mu.abs() < 0.2 && mv.abs() < 0.2, "first moments {mu}, {mv}");
        assert!((m2 - 4.0).abs() < 0.1, "{m2}");
    }

    #[test]
    fn members_across_a_thin_part_are_left_out() {
        let mut c: Vec<(usize, Vec3)> = (0..8)
            .map(|j| {
                let a = j as f64 * std::f64::consts::FRAC_PI_4;
                (j, [0.1 * a.cos(), 0.1 * a.sin(), 0.0])
            })
            .collect();
        c.push((8, [0.0, 0.0, 0.05]));
        let s = positive_stencil(&[0.0; 3], &[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &c);
        assert!(s.iter().all(|e| e.0 != 8));
    }

    #[test]
    fn a_wrong_tangent_plane_falls_back_to_the_pca_plane() {
        // Neighbours in the z = 0 plane, the fit's plane given as x = 0: the PCA plane is used.
        let c: Vec<(usize, Vec3)> = (0..8)
            .map(|j| {
                let a = j as f64 * std::f64::consts::FRAC_PI_4;
                (j, [0.1 * a.cos(), 0.1 * a.sin(), 0.0])
            })
            .collect();
        let s = positive_stencil(&[0.0; 3], &[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0], &c);
        assert_eq!(s.len(), 8);
        let f = |p: &Vec3| p[0] * p[0] + p[1] * p[1];
        let lap: f64 = s.iter().map(|&(j, w)| w * f(&c[j].1)).sum();
        assert!((lap - 4.0).abs() < 4.0 * 1e-2, "{lap}");
    }

    #[test]
    fn limiting_keeps_zero_row_sums_and_leaves_good_rows() {
        assert_eq!(blend(1.0), 0.0);
        assert_eq!(blend(LIMIT_TO), 1.0);
        let mut row = vec![(0, -4.0), (1, 3.0), (2, -2.0), (3, 3.0)];
        let q = negative_ratio(&row, 0);
        assert!((q - 0.5).abs() < 1e-15);
        limit(&mut row, 0, &[(1, 1.0), (4, 2.0)], 0.5);
        let s: f64 = row.iter().map(|e| e.1).sum();
        assert!(s.abs() < 1e-15);
        assert_eq!(negative_ratio(&[(0, 1.0), (1, -1.0)], 0), f64::INFINITY);
    }
}
