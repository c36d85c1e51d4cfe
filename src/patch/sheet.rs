//! One-sheet patches (docs/architecture.md, One-sheet patches): where the two faces of a thin
//! part lie closer than a patch's reach, a ball of nearest points takes both, the height fit
//! averages them and its normal, curvature and Laplacian rows are wrong (on the dino's vertices
//! the Evolver's patches straddled plates 1.1 spacings thick and its first implicit step threw
//! them out of the surface). Given oriented normals, cores and overlaps here keep to the sheet of
//! their seed: a point whose normal makes more than 90° with the seed's belongs to another face.
//! On a smooth, well-sampled surface no normal in a patch turns that far, and the patches are the
//! ball patches of `patching.rs` unchanged.

use super::patching::{centers, Neighbours, Patches, Query};
use crate::geometry::{dot, Vec3};

/// Nearest neighbours searched for a displaced core point's new core.
const REASSIGN_NEIGHBOURS: usize = 16;
/// The overlap's candidates: up to this many times `|core| + overlap` nearest points.
const OVERLAP_REACH: usize = 4;

/// Two oriented normals on one sheet (less than 90° apart).
fn same_sheet(a: &Vec3, b: &Vec3) -> bool {
    dot(a, b) > 0.0
}

/// Oriented normals given for `n` points: one finite row per point, else an error naming the
/// argument `normals`.
pub fn check_normals(n: usize, normals: &[Vec3]) -> crate::error::LbResult<()> {
    use crate::error::LbError;
    if normals.len() != n {
        return Err(LbError::invalid(
            "normals",
            format!("expected {n} rows (one per point), got {}", normals.len()),
        ));
    }
    if let Some(i) = normals
        .iter()
        .position(|v| !v.iter().all(|x| x.is_finite()))
    {
        return Err(LbError::invalid(
            "normals",
            format!("must be finite, row {i} is {:?}", normals[i]),
        ));
    }
    Ok(())
}

/// Whether the normals can tell sheets apart (finite everywhere: the operators of an unoriented
/// cloud pass NaN).
pub fn usable(normals: &[Vec3]) -> bool {
    !normals.is_empty() && normals.iter().all(|n| n.iter().all(|x| x.is_finite()))
}

/// Move every core point whose normal disagrees with its core's seed to the core of its nearest
/// neighbour on its own sheet, or make it the seed of a new core when none of its
/// `REASSIGN_NEIGHBOURS` nearest points is. Visited in index order (deterministic). Returns the
/// number of points moved.
pub fn split_cores<T: Neighbours>(
    points: &[Vec3],
    tree: &T,
    normals: &[Vec3],
    cores: &mut Patches,
) -> usize {
    let seed_normal = |c: u32| normals[cores.seed[c as usize] as usize];
    let off: Vec<usize> = (0..points.len())
        .filter(|&i| !same_sheet(&normals[i], &seed_normal(cores.core_of[i])))
        .collect();
    if off.is_empty() {
        return 0;
    }
    const UNSET: u32 = u32::MAX;
    for &i in &off {
        cores.core_of[i] = UNSET;
    }
    let (mut query, mut near) = (Query::default(), Vec::new());
    let k = REASSIGN_NEIGHBOURS.min(points.len());
    for &i in &off {
        tree.nearest(&points[i], k, &mut query, &mut near);
        let n = normals[i];
        let home = near.iter().find(|&&j| {
            let c = cores.core_of[j as usize];
            j as usize != i
                && c != UNSET
                && same_sheet(&n, &normals[j as usize])
                && same_sheet(&n, &normals[cores.seed[c as usize] as usize])
        });
        cores.core_of[i] = match home {
            Some(&j) => cores.core_of[j as usize],
            None => {
                cores.seed.push(i as u32);
                let ring_len = cores.ring_len;
                if ring_len > 0 {
                    tree.nearest(&points[i], ring_len, &mut Query::default(), &mut near);
                    near.resize(ring_len, i as u32);
                    cores.rings.extend_from_slice(&near);
                }
                (cores.seed.len() - 1) as u32
            }
        };
    }
    cores.regroup(cores.seed.len());
    cores.center = centers(points, cores);
    off.len()
}

/// The patch of core `k` on its sheet: its core points, then the `overlap` nearest other points to
/// the center whose normals agree with the center's (among up to `OVERLAP_REACH` times
/// `|core| + overlap` nearest; where a small part has fewer, the nearest others fill the count, so
/// that every patch keeps enough points for its fit).
pub fn patch_points<T: Neighbours>(
    points: &[Vec3],
    tree: &T,
    normals: &[Vec3],
    cores: &Patches,
    k: usize,
    overlap: usize,
) -> Vec<u32> {
    let center = cores.center[k] as usize;
    let (c, nc) = (&points[center], normals[center]);
    // The ball patch where it keeps to one sheet (every smooth, well-sampled stretch).
    let mut out = super::patching::patch_points(points, tree, cores, k, overlap);
    if out.iter().all(|&i| same_sheet(&nc, &normals[i as usize])) {
        return out;
    }
    let core = cores.core(k);
    out.truncate(core.len());
    let kk = k as u32;
    let want = (core.len() + overlap).min(points.len());
    let reach = (OVERLAP_REACH * want).min(points.len());
    let mut near = Vec::new();
    tree.nearest(c, reach, &mut Query::default(), &mut near);
    let others = || {
        near.iter()
            .copied()
            .filter(|&i| cores.core_of[i as usize] != kk)
    };
    out.extend(
        others()
            .filter(|&i| same_sheet(&nc, &normals[i as usize]))
            .take(overlap),
    );
    if out.len() < want {
        let short = want - out.len();
        let fill: Vec<u32> = others()
            .filter(|&i| !same_sheet(&nc, &normals[i as usize]))
            .take(short)
            .collect();
        out.extend(fill);
    }
    out
}
