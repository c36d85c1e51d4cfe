//! Thin parts collapsing (docs/architecture.md, Singularities of the flow): mean curvature flow
//! makes a thin part thinner until its faces meet (a neck pinching, a plate or tube vanishing),
//! a singularity past which the surface changes topology. The Evolver keeps its patches and
//! cannot follow that change, so it stops there with the place and the time.
//!
//! The event is seen on pairs of *facing* points: `j` among the nearest points of `i`, with a
//! normal turned away from `i`'s (`n_i . n_j < FACING_COS`), clearly behind `i`'s tangent plane
//! (`(x_j - x_i) . n_i < -FACING_ELEVATION |x_j - x_i|`) and `i` as clearly behind `j`'s: the two
//! faces of a thin part seen across its inside. Where a step carries `j` in front of `i`'s plane,
//! the faces crossed: the part collapsed within the step. Same-sheet neighbours lie near the
//! tangent plane and never pair, even where a wrong normal sign makes them look opposite; the
//! second plane catches a tilted wrong normal, which can put a same-sheet neighbour behind its
//! point's plane but leaves the point in front of the neighbour's (on the diplodocus' vertices
//! one normal 155° off the mesh's paired three neighbours of its sheet). The caller passes NaN
//! for normals it does not trust (`stage::core_facing_normals`), which pair with nothing.

use rayon::prelude::*;

use crate::error::{LbError, LbResult};
use crate::geometry::{dot, Vec3};
use crate::patch::knn::KnnTree;

/// Nearest points searched for a facing partner.
const FACING_NEIGHBOURS: usize = 12;
/// Normals of facing points are more than 120° apart.
const FACING_COS: f64 = -0.5;
/// A facing partner lies at least this sine of elevation behind the point's tangent plane (15°).
const FACING_ELEVATION: f64 = 0.26;

/// A facing pair `(i, j)` and its gap `-(x_j - x_i) . n_i` at the step's start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facing {
    pub i: u32,
    pub j: u32,
    pub gap: f64,
}

/// Nearest points kept per point by [`Neighbours`]: more than [`FACING_NEIGHBOURS`], so that the
/// nearest ones stay among them while the points move a little (a Verlet list). On the 4890-point
/// sphere under MCF at dt = 1e-3 (one thread) 20 were searched again every second step (14.4 ms
/// per step), 28 every sixth (10.7), 32 every sixth (9.3), 48 every tenth (9.9).
const CANDIDATES: usize = 32;

/// The [`CANDIDATES`] nearest points of every point of a state, kept between steps: building the
/// kd-tree and searching it was 4 ms of a 7.5 ms explicit step on the 4890-point sphere, and the
/// lists stay right for many steps. A list still holds its point's [`FACING_NEIGHBOURS`] nearest
/// when `2 (d_i + d_max) < margin_i`, with `d_i` the point's displacement since the lists were
/// made, `d_max` the largest one and `margin_i` the distance of its farthest candidate less that
/// of its `FACING_NEIGHBOURS`-th: then no other point can have come nearer than those. Else (or
/// when the number of points changed) the lists are searched again.
#[derive(Debug, Clone, Default)]
pub struct Neighbours {
    reference: Vec<Vec3>,
    /// `k` candidates per point, nearest first, flat.
    lists: Vec<u32>,
    k: usize,
    margins: Vec<f64>,
}

impl Neighbours {
    fn new(points: &[Vec3]) -> Self {
        let k = CANDIDATES.min(points.len());
        // The core's kd-tree (`patch::knn`): the same squared distances as kiddo's, ties by index,
        // and no heap for 32 neighbours (kiddo's search and tree took 6.5 ms of a 52 ms
        // semi-implicit step on the 4890-point sphere, quick build; this one 4.4 ms).
        let tree = KnnTree::new(points);
        let found: Vec<(Vec<u32>, f64)> = points
            .par_iter()
            .with_min_len(256)
            .map_init(
                || (Vec::new(), f64::INFINITY),
                |(best, hint), x| {
                    let mut nb = Vec::with_capacity(k);
                    tree.nearest_hinted(x, k, hint, best, &mut nb);
                    let margin = if k < points.len() && k > FACING_NEIGHBOURS {
                        best[k - 1].0.sqrt() - best[FACING_NEIGHBOURS - 1].0.sqrt()
                    } else if k == points.len() {
                        f64::INFINITY // every point is a candidate
                    } else {
                        0.0
                    };
                    (nb, margin)
                },
            )
            .collect();
        let mut lists = Vec::with_capacity(k * points.len());
        let mut margins = Vec::with_capacity(points.len());
        for (l, m) in found {
            lists.extend(l);
            margins.push(m);
        }
        Neighbours {
            reference: points.to_vec(),
            lists,
            k,
            margins,
        }
    }

    /// Whether the lists still hold every point's [`FACING_NEIGHBOURS`] nearest in `points`.
    fn holds(&self, points: &[Vec3]) -> bool {
        if points.len() != self.reference.len() {
            return false;
        }
        let moved: Vec<f64> = points
            .par_iter()
            .zip(&self.reference)
            .with_min_len(1024)
            .map(|(x, r)| crate::geometry::distance(x, r))
            .collect();
        let far = moved.iter().copied().fold(0.0, f64::max);
        moved
            .iter()
            .zip(&self.margins)
            .all(|(d, m)| 2.0 * (d + far) < *m)
    }
}

/// The facing pairs of a state (`normals` outward, one per point), in point order; `cache` keeps
/// the neighbour lists between calls ([`Neighbours`]: the same pairs as a fresh search).
pub fn facing_pairs(
    points: &[Vec3],
    normals: &[Vec3],
    cache: &mut Option<Neighbours>,
) -> Vec<Facing> {
    if points.len() < 2 {
        return Vec::new();
    }
    if !cache.as_ref().is_some_and(|c| c.holds(points)) {
        *cache = Some(Neighbours::new(points));
    }
    let nb = cache.as_ref().unwrap();
    let k = FACING_NEIGHBOURS.min(points.len());
    points
        .par_iter()
        .enumerate()
        .with_min_len(1024)
        .flat_map_iter(|(i, x)| {
            let n = normals[i];
            // The nearest `k` of the candidates, by their distance now.
            let mut near: Vec<(f64, usize)> = nb.lists[i * nb.k..(i + 1) * nb.k]
                .iter()
                .map(|&j| {
                    (
                        crate::geometry::distance2(&points[j as usize], x),
                        j as usize,
                    )
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            near.truncate(k);
            near.into_iter().filter_map(move |(d2, j)| {
                if j == i || !(dot(&n, &normals[j]) < FACING_COS) {
                    return None;
                }
                let d = [
                    points[j][0] - x[0],
                    points[j][1] - x[1],
                    points[j][2] - x[2],
                ];
                let along = dot(&d, &n);
                let back = -dot(&d, &normals[j]);
                let lim = -FACING_ELEVATION * d2.sqrt();
                (along < lim && back < lim).then_some(Facing {
                    i: i as u32,
                    j: j as u32,
                    gap: -along,
                })
            })
        })
        .collect()
}

/// The pairs of `pairs` whose faces crossed between `before` (with its `normals`) and `after`:
/// `j` now lies in front of `i`'s tangent plane of the step's start.
pub fn crossed(pairs: &[Facing], normals: &[Vec3], after: &[Vec3]) -> Vec<Facing> {
    pairs
        .par_iter()
        .with_min_len(1024)
        .filter(|f| {
            let (i, j) = (f.i as usize, f.j as usize);
            let d = [
                after[j][0] - after[i][0],
                after[j][1] - after[i][1],
                after[j][2] - after[i][2],
            ];
            dot(&d, &normals[i]) > 0.0
        })
        .copied()
        .collect()
}

/// How the error of [`check`] begins (the step's wrapper gives it no time-step advice: no step
/// length avoids a singularity of the flow).
pub const COLLAPSED: &str = "a thin part collapsed";

/// The error of a step whose facing pairs crossed (none: `Ok`).
pub fn check(crossings: &[Facing], time: f64, dt: f64, spacing: f64) -> LbResult<()> {
    if crossings.is_empty() {
        return Ok(());
    }
    let mut points: Vec<u32> = crossings.iter().flat_map(|f| [f.i, f.j]).collect();
    points.sort_unstable();
    points.dedup();
    let names: Vec<String> = points.iter().take(8).map(|i| i.to_string()).collect();
    let thin = crossings
        .iter()
        .map(|f| f.gap)
        .fold(f64::INFINITY, f64::min);
    Err(LbError::Numerical(format!(
        "{COLLAPSED} between t = {time:.6} and t = {:.6}: its opposite faces crossed at {} \
         point(s) (points {}{}; {:.2} spacings apart at the step's start). Mean curvature flow has \
         reached a singularity there (a neck pinching or a thin part vanishing), past which the \
         surface changes topology, which the Evolver does not do. The last good state is kept \
         and can be saved; to go on, remove the collapsing part or start from that state with \
         its points thinned there. Where the part thins within one step, a smaller dt lets \
         density control thin it away instead (the bear's arm: reported at dt = 1e-3, thinned \
         smoothly at 5e-4)",
        time + dt,
        points.len(),
        names.join(", "),
        if points.len() > 8 { ", ..." } else { "" },
        thin / spacing
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two parallel sheets `gap` apart (z = 0 facing down, z = gap facing up), a plate.
    fn plate(gap: f64) -> (Vec<Vec3>, Vec<Vec3>) {
        let (mut p, mut n) = (Vec::new(), Vec::new());
        for i in 0..10 {
            for j in 0..10 {
                let (x, y) = (i as f64 * 0.1, j as f64 * 0.1);
                p.push([x, y, 0.0]);
                n.push([0.0, 0.0, -1.0]);
                p.push([x, y, gap]);
                n.push([0.0, 0.0, 1.0]);
            }
        }
        (p, n)
    }

    #[test]
    fn the_faces_of_a_thin_plate_pair_and_their_crossing_is_reported() {
        let (p, n) = plate(0.1);
        let pairs = facing_pairs(&p, &n, &mut None);
        assert!(pairs.len() >= p.len(), "{} pairs", pairs.len());
        assert!(pairs.iter().all(|f| f.gap > 0.0 && (f.i % 2) != (f.j % 2)));
        // The plate thins: no crossing.
        let thinner: Vec<Vec3> = p
            .iter()
            .map(|x| [x[0], x[1], 0.05 + 0.5 * (x[2] - 0.05)])
            .collect();
        assert!(crossed(&pairs, &n, &thinner).is_empty());
        // The faces pass through each other: every pair crosses, the message names the time.
        let through: Vec<Vec3> = p.iter().map(|x| [x[0], x[1], 0.1 - x[2]]).collect();
        let c = crossed(&pairs, &n, &through);
        assert_eq!(c.len(), pairs.len());
        let e = check(&c, 0.25, 0.01, 0.1).unwrap_err().to_string();
        assert!(e.contains("collapsed") && e.contains("t = 0.25"), "{e}");
    }

    #[test]
    fn one_sheet_never_pairs_even_with_a_wrong_normal_sign() {
        let (p, mut n) = plate(10.0); // faces far apart: each is alone among its neighbours
        n[0] = [0.0, 0.0, 1.0]; // a flipped sign on the lower face
        assert!(facing_pairs(&p, &n, &mut None).is_empty());
    }

    /// A tilted wrong normal on one sheet: a point of the flat lower face whose normal is turned
    /// 150° (up and sideways) puts its neighbour on the far side behind its plane, but the
    /// neighbour (normal right) sees the point in its own plane: no pair.
    #[test]
    fn a_tilted_wrong_normal_does_not_pair_its_own_sheet() {
        let (p, mut n) = plate(10.0);
        let (s, c) = (150f64.to_radians().sin(), 150f64.to_radians().cos());
        // Point 22 is (0.1, 0.1, 0) on the lower face (normal -z); turn it 150° towards +x.
        n[22] = [s, 0.0, -c];
        // Alone, the one-plane test would pair it with its -x neighbour.
        let d = [p[2][0] - p[22][0], p[2][1] - p[22][1], p[2][2] - p[22][2]];
        let len = dot(&d, &d).sqrt();
        assert!(dot(&d, &n[22]) < -FACING_ELEVATION * len && dot(&n[22], &n[2]) < FACING_COS);
        assert!(facing_pairs(&p, &n, &mut None).is_empty());
        // A NaN normal pairs with nothing either, on a plate whose faces do pair.
        let (q, mut m) = plate(0.1);
        let all = facing_pairs(&q, &m, &mut None);
        m[22] = [f64::NAN; 3];
        let some = facing_pairs(&q, &m, &mut None);
        assert!(some.len() < all.len());
        assert!(some.iter().all(|f| f.i != 22 && f.j != 22));
    }

    /// The kept lists give the pairs of a fresh search, step after step, on a cloud that moves a
    /// little each step (kept for a while, then searched again) and after a jump.
    #[test]
    fn kept_neighbour_lists_give_the_fresh_pairs() {
        let (p0, n) = plate(0.12);
        let mut cache = None;
        let (mut kept, mut refreshed) = (0, 0);
        for s in 0..40 {
            // Each face breathes and drifts sideways a little, differently per point.
            let t = s as f64 * 0.002;
            let p: Vec<Vec3> = p0
                .iter()
                .enumerate()
                .map(|(k, x)| {
                    let w = (k as f64 * 0.7).sin();
                    [x[0] + t * w, x[1] - 0.5 * t * w, x[2] * (1.0 - 2.0 * t)]
                })
                .collect();
            let before = cache.as_ref().map(|c: &Neighbours| c.reference.clone());
            let pairs = facing_pairs(&p, &n, &mut cache);
            if before.as_ref() == cache.as_ref().map(|c| &c.reference) {
                kept += 1;
            } else {
                refreshed += 1;
            }
            assert_eq!(pairs, facing_pairs(&p, &n, &mut None), "step {s}");
        }
        assert!(
            kept > 10 && refreshed > 1,
            "kept {kept}, refreshed {refreshed}"
        );
        // A jump (a resampled cloud) or another count is searched afresh.
        let far: Vec<Vec3> = p0.iter().map(|x| [x[1], x[0], x[2]]).collect();
        assert_eq!(
            facing_pairs(&far, &n, &mut cache),
            facing_pairs(&far, &n, &mut None)
        );
        assert_eq!(cache.as_ref().unwrap().reference, far);
        let fewer = facing_pairs(&far[..100], &n[..100], &mut cache);
        assert_eq!(fewer, facing_pairs(&far[..100], &n[..100], &mut None));
    }
}
