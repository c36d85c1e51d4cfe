//! Blending of the noisy scales' fits (issue 18, item 1;
//! docs/architecture.md, "Data flow of a static estimate"). A wide patch's fit is shared by its
//! whole core and evaluated off its centre, so neighbouring cores' normals scatter by the fits'
//! own noise, patch by patch. Each point of a wide scale therefore
//! takes the mean of its neighbours' first-order predictions at its position:
//!
//! - the normal `n_j + S_j (x_i - x_j)`, with `S_j = k1 d1 d1^T + k2 d2 d2^T` the neighbour's shape
//!   operator (`dn = S dx` for the normal that makes a sphere's curvatures positive), each turned
//!   to the side of the point's own normal;
//! - the shape operator `S_j` (on the same side), projected on the new tangent plane, whose
//!   eigenpairs give the principal curvatures and directions.
//!
//! Without the transport term the mean is biased by the normal's turn across the neighbourhood
//! (about 2 degrees per spacing on a 2·10^4-point ellipsoid: the plain mean of 4 normals was worse
//! than none). The neighbours are the nearest points of a wide scale, as many as a core of the
//! point's scale holds (at most 32), so that a mean reaches the cores around its own; those
//! whose prediction turns far or disagrees with the point's own normal are left out
//! ([`Blend`]). Points at the fine scale keep their fits: on a thin tube a few spacings across
//! those are the good ones, and blending them (as strays among wide neighbours) put its worst
//! normal 92 degrees off.
//!
//! Every point's result depends only on its neighbours, summed in their order (nearest first,
//! ties by index), so it does not depend on the number of threads.

use rayon::prelude::*;

use super::knn::KnnTree;
use crate::geometry::{cross, dot, norm, PointGeometry, Vec3};

/// Parameters of the blending (one source: `Blend::default()`).
#[derive(Debug, Clone, Copy)]
pub struct Blend {
    /// Neighbours per mean: the point's scale's core size, at most this many ...
    pub max_k: usize,
    /// A neighbour whose first-order prediction turns its normal by more than this
    /// (`|S_j (x_i - x_j)|`) does not count: its fit went wild, or it lies across a crease or a
    /// thin part's rim, where the first order says nothing ...
    pub max_turn: f64,
    /// ... nor one whose predicted normal makes an angle with the point's own normal (either
    /// side) whose cosine is below this: it lies on another part of the surface.
    pub min_agree: f64,
}

impl Default for Blend {
    /// A core of neighbours: with 16 at every scale the torus at 0.125 % noise and 12000 points
    /// (its points at the 332-point scale) came out at 1.16x the best jet's normals, against
    /// 1.08x with 32; at most 32: the widest scale's 64 cost 12.6 s at 10^6 points (16: 3.5 s),
    /// for 1 % better normals.
    /// 0.5 (about 30 degrees): one neighbour of the elk's noisy resampling with `|S_j d| >> 1`
    /// outweighed the rest before the predictions were capped and normalised. 45 degrees: on the
    /// torus (1, 0.05) at 1500 points (8 points round the tube, most at the 664-point scale) the
    /// neighbours reach round the tube; the noise's own errors stay far below it (9 degrees RMS
    /// at 1.2 % of the diagonal).
    fn default() -> Self {
        Blend {
            max_k: 32,
            max_turn: 0.5,
            min_agree: std::f64::consts::FRAC_1_SQRT_2,
        }
    }
}

fn finite(g: &PointGeometry) -> bool {
    g.normal
        .iter()
        .chain(&g.d1)
        .chain(&g.d2)
        .all(|x| x.is_finite())
        && g.k1.is_finite()
        && g.k2.is_finite()
}

/// `S v` for the shape operator of `g`.
fn shape_times(g: &PointGeometry, v: &Vec3) -> Vec3 {
    let (a, b) = (g.k1 * dot(&g.d1, v), g.k2 * dot(&g.d2, v));
    [
        a * g.d1[0] + b * g.d2[0],
        a * g.d1[1] + b * g.d2[1],
        a * g.d1[2] + b * g.d2[2],
    ]
}

/// The blended geometry of every point (`None`: the point keeps its own); `core[i]`: the core size
/// of the wide scale that gave the point's geometry, 0 at the fine scale (only wide points are
/// blended, and only those count). A point's mean takes `min(core[i], max_k)` neighbours.
pub fn blend(
    points: &[Vec3],
    geometry: &[PointGeometry],
    core: &[u32],
    o: &Blend,
) -> Vec<Option<PointGeometry>> {
    let n = points.len();
    let sources: Vec<u32> = (0..n as u32)
        .filter(|&i| core[i as usize] > 0 && finite(&geometry[i as usize]))
        .collect();
    if sources.is_empty() {
        return vec![None; n];
    }
    let src_points: Vec<Vec3> = sources.iter().map(|&i| points[i as usize]).collect();
    let tree = KnnTree::new(&src_points);
    // The queries in the tree's leaf order (the sources, then any other wide point), not in the
    // input's: at 10^6 points in a generator's order (a Fibonacci spiral puts consecutive points
    // far apart) the queries in input order missed the cache on every node.
    let mut order: Vec<u32> = tree
        .leaf_order()
        .iter()
        .map(|&s| sources[s as usize])
        .collect();
    order.extend((0..n as u32).filter(|&i| core[i as usize] > 0 && !finite(&geometry[i as usize])));
    let got: Vec<Option<PointGeometry>> = order
        .par_iter()
        .with_min_len(256)
        .map_init(
            || (Vec::new(), Vec::new(), f64::INFINITY, 1usize),
            |(best, out, hint, last_k), &i| {
                let i = i as usize;
                let own = &geometry[i];
                if !own.normal.iter().all(|x| x.is_finite()) {
                    return None;
                }
                // Neighbouring points may ask for different counts (their scales' core sizes):
                // on a surface the count grows as the squared radius, and so does the hint
                // (without this 13 % of the samples of a blend of the noisy 10^6-point
                // ellipsoid were exact queries after a miss, with it 8 %).
                let k = (core[i] as usize).min(o.max_k);
                *hint *= k as f64 / *last_k as f64;
                *last_k = k.max(1);
                tree.nearest_hinted(&points[i], k, hint, best, out);
                blended(
                    points,
                    geometry,
                    i,
                    out.iter().map(|&s| sources[s as usize] as usize),
                    o,
                )
            },
        )
        .collect();
    // Back to point order as a parallel gather (a serial scatter of the records took 0.07 s of
    // the noisy 10^6-point cloud's blend).
    let mut pos = vec![u32::MAX; n];
    for (p, &i) in order.iter().enumerate() {
        pos[i as usize] = p as u32;
    }
    pos.par_iter()
        .with_min_len(4096)
        .map(|&p| if p == u32::MAX { None } else { got[p as usize] })
        .collect()
}

/// The mean of the neighbours' predictions at point `i` (see the module doc) that agree with its
/// own normal within 45 degrees (either side).
fn blended(
    points: &[Vec3],
    geometry: &[PointGeometry],
    i: usize,
    neighbours: impl Iterator<Item = usize>,
    o: &Blend,
) -> Option<PointGeometry> {
    let own = &geometry[i];
    let mut nsum = [0.0; 3];
    let mut s = [[0.0; 3]; 3];
    let mut count = 0usize;
    for j in neighbours {
        let g = &geometry[j];
        let d = [
            points[i][0] - points[j][0],
            points[i][1] - points[j][1],
            points[i][2] - points[j][2],
        ];
        let t = shape_times(g, &d);
        if !(norm(&t) <= o.max_turn) {
            continue; // a first order that turns this far is no prediction (a wild fit, a crease)
        }
        let pred = [g.normal[0] + t[0], g.normal[1] + t[1], g.normal[2] + t[2]];
        let l = norm(&pred);
        let pred = [pred[0] / l, pred[1] / l, pred[2] / l];
        let c = dot(&pred, &own.normal);
        if c.abs() < o.min_agree {
            continue; // another part of the surface (round a tube a few spacings thick)
        }
        let side = if c < 0.0 { -1.0 } else { 1.0 };
        for a in 0..3 {
            nsum[a] += side * pred[a];
            for b in 0..3 {
                s[a][b] += side * (g.k1 * g.d1[a] * g.d1[b] + g.k2 * g.d2[a] * g.d2[b]);
            }
        }
        count += 1;
    }
    let len = norm(&nsum);
    if count == 0 || !(len > 0.0) || !len.is_finite() {
        return None;
    }
    // On the own normal's side (the signs are decided on the unblended normals), the shape
    // operator with it.
    let turn = if dot(&nsum, &own.normal) < 0.0 {
        -1.0
    } else {
        1.0
    };
    let nrm = [
        turn * nsum[0] / len,
        turn * nsum[1] / len,
        turn * nsum[2] / len,
    ];
    for row in s.iter_mut() {
        for x in row.iter_mut() {
            *x *= turn;
        }
    }
    // A tangent basis: the point's own first direction, projected on the new plane.
    let mut e1 = own.d1;
    let c = dot(&e1, &nrm);
    for a in 0..3 {
        e1[a] -= c * nrm[a];
    }
    let l1 = norm(&e1);
    if !(l1 > 1e-8) || !l1.is_finite() {
        // (The old direction along the new normal: any tangent will do.)
        let axis = if nrm[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        e1 = cross(&nrm, &axis);
    }
    let l1 = norm(&e1);
    let e1 = [e1[0] / l1, e1[1] / l1, e1[2] / l1];
    let e2 = cross(&nrm, &e1);
    let quad = |u: &Vec3, v: &Vec3| -> f64 {
        let mut acc = 0.0;
        for a in 0..3 {
            for b in 0..3 {
                acc += u[a] * s[a][b] * v[b];
            }
        }
        acc / count as f64
    };
    let (p, q, r) = (
        quad(&e1, &e1),
        0.5 * (quad(&e1, &e2) + quad(&e2, &e1)),
        quad(&e2, &e2),
    );
    let mean = 0.5 * (p + r);
    let disc = (0.25 * (p - r) * (p - r) + q * q).sqrt();
    let theta = 0.5 * q.atan2(0.5 * (p - r));
    let (ct, st) = (theta.cos(), theta.sin());
    let d1 = [
        ct * e1[0] + st * e2[0],
        ct * e1[1] + st * e2[1],
        ct * e1[2] + st * e2[2],
    ];
    let d2 = cross(&nrm, &d1);
    let (k1, k2) = (mean + disc, mean - disc);
    Some(PointGeometry {
        normal: nrm,
        mean,
        gaussian: k1 * k2,
        k1,
        k2,
        d1,
        d2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fibonacci_sphere;

    fn sphere_geometry(p: &Vec3, r: f64) -> PointGeometry {
        let n = [p[0] / r, p[1] / r, p[2] / r];
        let axis = if n[2].abs() < 0.9 {
            [0.0, 0.0, 1.0]
        } else {
            [1.0, 0.0, 0.0]
        };
        let d1 = cross(&axis, &n);
        let l = norm(&d1);
        let d1 = [d1[0] / l, d1[1] / l, d1[2] / l];
        PointGeometry {
            normal: n,
            mean: 1.0 / r,
            gaussian: 1.0 / (r * r),
            k1: 1.0 / r,
            k2: 1.0 / r,
            d1,
            d2: cross(&n, &d1),
        }
    }

    #[test]
    fn exact_sphere_geometry_is_a_fixed_point() {
        // The transported normals of an exact sphere all predict the point's own normal to
        // first order; the shape operators average to the same umbilic one.
        let r = 2.0;
        let pts = fibonacci_sphere(4000, r);
        let geo: Vec<PointGeometry> = pts.iter().map(|p| sphere_geometry(p, r)).collect();
        let out = blend(&pts, &geo, &vec![16; pts.len()], &Blend::default());
        for (g, e) in out.iter().zip(&geo) {
            let g = g.as_ref().unwrap();
            assert!(dot(&g.normal, &e.normal) > 1.0 - 1e-5);
            assert!((g.mean - 0.5).abs() < 5e-3 && (g.gaussian - 0.25).abs() < 5e-3);
            assert!(dot(&g.d1, &g.normal).abs() < 1e-12 && dot(&g.d2, &g.d1).abs() < 1e-12);
        }
    }

    #[test]
    fn noisy_normals_are_averaged_and_signs_follow_the_point() {
        let r = 1.0;
        let pts = fibonacci_sphere(3000, r);
        let exact: Vec<PointGeometry> = pts.iter().map(|p| sphere_geometry(p, r)).collect();
        // Deterministic tilts of about 2 degrees, and every third point turned over.
        let noisy: Vec<PointGeometry> = exact
            .iter()
            .enumerate()
            .map(|(i, g)| {
                let t = 0.035 * ((i as f64 * 12.9898).sin() * 43758.5453).fract();
                let n = [
                    g.normal[0] + t * g.d1[0],
                    g.normal[1] + t * g.d1[1],
                    g.normal[2] + t * g.d1[2],
                ];
                let l = norm(&n);
                let g = PointGeometry {
                    normal: [n[0] / l, n[1] / l, n[2] / l],
                    ..*g
                };
                if i % 3 == 0 {
                    g.flipped()
                } else {
                    g
                }
            })
            .collect();
        let err = |g: &[PointGeometry]| -> f64 {
            g.iter()
                .zip(&exact)
                .map(|(a, b)| 1.0 - dot(&a.normal, &b.normal).abs())
                .sum::<f64>()
        };
        let out = blend(&pts, &noisy, &vec![16; pts.len()], &Blend::default());
        let out_g: Vec<PointGeometry> = out.iter().map(|g| g.unwrap()).collect();
        assert!(err(&out_g) < 0.2 * err(&noisy));
        for (i, (g, e)) in out_g.iter().zip(&exact).enumerate() {
            let side = if i % 3 == 0 { -1.0 } else { 1.0 };
            assert!(side * dot(&g.normal, &e.normal) > 0.99);
            assert!((side * g.mean - 1.0).abs() < 1e-2);
        }
        // The same bits on one thread.
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        assert_eq!(
            one.install(|| blend(&pts, &noisy, &vec![16; pts.len()], &Blend::default())),
            out
        );
    }

    #[test]
    fn fine_points_keep_their_fit_and_wild_or_other_sheet_neighbours_do_not_count() {
        let r = 1.0;
        let pts = fibonacci_sphere(2000, r);
        let exact: Vec<PointGeometry> = pts.iter().map(|p| sphere_geometry(p, r)).collect();
        let mut geo = exact.clone();
        // Point 7 is at the fine scale, with a wild fit: it keeps it.
        geo[7].k1 = 40.0;
        let mut k = vec![16u32; pts.len()];
        k[7] = 0;
        // Point 8's fit went wild too (a curvature of 200 turns its prediction at any
        // neighbour by far more than 30 degrees), and point 9's normal is tipped by 60
        // degrees: neither counts for its neighbours.
        geo[8].k1 = 200.0;
        geo[8].mean = 100.5;
        let tip = 60f64.to_radians();
        let g9 = exact[9];
        geo[9].normal = [
            tip.cos() * g9.normal[0] + tip.sin() * g9.d1[0],
            tip.cos() * g9.normal[1] + tip.sin() * g9.d1[1],
            tip.cos() * g9.normal[2] + tip.sin() * g9.d1[2],
        ];
        let out = blend(&pts, &geo, &k, &Blend::default());
        assert!(out[7].is_none());
        let tree = KnnTree::new(&pts);
        for i in [8usize, 9] {
            for &j in &tree.nearest(&pts[i], 17) {
                let j = j as usize;
                if j == i || j == 7 || j == 8 || j == 9 {
                    continue;
                }
                let g = out[j].unwrap();
                assert!(
                    dot(&g.normal, &exact[j].normal) > 1.0 - 1e-5,
                    "neighbour {j} of {i}"
                );
                assert!(
                    (g.mean - 1.0).abs() < 1e-2,
                    "neighbour {j} of {i}: H {}",
                    g.mean
                );
            }
        }
        // Only fine points: nothing changes.
        let none = blend(&pts, &geo, &vec![0; pts.len()], &Blend::default());
        assert!(none.iter().all(|g| g.is_none()));
    }
}
