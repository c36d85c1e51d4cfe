//! The bounding box that a step may not leave: mean curvature flow keeps a closed surface inside
//! its convex hull (the avoidance principle), and a resampled point lies on the patches, so a
//! point far outside the box of the state before shows a diverged solve or a patch that no longer
//! holds the surface (implicit.rs, density.rs).

use crate::geometry::Vec3;

/// The points of `after` farther than `slack` outside the bounding box of `before`, with how far
/// (infinite for a non-finite point), in point order.
pub fn outside(before: &[Vec3], after: &[Vec3], slack: f64) -> Vec<(usize, f64)> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in before {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    after
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let by = (0..3)
                .map(|d| {
                    let by = (lo[d] - p[d]).max(p[d] - hi[d]);
                    if by.is_nan() {
                        f64::INFINITY
                    } else {
                        by
                    }
                })
                .fold(f64::NEG_INFINITY, f64::max);
            (by > slack).then_some((i, by))
        })
        .collect()
}
