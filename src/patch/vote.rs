//! Isolated sign errors of a noisy cloud (docs/architecture.md, Orientation, step 4). Where noise
//! takes most points to the wide fits, their patch signs stand (the point signs do not run), and
//! a few wide patches come out with the wrong sign: clusters of two to eight points whose normals
//! point 180 degrees off among neighbours that are right (the mushroom's 0.2 %-noise resampling:
//! 83 of 50000 points, in clusters of at most 5). Each point here asks its nearest neighbours
//! *on its own sheet*: those whose normal lies along its own (`|n_i . n_j| > parallel`, a line
//! parallel to the point's) and that lie near its tangent plane (the offset along its normal under
//! `elevation` times their distance: the other face of a thin part lies behind the plane, along
//! the normal). A point that most of them contradict (more than `against` of at least `least`
//! votes) takes their sign. The rounds are Jacobi sweeps: each decides on the signs of the round
//! before, so the result depends neither on the point order nor on the threads. With the
//! defaults a cluster of up to seven points comes back whatever its shape (a member sees at most
//! six turned mates among its 16 neighbours); a compact one of eight, each member with the other
//! seven among its 16 nearest, gets 9 of 16 votes against and stays.

use rayon::prelude::*;

use crate::geometry::{dot, Vec3};
use crate::patch::knn::KnnTree;

/// The vote's settings; the defaults were chosen on the development set's noisy resamplings
/// (`BENCHMARKS.md`, "Isolated signs under noise").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignVote {
    /// Nearest points asked.
    pub neighbours: usize,
    /// A neighbour votes where `|n_i . n_j|` exceeds this (its normal's line within 37 degrees).
    pub parallel: f64,
    /// ... and where its offset along `n_i` is under this fraction of its distance (35 degrees of
    /// elevation: noise of 0.4 spacings tilts same-sheet neighbours by up to 30).
    pub elevation: f64,
    /// A point is turned where more than this fraction of its votes contradict it...
    pub against: f64,
    /// ... out of at least this many votes.
    pub least: usize,
    /// Jacobi rounds at most (a cluster shrinks from its rim inward, a round per ring).
    pub rounds: usize,
}

impl Default for SignVote {
    fn default() -> Self {
        SignVote {
            neighbours: 16,
            parallel: 0.8,
            elevation: 0.7,
            against: 0.6,
            least: 6,
            rounds: 4,
        }
    }
}

/// Which points end turned (an odd number of times) after the vote on `normals` (NaN rows neither
/// vote nor turn).
pub fn vote(points: &[Vec3], normals: &[Vec3], o: &SignVote) -> Vec<bool> {
    let n = points.len();
    let k = o.neighbours.min(n.saturating_sub(1));
    let mut turned = vec![false; n];
    if k == 0 || o.least > k || o.rounds == 0 {
        return turned;
    }
    let tree = KnnTree::new(points);
    // Each point's neighbours, nearest first, itself left out (a duplicate of it is no vote: its
    // offset and distance are both zero). The queries run in the tree's leaf order, so that
    // they find its nodes in cache (10^6 points in a generator's order: 2.1 s in input order
    // with kiddo). Which of them vote, and whether they contradict the point as the normals
    // come, is decided with them: the geometry of a vote does not change with the signs. A slot
    // holds `u32::MAX` where its neighbour does not vote.
    let order = tree.leaf_order();
    // The slots are written in place, in leaf order, and stay there (a vector per point, their
    // flattening and a scatter to point order took 0.27 s of the 1.42 s vote of the noisy
    // 10^6-point ellipsoid, quick build).
    let mut found: Vec<(u32, bool)> = vec![(u32::MAX, false); n * k];
    found
        .par_chunks_mut(k)
        .zip(order.par_iter())
        .with_min_len(1024)
        .for_each_init(
            || (Vec::new(), Vec::new(), f64::INFINITY),
            |(best, out, hint), (slots, &i)| {
                tree.nearest_hinted(&points[i as usize], k + 1, hint, best, out);
                let (xi, ni) = (points[i as usize], normals[i as usize]);
                for (slot, &j) in slots
                    .iter_mut()
                    .zip(out.iter().filter(|&&j| j != i).take(k))
                {
                    let (xj, nj) = (points[j as usize], normals[j as usize]);
                    let c = dot(&ni, &nj);
                    let e = [xj[0] - xi[0], xj[1] - xi[1], xj[2] - xi[2]];
                    let votes = c.abs() > o.parallel
                        && dot(&e, &ni).abs() < o.elevation * dot(&e, &e).sqrt();
                    if votes {
                        *slot = (j, c < 0.0);
                    }
                }
            },
        );
    // The rounds run in the same leaf order: `found[p * k..]` are the votes of point `order[p]`.
    let votes: Vec<usize> = found
        .par_chunks(k)
        .with_min_len(1024)
        .map(|v| v.iter().filter(|e| e.0 != u32::MAX).count())
        .collect();
    for _ in 0..o.rounds {
        let flip: Vec<bool> = found
            .par_chunks(k)
            .zip(order.par_iter())
            .zip(votes.par_iter())
            .with_min_len(1024)
            .map(|((list, &i), &votes)| {
                if votes < o.least {
                    return false;
                }
                // A vote contradicts the point now where it did at the start unless exactly one
                // of the two has turned since.
                let ti = turned[i as usize];
                let contra = list
                    .iter()
                    .filter(|&&(j, a)| j != u32::MAX && a != (ti != turned[j as usize]))
                    .count();
                contra as f64 > o.against * votes as f64
            })
            .collect();
        if !flip.contains(&true) {
            break;
        }
        for (&i, f) in order.iter().zip(flip) {
            turned[i as usize] ^= f;
        }
    }
    turned
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fibonacci_sphere;
    use crate::patch::patching::Tree;
    use kiddo::immutable::float::kdtree::ImmutableKdTree;
    use kiddo::SquaredEuclidean;
    use std::num::NonZero;

    /// A unit sphere whose outward normals are turned in a few small clusters comes back
    /// outward, and a right sphere is left alone.
    #[test]
    fn small_clusters_of_turned_normals_on_a_sphere_come_back() {
        let points = fibonacci_sphere(4000, 1.0);
        let right: Vec<Vec3> = points.clone();
        assert!(vote(&points, &right, &SignVote::default())
            .iter()
            .all(|t| !t));
        // Turn the 1, 3 and 5 nearest points around three centres.
        let mut wrong = right.clone();
        let tree: Tree = ImmutableKdTree::new_from_slice(&points);
        let mut turned = vec![false; points.len()];
        for (c, m) in [(10usize, 1usize), (1500, 3), (3200, 5)] {
            for e in tree.nearest_n::<SquaredEuclidean>(&points[c], NonZero::new(m).unwrap()) {
                turned[e.item as usize] = true;
            }
        }
        for (w, &t) in wrong.iter_mut().zip(&turned) {
            if t {
                *w = [-w[0], -w[1], -w[2]];
            }
        }
        let back = vote(&points, &wrong, &SignVote::default());
        assert_eq!(back, turned);
    }

    /// The two faces of a thin plate (normals opposite, 1.2 spacings apart) keep their signs:
    /// the other face lies behind each point's tangent plane and does not vote.
    #[test]
    fn the_faces_of_a_thin_plate_keep_their_signs() {
        let (m, h) = (30usize, 1.0 / 30.0);
        let mut points = Vec::new();
        let mut normals = Vec::new();
        for (z, nz) in [(0.0, -1.0), (1.2 * h, 1.0)] {
            for a in 0..m {
                for b in 0..m {
                    points.push([a as f64 * h, b as f64 * h, z]);
                    normals.push([0.0, 0.0, nz]);
                }
            }
        }
        assert!(vote(&points, &normals, &SignVote::default())
            .iter()
            .all(|t| !t));
    }
}
