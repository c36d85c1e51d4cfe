//! Even sampling after density control. Removing one point of every pair closer than `d_min`
//! (the literal reading of paper section 3.6) punches holes into a regular cloud as it shrinks:
//! on a shrunk Fibonacci sphere the pairwise rule removed most of the points at once and left
//! one-sided neighbourhoods, whose curvature operator had spurious growing modes far above the
//! physical rate. Here removal is a Poisson-disk thinning (no two kept points closer than
//! `d_min`, visited in index order), followed by a few sweeps of tangential repulsion that move
//! points along the surface to even out the spacing, which brings the same cloud's largest rate
//! close to the physical one (figures: BENCHMARKS.md, "Rust core comments").
//!
//! A thinned cloud's sampling also fluctuates at long wavelengths, which moves the centroid of
//! the points (figures: BENCHMARKS.md, "Rust core comments") and with it every centroid-based
//! measure of the shape; a last tangential shift of the sampling restores the centroid that the
//! points had before the event ([`keep_centroid`]).
//!
//! Each sweep moves points in their tangent plane and puts them back on the surface with a
//! projection supplied by the caller (the evolver projects onto the point's core patch), so the
//! shape is kept to the accuracy of the patch fits.

use std::num::NonZero;

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use rayon::prelude::*;

use crate::geometry::{distance, dot, Vec3};
use crate::patch::patching::Tree;

/// Sweeps of tangential repulsion after a density event.
pub const RELAX_SWEEPS: usize = 20;
/// Neighbours that push a point.
const NEIGHBOURS: usize = 6;
/// Neighbours closer than this multiple of the mean neighbour distance push.
const PUSH_RADIUS: f64 = 1.2;
/// Step of each sweep as a fraction of the mean neighbour distance.
const STEP: f64 = 0.3;

/// Poisson-disk thinning: `true` for the points to remove so that no two kept points are closer
/// than `d_min` (greedy in index order, so the result does not depend on the thread count).
pub fn thin(points: &[Vec3], d_min: f64) -> Vec<bool> {
    thin_scaled(points, d_min, None, None)
}

/// [`thin`] with a disk per pair: `i` and `j` may not be closer than `d_min min(s_i, s_j)`,
/// `s` the points' reference scales (`None`: all 1, the same arithmetic as [`thin`]), so that a
/// cloud whose density varies is thinned against its own local spacing (the smaller of the two:
/// a dense part's points are not thinned by a coarser neighbour's disk). With `normals`, points
/// that face away from each other (the two sides of a thin part) never conflict: on the hand the
/// disks reached across the fingers and took 81 points of their far sides in the first event.
pub fn thin_scaled(
    points: &[Vec3],
    d_min: f64,
    scale: Option<&[f64]>,
    normals: Option<&[Vec3]>,
) -> Vec<bool> {
    let tree: Tree = ImmutableKdTree::new_from_slice(points);
    let mut removed = vec![false; points.len()];
    for i in 0..points.len() {
        if removed[i] {
            continue;
        }
        let reach = match scale {
            None => d_min,
            Some(s) => d_min * s[i],
        };
        for n in tree.within_unsorted::<SquaredEuclidean>(&points[i], reach * reach) {
            let j = n.item as usize;
            let disk = match scale {
                None => d_min,
                Some(s) => d_min * s[i].min(s[j]),
            };
            let facing_away = normals.is_some_and(|nm| dot(&nm[i], &nm[j]) < 0.0);
            if j != i && n.distance < disk * disk && !facing_away {
                removed[j] = true;
            }
        }
    }
    removed
}

/// Candidate neighbours for the sweeps: the `CANDIDATES` nearest points of every point when the
/// kd-tree was last built, and the distance of the farthest (`reach`). Points move little per
/// sweep, so the tree is rebuilt only when a point's candidates can no longer be proven to hold
/// its `NEIGHBOURS` nearest: every other point was at least `reach` away at the build and has
/// come closer by at most twice the largest displacement since.
struct Candidates {
    built_at: Vec<Vec3>,
    lists: Vec<[u32; CANDIDATES]>,
    reach: Vec<f64>,
}

/// Candidate neighbours kept per point (the kd-tree query of a rebuild).
const CANDIDATES: usize = 16;

impl Candidates {
    fn new(points: &[Vec3]) -> Self {
        let tree: Tree = ImmutableKdTree::new_from_slice(points);
        let k = NonZero::new(CANDIDATES + 1).unwrap();
        let (lists, reach) = points
            .par_iter()
            .with_min_len(256)
            .enumerate()
            .map(|(i, p)| {
                let mut list = [i as u32; CANDIDATES];
                let mut reach = f64::INFINITY;
                let found = tree.nearest_n::<SquaredEuclidean>(p, k);
                // With fewer points than candidates every point is one and nothing lies beyond.
                let full = found.len() == CANDIDATES + 1;
                for (slot, n) in list
                    .iter_mut()
                    .zip(found.iter().filter(|n| n.item as usize != i))
                {
                    *slot = n.item;
                    reach = n.distance.sqrt();
                }
                (list, if full { reach } else { f64::INFINITY })
            })
            .unzip();
        Candidates {
            built_at: points.to_vec(),
            lists,
            reach,
        }
    }

    /// The `NEIGHBOURS` nearest other points of every point (distance, index), nearest first,
    /// ties by index; the same sets as a fresh kd-tree query.
    fn nearest(&mut self, points: &[Vec3]) -> Vec<Neighbours> {
        if let Some(near) = self.pick(points, false) {
            return near;
        }
        *self = Candidates::new(points);
        self.pick(points, true)
            .expect("fresh candidate lists are trusted")
    }

    /// The nearest candidates of every point, or `None` when some point's set is not proven
    /// (unless `trusted`: the lists were just queried at these positions). Every point has at
    /// least `NEIGHBOURS` other candidates since the cloud has more than `NEIGHBOURS` points.
    fn pick(&self, points: &[Vec3], trusted: bool) -> Option<Vec<Neighbours>> {
        let moved = points
            .par_iter()
            .zip(&self.built_at)
            .with_min_len(1024)
            .map(|(p, q)| distance(p, q))
            .reduce(|| 0.0, f64::max);
        self.lists
            .par_iter()
            .zip(&self.reach)
            .with_min_len(256)
            .enumerate()
            .map(|(i, (list, &reach))| {
                let mut near = [(f64::INFINITY, usize::MAX); CANDIDATES];
                for (slot, &j) in near
                    .iter_mut()
                    .zip(list.iter().filter(|&&j| j as usize != i))
                {
                    *slot = (distance(&points[i], &points[j as usize]), j as usize);
                }
                near.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let mut out = [(0.0, 0); NEIGHBOURS];
                out.copy_from_slice(&near[..NEIGHBOURS]);
                (trusted || out[NEIGHBOURS - 1].0 < reach - 2.0 * moved).then_some(out)
            })
            .collect()
    }
}

/// The `NEIGHBOURS` nearest other points of a point: (distance, index), nearest first.
type Neighbours = [(f64, usize); NEIGHBOURS];

/// Move `points` tangentially to even out their spacing (Jacobi sweeps, deterministic): each sweep
/// pushes every point away from its nearest neighbours within the tangent plane of `normals[i]`,
/// then `project(&mut state[i], x)` puts point `i` back on the surface (the state carries what
/// the projection needs from one sweep to the next, the evolver's patch parameters).
///
/// With `local = (s, active)`, reference scales (density.rs) and the points that may move, the
/// pair `i, j` is pushed against the spacing `h (s_i + s_j) / (2 mean s)` instead of the mean
/// `h`, and only the active points move (the others push but stay): a cloud denser in some parts
/// keeps them denser, and only the sampling around an event is evened (evening the whole hand to
/// `h` at every event thinned its fingers until their patches tore).
pub fn relax<S: Send>(
    points: &mut [Vec3],
    normals: &[Vec3],
    sweeps: usize,
    state: &mut [S],
    local: Option<(&[f64], &[bool])>,
    project: impl Fn(&mut S, &Vec3) -> Vec3 + Sync,
) {
    if points.len() <= NEIGHBOURS {
        return;
    }
    let scale = local.map(|l| l.0);
    let mean_scale = scale.map_or(1.0, |s| s.iter().sum::<f64>() / s.len().max(1) as f64);
    let mut candidates = Candidates::new(points);
    for _ in 0..sweeps {
        let near = candidates.nearest(points);
        let count = near.len() * NEIGHBOURS;
        let h = near.iter().flatten().map(|&(d, _)| d).sum::<f64>() / count.max(1) as f64;
        let moved: Vec<Vec3> = points
            .par_iter()
            .zip(state.par_iter_mut())
            .with_min_len(256)
            .enumerate()
            .map(|(i, (p, state))| {
                if local.is_some_and(|l| !l.1[i]) {
                    return *p;
                }
                let mut f = [0.0; 3];
                for &(d, j) in &near[i] {
                    let h = match scale {
                        None => h,
                        Some(s) => h * 0.5 * (s[i] + s[j]) / mean_scale,
                    };
                    let strength = (1.0 - d / (PUSH_RADIUS * h)).max(0.0);
                    if d > 0.0 && strength > 0.0 {
                        for a in 0..3 {
                            f[a] += (p[a] - points[j][a]) / d * strength * STEP * h;
                        }
                    }
                }
                let n = &normals[i];
                let fn_ = dot(&f, n);
                let x = [
                    p[0] + f[0] - fn_ * n[0],
                    p[1] + f[1] - fn_ * n[1],
                    p[2] + f[2] - fn_ * n[2],
                ];
                project(state, &x)
            })
            .collect();
        points.copy_from_slice(&moved);
    }
}

pub fn centroid(points: &[Vec3]) -> Vec3 {
    let mut c = [0.0; 3];
    for p in points {
        for a in 0..3 {
            c[a] += p[a] / points.len() as f64;
        }
    }
    c
}

/// Shift the sampling along the surface so that the centroid of `points` returns to `target`:
/// `x_i += -(I - n_i n_i^T) a` with `sum_i (I - n_i n_i^T) a = N (centroid - target)` over the
/// points that move (all, or those of `only`; the mean tangential projector is `2/3 I` on a
/// sphere), then `project` back onto the surface (with per-point state as in [`relax`]); twice.
/// `only` leaves the other points where they are: projecting a point moves it by its patch's
/// fit error, up to a spacing on a real mesh's coarse parts, where its neighbours then came
/// closer than `d_min` and were dropped (the cow's vertices lost 160 points in a density control
/// with no motion at all). With `only`, directions in which the moving points' tangent planes
/// barely reach (an eigenvalue of the projector sum below a tenth of its mean) get no shift.
pub fn keep_centroid<S: Send>(
    points: &mut [Vec3],
    normals: &[Vec3],
    target: &Vec3,
    state: &mut [S],
    only: Option<&[bool]>,
    project: impl Fn(&mut S, &Vec3) -> Vec3 + Sync,
) {
    if points.is_empty() {
        return;
    }
    let moves = |i: usize| only.is_none_or(|o| o[i]);
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for (i, n) in normals.iter().enumerate() {
        if moves(i) {
            let v = nalgebra::Vector3::new(n[0], n[1], n[2]);
            m += nalgebra::Matrix3::identity() - v * v.transpose();
        }
    }
    m /= normals.len() as f64;
    let inv = if only.is_none() {
        let Some(inv) = m.try_inverse() else {
            return;
        };
        inv
    } else {
        let e = m.symmetric_eigen();
        let floor = 0.1 * e.eigenvalues.sum() / 3.0;
        if !(floor > 0.0) {
            return;
        }
        let d = e.eigenvalues.map(|l| if l > floor { 1.0 / l } else { 0.0 });
        e.eigenvectors * nalgebra::Matrix3::from_diagonal(&d) * e.eigenvectors.transpose()
    };
    for _ in 0..2 {
        let c = centroid(points);
        let a = inv * nalgebra::Vector3::new(c[0] - target[0], c[1] - target[1], c[2] - target[2]);
        let a = [a[0], a[1], a[2]];
        let moved: Vec<Vec3> = points
            .par_iter()
            .with_min_len(256)
            .zip(normals.par_iter())
            .zip(state.par_iter_mut())
            .enumerate()
            .map(|(i, ((p, n), state))| {
                if !moves(i) {
                    return *p;
                }
                let an = dot(&a, n);
                let x = [
                    p[0] - (a[0] - an * n[0]),
                    p[1] - (a[1] - an * n[1]),
                    p[2] - (a[2] - an * n[2]),
                ];
                project(state, &x)
            })
            .collect();
        points.copy_from_slice(&moved);
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::fibonacci_sphere;
    use super::*;

    #[test]
    fn thinning_keeps_no_close_pair_and_covers() {
        let pts = fibonacci_sphere(3000, 1.0);
        let d_min = 0.06;
        let removed = thin(&pts, d_min);
        let kept: Vec<Vec3> = pts
            .iter()
            .zip(&removed)
            .filter(|(_, &r)| !r)
            .map(|(p, _)| *p)
            .collect();
        assert!(kept.len() < pts.len() && kept.len() > pts.len() / 4);
        let near = super::super::neighbours::nearest(&kept);
        assert!(near.iter().all(|&(d, _)| d >= d_min));
        // Every removed point has a kept point within d_min (no holes beyond the disk radius).
        let tree: Tree = ImmutableKdTree::new_from_slice(&kept);
        for (p, _) in pts.iter().zip(&removed).filter(|(_, &r)| r) {
            let n = tree.nearest_one::<SquaredEuclidean>(p);
            assert!(n.distance.sqrt() < d_min);
        }
    }

    #[test]
    fn candidate_lists_give_the_nearest_neighbours_of_a_fresh_query() {
        let mut pts = fibonacci_sphere(2000, 1.0);
        let mut candidates = Candidates::new(&pts);
        let fresh = |pts: &[Vec3]| -> Vec<Vec<f64>> {
            let tree: Tree = ImmutableKdTree::new_from_slice(pts);
            let k = NonZero::new(NEIGHBOURS + 1).unwrap();
            pts.iter()
                .enumerate()
                .map(|(i, p)| {
                    tree.nearest_n::<SquaredEuclidean>(p, k)
                        .into_iter()
                        .filter(|n| n.item as usize != i)
                        .map(|n| n.distance.sqrt())
                        .collect()
                })
                .collect()
        };
        // Small moves keep the lists, a large one forces a rebuild; the neighbour distances
        // always match a kd-tree query at the current positions.
        for (round, scale) in [0.002, 0.004, 0.006, 0.05, 0.001].into_iter().enumerate() {
            for (i, p) in pts.iter_mut().enumerate() {
                let a = (i * 7 + round * 13) as f64;
                p[0] += scale * (a * 0.618).sin();
                p[1] += scale * (a * 0.414).cos();
                p[2] += scale * (a * 0.271).sin();
            }
            let near = candidates.nearest(&pts);
            for (i, want) in fresh(&pts).iter().enumerate() {
                let got: Vec<f64> = near[i].iter().map(|n| n.0).collect();
                assert_eq!(got.len(), want.len());
                for (g, w) in got.iter().zip(want) {
                    assert!(
                        (g - w).abs() < 1e-15,
                        "round {round}, point {i}: {got:?} vs {want:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn relaxation_keeps_points_on_the_sphere_and_evens_the_spacing() {
        let pts = fibonacci_sphere(3000, 0.5);
        let removed = thin(&pts, 0.035);
        let mut kept: Vec<Vec3> = pts
            .iter()
            .zip(&removed)
            .filter(|(_, &r)| !r)
            .map(|(p, _)| *p)
            .collect();
        let spread = |p: &[Vec3]| {
            let d: Vec<f64> = super::super::neighbours::nearest(p)
                .iter()
                .map(|x| x.0)
                .collect();
            let m = d.iter().sum::<f64>() / d.len() as f64;
            (d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / d.len() as f64).sqrt() / m
        };
        let before = spread(&kept);
        let normals: Vec<Vec3> = kept
            .iter()
            .map(|p| [2.0 * p[0], 2.0 * p[1], 2.0 * p[2]])
            .collect();
        let mut state = vec![(); kept.len()];
        let onto_sphere = |_: &mut (), x: &Vec3| {
            let r = crate::geometry::norm(x) / 0.5;
            [x[0] / r, x[1] / r, x[2] / r]
        };
        relax(
            &mut kept,
            &normals,
            RELAX_SWEEPS,
            &mut state,
            None,
            onto_sphere,
        );
        assert!(spread(&kept) < before, "{} vs {before}", spread(&kept));
        assert!(kept
            .iter()
            .all(|p| (crate::geometry::norm(p) - 0.5).abs() < 1e-12));
        // The centroid shift of thinning is undone along the surface.
        let target = [0.0; 3];
        let before = crate::geometry::norm(&centroid(&kept));
        keep_centroid(&mut kept, &normals, &target, &mut state, None, onto_sphere);
        let after = crate::geometry::norm(&centroid(&kept));
        assert!(
            before > 1e-4 && after < 1e-3 * before,
            "{before:.2e} -> {after:.2e}"
        );
    }
}
