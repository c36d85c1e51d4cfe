//! Point-level orientation (issue 18, items 2–3; docs/architecture.md, Orientation). The patch
//! signs of `orient.rs` give every core point of a patch its frame's sign, which is wrong where a
//! core reaches across a thin part, and one wrong patch sign carries over a whole region. Here:
//!
//! 0. a point whose normal is more than [`Reorient::pca_angle`] from the PCA plane of its
//!    [`Reorient::pca_k`] nearest points (a fit gone wild on a coarse, thin part) has its sign
//!    carried by that plane, where the caller allows it;
//! 1. signs are propagated point by point along a minimum spanning tree of the k-nearest-neighbour
//!    graph, with the cost `1 - |n_i . n_j|` of Hoppe et al. (1992) plus the elevation
//!    `max(|n_i . e|, |n_j . e|)` of the edge direction `e` out of the tangent planes: an edge
//!    between two sheets of a thin part runs along the normals and costs about 1 more, so the tree
//!    goes round the rim instead of through the gap;
//! 2. the tree is cut at its costly edges (cost above [`Reorient::cut`]) into segments, each
//!    consistent on its own;
//! 3. each connected component is made outward by the ray parity of sampled points
//!    (`parity.rs`), or by its signed volume where no ray pair is decisive (open surfaces); then
//!    every segment whose own rays clearly disagree with it is flipped;
//! 4. last, each component's side is checked by the winding number of its oriented normals
//!    (`winding.rs`), which holes and folds mislead less than rays; a weak winding number (an
//!    open surface) leaves the side to the signed volume.
//!
//! [`check_signs`] is the cheap check of a clean cloud, which skips all this: same-sheet sign
//! disagreements, and the winding number's and the rays' verdict on the side.
//!
//! Everything is computed in point order or in parallel and collected in order, so the result does
//! not depend on the number of threads.

use rayon::prelude::*;

use super::frame::Frame;
use super::knn::KnnTree;
use super::parity::{self, Discs};
use super::winding;
use crate::geometry::{dot, Vec3};

/// Parameters of the point-level orientation (one source: `Reorient::default()`).
#[derive(Debug, Clone, Copy)]
pub struct Reorient {
    /// Neighbours per point in the graph.
    pub k: usize,
    /// Tree edges costlier than this separate segments (cost 1 - |cos| + elevation, in [0, 2]).
    pub cut: f64,
    /// Points per segment whose rays vote (evenly spread over the segment's points).
    pub samples: usize,
    /// A segment is flipped when its rays vote against it by at least this margin of their number
    pub margin: f64,
    /// ... and at least this many ray pairs voted.
    pub min_votes: u64,
    /// Points whose rays vote, at most, in all (or n / 64 when more).
    pub budget: usize,
    /// Neighbours of the PCA normal that may carry a point's sign ...
    pub pca_k: usize,
    /// ... where it differs from the given normal by more than this many degrees.
    pub pca_angle: f64,
    /// The winding-number check of each component uses at most `winding_samples` points, and
    /// fewer where `samples * n` would exceed `winding_terms` terms (16 at least) ...
    pub winding_terms: f64,
    pub winding_samples: usize,
    /// ... and decides its side where their mean outwardness reaches this margin (else the signed
    /// volume decides).
    pub winding_margin: f64,
    /// `check_signs` casts rays only for clouds of at most this many points.
    pub rays_below: usize,
}

impl Default for Reorient {
    /// Tuned on the development meshes of issue 18 (BENCHMARKS.md, "Orientation point by point"):
    /// a cut at 0.3 (edges turning by more than about 45 degrees, or leaving the tangent plane by
    /// more than 17) halves the inward normals of the elk against a cut at 0.6, and the margin of
    /// 0.7 over at least 8 votes keeps the segments of clouds with noise of the spacing's order
    /// (whose rays are less sure) from being flipped wrongly. 16 samples of 5 ray pairs decide a
    /// segment within a few milliseconds; the budget of 4096 voting points bounds the rays of
    /// noisy clouds, whose tiny segments would otherwise each cast them. The winding number's 2e7
    /// terms (16 samples at 10^6 points) and the rays' limit of 2*10^5 points keep the check of a
    /// clean 10^6-point cloud to about the cost of one kd-tree.
    fn default() -> Self {
        Reorient {
            k: 8,
            cut: 0.3,
            samples: 16,
            margin: 0.7,
            min_votes: 8,
            budget: 4096,
            pca_k: 16,
            pca_angle: 30.0,
            winding_terms: 2e7,
            winding_samples: 256,
            winding_margin: 0.3,
            rays_below: 200_000,
        }
    }
}

/// The result: which given normals to flip, and the points whose fine fit went wild (more than
/// `pca_angle` from the PCA plane of their `pca_k` nearest), with that plane's normal, oriented.
pub struct Signs {
    pub flip: Vec<bool>,
    pub replaced: Vec<Option<Vec3>>,
    /// Connected component of every point in the neighbour graph (`0..`, in the order of their
    /// lowest point): the sets of points oriented as one.
    pub component: Vec<u32>,
}

/// The tangent discs that the rays of [`reorient`] count crossings with, where they are not the
/// points' own: a tile of a cloud cut into tiles (`lbspline_rs.dask`) casts its rays among the
/// discs of the whole cloud, since a ray that leaves the tile through its cut would miss the
/// sheets beyond it and count the wrong parity. Disc `j` is centred at `centres[j]`, lies in the
/// plane of `normals[j]`, has radius `radius[j]` and merges hits closer than `gap[j]`.
pub struct RayDiscs<'a> {
    pub centres: &'a [Vec3],
    pub normals: &'a [Vec3],
    pub radius: &'a [f64],
    pub gap: &'a [f64],
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[x as usize];
        parent[x as usize] = parent[p as usize];
        x = p;
    }
    x
}

/// Which points to flip so that the normals are consistent and (for `outward = Some(true)`)
/// outward, `Some(false)` inward; `None` keeps each component's majority of the given signs.
/// `substitute` marks the points whose sign may be carried by their PCA normal (the caller's choice:
/// every point of an adaptive-scale estimate, none of a fixed-scale one, whose noisy fits a PCA of
/// 16 points cannot tell from wild ones). `noise` is each point's noise
/// estimate (0 where clean): rays start beyond three times it, and hits within that depth of each
/// other are one crossing.
pub fn reorient(
    points: &[Vec3],
    normals: &[Vec3],
    noise: &[f64],
    substitute: &[bool],
    outward: Option<bool>,
    o: &Reorient,
    rays: Option<&RayDiscs<'_>>,
) -> Signs {
    let n = points.len();
    if n < 2 {
        return Signs {
            flip: vec![false; n],
            replaced: vec![None; n],
            component: vec![0; n],
        };
    }
    let k = o.k.min(n - 1);
    let k_query = k.max(o.pca_k.min(n - 1));
    let tree = KnnTree::new(points);
    let unit = |v: &Vec3| {
        let l = dot(v, v).sqrt();
        if l > 0.0 && l.is_finite() {
            [v[0] / l, v[1] / l, v[2] / l]
        } else {
            [0.0, 0.0, 0.0]
        }
    };
    // Neighbours, the nearest-neighbour distance h, the disc radius (distance to the 6th) and the
    // normal that carries the sign: the given one, or the PCA normal of the `pca_k` nearest where
    // the point may be substituted and the two differ by more than `pca_angle` (a high-order fit
    // that went wild on a coarse, thin part; PCA's plane is rough but not wild).
    let cos_sub = o.pca_angle.to_radians().cos();
    let near: Vec<(Vec<u32>, f64, f64, Vec3)> = (0..n)
        .into_par_iter()
        .with_min_len(1024)
        .map_init(
            || (Vec::new(), Vec::new(), Vec::new()),
            |(best, out, nbh), i| {
                let sub = substitute.get(i).copied().unwrap_or(false);
                tree.nearest_into(&points[i], if sub { k_query } else { k } + 1, best, out);
                let nb: Vec<u32> = out
                    .iter()
                    .copied()
                    .filter(|&j| j as usize != i)
                    .take(k)
                    .collect();
                let d = |m: usize| best.get(m.min(best.len() - 1)).map_or(0.0, |b| b.0.sqrt());
                let given = unit(&normals[i]);
                let mut carry = given;
                if sub {
                    nbh.clear();
                    nbh.extend(out.iter().take(o.pca_k + 1).map(|&j| points[j as usize]));
                    if let Some(f) = Frame::pca(nbh) {
                        if dot(&f.axes[2], &given).abs() < cos_sub {
                            carry = f.axes[2];
                        }
                    }
                }
                (nb, d(1), d(6.min(k)), carry)
            },
        )
        .collect();
    let nrm: Vec<Vec3> = near.iter().map(|x| x.3).collect();
    // Edges (i < j) with their cost, sorted by (cost, i, j): Kruskal's order, a total order.
    let mut edges: Vec<(u64, u32, u32)> = near
        .par_iter()
        .enumerate()
        .with_min_len(1024)
        .flat_map_iter(|(i, (nb, _, _, _))| {
            let (points, nrm) = (&points, &nrm);
            nb.iter().map(move |&j| {
                let (a, b) = (i.min(j as usize), i.max(j as usize));
                let e = unit(&[
                    points[b][0] - points[a][0],
                    points[b][1] - points[a][1],
                    points[b][2] - points[a][2],
                ]);
                let c = 1.0 - dot(&nrm[a], &nrm[b]).abs()
                    + dot(&nrm[a], &e).abs().max(dot(&nrm[b], &e).abs());
                (c.clamp(0.0, 2.0).to_bits(), a as u32, b as u32)
            })
        })
        .collect();
    edges.par_sort_unstable();
    edges.dedup();
    let mut tree_parent: Vec<u32> = (0..n as u32).collect();
    let mut seg_parent: Vec<u32> = (0..n as u32).collect();
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    for &(c, a, b) in &edges {
        let (ra, rb) = (find(&mut tree_parent, a), find(&mut tree_parent, b));
        if ra == rb {
            continue;
        }
        tree_parent[ra.max(rb) as usize] = ra.min(rb);
        adj[a as usize].push(b);
        adj[b as usize].push(a);
        if f64::from_bits(c) <= o.cut {
            let (sa, sb) = (find(&mut seg_parent, a), find(&mut seg_parent, b));
            seg_parent[sa.max(sb) as usize] = sa.min(sb);
        }
    }
    // Propagation from each component's lowest point, breadth first: `sign[i]` multiplies the
    // given normal.
    let mut sign = vec![0i8; n];
    let mut queue = std::collections::VecDeque::new();
    for root in 0..n {
        if sign[root] != 0 {
            continue;
        }
        sign[root] = 1;
        queue.push_back(root as u32);
        while let Some(p) = queue.pop_front() {
            let p = p as usize;
            for &c in &adj[p] {
                let c = c as usize;
                if sign[c] == 0 {
                    sign[c] = if dot(&nrm[p], &nrm[c]) * sign[p] as f64 >= 0.0 {
                        1
                    } else {
                        -1
                    };
                    queue.push_back(c as u32);
                }
            }
        }
    }
    let comp: Vec<u32> = (0..n as u32).map(|i| find(&mut tree_parent, i)).collect();
    let seg: Vec<u32> = (0..n as u32).map(|i| find(&mut seg_parent, i)).collect();
    let oriented: Vec<Vec3> = (0..n)
        .map(|i| {
            let s = sign[i] as f64;
            [s * nrm[i][0], s * nrm[i][1], s * nrm[i][2]]
        })
        .collect();
    // Segment members in point order (segments keyed by their lowest point).
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); n];
    for i in 0..n {
        members[seg[i] as usize].push(i as u32);
    }
    let segments: Vec<u32> = (0..n as u32)
        .filter(|&s| !members[s as usize].is_empty())
        .collect();
    // Component sign: +1 keeps the propagated normals.
    let mut comp_sign = vec![1.0f64; n];
    let mut seg_vote: Vec<(i64, u64)> = vec![(0, 0); n];
    match outward {
        None => {
            let mut agree = vec![0i64; n];
            for i in 0..n {
                agree[comp[i] as usize] += sign[i] as i64;
            }
            for c in 0..n {
                if agree[c] < 0 {
                    comp_sign[c] = -1.0;
                }
            }
        }
        Some(out) => {
            let gap: Vec<f64> = (0..n)
                .map(|i| (0.5 * near[i].1).max(3.0 * noise[i]))
                .collect();
            let radius: Vec<f64> = near.iter().map(|x| x.2).collect();
            let (discs, disc_gap) = match rays {
                Some(r) => (Discs::new(r.centres, r.normals, r.radius), r.gap),
                None => (Discs::new(points, &nrm, &radius), &gap[..]),
            };
            // Samples per segment: up to `o.samples`, largest segments first, within a budget of
            // `max(o.budget, n / 64)` points. A segment too small to reach `min_votes` follows its
            // component and casts no rays (noise leaves many tiny segments between costly edges).
            let mut by_size: Vec<u32> = segments.clone();
            by_size.sort_by_key(|&s| (std::cmp::Reverse(members[s as usize].len()), s));
            let mut take = vec![0usize; n];
            let mut left = o.budget.max(n / 64);
            for &s in &by_size {
                let len = members[s as usize].len();
                if ((len * parity::RAYS) as u64) < o.min_votes || left == 0 {
                    continue;
                }
                let t = len.min(o.samples).min(left);
                take[s as usize] = t;
                left -= t;
            }
            let votes: Vec<(i64, u64)> = segments
                .par_iter()
                .map_init(Vec::new, |hits, &s| {
                    let m = &members[s as usize];
                    let take = take[s as usize];
                    let (mut v, mut valid) = (0i64, 0u64);
                    for q in 0..take {
                        let i = m[q * m.len() / take] as usize;
                        // Rays start beyond the point's noise depth, where its own sheet's
                        // discs no longer meet them.
                        let (a, b) = parity::votes_from(
                            &discs,
                            &points[i],
                            &oriented[i],
                            gap[i],
                            disc_gap,
                            hits,
                        );
                        v += a as i64 - b as i64;
                        valid += (a + b) as u64;
                    }
                    (v, valid)
                })
                .collect();
            // Each component: the segments' vote fractions weighted by their sizes.
            let mut total = vec![0.0f64; n];
            let mut decided = vec![0u64; n];
            for (&s, &(v, valid)) in segments.iter().zip(&votes) {
                seg_vote[s as usize] = (v, valid);
                if valid > 0 {
                    let c = comp[s as usize] as usize;
                    total[c] += members[s as usize].len() as f64 * v as f64 / valid as f64;
                    decided[c] += valid;
                }
            }
            // Signed volume where no ray decides: sum (x - c) . n h^2 over the component.
            let mut centroid = vec![[0.0f64; 4]; n];
            for i in 0..n {
                let c = &mut centroid[comp[i] as usize];
                for d in 0..3 {
                    c[d] += points[i][d];
                }
                c[3] += 1.0;
            }
            let mut volume = vec![0.0f64; n];
            for i in 0..n {
                let c = &centroid[comp[i] as usize];
                let q = [
                    points[i][0] - c[0] / c[3],
                    points[i][1] - c[1] / c[3],
                    points[i][2] - c[2] / c[3],
                ];
                volume[comp[i] as usize] += dot(&q, &oriented[i]) * near[i].1 * near[i].1;
            }
            for c in 0..n {
                let outward_now = if decided[c] > 0 && total[c] != 0.0 {
                    total[c] > 0.0
                } else {
                    volume[c] >= 0.0
                };
                comp_sign[c] = if outward_now == out { 1.0 } else { -1.0 };
            }
        }
    }
    // Segments whose own rays clearly disagree with their component's choice are flipped.
    let mut seg_sign = vec![1.0f64; n];
    if let Some(out) = outward {
        for &s in &segments {
            let (v, valid) = seg_vote[s as usize];
            let c = comp_sign[comp[s as usize] as usize];
            // `v > 0`: the propagated normals are outward; after the component sign `c` they are
            // outward iff `c > 0`.
            let v = v as f64 * c * if out { 1.0 } else { -1.0 };
            if valid >= o.min_votes && -v >= o.margin * valid as f64 {
                seg_sign[s as usize] = -1.0;
            }
        }
    }
    // Last, each component's sign against the winding number of its oriented normals (rays
    // miscount where the discs leave holes: sparse or folded scans). Mostly outward normals give
    // an outwardness near 1, mostly inward ones near -1; the mean over evenly spread samples
    // flips the component only where it clearly says the other side.
    // (Not among a tile's points with the whole cloud's discs: the winding number of a surface
    // that the tile's bounds cut open is weak, and the tile graph tests each whole component.)
    if let (Some(out), None) = (outward, rays) {
        let area: Vec<f64> = near
            .iter()
            .map(|x| std::f64::consts::PI * x.2 * x.2 / 7.0)
            .collect();
        let now: Vec<Vec3> = (0..n)
            .map(|i| {
                let s = sign[i] as f64 * comp_sign[comp[i] as usize] * seg_sign[seg[i] as usize];
                nrm[i].map(|x| x * s)
            })
            .collect();
        let per_comp = ((o.winding_terms / n as f64) as usize).clamp(16, o.winding_samples);
        let mut by_comp: Vec<Vec<u32>> = vec![Vec::new(); n];
        for i in 0..n {
            by_comp[comp[i] as usize].push(i as u32);
        }
        // Every component's samples in one batched winding pass (component by component, a
        // large component's samples were one thread's serial passes over the whole cloud).
        let tested: Vec<usize> = (0..by_comp.len())
            .filter(|&c| by_comp[c].len() >= 8)
            .collect();
        let mut first = Vec::with_capacity(tested.len() + 1);
        let mut samples: Vec<(usize, f64)> = Vec::new();
        for &c in &tested {
            let m = &by_comp[c];
            first.push(samples.len());
            let take = m.len().min(per_comp);
            for q in 0..take {
                let i = m[q * m.len() / take] as usize;
                samples.push((i, (2.0 * near[i].1).max(3.0 * noise[i])));
            }
        }
        first.push(samples.len());
        let outs = winding::outwardness_many(points, &now, &area, &samples);
        let sides: Vec<(usize, f64, f64)> = tested
            .par_iter()
            .enumerate()
            .map(|(t, &c)| {
                let m = &by_comp[c];
                let take = first[t + 1] - first[t];
                let sum: f64 = outs[first[t]..first[t + 1]].iter().sum();
                // The signed volume about the centroid, sum (x - c) . n a.
                let mut centre = [0.0; 3];
                for &i in m {
                    for d in 0..3 {
                        centre[d] += points[i as usize][d] / m.len() as f64;
                    }
                }
                let volume: f64 = m
                    .iter()
                    .map(|&i| {
                        let i = i as usize;
                        let q = [
                            points[i][0] - centre[0],
                            points[i][1] - centre[1],
                            points[i][2] - centre[2],
                        ];
                        dot(&q, &now[i]) * area[i]
                    })
                    .sum();
                (c, sum / take as f64, volume)
            })
            .collect();
        // A clear winding number decides; a weak one means a surface too open or holey for any
        // inside test, rays included, and the signed volume decides as for the patch signs.
        for (c, j, volume) in sides {
            let outward_now = if j.abs() >= o.winding_margin {
                j > 0.0
            } else {
                volume >= 0.0
            };
            if outward_now != out {
                comp_sign[c] = -comp_sign[c];
            }
        }
    }
    // The given normal's flip: against the oriented carrier of its sign.
    let s = |i: usize| sign[i] as f64 * comp_sign[comp[i] as usize] * seg_sign[seg[i] as usize];
    let flip = (0..n)
        .map(|i| s(i) * dot(&nrm[i], &unit(&normals[i])) < 0.0)
        .collect();
    let replaced = (0..n)
        .map(|i| {
            let given = unit(&normals[i]);
            (nrm[i] != given).then(|| nrm[i].map(|x| x * s(i)))
        })
        .collect();
    // Dense labels: a component's root is its lowest point, so numbering the roots in point
    // order numbers the components by their lowest point.
    let mut label = vec![u32::MAX; n];
    let mut next = 0u32;
    let component = comp
        .iter()
        .map(|&r| {
            let l = &mut label[r as usize];
            if *l == u32::MAX {
                *l = next;
                next += 1;
            }
            *l
        })
        .collect();
    Signs {
        flip,
        replaced,
        component,
    }
}

/// A check of given signs that needs no spanning tree: whether they disagree anywhere on one
/// sheet, and their mean outwardness by the winding number (`winding.rs`).
#[derive(Debug, Clone, Copy)]
pub struct SignCheck {
    /// At some point of the subsample, a neighbour among its 8 nearest lies near its tangent plane
    /// (elevation under 30 degrees) with a normal turned by more than 120 degrees. A thin part's
    /// other face lies along the normal, not in the tangent plane, and does not count.
    pub disagree: bool,
    /// Mean outwardness at evenly spread points: about 1 for outward normals of a closed surface,
    /// -1 for inward ones, near 0 for open surfaces (and weak where the sampling is so uneven
    /// that the areas per point are poor: CAD meshes' vertices) ...
    pub outwardness: f64,
    /// ... and the ray pairs through the subsample (`parity::votes`, discs through the 6th
    /// nearest neighbour) that say outward, minus inward, of `votes` that voted.
    pub outward: i64,
    pub votes: u64,
}

/// [`SignCheck`] at a regular subsample of about `sample` points (the winding number at fewer
/// of them: `Reorient::default()`'s budget), with `spacing` each point's nearest-neighbour distance.
/// Cheap where the signs hold: clean smooth clouds, where [`reorient`] is skipped, but whose
/// signed volume can still mislead (a gear's bore and teeth).
pub fn check_signs(points: &[Vec3], normals: &[Vec3], spacing: &[f64], sample: usize) -> SignCheck {
    check_signs_in(
        &KnnTree::new(points),
        points,
        normals,
        spacing,
        sample,
        true,
    )
}

/// [`check_signs`] with the cloud's kd-tree given (the static estimate's own), and the side tests
/// (winding number and rays) only where `side` asks for them: a consistent orientation needs the
/// disagreement alone (`outwardness`, `outward` and `votes` are 0 then).
pub fn check_signs_in(
    tree: &KnnTree,
    points: &[Vec3],
    normals: &[Vec3],
    spacing: &[f64],
    sample: usize,
    side: bool,
) -> SignCheck {
    let n = points.len();
    if n < 2 {
        return SignCheck {
            disagree: false,
            outwardness: 0.0,
            outward: 0,
            votes: 0,
        };
    }
    let step = (n / sample.max(1)).max(1);
    let disagree_and_radius = (0..n.div_ceil(step))
        .into_par_iter()
        .map_init(
            || (Vec::new(), Vec::new()),
            |(best, out), s| {
                let i = s * step;
                tree.nearest_into(&points[i], 9.min(n), best, out);
                let r6 = best.get(6.min(best.len() - 1)).map_or(0.0, |b| b.0.sqrt());
                let bad = out.iter().any(|&j| {
                    let j = j as usize;
                    let d = [
                        points[j][0] - points[i][0],
                        points[j][1] - points[i][1],
                        points[j][2] - points[i][2],
                    ];
                    let len = dot(&d, &d).sqrt();
                    j != i
                        && dot(&normals[i], &normals[j]) < -0.5
                        && dot(&normals[i], &d).abs() < 0.5 * len
                });
                (bad, r6)
            },
        )
        .collect::<Vec<(bool, f64)>>();
    let disagree = disagree_and_radius.iter().any(|x| x.0);
    if !side {
        return SignCheck {
            disagree,
            outwardness: 0.0,
            outward: 0,
            votes: 0,
        };
    }
    // Rays through the subsample, against discs through each point's 6th nearest neighbour (the
    // subsample's radii spread to every point of its stretch of indices).
    // Above `rays_below` points the disc grid costs more than the rest of the check, and a
    // cloud that large is sampled finely enough for the winding number's areas.
    let o = Reorient::default();
    let (outward, votes) = if n <= o.rays_below {
        let radius: Vec<f64> = (0..n).map(|i| disagree_and_radius[i / step].1).collect();
        let discs = Discs::new(points, normals, &radius);
        let gap: Vec<f64> = radius.iter().map(|r| 0.2 * r).collect();
        (0..n.div_ceil(step))
            .into_par_iter()
            .map_init(Vec::new, |hits, s| {
                let i = s * step;
                let (a, b) = parity::votes(&discs, i, &normals[i], gap[i], &gap, hits);
                (a as i64 - b as i64, (a + b) as u64)
            })
            .reduce(|| (0, 0), |x, y| (x.0 + y.0, x.1 + y.1))
    } else {
        (0, 0)
    };
    // Area per point: a hexagonal packing at the nearest-neighbour distance.
    let area: Vec<f64> = spacing.iter().map(|h| 0.866 * h * h).collect();
    let take = ((o.winding_terms / n as f64) as usize)
        .clamp(16, o.winding_samples)
        .min(n);
    let samples: Vec<(usize, f64)> = (0..take)
        .map(|q| {
            let i = q * n / take;
            (i, 2.0 * spacing[i])
        })
        .collect();
    let total: f64 = winding::outwardness_many(points, normals, &area, &samples)
        .iter()
        .sum();
    SignCheck {
        disagree,
        outwardness: total / take as f64,
        outward,
        votes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fibonacci_sphere;

    #[test]
    fn scrambled_sphere_normals_come_out_outward_and_inward() {
        let pts = fibonacci_sphere(3000, 1.0);
        let scrambled: Vec<Vec3> = pts
            .iter()
            .enumerate()
            .map(|(i, p)| {
                if i % 3 == 0 {
                    [-p[0], -p[1], -p[2]]
                } else {
                    *p
                }
            })
            .collect();
        let noise = vec![0.0; pts.len()];
        let o = Reorient::default();
        for (want, sign) in [(Some(true), 1.0), (Some(false), -1.0)] {
            let flip = reorient(&pts, &scrambled, &noise, &[], want, &o, None).flip;
            for i in 0..pts.len() {
                let s = if flip[i] { -1.0 } else { 1.0 };
                assert!(s * dot(&scrambled[i], &pts[i]) * sign > 0.0, "point {i}");
            }
        }
        // Consistent: the majority of the given signs wins.
        let flip = reorient(&pts, &scrambled, &noise, &[], None, &o, None).flip;
        assert!((0..pts.len()).all(|i| (i % 3 == 0) == flip[i]));
    }

    #[test]
    fn a_tile_among_the_whole_clouds_discs_takes_the_side_of_the_whole_cloud() {
        // A hollow ball: the outer sphere (r = 1) and the inner one (r = 0.5), whose outward
        // normals point into the cavity. A tile holding only the inner sphere is a closed sphere
        // on its own, and its own rays turn it away from the centre; among the whole cloud's
        // discs a ray into the cavity crosses the inner sphere and then the outer one (even).
        let inner: Vec<Vec3> = fibonacci_sphere(800, 0.5);
        let outer: Vec<Vec3> = fibonacci_sphere(3000, 1.0);
        let h_in = 0.5 * (4.0 * std::f64::consts::PI / 800.0).sqrt();
        let h_out = (4.0 * std::f64::consts::PI / 3000.0).sqrt();
        let mut centres = inner.clone();
        centres.extend_from_slice(&outer);
        let unit = |p: &Vec3| {
            let l = dot(p, p).sqrt();
            [p[0] / l, p[1] / l, p[2] / l]
        };
        let normals: Vec<Vec3> = centres.iter().map(unit).collect();
        let h: Vec<f64> = (0..centres.len())
            .map(|j| if j < inner.len() { h_in } else { h_out })
            .collect();
        let radius: Vec<f64> = h.iter().map(|x| 1.5 * x).collect();
        let gap: Vec<f64> = h.iter().map(|x| 0.5 * x).collect();
        let whole = RayDiscs {
            centres: &centres,
            normals: &normals,
            radius: &radius,
            gap: &gap,
        };
        let given: Vec<Vec3> = inner.iter().map(unit).collect();
        let noise = vec![0.0; inner.len()];
        let o = Reorient::default();
        let towards_centre = |flip: &[bool]| {
            (0..inner.len())
                .filter(|&i| flip[i] == (dot(&given[i], &inner[i]) > 0.0))
                .count()
        };
        let alone = reorient(&inner, &given, &noise, &[], Some(true), &o, None).flip;
        assert_eq!(towards_centre(&alone), 0);
        let among = reorient(&inner, &given, &noise, &[], Some(true), &o, Some(&whole)).flip;
        assert_eq!(towards_centre(&among), inner.len());
    }

    #[test]
    fn the_two_faces_of_a_thin_plate_point_away_from_each_other() {
        // A 40 x 40 plate whose faces are 1.5 spacings apart, closed by a rim: both faces point
        // outward although every face point's nearest neighbours include the other face.
        let (m, h) = (40usize, 1.0 / 40.0);
        let mut pts = Vec::new();
        let mut up = Vec::new();
        for s in [1.0, -1.0] {
            for a in 0..m {
                for b in 0..m {
                    pts.push([a as f64 * h, b as f64 * h, s * 0.75 * h]);
                    up.push([0.0, 0.0, 1.0]);
                }
            }
        }
        let faces = pts.len();
        for a in 0..m {
            let t = a as f64 * h;
            let e = (m - 1) as f64 * h;
            for (p, nn) in [
                ([t, -0.5 * h, 0.0], [0.0, -1.0, 0.0]),
                ([t, e + 0.5 * h, 0.0], [0.0, 1.0, 0.0]),
                ([-0.5 * h, t, 0.0], [-1.0, 0.0, 0.0]),
                ([e + 0.5 * h, t, 0.0], [1.0, 0.0, 0.0]),
            ] {
                pts.push(p);
                up.push(nn);
            }
        }
        let flip = reorient(
            &pts,
            &up,
            &vec![0.0; pts.len()],
            &[],
            Some(true),
            &Reorient::default(),
            None,
        )
        .flip;
        let inward = (0..faces)
            .filter(|&i| (pts[i][2] > 0.0) == flip[i]) // top keeps +z, bottom flips to -z
            .count();
        assert_eq!(inward, 0);
    }
}
