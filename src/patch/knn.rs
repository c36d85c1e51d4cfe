//! A static kd-tree for the k-nearest-neighbour queries of the patching (section 3.1), built in
//! parallel and queried with a small sorted candidate list instead of a binary heap.
//!
//! Shape: the points are split at the median (ties by index) along the widest extent of each
//! node's bounding box, down to a fixed depth, so the tree depends only on the points — never on
//! the number of threads. A query visits nodes nearest box first and prunes boxes farther than the
//! current `k`-th candidate. Results are the `k` smallest `(d^2, index)` pairs in that order, with
//! `d^2 = (dx^2 + dy^2) + dz^2` summed as kiddo sums it, so they agree with kiddo's `nearest_n`
//! wherever distances are distinct.

use rayon::prelude::*;

use crate::geometry::Vec3;

/// Points per leaf at most.
const LEAF: usize = 16;
/// Subtrees above this many points are built in parallel.
const PAR_BUILD: usize = 1 << 14;
/// Margin on the squared radius of the previous query's `k`-th neighbour that bounds the next
/// query of [`KnnTree::nearest_hinted`] (consecutive queries in leaf order, or seeds along a
/// front, are close, so their `k`-th distances differ little; a miss costs one exact query).
pub const HINT_MARGIN: f64 = 1.3;

pub struct KnnTree {
    /// The points in leaf order, with their indices in the input.
    pts: Vec<Vec3>,
    idx: Vec<u32>,
    /// Bounding boxes `[lo, hi]` of the nodes in heap order (children of `i`: `2i + 1`, `2i + 2`).
    boxes: Vec<[Vec3; 2]>,
    /// Leaf `j` (node `first_leaf + j`) holds `pts[leaf_start[j]..leaf_start[j + 1]]`.
    leaf_start: Vec<usize>,
    depth: u32,
}

/// Above this many neighbours a query keeps its best keys in a heap (see [`KnnTree::nearest_into`]).
const HEAP_ABOVE: usize = 48;

/// `a` before `b` in the order of the queries: distance, then index.
#[inline(always)]
fn before(a: (f64, u32), b: (f64, u32)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

/// Push `key` onto the max-heap `h` (the last key in the query order at the root).
fn heap_push(h: &mut Vec<(f64, u32)>, key: (f64, u32)) {
    let mut i = h.len();
    h.push(key);
    while i > 0 {
        let parent = (i - 1) / 2;
        if !before(h[parent], h[i]) {
            break;
        }
        h.swap(parent, i);
        i = parent;
    }
}

/// Replace the root of the max-heap `h` by `key` and restore the heap.
fn heap_replace_top(h: &mut [(f64, u32)], key: (f64, u32)) {
    h[0] = key;
    let n = h.len();
    let mut i = 0;
    loop {
        let (l, r) = (2 * i + 1, 2 * i + 2);
        let mut m = i;
        if l < n && before(h[m], h[l]) {
            m = l;
        }
        if r < n && before(h[m], h[r]) {
            m = r;
        }
        if m == i {
            break;
        }
        h.swap(i, m);
        i = m;
    }
}

#[inline(always)]
fn d2(a: &Vec3, b: &Vec3) -> f64 {
    crate::geometry::distance2(a, b)
}

#[inline(always)]
fn box_d2(b: &[Vec3; 2], q: &Vec3) -> f64 {
    let mut s = 0.0;
    for d in 0..3 {
        let e = (b[0][d] - q[d]).max(q[d] - b[1][d]).max(0.0);
        s += e * e;
    }
    s
}

fn bounds(pts: &[(Vec3, u32)]) -> [Vec3; 2] {
    let mut b = [[f64::INFINITY; 3], [f64::NEG_INFINITY; 3]];
    for (p, _) in pts {
        for d in 0..3 {
            b[0][d] = b[0][d].min(p[d]);
            b[1][d] = b[1][d].max(p[d]);
        }
    }
    b
}

/// Median splits of `items` down to `depth` (ties broken by index): a fixed partition.
fn split(items: &mut [(Vec3, u32)], depth: u32) {
    if depth == 0 || items.len() < 2 {
        return;
    }
    let b = bounds(items);
    let axis = (0..3)
        .max_by(|&a, &c| (b[1][a] - b[0][a]).total_cmp(&(b[1][c] - b[0][c])))
        .unwrap();
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |x, y| {
        x.0[axis].total_cmp(&y.0[axis]).then(x.1.cmp(&y.1))
    });
    let (l, r) = items.split_at_mut(mid);
    if l.len() + r.len() > PAR_BUILD {
        rayon::join(|| split(l, depth - 1), || split(r, depth - 1));
    } else {
        split(l, depth - 1);
        split(r, depth - 1);
    }
}

/// Start offsets of the `2^depth` leaves of a range of `n` points split at `n / 2` each time.
fn leaf_starts(n: usize, depth: u32, start: usize, out: &mut Vec<usize>) {
    if depth == 0 {
        out.push(start);
        return;
    }
    let mid = n / 2;
    leaf_starts(mid, depth - 1, start, out);
    leaf_starts(n - mid, depth - 1, start + mid, out);
}

impl KnnTree {
    pub fn new(points: &[Vec3]) -> KnnTree {
        let n = points.len();
        let mut depth = 0u32;
        while (n >> depth) > LEAF {
            depth += 1;
        }
        let mut items: Vec<(Vec3, u32)> = points
            .par_iter()
            .with_min_len(1 << 14)
            .enumerate()
            .map(|(i, p)| (*p, i as u32))
            .collect();
        split(&mut items, depth);
        let mut leaf_start = Vec::with_capacity((1 << depth) + 1);
        leaf_starts(n, depth, 0, &mut leaf_start);
        leaf_start.push(n);
        let n_leaves = 1usize << depth;
        let first_leaf = n_leaves - 1;
        let mut boxes = vec![[[f64::INFINITY; 3], [f64::NEG_INFINITY; 3]]; 2 * n_leaves - 1];
        boxes[first_leaf..]
            .par_iter_mut()
            .with_min_len(256)
            .enumerate()
            .for_each(|(j, b)| *b = bounds(&items[leaf_start[j]..leaf_start[j + 1]]));
        for i in (0..first_leaf).rev() {
            let (l, r) = (boxes[2 * i + 1], boxes[2 * i + 2]);
            for d in 0..3 {
                boxes[i][0][d] = l[0][d].min(r[0][d]);
                boxes[i][1][d] = l[1][d].max(r[1][d]);
            }
        }
        let (pts, idx) = items.into_iter().unzip();
        KnnTree {
            pts,
            idx,
            boxes,
            leaf_start,
            depth,
        }
    }

    pub fn len(&self) -> usize {
        self.pts.len()
    }

    /// The input indices in leaf order: neighbours in space lie near each other in it, so queries
    /// made in this order find the tree's nodes and points in cache.
    pub fn leaf_order(&self) -> &[u32] {
        &self.idx
    }

    pub fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }

    /// The input indices of the `2^depth` subtrees at `depth`, each ascending (`None` below the
    /// tree's own depth): the median cuts along the widest extent, ties by index, that the seeding
    /// cuts its blocks by (`patching::blocks`), already made by the build.
    pub fn subtrees(&self, depth: u32) -> Option<Vec<Vec<u32>>> {
        if depth > self.depth {
            return None;
        }
        let n = self.pts.len();
        let mut starts = Vec::with_capacity((1 << depth) + 1);
        leaf_starts(n, depth, 0, &mut starts);
        starts.push(n);
        // Each index's subtree, then one pass in index order: every list comes out ascending
        // without a sort (sorting each subtree's slice took 0.03 s of a clean 10^6-point estimate).
        let mut subtree_of = vec![0u32; n];
        for (b, w) in starts.windows(2).enumerate() {
            for &i in &self.idx[w[0]..w[1]] {
                subtree_of[i as usize] = b as u32;
            }
        }
        let mut out: Vec<Vec<u32>> = starts
            .windows(2)
            .map(|w| Vec::with_capacity(w[1] - w[0]))
            .collect();
        for (i, &b) in subtree_of.iter().enumerate() {
            out[b as usize].push(i as u32);
        }
        Some(out)
    }

    /// Indices of the `k` nearest points to `q` (all of them when fewer), nearest first, ties by
    /// index, into `out` (cleared); `best` is a reusable buffer.
    pub fn nearest_into(&self, q: &Vec3, k: usize, best: &mut Vec<(f64, u32)>, out: &mut Vec<u32>) {
        best.clear();
        out.clear();
        let k = k.min(self.pts.len());
        if k == 0 {
            return;
        }
        let first_leaf = (1usize << self.depth) - 1;
        // Many neighbours (the wide patches of the adaptive scale: 166-664): a max-heap of the
        // `k` best so far instead of a sorted list, whose insertions move `O(k)` entries each
        // (a third of a wide pass went to them); the same `k` keys come out in the same order.
        let heap = k > HEAP_ABOVE;
        // Explicit stack of (box distance, node); depth + 1 entries at most are pending.
        let mut stack: [(f64, usize); 64] = [(0.0, 0); 64];
        let mut top = 1;
        let mut worst = f64::INFINITY;
        while top > 0 {
            top -= 1;
            let (bd, mut node) = stack[top];
            if bd > worst {
                continue;
            }
            // Descend to a leaf, nearer child first, pushing the other one.
            while node < first_leaf {
                let (l, r) = (2 * node + 1, 2 * node + 2);
                let (dl, dr) = (box_d2(&self.boxes[l], q), box_d2(&self.boxes[r], q));
                let (near, far, df) = if dl <= dr { (l, r, dr) } else { (r, l, dl) };
                if df <= worst {
                    stack[top] = (df, far);
                    top += 1;
                }
                node = near;
            }
            let j = node - first_leaf;
            let (s, e) = (self.leaf_start[j], self.leaf_start[j + 1]);
            for t in s..e {
                let d = d2(&self.pts[t], q);
                if d > worst {
                    continue;
                }
                let id = self.idx[t];
                let key = (d, id);
                if heap {
                    if best.len() < k {
                        heap_push(best, key);
                    } else if before(key, best[0]) {
                        heap_replace_top(best, key);
                    } else {
                        continue;
                    }
                    if best.len() == k {
                        worst = best[0].0;
                    }
                    continue;
                }
                if best.len() == k {
                    let last = best[k - 1];
                    if (key.0, key.1) >= (last.0, last.1) {
                        continue;
                    }
                    best.pop();
                }
                let pos = best.partition_point(|&(bd, bi)| (bd, bi) < key);
                best.insert(pos, key);
                if best.len() == k {
                    worst = best[k - 1].0;
                }
            }
        }
        if heap {
            // Keys are distinct (one index each): any sort gives the one ascending order.
            best.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        }
        out.extend(best.iter().map(|&(_, i)| i));
    }

    /// [`KnnTree::nearest_into`] when the `k`-th nearest distance is at most `sqrt(r2)`: all points
    /// within it are collected and the `k` smallest `(d^2, index)` kept, which is the same list.
    /// Returns `false` (and leaves `out` empty) when fewer than `k` points lie within `sqrt(r2)`.
    pub fn nearest_within_into(
        &self,
        q: &Vec3,
        k: usize,
        r2: f64,
        best: &mut Vec<(f64, u32)>,
        out: &mut Vec<u32>,
    ) -> bool {
        best.clear();
        out.clear();
        let k = k.min(self.pts.len());
        if k == 0 {
            return true;
        }
        let first_leaf = (1usize << self.depth) - 1;
        let mut stack: [usize; 64] = [0; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = stack[top];
            if node < first_leaf {
                for c in [2 * node + 2, 2 * node + 1] {
                    if box_d2(&self.boxes[c], q) <= r2 {
                        stack[top] = c;
                        top += 1;
                    }
                }
                continue;
            }
            let j = node - first_leaf;
            for t in self.leaf_start[j]..self.leaf_start[j + 1] {
                let d = d2(&self.pts[t], q);
                if d <= r2 {
                    best.push((d, self.idx[t]));
                }
            }
        }
        if best.len() < k {
            return false;
        }
        // (d^2, index) as one integer key: d^2 >= +0 is finite, so its bits order as its value.
        let key = |a: &(f64, u32)| ((a.0.to_bits() as u128) << 32) | a.1 as u128;
        if best.len() > k {
            best.select_nth_unstable_by_key(k - 1, key);
            best.truncate(k);
        }
        best.sort_unstable_by_key(key);
        out.extend(best.iter().map(|&(_, i)| i));
        true
    }

    /// [`KnnTree::nearest_into`], first bounded by `hint`, the squared radius that the previous
    /// query's `k`-th neighbour gave (times [`HINT_MARGIN`]; infinite: none), which it updates.
    /// The same list either way: the bound only prunes, and a miss runs the exact query. Queries
    /// in the tree's leaf order (or along a front) find their `k` neighbours within the hint
    /// nearly always and visit fewer nodes.
    pub fn nearest_hinted(
        &self,
        q: &Vec3,
        k: usize,
        hint: &mut f64,
        best: &mut Vec<(f64, u32)>,
        out: &mut Vec<u32>,
    ) {
        let mut hit = hint.is_finite() && self.nearest_within_into(q, k, *hint, best, out);
        if !hit && hint.is_finite() && !best.is_empty() {
            // A miss found `best.len()` points within the hint: on a surface the count grows as
            // the squared radius, so one more bounded query at the radius that count suggests
            // nearly always holds `k` (a fifth of the seeding's queries of a noisy cloud missed,
            // and the unbounded query of 600-700 neighbours that followed was the dearer part).
            // At most 16 times the area: far off (a jump of density), the unbounded query is
            // cheaper than collecting a ball that large.
            let grow = (k as f64 / best.len() as f64 * HINT_MARGIN).clamp(2.0, 16.0);
            hit = self.nearest_within_into(q, k, *hint * grow, best, out);
        }
        if !hit {
            self.nearest_into(q, k, best, out);
        }
        *hint = best.last().map_or(f64::INFINITY, |b| b.0 * HINT_MARGIN);
    }

    /// [`KnnTree::nearest_into`] into a new vector.
    pub fn nearest(&self, q: &Vec3, k: usize) -> Vec<u32> {
        let (mut best, mut out) = (Vec::with_capacity(k), Vec::with_capacity(k));
        self.nearest_into(q, k, &mut best, &mut out);
        out
    }

    /// Index of the nearest point (ties: the lowest index).
    pub fn nearest_one(&self, q: &Vec3) -> u32 {
        let mut best = Vec::with_capacity(1);
        let mut out = Vec::with_capacity(1);
        self.nearest_into(q, 1, &mut best, &mut out);
        out[0]
    }
}

/// Nearest member (distance, global index) of each of a patch's first `out.len()` members (its
/// core), with `at(b)` the position of member `b`: the first nearest in member order.
#[inline]
pub fn nearest_among(members: &[u32], at: impl Fn(usize) -> Vec3, out: &mut [(f64, u32)]) {
    for (a, out) in out.iter_mut().enumerate() {
        let x = at(a);
        let mut best = (f64::INFINITY, members[a]);
        for (b, &mb) in members.iter().enumerate() {
            let y = at(b);
            let d2 = crate::geometry::distance2(&x, &y);
            if b != a && d2 < best.0 {
                best = (d2, mb);
            }
        }
        *out = (best.0.sqrt(), best.1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force_with_ties() {
        // A lattice (many exact ties) plus scattered points.
        let mut pts: Vec<Vec3> = Vec::new();
        for i in 0..12 {
            for j in 0..12 {
                pts.push([i as f64, j as f64, 0.0]);
            }
        }
        for t in 0..500 {
            let a = t as f64 * 2.399963;
            pts.push([
                6.0 + 4.0 * a.cos(),
                6.0 + 3.0 * a.sin(),
                (t as f64 * 0.37).sin(),
            ]);
        }
        let tree = KnnTree::new(&pts);
        for (qi, q) in pts.iter().enumerate().step_by(7) {
            for k in [1usize, 5, 16, 46, 48, 49, 166, 700] {
                let got = tree.nearest(q, k);
                let mut all: Vec<(f64, u32)> = pts
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (d2(p, q), i as u32))
                    .collect();
                all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let want: Vec<u32> = all.iter().take(k).map(|x| x.1).collect();
                assert_eq!(got, want, "query {qi}, k {k}");
            }
        }
        assert_eq!(tree.nearest_one(&[3.0, 4.0, 0.0]), 3 * 12 + 4);
    }

    #[test]
    fn a_hinted_query_gives_the_exact_list_whatever_the_hint() {
        // A lattice (exact ties) and a spiral of varying density; queries in leaf order (the hint
        // nearly always holds), in input order (it often misses) and with hints far too small
        // and far too large.
        let mut pts: Vec<Vec3> = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pts.push([i as f64, j as f64, 0.0]);
            }
        }
        for t in 0..1500 {
            let a = t as f64 * 2.399963;
            let r = 1.0 + 0.01 * t as f64;
            pts.push([
                10.0 + r * a.cos(),
                10.0 + r * a.sin(),
                (t as f64 * 0.37).sin(),
            ]);
        }
        let tree = KnnTree::new(&pts);
        let (mut best, mut out) = (Vec::new(), Vec::new());
        for k in [1usize, 8, 17, 33, 200] {
            let leaf: Vec<usize> = tree.leaf_order().iter().map(|&i| i as usize).collect();
            let input: Vec<usize> = (0..pts.len()).collect();
            for order in [leaf, input] {
                let mut hint = f64::INFINITY;
                for &i in &order {
                    tree.nearest_hinted(&pts[i], k, &mut hint, &mut best, &mut out);
                    assert_eq!(out, tree.nearest(&pts[i], k), "point {i}, k {k}");
                }
            }
            for stale in [1e-12, 1e12] {
                for i in (0..pts.len()).step_by(13) {
                    let mut hint = stale;
                    tree.nearest_hinted(&pts[i], k, &mut hint, &mut best, &mut out);
                    assert_eq!(
                        out,
                        tree.nearest(&pts[i], k),
                        "point {i}, k {k}, hint {stale}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_same_tree_for_any_number_of_threads() {
        let pts: Vec<Vec3> = (0..(3 * PAR_BUILD))
            .map(|i| {
                let a = i as f64 * 2.399963;
                [
                    a.cos() * (i as f64).sqrt(),
                    a.sin() * (i as f64).sqrt(),
                    (i % 7) as f64,
                ]
            })
            .collect();
        let a = KnnTree::new(&pts);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = one.install(|| KnnTree::new(&pts));
        assert_eq!(a.idx, b.idx);
        assert_eq!(a.leaf_start, b.leaf_start);
    }
}
