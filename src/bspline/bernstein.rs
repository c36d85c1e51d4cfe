//! The Bernstein polynomials: the B-splines of a single Bézier element, evaluated without the
//! Cox–de Boor recursion (the single-element patches' fast paths).
//!
//! Two forms live here, and each path keeps the one it was written with, because they round
//! differently: the power form (`bernstein`, `bernstein_ders2`: the static fit's rows and height
//! evaluation) and de Casteljau's triangle (`values_and_slopes_bezier`: `S, S_u, S_v` of the nets,
//! closest points). Merging them would change results in the last bits; docs/architecture.md,
//! "Layers", records this as the one known duplicate of the spline layer.

use super::knots::{KnotVector, MAX_DEGREE};

const W: usize = MAX_DEGREE + 1;

/// A single Bézier element on `[0, 1]` (open knots `0^{p+1} 1^{p+1}`): its B-splines are the
/// Bernstein polynomials.
pub fn is_unit_bezier(kv: &KnotVector) -> bool {
    let t = kv.knots();
    kv.n_coef() == kv.degree() + 1 && t[0] == 0.0 && t[t.len() - 1] == 1.0
}

/// Binomial coefficients `C(p, i)` for `p <= MAX_DEGREE` (Pascal's triangle at compile time).
const BINOMIAL: [[f64; W]; W] = {
    let mut t = [[0.0; W]; W];
    let mut p = 0;
    while p < W {
        t[p][0] = 1.0;
        let mut i = 1;
        while i <= p {
            t[p][i] = t[p - 1][i - 1] + if i < p { t[p - 1][i] } else { 0.0 };
            i += 1;
        }
        p += 1;
    }
    t
};

/// Bernstein polynomials `C(p, i) x^i (1 - x)^(p - i)` into `out[..p + 1]` (`x` in `[0, 1]`), the
/// values of `basis_values_at` for a unit Bézier element without the Cox–de Boor recursion.
#[inline]
pub fn bernstein(p: usize, x: f64, out: &mut [f64]) {
    let y = 1.0 - x;
    let binom = &BINOMIAL[p];
    let mut xi = 1.0;
    for (o, b) in out[..=p].iter_mut().zip(binom) {
        *o = xi * b;
        xi *= x;
    }
    let mut yi = 1.0;
    for o in out[..=p].iter_mut().rev() {
        *o *= yi;
        yi *= y;
    }
}

/// Bernstein values and first and second derivatives, laid out as `basis_derivatives_at` with
/// `n = 2`: `out[r * (p + 1) + i]`. `B'_{i,p} = p (B_{i-1,p-1} - B_{i,p-1})` and
/// `B''_{i,p} = p (p - 1) (B_{i-2,p-2} - 2 B_{i-1,p-2} + B_{i,p-2})`.
#[inline]
pub fn bernstein_ders2(p: usize, x: f64, out: &mut [f64]) {
    let w = p + 1;
    bernstein(p, x, &mut out[..w]);
    let (mut b1, mut b2) = ([0.0; W], [0.0; W]);
    let at = |b: &[f64; W], i: isize, deg: usize| -> f64 {
        if i < 0 || i as usize > deg {
            0.0
        } else {
            b[i as usize]
        }
    };
    if p >= 1 {
        bernstein(p - 1, x, &mut b1);
    }
    if p >= 2 {
        bernstein(p - 2, x, &mut b2);
    }
    let pf = p as f64;
    for i in 0..w {
        let ii = i as isize;
        out[w + i] = if p >= 1 {
            pf * (at(&b1, ii - 1, p - 1) - at(&b1, ii, p - 1))
        } else {
            0.0
        };
        out[2 * w + i] = if p >= 2 {
            pf * (pf - 1.0)
                * (at(&b2, ii - 2, p - 2) - 2.0 * at(&b2, ii - 1, p - 2) + at(&b2, ii, p - 2))
        } else {
            0.0
        };
    }
}

/// Bernstein polynomials of degree `K` at `t` in [0, 1] and their derivatives in `t`: de
/// Casteljau's triangle up to degree `K - 1` gives the slopes `K (B_{i-1}^{K-1} - B_i^{K-1})`,
/// one more row the values (`K` fixed so that the loops unroll; degree 0 has value 1, slope 0).
#[inline]
pub fn values_and_slopes_bezier<const K: usize>(t: f64) -> ([f64; W], [f64; W]) {
    let mut values = [0.0; W];
    let mut slopes = [0.0; W];
    values[0] = 1.0;
    for j in 1..=K {
        if j == K {
            for i in 0..=K {
                let left = if i > 0 { values[i - 1] } else { 0.0 };
                slopes[i] = K as f64 * (left - values[i]);
            }
        }
        for i in (1..=j).rev() {
            values[i] = (1.0 - t) * values[i] + t * values[i - 1];
        }
        values[0] *= 1.0 - t;
    }
    (values, slopes)
}
