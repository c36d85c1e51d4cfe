//! Nearest neighbours in the cloud and among a patch's members: the spacing that density control
//! (paper section 3.6) and the tolerances are measured in.

use std::num::NonZero;

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use rayon::prelude::*;

use crate::geometry::Vec3;
use crate::patch::patching::Tree;

/// Mean distance of each point to its nearest other point.
pub fn mean_spacing(points: &[Vec3]) -> f64 {
    let d = nearest_distances(points);
    d.iter().sum::<f64>() / d.len().max(1) as f64
}

/// Distance of every point to its nearest other point (and that neighbour).
pub fn nearest(points: &[Vec3]) -> Vec<(f64, u32)> {
    let tree: Tree = ImmutableKdTree::new_from_slice(points);
    let two = NonZero::new(2).unwrap();
    points
        .par_iter()
        .with_min_len(1024)
        .enumerate()
        .map(|(i, p)| {
            tree.nearest_n::<SquaredEuclidean>(p, two)
                .into_iter()
                .find(|n| n.item as usize != i)
                .map(|n| (n.distance.sqrt(), n.item))
                .unwrap_or((f64::INFINITY, i as u32))
        })
        .collect()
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

fn nearest_distances(points: &[Vec3]) -> Vec<f64> {
    nearest(points).into_iter().map(|(d, _)| d).collect()
}
