//! `S`, `S_u` and `S_v` of a surface in R^3 at one parameter pair, without checks or allocation:
//! the closest-point (Gauss–Newton) iterations of density control evaluate this a few times per
//! point and relaxation sweep. Single-element knot vectors of degree <= 5 (the evolving patches'
//! Bézier case) use Bernstein polynomials, others Cox–de Boor (A2.3). Plain multiply-adds:
//! `mul_add` without a compile-time FMA target is a libm call.

use super::basis::basis_derivatives_at;
use super::bernstein::values_and_slopes_bezier;
use super::knots::{KnotVector, MAX_DEGREE};
use super::surface::TensorSurface;
use crate::geometry::Vec3;

const W: usize = MAX_DEGREE + 1;

/// First non-zero basis index at `x`, the `k + 1` values there and their first derivatives.
#[inline]
fn values_and_slopes(kv: &KnotVector, x: f64) -> (usize, [f64; W], [f64; W]) {
    let k = kv.degree();
    if kv.n_coef() == k + 1 && k <= 5 {
        let (a, b) = kv.domain();
        let t = (x - a) / (b - a);
        let (values, mut slopes) = match k {
            0 => values_and_slopes_bezier::<0>(t),
            1 => values_and_slopes_bezier::<1>(t),
            2 => values_and_slopes_bezier::<2>(t),
            3 => values_and_slopes_bezier::<3>(t),
            4 => values_and_slopes_bezier::<4>(t),
            _ => values_and_slopes_bezier::<5>(t),
        };
        for s in &mut slopes[..=k] {
            *s /= b - a;
        }
        return (0, values, slopes);
    }
    let span = kv.find_span(x);
    let mut out = [0.0; 2 * W];
    basis_derivatives_at(kv, span, x, 1, &mut out);
    let (mut values, mut slopes) = ([0.0; W], [0.0; W]);
    values[..=k].copy_from_slice(&out[..=k]);
    slopes[..=k].copy_from_slice(&out[k + 1..2 * k + 2]);
    (span - k, values, slopes)
}

impl TensorSurface {
    /// `(S, S_u, S_v)` at `(x, y)`, which must lie in the domain; the surface must have `dim = 3`.
    pub fn point_and_tangents(&self, x: f64, y: f64) -> [Vec3; 3] {
        debug_assert_eq!(self.dim, 3);
        let (iu, bu, du) = values_and_slopes(&self.tu, x);
        let (iv, bv, dv) = values_and_slopes(&self.tv, y);
        let at = Window {
            c: &self.c,
            nv: self.tv.n_coef(),
            iu,
            iv,
        };
        // Fixed sizes for the patches' degrees, so that the sums unroll.
        match (self.tu.degree(), self.tv.degree()) {
            (4, 4) => at.sum::<5, 5>(&bu, &du, &bv, &dv),
            (3, 3) => at.sum::<4, 4>(&bu, &du, &bv, &dv),
            (2, 2) => at.sum::<3, 3>(&bu, &du, &bv, &dv),
            (p, q) => at.sum_sized(p + 1, q + 1, &bu, &du, &bv, &dv),
        }
    }
}

/// The control points under the non-zero basis functions at one parameter pair.
struct Window<'a> {
    c: &'a [f64],
    nv: usize,
    iu: usize,
    iv: usize,
}

impl Window<'_> {
    #[inline]
    fn sum<const WU: usize, const WV: usize>(
        &self,
        bu: &[f64; W],
        du: &[f64; W],
        bv: &[f64; W],
        dv: &[f64; W],
    ) -> [Vec3; 3] {
        self.sum_sized(WU, WV, bu, du, bv, dv)
    }

    /// `sum_ij P_ij (N_i M_j, N_i' M_j, N_i M_j')` over `wu x wv` functions.
    #[inline(always)]
    fn sum_sized(
        &self,
        wu: usize,
        wv: usize,
        bu: &[f64; W],
        du: &[f64; W],
        bv: &[f64; W],
        dv: &[f64; W],
    ) -> [Vec3; 3] {
        let mut out = [[0.0; 3]; 3];
        for i in 0..wu {
            // Row sums over v: sum_j P_ij M_j and sum_j P_ij M_j'.
            let base = ((self.iu + i) * self.nv + self.iv) * 3;
            let row = &self.c[base..base + 3 * wv];
            let (mut s, mut sv) = ([0.0; 3], [0.0; 3]);
            for j in 0..wv {
                for d in 0..3 {
                    s[d] += bv[j] * row[3 * j + d];
                    sv[d] += dv[j] * row[3 * j + d];
                }
            }
            for d in 0..3 {
                out[0][d] += bu[i] * s[d];
                out[1][d] += du[i] * s[d];
                out[2][d] += bu[i] * sv[d];
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn surface(nu: usize, nv: usize, p: usize, q: usize) -> TensorSurface {
        let tu = KnotVector::open_uniform(nu, p, 0.0, 1.0).unwrap();
        let tv = KnotVector::open_uniform(nv, q, 0.0, 1.0).unwrap();
        let c = (0..nu * nv * 3)
            .map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0)
            .collect();
        TensorSurface::new(tu, tv, c, 3).unwrap()
    }

    #[test]
    fn agrees_with_the_general_derivatives() {
        // Bézier (single element) in both directions, then several elements and mixed degrees.
        for (nu, nv, p, q) in [
            (5, 5, 4, 4),
            (4, 4, 3, 3),
            (7, 6, 4, 3),
            (5, 3, 4, 2),
            (2, 2, 1, 1),
        ] {
            let s = surface(nu, nv, p, q);
            for &(x, y) in &[
                (0.0, 0.0),
                (0.3, 0.71),
                (1.0, 0.5),
                (0.999, 1.0),
                (0.5, 0.25),
            ] {
                let got = s.point_and_tangents(x, y);
                let want = s.derivatives(&[x], &[y], 1).unwrap();
                for (k, g) in got.iter().enumerate() {
                    for d in 0..3 {
                        let w = want[3 * k + d];
                        assert!(
                            (g[d] - w).abs() <= 1e-13 * (1.0 + w.abs()),
                            "({nu},{nv},{p},{q}) at ({x},{y}) term {k}: {} vs {w}",
                            g[d]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn bezier_slopes_on_a_shifted_domain() {
        let kv = KnotVector::open_uniform(5, 4, 2.0, 4.0).unwrap();
        let span = kv.find_span(2.6);
        let mut want = [0.0; 10];
        basis_derivatives_at(&kv, span, 2.6, 1, &mut want);
        let (first, values, slopes) = values_and_slopes(&kv, 2.6);
        assert_eq!(first, 0);
        for j in 0..5 {
            assert!((values[j] - want[j]).abs() < 1e-14);
            assert!((slopes[j] - want[5 + j]).abs() < 1e-13);
        }
    }
}
