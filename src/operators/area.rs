//! Per-point area weights: a quadrature `int_Gamma f dA ~ sum_i a_i f_i` that is exact for the
//! fitted fields. A smooth partition of unity over the patches,
//! `beta_k(x) = phi(|x - c_k| / R_k) / sum_l phi(|x - c_l| / R_l)` with the C-infinity bump
//! `phi(r) = exp(1 - 1 / (1 - r^2))`, splits the surface into pieces that each patch integrates
//! over the part of its parameter square that can reach its support by Gauss–Legendre quadrature:
//! `int f dA = sum_k int beta_k(S_k) f_k(u, v) |S_u x S_v| du dv`. With `f_k` the patch's weighted
//! least-squares fit of the member values (linear in them, see [`super::weights`]) this is a fixed
//! combination of the values; constants are reproduced, so `sum_i a_i` is the area of the
//! patched surface up to quadrature and fit error.

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use rayon::prelude::*;

use super::weights::FieldFit;
use crate::bspline::{basis_derivatives_at, KnotVector, MAX_DEGREE};
use crate::geometry::{cross, distance, norm, Vec3};
use crate::patch::Patch;

/// 6-point Gauss–Legendre rule on `[-1, 1]`.
const GL_X: [f64; 6] = [
    -0.932_469_514_203_152,
    -0.661_209_386_466_264_5,
    -0.238_619_186_083_196_9,
    0.238_619_186_083_196_9,
    0.661_209_386_466_264_5,
    0.932_469_514_203_152,
];
const GL_W: [f64; 6] = [
    0.171_324_492_379_170_4,
    0.360_761_573_048_138_6,
    0.467_913_934_572_691,
    0.467_913_934_572_691,
    0.360_761_573_048_138_6,
    0.171_324_492_379_170_4,
];

/// `phi` of `r^2 = |x - c|^2 / R^2` (no square root needed).
#[inline]
fn bump2(r2: f64) -> f64 {
    if r2 >= 1.0 {
        0.0
    } else {
        (1.0 - 1.0 / (1.0 - r2)).exp()
    }
}

/// The basis factors of one direction at one abscissa: the first non-zero function, the number
/// of non-zero functions, and their values and first derivatives, laid out as
/// [`super::weights::BasisJet::new`] computes them (`vals[order * w + i]`).
#[derive(Clone, Copy)]
struct Factor {
    first: usize,
    w: usize,
    vals: [f64; 3 * W],
}

const W: usize = MAX_DEGREE + 1;

impl Factor {
    fn new(kv: &KnotVector, x: f64) -> Factor {
        let span = kv.find_span(x);
        let mut vals = [0.0; 3 * W];
        basis_derivatives_at(kv, span, x, 1, &mut vals);
        Factor {
            first: span - kv.degree(),
            w: kv.degree() + 1,
            vals,
        }
    }
}

/// A point of a patch given by the factors of its two parameters. Each tensor term is formed on
/// the fly (the same products in the same order as a `BasisJet`, without building its table,
/// which the quadrature would do 36 times per cell).
struct TensorPoint<'a> {
    u: &'a Factor,
    v: &'a Factor,
    /// Control points per net row (`tv.n_coef()`).
    n_v: usize,
}

impl TensorPoint<'_> {
    /// `S, S_u, S_v` of a dim-3 patch.
    fn position(&self, p: &Patch) -> [Vec3; 3] {
        let mut out = [[0.0; 3]; 3];
        let c = &p.surface.c;
        let (wu, wv) = (self.u.w, self.v.w);
        for i in 0..wu {
            for j in 0..wv {
                let col = (self.u.first + i) * self.n_v + self.v.first + j;
                for (o, (a, b)) in out.iter_mut().zip([(0, 0), (1, 0), (0, 1)]) {
                    let value = self.u.vals[a * wu + i] * self.v.vals[b * wv + j];
                    for d in 0..3 {
                        o[d] += value * c[col * 3 + d];
                    }
                }
            }
        }
        out
    }

    /// Add `scale * B_j` (the basis values) to the dense functional `ell`.
    fn add_values(&self, scale: f64, ell: &mut [f64]) {
        for i in 0..self.u.w {
            for j in 0..self.v.w {
                let col = (self.u.first + i) * self.n_v + self.v.first + j;
                ell[col] += scale * (self.u.vals[i] * self.v.vals[j]);
            }
        }
    }
}

/// `S, S_u, S_v` of patch `p` at `(u, v)`.
fn position_at(p: &Patch, u: f64, v: f64) -> [Vec3; 3] {
    let (tu, tv) = (&p.surface.tu, &p.surface.tv);
    TensorPoint {
        u: &Factor::new(tu, u),
        v: &Factor::new(tv, v),
        n_v: tv.n_coef(),
    }
    .position(p)
}

/// Support of a patch's blending function: a ball around `S(mean core uv)` and the box of
/// parameters whose image can reach it.
struct Support {
    centre: Vec3,
    radius: f64,
    /// `[u0, u1, v0, v1]` inside `[0, 1]^2`.
    uv_box: [f64; 4],
}

/// The radius is three times the core's radius (the centres are about two apart, so the supports
/// cover the surface with overlap), between half and 0.95 times the distance from the centre to
/// the image of the parameter square's boundary (so the support stays where the patch has data).
fn support(p: &Patch) -> Support {
    let n = p.n_core.max(1) as f64;
    let (mut uc, mut vc) = (0.0, 0.0);
    for q in &p.uv[..p.n_core] {
        uc += q[0] / n;
        vc += q[1] / n;
    }
    let at = |u: f64, v: f64| position_at(p, u, v)[0];
    let [c, su, sv] = position_at(p, uc, vc);
    let mut inscribed = f64::INFINITY;
    let m = 48;
    for s in 0..=m {
        let t = s as f64 / m as f64;
        for (u, v) in [(t, 0.0), (t, 1.0), (0.0, t), (1.0, t)] {
            inscribed = inscribed.min(distance(&at(u, v), &c));
        }
    }
    let core = p.uv[..p.n_core]
        .iter()
        .map(|q| distance(&at(q[0], q[1]), &c))
        .fold(0.0, f64::max);
    let radius = (3.0 * core).clamp(0.5 * inscribed, 0.95 * inscribed);
    // Parameters within radius / sigma_min(J) of the centre map into the ball to first order
    // (J = [S_u S_v]); 1.5 times that leaves room for the patch's curvature.
    let (e, f, g) = (
        su[0] * su[0] + su[1] * su[1] + su[2] * su[2],
        su[0] * sv[0] + su[1] * sv[1] + su[2] * sv[2],
        sv[0] * sv[0] + sv[1] * sv[1] + sv[2] * sv[2],
    );
    let lmin = 0.5 * (e + g) - (0.25 * (e - g) * (e - g) + f * f).sqrt();
    let half = if lmin > 0.0 {
        1.5 * radius / lmin.sqrt()
    } else {
        1.0
    };
    Support {
        centre: c,
        radius,
        uv_box: [
            (uc - half).max(0.0),
            (uc + half).min(1.0),
            (vc - half).max(0.0),
            (vc + half).min(1.0),
        ],
    }
}

/// The supports of the patches' blending functions, and a kd-tree of their centres.
struct Supports {
    all: Vec<Support>,
    tree: ImmutableKdTree<f64, u32, 3, 32>,
    r_max: f64,
}

impl Supports {
    fn new(patches: &[&Patch]) -> Supports {
        let all: Vec<Support> = patches.par_iter().map(|p| support(p)).collect();
        let centres: Vec<Vec3> = all.iter().map(|s| s.centre).collect();
        let r_max = all.iter().map(|s| s.radius).fold(0.0, f64::max);
        let tree = ImmutableKdTree::new_from_slice(&centres);
        Supports { all, tree, r_max }
    }

    /// Patch `k`'s share of the area, node by node: `visit(jet, w)` at every quadrature node of
    /// its parameter box where its blending function is non-zero, with `w` the node's weight
    /// times `beta_k |S_u x S_v|` (the nodes in a fixed order: the sums are the same whatever the
    /// threads).
    fn integrate(
        &self,
        p: &Patch,
        k: usize,
        cells: usize,
        mut visit: impl FnMut(&TensorPoint<'_>, f64),
    ) {
        let (ck, rk) = (self.all[k].centre, self.all[k].radius);
        // A support of no radius has no share: a one-point core at a corner of its parameter
        // square (the square's boundary passes through its centre; seen on the dino's vertices
        // under MCF, where such a patch left its members' area weights NaN). The other patches'
        // blending functions cover its points.
        if !(rk > 0.0) {
            return;
        }
        let [u0, u1, v0, v1] = self.all[k].uv_box;
        let reach = rk + self.r_max;
        // Patches whose support can meet this one's: |c_l - c_k| < R_k + R_l.
        let mut nbrs: Vec<(Vec3, f64)> = self
            .tree
            .within_unsorted::<SquaredEuclidean>(&ck, reach * reach)
            .into_iter()
            .map(|nb| nb.item as usize)
            .filter(|&l| self.all[l].radius > 0.0)
            .filter(|&l| distance(&self.all[l].centre, &ck) < rk + self.all[l].radius)
            .map(|l| {
                (
                    self.all[l].centre,
                    1.0 / (self.all[l].radius * self.all[l].radius),
                )
            })
            .collect();
        // A fixed order keeps the sums identical whatever the tree returns.
        nbrs.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
        let inv_rk2 = 1.0 / (rk * rk);
        let (tu, tv) = (&p.surface.tu, &p.surface.tv);
        let (hu, hv) = ((u1 - u0) / cells as f64, (v1 - v0) / cells as f64);
        // The factors of the cells' abscissae, once per direction (cell-major, then node).
        let nodes = |kv: &KnotVector, lo: f64, h: f64| -> Vec<Factor> {
            (0..cells)
                .flat_map(|c| GL_X.iter().map(move |a| (c, a)))
                .map(|(c, a)| Factor::new(kv, lo + h * (c as f64 + 0.5 * (a + 1.0))))
                .collect()
        };
        let (us, vs) = (nodes(tu, u0, hu), nodes(tv, v0, hv));
        for cu in 0..cells {
            for cv in 0..cells {
                for (ia, wa) in GL_W.iter().enumerate() {
                    for (ib, wb) in GL_W.iter().enumerate() {
                        let jet = TensorPoint {
                            u: &us[cu * GL_X.len() + ia],
                            v: &vs[cv * GL_X.len() + ib],
                            n_v: tv.n_coef(),
                        };
                        let [x, xu, xv] = jet.position(p);
                        let own = bump2(crate::geometry::distance2(&x, &ck) * inv_rk2);
                        if own == 0.0 {
                            continue;
                        }
                        let total: f64 = nbrs
                            .iter()
                            .map(|(c, inv)| bump2(crate::geometry::distance2(&x, c) * inv))
                            .sum();
                        let w = 0.25 * hu * hv * wa * wb * own / total * norm(&cross(&xu, &xv));
                        visit(&jet, w);
                    }
                }
            }
        }
    }
}

/// Area weights of every point (`n` points) from the patches and their field fits.
pub fn area_weights(n: usize, patches: &[&Patch], fits: &[FieldFit<'_>], cells: usize) -> Vec<f64> {
    let supports = Supports::new(patches);
    let contributions: Vec<Vec<(u32, f64)>> = fits
        .par_iter()
        .enumerate()
        .map(|(k, fit)| {
            let p = fit.patch;
            let mut ell = vec![0.0; p.normal.n];
            supports.integrate(p, k, cells, |jet, w| jet.add_values(w, &mut ell));
            let row = limited(fit, &ell, fit.row(&ell));
            p.members.iter().copied().zip(row).collect()
        })
        .collect();
    let mut area = vec![0.0; n];
    for c in contributions {
        for (m, a) in c {
            area[m as usize] += a;
        }
    }
    area
}

/// Every patch's share of the area of the patched surface, `int beta_k |S_u x S_v| du dv`, by
/// the quadrature of [`area_weights`] (whose rows sum to these shares): the area without the
/// field fits, for a state's total area (the Evolver's check that mean curvature flow shrinks it).
pub fn patch_areas(patches: &[&Patch], cells: usize) -> Vec<f64> {
    let supports = Supports::new(patches);
    patches
        .par_iter()
        .enumerate()
        .map(|(k, p)| {
            let mut a = 0.0;
            supports.integrate(p, k, cells, |_, w| a += w);
            a
        })
        .collect()
}

/// `q = sum_m |r_m| / sum_m r_m` of a patch's area row up to which the row is kept as fitted. A
/// least-squares row has negative weights wherever the fit reaches out to far members, and they
/// integrate smooth fields to high order (uniformly random samplings of the sphere: `q` up to 15
/// and single areas down to -14 times the mean, yet `int z^2` within 5e-5). A fit that its points
/// barely determine (a coarse or thin part of a real shape) has rows of huge weights of both signs
/// (`q` up to 2.5e3 on the dino's vertices, 2.5e4 on the diplodocus', infinite on the camel's),
/// whose sums still give the patch's area: single points got areas of -2e6 to 3e6 times the mean,
/// and the volume `sum a (x . n) / 3` came out 86 times the mesh's. Ramps from `q` = 3 or 1.5
/// cleaned those too, but cost the random spheres' integrals a factor 30–180 in accuracy
/// (BENCHMARKS.md, "Area weights on real shapes").
const AREA_LIMIT_FROM: f64 = 30.0;
/// `q` from which the row is the positive one alone ([`positive_row`]).
const AREA_LIMIT_TO: f64 = 100.0;

/// The area row `row` of the fit's patch, blended towards [`positive_row`] where its ratio `q`
/// exceeds [`AREA_LIMIT_FROM`] (smoothstep to [`AREA_LIMIT_TO`]). Both rows sum to the patch's
/// share of the area, so the total is kept.
fn limited(fit: &FieldFit<'_>, ell: &[f64], row: Vec<f64>) -> Vec<f64> {
    let sum: f64 = row.iter().sum();
    let abs: f64 = row.iter().map(|r| r.abs()).sum();
    let q = if sum > 0.0 { abs / sum } else { f64::INFINITY };
    let theta = super::limiter::smoothstep(q, AREA_LIMIT_FROM, AREA_LIMIT_TO);
    if theta == 0.0 {
        return row;
    }
    let pos = positive_row(fit, ell);
    row.iter()
        .zip(&pos)
        .map(|(r, p)| (1.0 - theta) * r + theta * p)
        .collect()
}

/// A non-negative area row of the fit's patch: each control point's share `ell_c` of the area goes
/// to the members in its support in proportion to `w_m B_c(u_m)` (the transpose of the fit's
/// weighted design, normalised per control point), and the share of a control point no member
/// supports in proportion to the weights `w_m`. The row sums to `sum_c ell_c`, the patch's area.
fn positive_row(fit: &FieldFit<'_>, ell: &[f64]) -> Vec<f64> {
    let nc = ell.len();
    let dense = fit.dense();
    let w = &fit.weights;
    let mut denom = vec![0.0; nc];
    for (b, wm) in dense.chunks_exact(nc).zip(w.iter()) {
        for (d, bc) in denom.iter_mut().zip(b) {
            *d += wm * bc;
        }
    }
    let mut spill = 0.0;
    let share: Vec<f64> = ell
        .iter()
        .zip(&denom)
        .map(|(e, d)| {
            if *d > 0.0 {
                e / d
            } else {
                spill += e;
                0.0
            }
        })
        .collect();
    let total_w: f64 = w.iter().sum();
    dense
        .chunks_exact(nc)
        .zip(w.iter())
        .map(|(b, wm)| {
            let own: f64 = b.iter().zip(&share).map(|(bc, s)| bc * s).sum();
            wm * own
                + if total_w > 0.0 {
                    spill * wm / total_w
                } else {
                    0.0
                }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fibonacci_sphere;
    use crate::patch::{build_patches, Options as PatchOptions};

    /// A one-point core at a corner of its parameter square has a support of radius 0: it gets no
    /// share (not NaN), and the shares of the others still sum to the sphere's area.
    #[test]
    fn a_support_of_no_radius_has_no_share() {
        let pts = fibonacci_sphere(1200, 1.0);
        let normals = vec![[f64::NAN; 3]; pts.len()];
        let (mut patches, _) = build_patches(&pts, &normals, &PatchOptions::flow()).unwrap();
        let refs: Vec<&Patch> = patches.iter().collect();
        let before: f64 = patch_areas(&refs, 4).iter().sum();
        patches[7].n_core = 1;
        patches[7].uv[0] = [1.0, 1.0];
        let refs: Vec<&Patch> = patches.iter().collect();
        let shares = patch_areas(&refs, 4);
        assert_eq!(shares[7], 0.0);
        assert!(shares.iter().all(|a| a.is_finite()));
        let after: f64 = shares.iter().sum();
        let exact = 4.0 * std::f64::consts::PI;
        assert!((before / exact - 1.0).abs() < 1e-4, "{before}");
        assert!((after / exact - 1.0).abs() < 1e-3, "{after}");
    }

    /// The invariants of the limiter on real patch fits: the positive row is non-negative and
    /// gives the patch the same area as the fitted row; a row within the ramp's start is kept bit
    /// for bit, one beyond its end becomes the positive row, and one on the ramp keeps the sum.
    #[test]
    fn limited_rows_keep_the_patch_area_and_the_positive_row_is_non_negative() {
        let pts = fibonacci_sphere(800, 1.0);
        let normals = vec![[f64::NAN; 3]; pts.len()];
        let (patches, _) = build_patches(&pts, &normals, &PatchOptions::flow()).unwrap();
        for p in patches.iter().take(40) {
            let dense = p.design.dense();
            let fit = FieldFit::new(p, None, &dense).unwrap();
            // A functional of positive weights over the control points (an area functional).
            let nc = p.normal.n;
            let ell: Vec<f64> = (0..nc)
                .map(|c| 1.0 + (c as f64 * 0.37).sin().abs())
                .collect();
            let total: f64 = ell.iter().sum();
            let pos = positive_row(&fit, &ell);
            assert!(pos.iter().all(|&r| r >= 0.0));
            assert!((pos.iter().sum::<f64>() / total - 1.0).abs() < 1e-12);
            let row = fit.row(&ell);
            let sum: f64 = row.iter().sum();
            assert!(
                (sum / total - 1.0).abs() < 1e-6,
                "a fitted row reproduces constants"
            );
            assert_eq!(
                limited(&fit, &ell, row.clone()),
                row,
                "q of a clean patch is near 1"
            );
            // Rows with weights of both signs added in pairs (the same sum): an ill-determined
            // fit's, beyond the ramp and on it.
            let pairs = 2 * (row.len() / 2);
            let spread = |d: f64| -> Vec<f64> {
                row.iter()
                    .enumerate()
                    .map(|(m, r)| match m {
                        m if m >= pairs => *r,
                        m if m % 2 == 0 => r + d,
                        _ => r - d,
                    })
                    .collect()
            };
            let ratio = |r: &[f64]| r.iter().map(|x| x.abs()).sum::<f64>() / r.iter().sum::<f64>();
            let wild = spread(1e3 * sum);
            assert!(ratio(&wild) > AREA_LIMIT_TO);
            assert_eq!(
                limited(&fit, &ell, wild),
                pos,
                "beyond the ramp: the positive row"
            );
            let mid = spread(0.5 * (AREA_LIMIT_FROM + AREA_LIMIT_TO) * sum / pairs as f64);
            let q = ratio(&mid);
            assert!(q > AREA_LIMIT_FROM && q < AREA_LIMIT_TO, "q {q}");
            let out = limited(&fit, &ell, mid.clone());
            assert!(out != mid && out != pos);
            assert!((out.iter().sum::<f64>() / sum - 1.0).abs() < 1e-6);
        }
    }
}
