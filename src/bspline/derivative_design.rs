//! The 1-D factors of the design matrices of `S, S_u, S_v, S_uu, S_uv, S_vv` at fixed parameters.
//! A Lagrangian patch evaluates its geometry at the same `(u, v)` every stage (its core points and
//! Greville abscissae, paper eq. moving_controlpoints), so the basis is computed once and each
//! evaluation is two small contractions with the control net.

use super::basis::basis_derivatives_at;
use super::knots::KnotVector;
use super::surface::TensorSurface;
use crate::error::{LbError, LbResult};

/// Number of terms per row: S, S_u, S_v, S_uu, S_uv, S_vv (the order of [`super::derivative_orders`]).
pub const SECOND_ORDER_TERMS: usize = 6;
const TERMS: [(usize, usize); SECOND_ORDER_TERMS] =
    [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)];

#[derive(Debug, Clone, PartialEq, Default)]
pub struct DerivativeDesign {
    p: usize,
    q: usize,
    n_v: usize,
    spans: Vec<(usize, usize)>,
    /// `bu[r * 3 (p+1) + a (p+1) + i] = d^a/du^a N_{span_u - p + i}(u_r)`, orders 0..=2.
    bu: Vec<f64>,
    /// Likewise in `v`.
    bv: Vec<f64>,
}

impl DerivativeDesign {
    /// Basis factors at every `(u, v)` of `uv` (validated against the knot domains).
    pub fn new(tu: &KnotVector, tv: &KnotVector, uv: &[[f64; 2]]) -> LbResult<Self> {
        let (p, q) = (tu.degree(), tv.degree());
        let (wu, wv) = (p + 1, q + 1);
        let mut spans = Vec::with_capacity(uv.len());
        let mut bu = vec![0.0; uv.len() * 3 * wu];
        let mut bv = vec![0.0; uv.len() * 3 * wv];
        let mut scratch = vec![0.0; 3 * (wu.max(wv))];
        for (r, &[x, y]) in uv.iter().enumerate() {
            tu.check_parameter(x, "u", r)?;
            tv.check_parameter(y, "v", r)?;
            let (su, sv) = (tu.find_span(x), tv.find_span(y));
            spans.push((su, sv));
            // Orders above the degree stay zero.
            scratch.fill(0.0);
            basis_derivatives_at(tu, su, x, 2.min(p), &mut scratch[..3 * wu]);
            bu[r * 3 * wu..(r + 1) * 3 * wu].copy_from_slice(&scratch[..3 * wu]);
            scratch.fill(0.0);
            basis_derivatives_at(tv, sv, y, 2.min(q), &mut scratch[..3 * wv]);
            bv[r * 3 * wv..(r + 1) * 3 * wv].copy_from_slice(&scratch[..3 * wv]);
        }
        Ok(DerivativeDesign {
            p,
            q,
            n_v: tv.n_coef(),
            spans,
            bu,
            bv,
        })
    }

    pub fn rows(&self) -> usize {
        self.spans.len()
    }

    /// Where the arrays that an evaluation reads begin (for [`crate::simd::prefetch_starts`]).
    pub fn starts(&self) -> crate::simd::Starts<3> {
        use crate::simd::start_of;
        [
            start_of(&self.spans),
            start_of(&self.bu),
            start_of(&self.bv),
        ]
    }

    /// Whether this design was built for the knot vectors of `s`.
    fn fits(&self, s: &TensorSurface) -> bool {
        s.tu.degree() == self.p && s.tv.degree() == self.q && s.tv.n_coef() == self.n_v
    }
}

impl TensorSurface {
    /// `S, S_u, S_v, S_uu, S_uv, S_vv` at the design's parameters, `dim * 6` values per row in that
    /// order (like [`TensorSurface::derivatives`] with order 2), written into `out`.
    pub fn derivatives_cached(&self, d: &DerivativeDesign, out: &mut [f64]) -> LbResult<()> {
        let dim = self.dim;
        let stride = SECOND_ORDER_TERMS * dim;
        if !d.fits(self) || out.len() != d.rows() * stride {
            return Err(LbError::invalid(
                "design",
                "the derivative design does not match this surface or the output size",
            ));
        }
        if dim == 3 {
            // 3-D nets on 4-lane points (x, y, z, 0): one vector operation per multiply-add.
            self.with_lanes3(|net| {
                crate::simd::dispatch!(avx2_fma: lanes::rows_x(d, net, out),
                    else lanes::rows(d, net, out))
            });
            return Ok(());
        }
        let (wu, wv) = (d.p + 1, d.q + 1);
        // tmp[i][b][dim]: the net contracted in v with the b-th v-derivative, for the wu rows in u.
        let mut tmp = vec![0.0; wu * 3 * dim];
        for (r, row) in out.chunks_mut(stride).enumerate() {
            let (su, sv) = d.spans[r];
            let bu = &d.bu[r * 3 * wu..(r + 1) * 3 * wu];
            let bv = &d.bv[r * 3 * wv..(r + 1) * 3 * wv];
            tmp.fill(0.0);
            for i in 0..wu {
                let base = (su - d.p + i) * d.n_v + (sv - d.q);
                for j in 0..wv {
                    let c = &self.c[(base + j) * dim..(base + j + 1) * dim];
                    for b in 0..3 {
                        let w = bv[b * wv + j];
                        let t = &mut tmp[(i * 3 + b) * dim..(i * 3 + b + 1) * dim];
                        for (t, &c) in t.iter_mut().zip(c) {
                            *t += w * c;
                        }
                    }
                }
            }
            row.fill(0.0);
            for (k, &(a, b)) in TERMS.iter().enumerate() {
                let acc = &mut row[k * dim..(k + 1) * dim];
                for i in 0..wu {
                    let w = bu[a * wu + i];
                    let t = &tmp[(i * 3 + b) * dim..(i * 3 + b + 1) * dim];
                    for (x, &t) in acc.iter_mut().zip(t) {
                        *x += w * t;
                    }
                }
            }
        }
        Ok(())
    }
}

impl TensorSurface {
    /// Run `f` on the 3-D net as 4-lane points `(x, y, z, 0)`, the layout of the vector kernels
    /// (on the stack for nets of up to 64 control points).
    pub(crate) fn with_lanes3<R>(&self, f: impl FnOnce(&[[f64; 4]]) -> R) -> R {
        const ON_STACK: usize = 64;
        let n = self.c.len() / 3;
        let fill = |out: &mut [[f64; 4]]| {
            for (o, p) in out.iter_mut().zip(self.c.chunks_exact(3)) {
                *o = [p[0], p[1], p[2], 0.0];
            }
        };
        if n <= ON_STACK {
            let mut buf = [[0.0; 4]; ON_STACK];
            fill(&mut buf[..n]);
            f(&buf[..n])
        } else {
            let mut buf = vec![[0.0; 4]; n];
            fill(&mut buf);
            f(&buf)
        }
    }
}

/// The rows of [`TensorSurface::derivatives_cached`] for a 3-D net given as 4-lane points.
mod lanes {
    use super::{DerivativeDesign, TERMS};
    use crate::bspline::MAX_DEGREE;

    pub(super) fn rows(d: &DerivativeDesign, net: &[[f64; 4]], out: &mut [f64]) {
        let (wu, wv) = (d.p + 1, d.q + 1);
        for (r, row) in out.chunks_exact_mut(18).enumerate() {
            let (su, sv) = d.spans[r];
            let bu = &d.bu[r * 3 * wu..(r + 1) * 3 * wu];
            let bv = &d.bv[r * 3 * wv..(r + 1) * 3 * wv];
            let mut tmp = [[[0.0f64; 4]; 3]; MAX_DEGREE + 1];
            for (i, t) in tmp.iter_mut().enumerate().take(wu) {
                let base = (su - d.p + i) * d.n_v + (sv - d.q);
                for (j, c) in net[base..base + wv].iter().enumerate() {
                    for (b, tb) in t.iter_mut().enumerate() {
                        let w = bv[b * wv + j];
                        for l in 0..4 {
                            tb[l] = w.mul_add(c[l], tb[l]);
                        }
                    }
                }
            }
            for (k, &(a, b)) in TERMS.iter().enumerate() {
                let mut acc = [0.0f64; 4];
                for (i, t) in tmp.iter().enumerate().take(wu) {
                    let w = bu[a * wu + i];
                    for l in 0..4 {
                        acc[l] = w.mul_add(t[b][l], acc[l]);
                    }
                }
                row[3 * k..3 * k + 3].copy_from_slice(&acc[..3]);
            }
        }
    }

    /// The AVX2 + FMA build of [`rows`] with intrinsics: the same fused multiply-adds in the
    /// same order (so the same bits), with the accumulations of a row interleaved (their latency
    /// bounds a contraction of `p + 1` terms) and kept in registers for degrees 2, 3 and 4.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn rows_x(d: &DerivativeDesign, net: &[[f64; 4]], out: &mut [f64]) {
        match (d.p, d.q) {
            (4, 4) => rows_fixed::<5>(d, net, out),
            (3, 3) => rows_fixed::<4>(d, net, out),
            (2, 2) => rows_fixed::<3>(d, net, out),
            _ => rows_fixed_any(d, net, out),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn rows_fixed_any(d: &DerivativeDesign, net: &[[f64; 4]], out: &mut [f64]) {
        use std::arch::x86_64::*;
        let (wu, wv) = (d.p + 1, d.q + 1);
        assert!(wu <= MAX_DEGREE + 1);
        let (rows, end) = (out.len() / 18, out.len() / 18 * 18);
        let out_at = out.as_mut_ptr();
        for r in 0..rows {
            let (su, sv) = d.spans[r];
            let bu = &d.bu[r * 3 * wu..(r + 1) * 3 * wu];
            let bv = &d.bv[r * 3 * wv..(r + 1) * 3 * wv];
            let mut tmp = [[_mm256_setzero_pd(); 3]; MAX_DEGREE + 1];
            for j in 0..wv {
                let w = [0, 1, 2].map(|b| _mm256_set1_pd(bv[b * wv + j]));
                for (i, t) in tmp.iter_mut().enumerate().take(wu) {
                    let base = (su - d.p + i) * d.n_v + (sv - d.q);
                    let c = _mm256_loadu_pd(net[base + j].as_ptr());
                    for (tb, w) in t.iter_mut().zip(w) {
                        *tb = _mm256_fmadd_pd(w, c, *tb);
                    }
                }
            }
            let mut acc = [_mm256_setzero_pd(); 6];
            for (i, t) in tmp.iter().enumerate().take(wu) {
                for (k, &(a, b)) in TERMS.iter().enumerate() {
                    acc[k] = _mm256_fmadd_pd(_mm256_set1_pd(bu[a * wu + i]), t[b], acc[k]);
                }
            }
            for (k, &a) in acc.iter().enumerate() {
                crate::simd::store3(out_at, (r * 6 + k) * 3, end, a);
            }
        }
    }

    /// [`rows_fixed_any`] with `p + 1 = q + 1 = W` known at compile time.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn rows_fixed<const W: usize>(d: &DerivativeDesign, net: &[[f64; 4]], out: &mut [f64]) {
        use std::arch::x86_64::*;
        assert!(d.p + 1 == W && d.q + 1 == W);
        let (rows, end) = (out.len() / 18, out.len() / 18 * 18);
        let out_at = out.as_mut_ptr();
        for r in 0..rows {
            let (su, sv) = d.spans[r];
            let bu = &d.bu[r * 3 * W..(r + 1) * 3 * W];
            let bv = &d.bv[r * 3 * W..(r + 1) * 3 * W];
            let base0 = (su - d.p) * d.n_v + (sv - d.q);
            assert!(base0 + (W - 1) * d.n_v + W <= net.len());
            let mut tmp = [[_mm256_setzero_pd(); 3]; W];
            for j in 0..W {
                let w = [0, 1, 2].map(|b| _mm256_set1_pd(bv[b * W + j]));
                for (i, t) in tmp.iter_mut().enumerate() {
                    let c = _mm256_loadu_pd(net.get_unchecked(base0 + i * d.n_v + j).as_ptr());
                    for (tb, w) in t.iter_mut().zip(w) {
                        *tb = _mm256_fmadd_pd(w, c, *tb);
                    }
                }
            }
            let mut acc = [_mm256_setzero_pd(); 6];
            for (i, t) in tmp.iter().enumerate() {
                for (k, &(a, b)) in TERMS.iter().enumerate() {
                    acc[k] = _mm256_fmadd_pd(_mm256_set1_pd(bu[a * W + i]), t[b], acc[k]);
                }
            }
            for (k, &a) in acc.iter().enumerate() {
                crate::simd::store3(out_at, (r * 6 + k) * 3, end, a);
            }
        }
    }
}

/// A 4-lane net of `n` arbitrary but fixed points, for the kernels' bit-identity tests.
#[cfg(test)]
pub(crate) fn test_net(n: usize) -> Vec<[f64; 4]> {
    (0..n)
        .map(|i| {
            let f = |k: usize| (((i * 3 + k) * 7919) % 1013) as f64 / 300.0 - 1.7;
            [f(0), f(1), f(2), 0.0]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cached_derivatives_equal_direct_evaluation() {
        for (p, q, nu, nv) in [(4, 4, 5, 5), (3, 2, 6, 4), (1, 2, 3, 5), (2, 1, 4, 2)] {
            let tu = KnotVector::open_uniform(nu, p, 0.0, 1.0).unwrap();
            let tv = KnotVector::open_uniform(nv, q, 0.0, 1.0).unwrap();
            let c: Vec<f64> = (0..nu * nv * 3)
                .map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0)
                .collect();
            let s = TensorSurface::new(tu.clone(), tv.clone(), c, 3).unwrap();
            let uv: Vec<[f64; 2]> = (0..40)
                .map(|k| [(k as f64 * 0.618) % 1.0, (k as f64 * 0.383 + 0.1) % 1.0])
                .chain([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0]])
                .collect();
            let d = DerivativeDesign::new(&tu, &tv, &uv).unwrap();
            let mut got = vec![0.0; uv.len() * 18];
            s.derivatives_cached(&d, &mut got).unwrap();
            let (u, v): (Vec<f64>, Vec<f64>) = uv.iter().map(|x| (x[0], x[1])).unzip();
            let want = s.derivatives(&u, &v, 2).unwrap();
            for (a, b) in got.iter().zip(&want) {
                assert!(
                    (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                    "{a} vs {b} (p={p}, q={q})"
                );
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn vector_build_gives_the_same_bits() {
        if !crate::simd::cpu_has_avx2_fma() {
            return;
        }
        // Mixed degrees, and the three builds specialised at compile time.
        for (nu, p, nv, q) in [
            (5, 4, 6, 3),
            (5, 4, 5, 4),
            (6, 3, 4, 3),
            (3, 2, 3, 2),
            (4, 2, 5, 2),
        ] {
            let tu = KnotVector::open_uniform(nu, p, 0.0, 1.0).unwrap();
            let tv = KnotVector::open_uniform(nv, q, 0.0, 1.0).unwrap();
            let uv: Vec<[f64; 2]> = (0..13)
                .map(|k| [(k as f64 * 0.618) % 1.0, (k as f64 * 0.383 + 0.1) % 1.0])
                .collect();
            let d = DerivativeDesign::new(&tu, &tv, &uv).unwrap();
            let net: Vec<[f64; 4]> = crate::bspline::derivative_design::test_net(nu * nv);
            let (mut a, mut b) = (vec![0.0; uv.len() * 18], vec![0.0; uv.len() * 18]);
            lanes::rows(&d, &net, &mut a);
            // SAFETY: AVX2 and FMA are available (checked above).
            unsafe { lanes::rows_x(&d, &net, &mut b) };
            assert_eq!(a, b, "p = {p}, q = {q}");
        }
    }

    #[test]
    fn mismatched_surface_is_an_error() {
        let tu = KnotVector::open_uniform(5, 4, 0.0, 1.0).unwrap();
        let d = DerivativeDesign::new(&tu, &tu, &[[0.5, 0.5]]).unwrap();
        let tv = KnotVector::open_uniform(6, 4, 0.0, 1.0).unwrap();
        let s = TensorSurface::new(tu.clone(), tv, vec![0.0; 5 * 6 * 3], 3).unwrap();
        assert!(s.derivatives_cached(&d, &mut [0.0; 18]).is_err());
    }
}
