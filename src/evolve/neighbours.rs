//! Nearest neighbours in the cloud (kd-tree) and within the patches: the spacing that density control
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

fn nearest_distances(points: &[Vec3]) -> Vec<f64> {
    nearest(points).into_iter().map(|(d, _)| d).collect()
}
