//! Core and overlap patches (paper section 3.1, eqs. core_patch and core+overlap).
//!
//! The paper leaves the choice of seeds open, and it decides whether cores are compact. Here:
//! 1. seeds are placed along an advancing front: a seed covers its `cover` nearest points, and
//!    the next seed is the nearest uncovered point on the front (FIFO over the neighbours of
//!    earlier seeds), which packs seeds evenly — a greedy Poisson-disk sampling in kNN units, so it
//!    adapts to density;
//! 2. every point joins the core of its nearest seed (a Voronoi partition), so each core is
//!    compact by construction, every point lies in exactly one core and no scattered leftovers
//!    remain;
//! 3. each core's center is its point nearest the centroid, and the overlap adds the `overlap`
//!    nearest other points to the center.

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use rayon::prelude::*;
use std::collections::VecDeque;
use std::num::NonZero;

use crate::geometry::Vec3;

pub type Tree = ImmutableKdTree<f64, u32, 3, 32>;

/// Seeds that cover their `cover` nearest points leave Voronoi cells of about
/// `cover / COVER_PER_CORE + COVER_OFFSET` points (measured on spheres and tori, N = 5e3..1e5;
/// hexagonal packing alone would give `pi / (sqrt(3)/2 * 1.15^2) ~ 2.75` per point).
const COVER_PER_CORE: f64 = 2.41;
const COVER_OFFSET: f64 = 0.5;
/// Relative tolerance (of the squared core extent) under which two core points are equally near
/// the centroid; well above rounding (~1e-13 after a translation by 100 patch radii).
const CENTER_TIE: f64 = 1e-9;

#[derive(Debug, Clone)]
pub struct Patches {
    /// Core `k` is `core_points[core_start[k]..core_start[k + 1]]` (ascending point indices).
    pub core_start: Vec<usize>,
    pub core_points: Vec<u32>,
    /// Core index of every point.
    pub core_of: Vec<u32>,
    /// Center point of every core.
    pub center: Vec<u32>,
}

impl Patches {
    pub fn len(&self) -> usize {
        self.center.len()
    }

    pub fn is_empty(&self) -> bool {
        self.center.is_empty()
    }

    pub fn core(&self, k: usize) -> &[u32] {
        &self.core_points[self.core_start[k]..self.core_start[k + 1]]
    }
}

fn nn(tree: &Tree, q: &Vec3, k: usize) -> Vec<u32> {
    let k = NonZero::new(k.max(1)).unwrap();
    tree.nearest_n::<SquaredEuclidean>(q, k)
        .into_iter()
        .map(|n| n.item)
        .collect()
}

/// Seeds along an advancing front (sequential and deterministic).
fn seeds(points: &[Vec3], tree: &Tree, core_size: usize) -> Vec<u32> {
    let n = points.len();
    let cover = (((core_size as f64 - COVER_OFFSET) * COVER_PER_CORE).round() as usize).clamp(1, n);
    let ring = (2 * cover + 4).min(n);
    let mut covered = vec![false; n];
    let mut queued = vec![false; n];
    let mut front = VecDeque::new();
    let mut out = Vec::new();
    let mut next_root = 0usize;
    loop {
        let p = match front.pop_front() {
            Some(p) => p,
            None => {
                while next_root < n && covered[next_root] {
                    next_root += 1;
                }
                if next_root == n {
                    break;
                }
                next_root
            }
        };
        if covered[p] {
            continue;
        }
        out.push(p as u32);
        covered[p] = true; // even when ties keep p out of its own kNN list
        let near = nn(tree, &points[p], ring);
        for (rank, &q) in near.iter().enumerate() {
            let q = q as usize;
            if rank < cover {
                covered[q] = true;
            } else if !covered[q] && !queued[q] {
                queued[q] = true;
                front.push_back(q);
            }
        }
    }
    out
}

/// Build the cores (Voronoi cells of the seeds) and their centers.
pub fn build(points: &[Vec3], tree: &Tree, core_size: usize) -> Patches {
    let n = points.len();
    let seed_idx = seeds(points, tree, core_size);
    let seed_pts: Vec<Vec3> = seed_idx.iter().map(|&s| points[s as usize]).collect();
    let seed_tree: Tree = ImmutableKdTree::new_from_slice(&seed_pts);
    let core_of: Vec<u32> = points
        .par_iter()
        .with_min_len(1024)
        .map(|p| seed_tree.nearest_one::<SquaredEuclidean>(p).item)
        .collect();
    let m = seed_idx.len();
    let mut count = vec![0usize; m + 1];
    for &c in &core_of {
        count[c as usize + 1] += 1;
    }
    for k in 0..m {
        count[k + 1] += count[k];
    }
    let core_start = count.clone();
    let mut fill = count;
    let mut core_points = vec![0u32; n];
    for (i, &c) in core_of.iter().enumerate() {
        core_points[fill[c as usize]] = i as u32;
        fill[c as usize] += 1;
    }
    // Every seed is its own nearest seed unless it duplicates another one: drop empty cores.
    let mut patches = Patches {
        core_start,
        core_points,
        core_of,
        center: Vec::new(),
    };
    if (0..m).any(|k| patches.core_start[k] == patches.core_start[k + 1]) {
        let keep: Vec<usize> = (0..m)
            .filter(|&k| patches.core_start[k] < patches.core_start[k + 1])
            .collect();
        let mut remap = vec![u32::MAX; m];
        let mut starts = vec![0usize];
        let mut pts = Vec::with_capacity(n);
        for (new, &k) in keep.iter().enumerate() {
            remap[k] = new as u32;
            pts.extend_from_slice(patches.core(k));
            starts.push(pts.len());
        }
        for c in patches.core_of.iter_mut() {
            *c = remap[*c as usize];
        }
        patches.core_start = starts;
        patches.core_points = pts;
    }
    let centers: Vec<u32> = (0..patches.core_start.len() - 1)
        .into_par_iter()
        .map(|k| {
            let core = patches.core(k);
            let mut c = [0.0; 3];
            for &i in core {
                for d in 0..3 {
                    c[d] += points[i as usize][d] / core.len() as f64;
                }
            }
            let d2 = |i: u32| {
                let p = points[i as usize];
                (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)
            };
            // Ties (a two-point core is always one) go to the lowest index, with a tolerance
            // relative to the core's extent: rounding after a rotation, translation or scaling
            // must not pick the other point (tests/test_scale_invariance.py).
            let far = core.iter().map(|&i| d2(i)).fold(0.0, f64::max);
            let near = core.iter().map(|&i| d2(i)).fold(f64::INFINITY, f64::min);
            *core
                .iter()
                .find(|&&i| d2(i) <= near + CENTER_TIE * far)
                .unwrap()
        })
        .collect();
    patches.center = centers;
    patches
}

/// The patch of core `k`: its core points followed by the `overlap` nearest other points to the
/// center (eq. core+overlap). Among the `|core| + overlap` nearest points at most `|core|` are
/// core points, so exactly `overlap` others are found (when the cloud has that many).
pub fn patch_points(
    points: &[Vec3],
    tree: &Tree,
    patches: &Patches,
    k: usize,
    overlap: usize,
) -> Vec<u32> {
    let core = patches.core(k);
    let mut out: Vec<u32> = core.to_vec();
    if overlap == 0 {
        return out;
    }
    let want = (core.len() + overlap).min(points.len());
    let near = nn(tree, &points[patches.center[k] as usize], want);
    let kk = k as u32;
    out.extend(
        near.into_iter()
            .filter(|&i| patches.core_of[i as usize] != kk)
            .take(overlap),
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(n: usize) -> Vec<Vec3> {
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let a = std::f64::consts::PI * (1.0 + 5f64.sqrt()) * i as f64;
                [r * a.cos(), r * a.sin(), z]
            })
            .collect()
    }

    #[test]
    fn cores_partition_the_cloud_and_are_compact() {
        let pts = sphere(3000);
        let tree: Tree = ImmutableKdTree::new_from_slice(&pts);
        for core_size in [1usize, 4, 6, 12] {
            let p = build(&pts, &tree, core_size);
            let mut seen = vec![0u8; pts.len()];
            for k in 0..p.len() {
                for &i in p.core(k) {
                    seen[i as usize] += 1;
                    assert_eq!(p.core_of[i as usize] as usize, k);
                }
            }
            assert!(seen.iter().all(|&s| s == 1));
            let mean = pts.len() as f64 / p.len() as f64;
            assert!(
                mean > 0.6 * core_size as f64 && mean < 1.6 * core_size as f64 + 0.5,
                "core_size {core_size}: mean {mean}"
            );
            // Compact: every core point is within a few spacings of its center.
            let h = (4.0 * std::f64::consts::PI / pts.len() as f64).sqrt();
            for k in 0..p.len() {
                let c = pts[p.center[k] as usize];
                for &i in p.core(k) {
                    let q = pts[i as usize];
                    let d = ((q[0] - c[0]).powi(2) + (q[1] - c[1]).powi(2) + (q[2] - c[2]).powi(2))
                        .sqrt();
                    assert!(
                        d < (1.5 + (core_size as f64).sqrt()) * h,
                        "core_size {core_size}: d = {d}"
                    );
                }
            }
            let pp = patch_points(&pts, &tree, &p, 0, 20);
            assert_eq!(pp.len(), p.core(0).len() + 20);
        }
    }
}
