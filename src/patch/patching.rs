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
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};

use super::knn::{KnnTree, HINT_MARGIN};
use crate::geometry::Vec3;

pub type Tree = ImmutableKdTree<f64, u32, 3, 32>;

/// Seeds that cover their `cover` nearest points leave Voronoi cells of about
/// `cover / COVER_PER_CORE + COVER_OFFSET` points (fitted to cell sizes measured on spheres and
/// tori, figures: BENCHMARKS.md, "Rust core comments"; hexagonal packing alone would give
/// `pi / (sqrt(3)/2 * 1.15^2) ~ 2.75` per point).
const COVER_PER_CORE: f64 = 2.41;
const COVER_OFFSET: f64 = 0.5;
/// Relative tolerance (of the squared core extent) under which two core points are equally near
/// the centroid; well above the rounding of a translated cloud (figures: BENCHMARKS.md, "Rust core
/// comments").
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
    /// The `ring_len` nearest points of every core's seed, nearest first (`rings[k * ring_len..]`),
    /// found while seeding; the overlap reuses them where the center is the seed.
    pub rings: Vec<u32>,
    pub ring_len: usize,
    /// Seed point of every core.
    pub seed: Vec<u32>,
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

    /// Rebuild `core_start` and `core_points` from `core_of` (cores numbered `0..n_cores`,
    /// points ascending within each core).
    pub fn regroup(&mut self, n_cores: usize) {
        let mut count = vec![0usize; n_cores + 1];
        for &c in &self.core_of {
            count[c as usize + 1] += 1;
        }
        for k in 0..n_cores {
            count[k + 1] += count[k];
        }
        self.core_start = count.clone();
        let mut fill = count;
        self.core_points = vec![0u32; self.core_of.len()];
        for (i, &c) in self.core_of.iter().enumerate() {
            self.core_points[fill[c as usize]] = i as u32;
            fill[c as usize] += 1;
        }
    }

    fn ring(&self, k: usize) -> &[u32] {
        &self.rings[k * self.ring_len..(k + 1) * self.ring_len]
    }
}

fn nn(tree: &Tree, q: &Vec3, k: usize) -> Vec<u32> {
    let k = NonZero::new(k.max(1)).unwrap();
    tree.nearest_n::<SquaredEuclidean>(q, k)
        .into_iter()
        .map(|n| n.item)
        .collect()
}

/// Reusable state of a sequence of nearby queries: a squared radius likely to hold the `k`
/// nearest points (from the previous query) and a candidate buffer.
pub struct Query {
    hint: f64,
    best: Vec<(f64, u32)>,
}

impl Default for Query {
    fn default() -> Self {
        Query {
            hint: f64::INFINITY,
            best: Vec::new(),
        }
    }
}

/// A k-nearest-neighbour index of the cloud: the `k` nearest points to `q`, nearest first.
pub trait Neighbours: Sync {
    fn nearest(&self, q: &Vec3, k: usize, state: &mut Query, out: &mut Vec<u32>);

    /// The seeding's blocks ([`blocks`]) where the index has already cut the cloud so.
    fn blocks(&self, _depth: u32) -> Option<Vec<Vec<u32>>> {
        None
    }
}

impl Neighbours for Tree {
    fn nearest(&self, q: &Vec3, k: usize, _state: &mut Query, out: &mut Vec<u32>) {
        *out = nn(self, q, k);
    }
}

impl Neighbours for KnnTree {
    /// The same list as kiddo's `nearest_n` where distances are distinct (ties: lower index).
    fn nearest(&self, q: &Vec3, k: usize, state: &mut Query, out: &mut Vec<u32>) {
        self.nearest_hinted(q, k, &mut state.hint, &mut state.best, out);
    }

    /// The tree's subtrees: its build made the same median cuts (about 0.06 s of a clean
    /// 10^6-point estimate when made again).
    fn blocks(&self, depth: u32) -> Option<Vec<Vec<u32>>> {
        self.subtrees(depth)
    }
}

/// Points per seeding block: larger clouds are split into blocks seeded in parallel.
const BLOCK_POINTS: usize = 1 << 17;
/// Ring length beyond the overlap, at least (twice the core size where that is more), so that
/// the points of most patches (whose center is their seed and whose core stays below this
/// margin) come from the seed's ring.
const RING_MARGIN: usize = 16;

/// Split the point indices into `2^depth` blocks of equal size by median cuts along the widest
/// extent (ties broken by index): a fixed partition, whatever the number of threads.
fn blocks(points: &[Vec3], depth: u32) -> Vec<Vec<u32>> {
    fn split(points: &[Vec3], mut b: Vec<u32>, depth: u32) -> Vec<Vec<u32>> {
        if depth == 0 {
            b.sort_unstable();
            return vec![b];
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for &i in &b {
            for d in 0..3 {
                lo[d] = lo[d].min(points[i as usize][d]);
                hi[d] = hi[d].max(points[i as usize][d]);
            }
        }
        let axis = (0..3)
            .max_by(|&a, &c| (hi[a] - lo[a]).total_cmp(&(hi[c] - lo[c])))
            .unwrap();
        let mid = b.len() / 2;
        // Contiguous (coordinate, index) keys: the selection does not chase the points.
        let mut keys: Vec<(f64, u32)> = b.iter().map(|&i| (points[i as usize][axis], i)).collect();
        keys.select_nth_unstable_by(mid, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let right: Vec<u32> = keys[mid..].iter().map(|k| k.1).collect();
        b.clear();
        b.extend(keys[..mid].iter().map(|k| k.1));
        drop(keys);
        let (mut l, r) = rayon::join(
            || split(points, b, depth - 1),
            || split(points, right, depth - 1),
        );
        l.extend(r);
        l
    }
    split(points, (0..points.len() as u32).collect(), depth)
}

/// Seeds along an advancing front inside one block (sequential and deterministic): the front
/// and the coverage only ever touch the block's own points; the kNN rings come from the whole
/// cloud. Returns the seeds with their rings (`ring_len` entries each).
#[allow(clippy::too_many_arguments)]
fn seed_block<T: Neighbours>(
    points: &[Vec3],
    tree: &T,
    own: &[u32],
    block_of: &[u32],
    b: u32,
    state: &[AtomicU8],
    cover: usize,
    front_len: usize,
    ring_len: usize,
) -> (Vec<u32>, Vec<u32>) {
    const COVERED: u8 = 1;
    const QUEUED: u8 = 2;
    let get = |i: usize| state[i].load(Ordering::Relaxed);
    let set = |i: usize, f: u8| state[i].store(get(i) | f, Ordering::Relaxed);
    let mut front = VecDeque::new();
    // About 2.6 / cover seeds a point (143168 of 10^6 at cover 18), and at most one: reserved
    // above that, so the rings are not copied as they grow (untouched capacity costs no pages).
    let expect = (3 * own.len() / cover.max(1) + 16).min(own.len());
    let (mut out, mut rings) = (
        Vec::with_capacity(expect),
        Vec::with_capacity(expect * ring_len),
    );
    let mut next_root = 0usize;
    let (mut query, mut near) = (Query::default(), Vec::new());
    loop {
        let p = match front.pop_front() {
            Some(p) => p,
            None => {
                while next_root < own.len() && get(own[next_root] as usize) & COVERED != 0 {
                    next_root += 1;
                }
                if next_root == own.len() {
                    break;
                }
                own[next_root] as usize
            }
        };
        if get(p) & COVERED != 0 {
            continue;
        }
        out.push(p as u32);
        set(p, COVERED); // even when ties keep p out of its own kNN list
        tree.nearest(&points[p], ring_len, &mut query, &mut near);
        for (rank, &q) in near.iter().take(front_len).enumerate() {
            let q = q as usize;
            if block_of[q] != b {
                continue;
            }
            if rank < cover {
                set(q, COVERED);
            } else if get(q) & (COVERED | QUEUED) == 0 {
                set(q, QUEUED);
                front.push_back(q);
            }
        }
        rings.extend_from_slice(&near);
    }
    (out, rings)
}

/// The points a seed covers and the length of its front's share of its neighbours.
fn front(core_size: usize, n: usize) -> (usize, usize) {
    let cover = (((core_size as f64 - COVER_OFFSET) * COVER_PER_CORE).round() as usize).clamp(1, n);
    (cover, (2 * cover + 4).min(n))
}

/// Seeds along an advancing front: a seed covers its `cover` nearest points, and the next seed
/// is the nearest uncovered point on the front (FIFO over the neighbours of earlier seeds).
/// Clouds above `BLOCK_POINTS` are cut into fixed blocks seeded in parallel (seeds from two
/// sides of a cut may sit closer than elsewhere, which only makes those cores smaller).
fn seeds<T: Neighbours>(
    points: &[Vec3],
    tree: &T,
    core_size: usize,
    ring_len: usize,
) -> (Vec<u32>, Vec<u32>) {
    let n = points.len();
    let (cover, front_len) = front(core_size, n);
    let ring_len = ring_len.max(front_len).min(n);
    let depth = n
        .div_ceil(BLOCK_POINTS)
        .next_power_of_two()
        .trailing_zeros();
    let parts = match tree.blocks(depth) {
        Some(p) if p.iter().map(Vec::len).sum::<usize>() == n => p,
        _ => blocks(points, depth),
    };
    let mut block_of = vec![0u32; n];
    for (b, part) in parts.iter().enumerate() {
        for &i in part {
            block_of[i as usize] = b as u32;
        }
    }
    let state: Vec<AtomicU8> = (0..n).map(|_| AtomicU8::new(0)).collect();
    let per_block: Vec<(Vec<u32>, Vec<u32>)> = parts
        .par_iter()
        .enumerate()
        .map(|(b, own)| {
            seed_block(
                points, tree, own, &block_of, b as u32, &state, cover, front_len, ring_len,
            )
        })
        .collect();
    // Sized at once: grown by doubling, the copies and fresh pages of the rings (46 indices a
    // seed) took 0.02 s of a clean 10^6-point estimate.
    let mut seeds = Vec::with_capacity(per_block.iter().map(|b| b.0.len()).sum());
    let mut rings = Vec::with_capacity(per_block.iter().map(|b| b.1.len()).sum());
    for (s, r) in per_block {
        seeds.extend(s);
        rings.extend(r);
    }
    (seeds, rings)
}

/// Nearest seed of every point (the Voronoi partition). Every seed's ring lists its `ring_len`
/// nearest points, so the best seed over the rings that list a point is its nearest seed
/// whenever that distance is below the smallest ring radius (an unlisted seed is farther than its
/// own ring radius); the other points (and any that no ring lists) query the seeds' kd-tree.
fn nearest_seeds(
    points: &[Vec3],
    seed_idx: &[u32],
    rings: &[u32],
    stride: usize,
    ring_len: usize,
) -> Vec<u32> {
    let n = points.len();
    let d2 = |a: &Vec3, b: &Vec3| crate::geometry::distance2(a, b);
    // Best (squared distance as f32 bits, seed) per point, packed so that an atomic minimum keeps
    // the nearest listing seed (ties: the lower seed index) in any order of the updates.
    let best: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(u64::MAX)).collect();
    let r_min = (0..seed_idx.len())
        .into_par_iter()
        .with_min_len(256)
        .map(|k| {
            let sp = points[seed_idx[k] as usize];
            let ring = &rings[k * stride..k * stride + ring_len];
            for &q in ring {
                let d = d2(&points[q as usize], &sp) as f32;
                let key = ((d.to_bits() as u64) << 32) | k as u64;
                best[q as usize].fetch_min(key, Ordering::Relaxed);
            }
            if ring_len < n {
                d2(&points[ring[ring_len - 1] as usize], &sp)
            } else {
                f64::INFINITY
            }
        })
        .reduce(|| f64::INFINITY, f64::min);
    // Margin for the f32 rounding of the listed distances.
    let r_min = r_min * (1.0 - 1e-6);
    let seed_pts: Vec<Vec3> = seed_idx.iter().map(|&s| points[s as usize]).collect();
    let seed_tree: Tree = ImmutableKdTree::new_from_slice(&seed_pts);
    best.par_iter()
        .enumerate()
        .with_min_len(4096)
        .map(|(i, b)| {
            let b = b.load(Ordering::Relaxed);
            let (d, k) = (f32::from_bits((b >> 32) as u32) as f64, b as u32);
            if b != u64::MAX && d < r_min {
                k
            } else {
                seed_tree.nearest_one::<SquaredEuclidean>(&points[i]).item
            }
        })
        .collect()
}

/// Build the cores (Voronoi cells of the seeds) and their centers.
pub fn build<T: Neighbours>(points: &[Vec3], tree: &T, core_size: usize) -> Patches {
    build_with_rings(points, tree, core_size, 0)
}

/// [`build`], keeping for each core the nearest points of its seed: `overlap` and at least
/// `RING_MARGIN` more (twice the core size where that is more).
pub fn build_with_rings<T: Neighbours>(
    points: &[Vec3],
    tree: &T,
    core_size: usize,
    overlap: usize,
) -> Patches {
    let n = points.len();
    // A patch's points are its core and the `overlap` nearest others of its center, which is most
    // often its seed: rings that hold them serve those patches without a query of their own. A
    // core is rarely more than twice `core_size` (the wide scales' patches queried anew every time
    // with rings of `overlap + RING_MARGIN`). The assignment to the nearest seed reads only the
    // rings' first `overlap + RING_MARGIN` entries (their own prefix: the lists are exact), as it
    // always has.
    let base = overlap + RING_MARGIN;
    let full = if overlap > 0 {
        overlap + RING_MARGIN.max(2 * core_size)
    } else {
        base
    };
    let (seed_idx, rings) = seeds(points, tree, core_size, full);
    let ring_len = rings.len() / seed_idx.len().max(1);
    let used = base.max(front(core_size, n).1).min(n).min(ring_len);
    let core_of = nearest_seeds(points, &seed_idx, &rings, ring_len, used);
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
        rings,
        ring_len,
        seed: seed_idx,
    };
    if (0..m).any(|k| patches.core_start[k] == patches.core_start[k + 1]) {
        let keep: Vec<usize> = (0..m)
            .filter(|&k| patches.core_start[k] < patches.core_start[k + 1])
            .collect();
        let mut remap = vec![u32::MAX; m];
        let mut starts = vec![0usize];
        let mut pts = Vec::with_capacity(n);
        let mut rings = Vec::with_capacity(keep.len() * ring_len);
        for (new, &k) in keep.iter().enumerate() {
            remap[k] = new as u32;
            pts.extend_from_slice(patches.core(k));
            starts.push(pts.len());
            rings.extend_from_slice(patches.ring(k));
        }
        for c in patches.core_of.iter_mut() {
            *c = remap[*c as usize];
        }
        patches.seed = keep.iter().map(|&k| patches.seed[k]).collect();
        patches.core_start = starts;
        patches.core_points = pts;
        patches.rings = rings;
    }
    patches.center = centers(points, &patches);
    patches
}

/// Every core's center: its point nearest the core's centroid (section 3.1).
pub fn centers(points: &[Vec3], patches: &Patches) -> Vec<u32> {
    (0..patches.core_start.len() - 1)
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
                crate::geometry::distance2(&p, &c)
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
        .collect()
}

/// The patch of core `k`: its core points followed by the `overlap` nearest other points to the
/// center (eq. core+overlap). Among the `|core| + overlap` nearest points at most `|core|` are
/// core points, so exactly `overlap` others are found (when the cloud has that many).
pub fn patch_points<T: Neighbours>(
    points: &[Vec3],
    tree: &T,
    patches: &Patches,
    k: usize,
    overlap: usize,
) -> Vec<u32> {
    let mut out = Vec::new();
    patch_points_into(points, tree, patches, k, overlap, &mut out);
    out
}

/// [`patch_points`] into a reused buffer; the seed's ring serves when the center is the seed and
/// the ring is long enough (the same points: both are the nearest points to the center in order).
pub fn patch_points_into<T: Neighbours>(
    points: &[Vec3],
    tree: &T,
    patches: &Patches,
    k: usize,
    overlap: usize,
    out: &mut Vec<u32>,
) {
    let core = patches.core(k);
    out.clear();
    out.extend_from_slice(core);
    if overlap == 0 {
        return;
    }
    let want = (core.len() + overlap).min(points.len());
    let kk = k as u32;
    let others = |near: &[u32], out: &mut Vec<u32>| {
        out.extend(
            near.iter()
                .copied()
                .filter(|&i| patches.core_of[i as usize] != kk)
                .take(overlap),
        )
    };
    if patches.seed[k] == patches.center[k] && patches.ring_len >= want {
        others(&patches.ring(k)[..want], out);
    } else {
        let mut near = Vec::new();
        let c = &points[patches.center[k] as usize];
        // The seed's ring bounds the query's radius: its last point lies `r` from the seed, so
        // the ball of `r + |c - seed|` round the center holds the whole ring (triangle
        // inequality; with a margin for rounding). A ring shorter than the query scales `r` as
        // the square root of the count (a surface: points grow as the radius squared), and a
        // miss costs one unbounded query (the same list either way).
        let mut query = Query::default();
        let ring = patches.ring(k);
        if ring.len() >= want {
            // The `want`-th nearest of the ring's points to the center bounds the `want`-th
            // nearest of all points (those ring points are among them, at distances computed as
            // the query computes them): a tight radius, where the ring's reach round the seed
            // took in about twice the points needed.
            let mut d: Vec<f64> = ring
                .iter()
                .map(|&q| crate::geometry::distance2(&points[q as usize], c))
                .collect();
            let (_, r2, _) = d.select_nth_unstable_by(want - 1, f64::total_cmp);
            query.hint = *r2;
        } else if let Some(&last) = ring.last() {
            let s = &points[patches.seed[k] as usize];
            let r = crate::geometry::distance2(&points[last as usize], s).sqrt();
            let grow = if want <= patches.ring_len {
                1.0
            } else {
                HINT_MARGIN * (want as f64 / patches.ring_len as f64).sqrt()
            };
            let reach = (r * grow + crate::geometry::distance2(c, s).sqrt()) * (1.0 + 1e-9);
            query.hint = reach * reach;
        }
        tree.nearest(c, want, &mut query, &mut near);
        others(&near, out);
    }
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
                    let d = crate::geometry::distance(&q, &c);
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

    #[test]
    fn the_knn_trees_subtrees_are_the_seedings_blocks() {
        // Ties too: a lattice with duplicated coordinates along every axis, plus a sphere.
        let mut pts = sphere(5000);
        for i in 0..40 {
            for j in 0..40 {
                pts.push([i as f64 * 0.05 - 1.0, j as f64 * 0.05 - 1.0, 1.5]);
            }
        }
        let tree = KnnTree::new(&pts);
        for depth in 0..6 {
            assert_eq!(
                tree.subtrees(depth),
                Some(blocks(&pts, depth)),
                "depth {depth}"
            );
        }
        assert_eq!(tree.subtrees(40), None);
        // Above BLOCK_POINTS the seeding takes them: the same patches as with kiddo's tree,
        // which has none to give.
        let pts = sphere(BLOCK_POINTS + 20_000);
        let a = build_with_rings(&pts, &KnnTree::new(&pts), 8, 30);
        let kiddo: Tree = ImmutableKdTree::new_from_slice(&pts);
        let b = build_with_rings(&pts, &kiddo, 8, 30);
        assert_eq!(a.core_points, b.core_points);
        assert_eq!(a.center, b.center);
        assert_eq!(a.rings, b.rings);
    }

    #[test]
    fn blocked_seeding_is_deterministic_partitions_and_stays_compact() {
        // Above BLOCK_POINTS the seeding runs in parallel blocks and the Voronoi cells come
        // from the seeds' rings: the same for any number of threads, and still compact.
        let pts = sphere(BLOCK_POINTS + 20_000);
        let tree: Tree = ImmutableKdTree::new_from_slice(&pts);
        let a = build_with_rings(&pts, &tree, 8, 30);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let b = pool.install(|| build_with_rings(&pts, &tree, 8, 30));
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let c = one.install(|| build_with_rings(&pts, &tree, 8, 30));
        for p in [&b, &c] {
            assert_eq!(a.core_points, p.core_points);
            assert_eq!(a.core_start, p.core_start);
            assert_eq!(a.center, p.center);
        }
        // Voronoi cells: every point's core is its nearest seed (checked by brute force on a
        // sample) and every core lies within a few spacings of its center.
        let seed_pts: Vec<Vec3> = a.seed.iter().map(|&s| pts[s as usize]).collect();
        let d2 = |p: &Vec3, q: &Vec3| (0..3).map(|d| (p[d] - q[d]).powi(2)).sum::<f64>();
        for i in (0..pts.len()).step_by(997) {
            let mine = d2(&pts[i], &seed_pts[a.core_of[i] as usize]);
            let best = seed_pts
                .iter()
                .map(|s| d2(&pts[i], s))
                .fold(f64::INFINITY, f64::min);
            assert!(mine <= best * (1.0 + 1e-5), "point {i}: {mine} vs {best}");
        }
        let h = (4.0 * std::f64::consts::PI / pts.len() as f64).sqrt();
        for k in 0..a.len() {
            let c = pts[a.center[k] as usize];
            for &i in a.core(k) {
                assert!(d2(&pts[i as usize], &c).sqrt() < (1.5 + 8f64.sqrt()) * h);
            }
        }
        let mean = pts.len() as f64 / a.len() as f64;
        assert!(mean > 6.0 && mean < 9.0, "mean core {mean}");
    }
}
