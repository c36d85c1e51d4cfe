//! Clouds sampled on flat facets (issue 18, "dense resamplings"; docs/architecture.md, Faceted
//! clouds). A mesh resampled on its triangles is a polyhedron: every point lies exactly on a
//! plane with its triangle's other points, and the fine patches (section 3.2) fit that polyhedron
//! faithfully, kinks and all. A user who resamples a mesh wants the smooth surface the polyhedron
//! stands for (the reference is the Phong blend of the vertex normals), so on such a cloud each
//! point takes a second-order jet instead: the total-degree-2 height `z = c0 + c1 u + c2 v +
//! c3 u^2 + c4 uv + c5 v^2` over the plane of its `k` nearest points, least squares, evaluated at
//! the point. That is the tensor patch of section 3.2 restricted to total degree 2: the
//! biquadratic's terms `u^2 v, u v^2, u^2 v^2` chase the kinks (bear, resampled: a biquadratic
//! per point over 25 points 0.37 degrees median, the jet over 24 0.28).
//!
//! - **Which clouds.** One with exact planes: a point is inside a facet when at least
//!   [`Facets::coplanar`] of its [`Facets::probe`] nearest points lie on a plane through it (within
//!   [`Facets::exact`] spacings) all round it, and the plane is its fit's tangent plane (within
//!   [`Facets::tangent`]); the cloud is faceted when a share
//!   [`Facets::share`] of a sample of its points are. A random sampling of a smooth surface
//!   (vertices of a mesh, a scan) has no four coplanar points, a noisy one neither, and a grid's
//!   coplanar points lie on convex curves (circles, lines), which surround none of their points.
//! - **Which neighbours.** Those whose (oriented) fine normal turns by less than [`Facets::turn`]
//!   from the point's (a CAD part's sharp edges are 90 degrees, a coarse mesh's kinks up to about 40; half
//!   that for a neighbour whose fit straddles a crease, whose normal is the mean of two faces'), and
//!   then, over [`Facets::rounds`] refits, those whose height lies within [`Facets::outlier`]
//!   times the median of the kept ones' off the jet (a few points across an edge that the turn
//!   let in: the flat faces of a CAD part stay flat).
//! - **Which points.** Those the caller makes eligible (`geometry.py`: fine-scale fits that are
//!   neither exact to rounding nor bent by half a radian per spacing); of those, a point whose `k`
//!   neighbours lie on its fine plane exactly (all but [`Facets::slack`]) keeps its fit: the
//!   inside of a face, exact already.
//!
//! Every point's jet depends on its own neighbours only, so the result does not depend on the
//! number of threads.

use rayon::prelude::*;

use super::frame::Frame;
use super::knn::KnnTree;
use crate::geometry::{cross, dot, from_height, norm, PointGeometry, Vec3};

/// Parameters of the faceted-cloud jets (one source: `Facets::default()`).
#[derive(Debug, Clone, Copy)]
pub struct Facets {
    /// Nearest points (the point included) searched for a plane through the point ...
    pub probe: usize,
    /// ... on which at least this many of them lie (the two that span it included), around it.
    pub coplanar: usize,
    /// "On the plane": within this many spacings (rounding only).
    pub exact: f64,
    /// The plane must be within this angle (radians) of the point's tangent plane (its fit's).
    pub tangent: f64,
    /// The cloud is faceted when this share of the sampled points is on a facet ...
    pub share: f64,
    /// ... of this many points sampled evenly through the cloud (all when fewer).
    pub sample: usize,
    /// Points per jet (the point included).
    pub k: usize,
    /// A neighbour whose fine normal turns from the point's by more than this (radians) does
    /// not count.
    pub turn: f64,
    /// Refits that leave out the neighbours farther off the jet than `outlier` times the median
    /// distance of the kept ones.
    pub rounds: usize,
    pub outlier: f64,
    /// A jet needs this many kept neighbours, or the point keeps its fit.
    pub min_points: usize,
    /// A point whose `k` neighbours but at most this many lie exactly on its fine plane keeps its
    /// fit.
    pub slack: usize,
}

impl Default for Facets {
    /// Measured on the development set's dense resamplings, 50000 points each (BENCHMARKS.md,
    /// "Faceted clouds"): 24 points per jet (18: bear 0.32 degrees against CGAL's 0.30; 32: the
    /// CAD flat faces' p95 over 1 degree); the turn 60 degrees (30: the coarse meshes' p95 stays
    /// at the fine fits' 19-26 degrees); the outliers at 4 medians over two refits (couplingdown's
    /// flat faces: p95 1.39 -> 0.88 degrees; 3 medians: 0.81, but the bear's median 0.276 ->
    /// 0.294). Inside a facet, with the plane within 15 degrees of the fit's: 4.3 % of the
    /// sampled points of diplodocus' resampling (about one point per triangle), 5.2 % of the
    /// bear's, 50-77 % of the coarser meshes' and the CAD parts'; 1.6 % of the bear's vertices,
    /// 0 of the diplodocus' and the hand's.
    fn default() -> Self {
        Facets {
            probe: 12,
            coplanar: 3,
            exact: 1e-9,
            tangent: 15f64.to_radians(),
            share: 0.03,
            sample: 4096,
            k: 24,
            turn: std::f64::consts::FRAC_PI_3,
            rounds: 2,
            outlier: 4.0,
            min_points: 10,
            slack: 2,
        }
    }
}

/// Whether point `i` lies inside a facet: strictly inside the hull of at least
/// [`Facets::coplanar`] of its [`Facets::probe`] nearest points that lie exactly on one plane
/// with it (`h`: its spacing). Inside, not only on the plane: the points of a structured sampling
/// of a smooth shape lie on planar curves (a grid's latitude circles, a cylinder's pairs of
/// rulings), and a point of a convex curve is never inside the hull of the others.
fn on_facet(
    points: &[Vec3],
    tree: &KnnTree,
    i: usize,
    h: f64,
    normal: &Vec3,
    o: &Facets,
    buf: &mut Buf,
) -> bool {
    tree.nearest_into(&points[i], o.probe, &mut buf.best, &mut buf.near);
    let p = points[i];
    buf.pts.clear();
    buf.pts
        .extend(buf.near.iter().filter(|&&j| j as usize != i).map(|&j| {
            let q = points[j as usize];
            [q[0] - p[0], q[1] - p[1], q[2] - p[2]]
        }));
    let x = &buf.pts;
    let tol = o.exact * h;
    for a in 0..x.len() {
        for b in a + 1..x.len() {
            let n = cross(&x[a], &x[b]);
            let l = norm(&n);
            // Two neighbours nearly in line with the point span no plane.
            if !(l > 1e-3 * norm(&x[a]) * norm(&x[b])) {
                continue;
            }
            let n = [n[0] / l, n[1] / l, n[2] / l];
            if dot(&n, normal).abs() < o.tangent.cos() {
                continue; // not the tangent plane: a plane across the surface
            }
            // The directions from the point to its coplanar neighbours, as angles in the plane.
            let e1 = {
                let la = norm(&x[a]);
                [x[a][0] / la, x[a][1] / la, x[a][2] / la]
            };
            let e2 = cross(&n, &e1);
            buf.dev.clear();
            buf.dev.extend(
                x.iter()
                    .filter(|y| dot(y, &n).abs() <= tol)
                    .map(|y| dot(y, &e2).atan2(dot(y, &e1))),
            );
            if buf.dev.len() < o.coplanar {
                continue;
            }
            // Inside the hull: no gap of pi or more between consecutive directions.
            buf.dev.sort_by(f64::total_cmp);
            let wrap = buf.dev[0] + std::f64::consts::TAU - buf.dev[buf.dev.len() - 1];
            let gap = buf.dev.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max);
            if gap < std::f64::consts::PI - 1e-6 {
                return true;
            }
        }
    }
    false
}

#[derive(Default)]
struct Buf {
    best: Vec<(f64, u32)>,
    near: Vec<u32>,
    pts: Vec<Vec3>,
    kept: Vec<bool>,
    first: Vec<bool>,
    dev: Vec<f64>,
    med: Vec<f64>,
}

/// Whether the cloud is faceted (see the module doc): `h[i]` is the spacing at point `i`.
pub fn is_faceted(
    points: &[Vec3],
    tree: &KnnTree,
    geometry: &[PointGeometry],
    h: &[f64],
    o: &Facets,
) -> bool {
    let n = points.len();
    if n < o.probe.max(4) {
        return false;
    }
    let m = o.sample.min(n).max(1);
    let hits: usize = (0..m)
        .into_par_iter()
        .with_min_len(64)
        .map_init(Buf::default, |buf, s| {
            let i = s * n / m;
            let n = &geometry[i].normal;
            usize::from(
                h[i] > 0.0
                    && h[i].is_finite()
                    && n.iter().all(|x| x.is_finite())
                    && on_facet(points, tree, i, h[i], n, o, buf),
            )
        })
        .sum();
    hits as f64 >= o.share * m as f64
}

/// The weighted jet at point `i` over the neighbours `near` with `kept[j]`: the geometry (in
/// global coordinates, normal on any side) and every neighbour's height off it (into `dev`).
fn jet(
    points: &[Vec3],
    i: usize,
    near: &[u32],
    kept: &[bool],
    pts: &mut Vec<Vec3>,
    dev: &mut Vec<f64>,
) -> Option<PointGeometry> {
    pts.clear();
    pts.extend(
        near.iter()
            .zip(kept)
            .filter(|(_, &k)| k)
            .map(|(&j, _)| points[j as usize]),
    );
    let frame = Frame::pca(pts)?;
    let p = points[i];
    // Local coordinates about the point, scaled by the farthest neighbour in the plane, so that
    // the monomials are of one size.
    let local = |q: &Vec3| {
        let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        [
            dot(&frame.axes[0], &d),
            dot(&frame.axes[1], &d),
            dot(&frame.axes[2], &d),
        ]
    };
    let rho = near
        .iter()
        .map(|&j| {
            let l = local(&points[j as usize]);
            l[0].hypot(l[1])
        })
        .fold(0.0, f64::max);
    if !(rho > 0.0) || !rho.is_finite() {
        return None;
    }
    let row = |l: &Vec3| {
        let (u, v) = (l[0] / rho, l[1] / rho);
        [1.0, u, v, u * u, u * v, v * v]
    };
    let mut a = [[0.0; 6]; 6];
    let mut b = [0.0; 6];
    for (&j, _) in near.iter().zip(kept).filter(|(_, &k)| k) {
        let l = local(&points[j as usize]);
        let r = row(&l);
        let z = l[2] / rho;
        for s in 0..6 {
            b[s] += r[s] * z;
            for t in 0..=s {
                a[s][t] += r[s] * r[t];
            }
        }
    }
    let c = solve6(a, b)?;
    dev.clear();
    dev.extend(near.iter().map(|&j| {
        let l = local(&points[j as usize]);
        let r = row(&l);
        let z: f64 = (0..6).map(|s| r[s] * c[s]).sum();
        (z * rho - l[2]).abs()
    }));
    // Height derivatives at the point (u = v = 0) in unscaled coordinates.
    let g = from_height(c[1], c[2], 2.0 * c[3] / rho, c[4] / rho, 2.0 * c[5] / rho)?;
    let r = frame.matrix();
    Some(g.rotated(&r))
}

/// Cholesky solve of the symmetric 6x6 system whose lower triangle is `a`; `None` when it is not
/// positive definite to rounding (the kept points lie on a curve).
fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    let scale = (0..6).map(|s| a[s][s]).fold(0.0, f64::max);
    if !(scale > 0.0) || !scale.is_finite() {
        return None;
    }
    for s in 0..6 {
        for t in 0..s {
            let mut x = a[s][t];
            for q in 0..t {
                x -= a[s][q] * a[t][q];
            }
            a[s][t] = x / a[t][t];
        }
        let mut d = a[s][s];
        for q in 0..s {
            d -= a[s][q] * a[s][q];
        }
        if !(d > 1e-12 * scale) {
            return None;
        }
        a[s][s] = d.sqrt();
    }
    for s in 0..6 {
        let mut x = b[s];
        for q in 0..s {
            x -= a[s][q] * b[q];
        }
        b[s] = x / a[s][s];
    }
    for s in (0..6).rev() {
        let mut x = b[s];
        for q in s + 1..6 {
            x -= a[q][s] * b[q];
        }
        b[s] = x / a[s][s];
    }
    Some(b)
}

/// The jet geometry of every `eligible` point of a faceted cloud (`None`: the point keeps its
/// own), on the side of its own normal; `geometry` holds the fine fits, `h` the spacings and
/// `straddling` the points on a crease that kept a fit across it.
pub fn smooth(
    points: &[Vec3],
    tree: &KnnTree,
    geometry: &[PointGeometry],
    h: &[f64],
    eligible: &[bool],
    straddling: &[bool],
    o: &Facets,
) -> Vec<Option<PointGeometry>> {
    let finite = |g: &PointGeometry| g.normal.iter().all(|x| x.is_finite());
    let cos_turn = o.turn.cos();
    // A straddling fit's normal is the mean of its two faces': it turns by half their angle.
    let cos_half = (0.5 * o.turn).cos();
    (0..points.len())
        .into_par_iter()
        .with_min_len(256)
        .map_init(Buf::default, |buf, i| {
            let own = &geometry[i];
            if !eligible[i] || !finite(own) || !(h[i] > 0.0) || !h[i].is_finite() {
                return None;
            }
            tree.nearest_into(&points[i], o.k, &mut buf.best, &mut buf.near);
            let p = points[i];
            let tol = o.exact * h[i];
            let on_plane = buf
                .near
                .iter()
                .filter(|&&j| {
                    let q = points[j as usize];
                    let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                    dot(&d, &own.normal).abs() <= tol
                })
                .count();
            if on_plane + o.slack >= buf.near.len() {
                return None; // inside a face: the fit is exact already
            }
            let near = std::mem::take(&mut buf.near);
            let mut kept: Vec<bool> = std::mem::take(&mut buf.kept);
            kept.clear();
            kept.extend(near.iter().map(|&j| {
                let g = &geometry[j as usize];
                // Signed: the normals are oriented, and the other side of a thin part (a tube's,
                // a plate's) faces the other way.
                let c = dot(&g.normal, &own.normal);
                finite(g)
                    && c >= if straddling[j as usize] {
                        cos_half
                    } else {
                        cos_turn
                    }
            }));
            let mut first = std::mem::take(&mut buf.first);
            first.clear();
            first.extend_from_slice(&kept);
            let mut out = None;
            for round in 0..=o.rounds {
                if kept.iter().filter(|&&k| k).count() < o.min_points {
                    out = None;
                    break;
                }
                out = jet(points, i, &near, &kept, &mut buf.pts, &mut buf.dev);
                if out.is_none() || round == o.rounds {
                    break;
                }
                let d = &mut buf.med;
                d.clear();
                d.extend(
                    buf.dev
                        .iter()
                        .zip(&kept)
                        .filter(|(_, &k)| k)
                        .map(|(&x, _)| x),
                );
                let mid = d.len() / 2;
                d.select_nth_unstable_by(mid, f64::total_cmp);
                let limit = o.outlier * d[mid] + tol;
                for (s, k) in kept.iter_mut().enumerate() {
                    *k = first[s] && buf.dev[s] <= limit;
                }
            }
            buf.near = near;
            buf.kept = kept;
            buf.first = first;
            out.map(|g| {
                if dot(&g.normal, &own.normal) < 0.0 {
                    g.flipped()
                } else {
                    g
                }
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A paraboloid sampled on a symmetric grid (so that its PCA plane is the tangent plane at
    /// the middle point): the jet there is exact, curvatures included.
    #[test]
    fn a_jet_reproduces_a_quadratic_height() {
        let mut pts = Vec::new();
        for a in -4..=4 {
            for b in -4..=4 {
                let (x, y) = (0.1 * a as f64, 0.08 * b as f64);
                pts.push([x, y, 0.5 * x * x + 0.3 * y * y]);
            }
        }
        let i = 40; // (0, 0, 0)
        let near: Vec<u32> = (0..pts.len() as u32).collect();
        let kept = vec![true; pts.len()];
        let (mut buf, mut dev) = (Vec::new(), Vec::new());
        let g = jet(&pts, i, &near, &kept, &mut buf, &mut dev).unwrap();
        assert!(g.normal[2].abs() > 1.0 - 1e-14, "{:?}", g.normal);
        // With the normal -z the bowl is a sphere's cap seen from outside: curvatures +2 * 0.5
        // and +2 * 0.3 (the crate's sign: positive on a sphere with outward normals).
        let s = -g.normal[2].signum();
        let (hi, lo) = if s * g.k1 > s * g.k2 {
            (g.k1, g.k2)
        } else {
            (g.k2, g.k1)
        };
        assert!(
            (s * hi - 1.0).abs() < 1e-10 && (s * lo - 0.6).abs() < 1e-10,
            "{} {}",
            g.k1,
            g.k2
        );
        assert!(dev.iter().all(|&d| d < 1e-12), "{dev:?}");
    }

    #[test]
    fn coplanar_points_make_a_facet_and_a_sphere_does_not() {
        let o = Facets::default();
        let plane: Vec<Vec3> = (0..100)
            .map(|k| {
                let (x, y) = (
                    (k % 10) as f64 * 0.1 + 0.003 * k as f64,
                    (k / 10) as f64 * 0.1,
                );
                [x, y, 0.2 * x - 0.1 * y]
            })
            .collect();
        let tree = KnnTree::new(&plane);
        let h = vec![0.1; plane.len()];
        let up = crate::geometry::from_height(0.2, -0.1, 0.0, 0.0, 0.0).unwrap();
        assert!(is_faceted(&plane, &tree, &vec![up; plane.len()], &h, &o));
        // The same points with normals across the plane: no facet (the plane is not tangent).
        let across = crate::geometry::from_height(1e3, 0.0, 0.0, 0.0, 0.0).unwrap();
        assert!(!is_faceted(
            &plane,
            &tree,
            &vec![across; plane.len()],
            &h,
            &o
        ));
        let sphere = crate::geometry::fibonacci_sphere(400, 1.0);
        let tree = KnnTree::new(&sphere);
        let h = vec![0.1; sphere.len()];
        let radial: Vec<PointGeometry> = sphere
            .iter()
            .map(|p| PointGeometry { normal: *p, ..up })
            .collect();
        assert!(!is_faceted(&sphere, &tree, &radial, &h, &o));
        // A latitude-longitude grid's circles are planar, but surround none of their points.
        let grid: Vec<Vec3> = (0..40 * 80)
            .map(|k| {
                let (t, f) = (
                    (k / 80) as f64 / 40.0 * 3.0 - 1.5,
                    (k % 80) as f64 / 80.0 * std::f64::consts::TAU,
                );
                [t.cos() * f.cos(), t.cos() * f.sin(), t.sin()]
            })
            .collect();
        let tree = KnnTree::new(&grid);
        let radial: Vec<PointGeometry> = grid
            .iter()
            .map(|p| PointGeometry { normal: *p, ..up })
            .collect();
        assert!(!is_faceted(
            &grid,
            &tree,
            &radial,
            &vec![0.05; grid.len()],
            &o
        ));
    }
}
