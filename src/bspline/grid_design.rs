//! The basis of `S, S_u, S_v, S_uu, S_uv, S_vv` on a tensor grid of parameters `us x vs` (the
//! Greville grid of a net, paper eq. moving_controlpoints). A grid shares its 1-D factors along
//! rows and columns, so the net is contracted in `v` once per grid column (for all `u` rows of
//! the net) and then in `u` per grid point: `nu * |vs| * 3 (q+1)` plus `|us| |vs| * 6 (p+1)`
//! products instead of `|us| |vs| * 3 (p+1)(q+1)` point by point.

use super::basis::basis_derivatives_at;
use super::derivative_design::SECOND_ORDER_TERMS;
use super::knots::KnotVector;
use super::surface::TensorSurface;
use crate::error::{LbError, LbResult};

/// Orders `(a, b)` of `d^a/du^a d^b/dv^b` in the order of the output rows.
const TERMS: [(usize, usize); SECOND_ORDER_TERMS] =
    [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)];

/// 1-D factors along one grid direction: span and the basis derivatives of orders 0..=2.
#[derive(Debug, Clone, PartialEq, Default)]
struct Axis {
    degree: usize,
    spans: Vec<usize>,
    /// `ders[r * 3 (k+1) + a (k+1) + i] = d^a N_{span_r - k + i}(x_r)`.
    ders: Vec<f64>,
}

impl Axis {
    fn new(kv: &KnotVector, x: &[f64], name: &str) -> LbResult<Self> {
        let k = kv.degree();
        let w = k + 1;
        let mut spans = Vec::with_capacity(x.len());
        let mut ders = vec![0.0; x.len() * 3 * w];
        for (r, &xr) in x.iter().enumerate() {
            kv.check_parameter(xr, name, r)?;
            let span = kv.find_span(xr);
            spans.push(span);
            // Orders above the degree stay zero.
            basis_derivatives_at(
                kv,
                span,
                xr,
                2.min(k),
                &mut ders[r * 3 * w..(r + 1) * 3 * w],
            );
        }
        Ok(Axis {
            degree: k,
            spans,
            ders,
        })
    }

    fn width(&self) -> usize {
        self.degree + 1
    }

    /// Basis derivative of order `a` at grid value `r`, with its first coefficient index.
    fn factors(&self, r: usize, a: usize) -> (usize, &[f64]) {
        let w = self.width();
        let at = r * 3 * w + a * w;
        (self.spans[r] - self.degree, &self.ders[at..at + w])
    }
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct GridDesign {
    u: Axis,
    v: Axis,
    n_u: usize,
    n_v: usize,
}

impl GridDesign {
    /// Basis factors on the grid `us x vs` (validated against the knot domains).
    pub fn new(tu: &KnotVector, tv: &KnotVector, us: &[f64], vs: &[f64]) -> LbResult<Self> {
        Ok(GridDesign {
            u: Axis::new(tu, us, "u")?,
            v: Axis::new(tv, vs, "v")?,
            n_u: tu.n_coef(),
            n_v: tv.n_coef(),
        })
    }

    /// Where the arrays that an evaluation reads begin (for [`crate::simd::prefetch_starts`]).
    pub fn starts(&self) -> crate::simd::Starts<4> {
        use crate::simd::start_of;
        [
            start_of(&self.u.spans),
            start_of(&self.u.ders),
            start_of(&self.v.spans),
            start_of(&self.v.ders),
        ]
    }

    /// Number of grid points (`|us| * |vs|`), row-major with `v` fastest.
    pub fn rows(&self) -> usize {
        self.u.spans.len() * self.v.spans.len()
    }

    fn fits(&self, s: &TensorSurface) -> bool {
        s.dim == 3
            && s.tu.degree() == self.u.degree
            && s.tv.degree() == self.v.degree
            && s.tu.n_coef() == self.n_u
            && s.tv.n_coef() == self.n_v
    }
}

impl TensorSurface {
    /// `S, S_u, S_v, S_uu, S_uv, S_vv` of a 3-D net at every grid point (18 values per point, in
    /// that order, like [`TensorSurface::derivatives_cached`]); `order = 0` writes `S` alone (3
    /// values per point).
    pub fn grid_derivatives(&self, g: &GridDesign, order: usize, out: &mut [f64]) -> LbResult<()> {
        let terms = if order == 0 { 1 } else { SECOND_ORDER_TERMS };
        if !g.fits(self) || order > 2 || out.len() != g.rows() * terms * 3 {
            return Err(LbError::invalid(
                "design",
                "the grid design does not match this 3-D surface or the output size",
            ));
        }
        self.with_lanes3(|net| dispatch_grid(g, net, terms, bv_orders(order), out));
        Ok(())
    }
}

fn bv_orders(order: usize) -> usize {
    if order == 0 {
        1
    } else {
        3
    }
}

/// Run the AVX2 + FMA build of [`kernels::grid`] where the CPU has it (same operations, same bits).
fn dispatch_grid(
    g: &GridDesign,
    net: &[[f64; 4]],
    terms: usize,
    bv_orders: usize,
    out: &mut [f64],
) {
    crate::simd::dispatch!(avx2_fma: intrinsics::grid_x(g, net, terms, bv_orders, out),
        else kernels::grid(g, net, terms, bv_orders, out))
}

/// The contraction on 4-lane points (x, y, z, 0): one fused vector multiply-add per term.
mod kernels {
    use super::{GridDesign, TERMS};

    pub(super) fn grid(
        g: &GridDesign,
        net: &[[f64; 4]],
        terms: usize,
        bv_orders: usize,
        out: &mut [f64],
    ) {
        let nv = g.v.spans.len();
        // tmp[(i * nv + c) * 3 + b] = sum_j d^b N_j(v_c) P_ij: the net contracted in v,
        // per net row i and grid column c.
        let mut tmp = vec![[0.0f64; 4]; g.n_u * nv * 3];
        for c in 0..nv {
            for b in 0..bv_orders {
                let (j0, bv) = g.v.factors(c, b);
                for i in 0..g.n_u {
                    let row = &net[i * g.n_v + j0..i * g.n_v + j0 + bv.len()];
                    let mut acc = [0.0f64; 4];
                    for (w, p) in bv.iter().zip(row) {
                        for l in 0..4 {
                            acc[l] = w.mul_add(p[l], acc[l]);
                        }
                    }
                    tmp[(i * nv + c) * 3 + b] = acc;
                }
            }
        }
        for (r, point) in out.chunks_exact_mut(terms * 3).enumerate() {
            let (ru, c) = (r / nv, r % nv);
            for (k, &(a, b)) in TERMS.iter().take(terms).enumerate() {
                let (i0, bu) = g.u.factors(ru, a);
                let mut acc = [0.0f64; 4];
                for (di, w) in bu.iter().enumerate() {
                    let t = &tmp[((i0 + di) * nv + c) * 3 + b];
                    for l in 0..4 {
                        acc[l] = w.mul_add(t[l], acc[l]);
                    }
                }
                point[3 * k..3 * k + 3].copy_from_slice(&acc[..3]);
            }
        }
    }
}

/// The AVX2 + FMA build of [`kernels::grid`], written with intrinsics (the compiler does not
/// keep the 4-lane points in vector registers): the same fused multiply-adds in the same order.
#[cfg(target_arch = "x86_64")]
mod intrinsics {
    use super::{GridDesign, TERMS};
    use crate::simd::store3;
    use std::arch::x86_64::*;

    /// Contracted values kept on the stack: a 7 x 7 net on a 7 x 7 grid (refined biquartics).
    const STACK_TERMS: usize = 7 * 7 * 3;

    /// Independent accumulations per pass (their latency, not the multiply-adds, bounds the
    /// contraction when each sums only `p + 1` terms).
    const CHAINS: usize = 8;

    /// [`grid_x`] for a single element of `N x N` control points on its `N x N` Greville grid,
    /// all six terms: the loops unroll and the accumulators stay in registers.
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::needless_range_loop)] // index loops over the tensor's axes read clearest here
    unsafe fn grid_square<const N: usize>(g: &GridDesign, net: &[[f64; 4]], out: &mut [f64]) {
        assert!(net.len() == N * N && out.len() == N * N * 18);
        let mut tmp = [[[_mm256_setzero_pd(); 3]; N]; N];
        for c in 0..N {
            for b in 0..3 {
                let bv = &g.v.ders[c * 3 * N + b * N..c * 3 * N + b * N + N];
                let mut acc = [_mm256_setzero_pd(); N];
                for j in 0..N {
                    let w = _mm256_set1_pd(bv[j]);
                    for i in 0..N {
                        acc[i] =
                            _mm256_fmadd_pd(w, _mm256_loadu_pd(net[i * N + j].as_ptr()), acc[i]);
                    }
                }
                for i in 0..N {
                    tmp[i][c][b] = acc[i];
                }
            }
        }
        let end = out.len();
        let out = out.as_mut_ptr();
        for ru in 0..N {
            let bu = &g.u.ders[ru * 3 * N..(ru + 1) * 3 * N];
            for c in 0..N {
                let mut acc = [_mm256_setzero_pd(); 6];
                for di in 0..N {
                    let t = &tmp[di][c];
                    for (k, &(a, b)) in TERMS.iter().enumerate() {
                        acc[k] = _mm256_fmadd_pd(_mm256_set1_pd(bu[a * N + di]), t[b], acc[k]);
                    }
                }
                for (k, &a) in acc.iter().enumerate() {
                    store3(out, ((ru * N + c) * 6 + k) * 3, end, a);
                }
            }
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn grid_x(
        g: &GridDesign,
        net: &[[f64; 4]],
        terms: usize,
        bv_orders: usize,
        out: &mut [f64],
    ) {
        let nv = g.v.spans.len();
        let (wu, wv) = (g.u.width(), g.v.width());
        let square = |n: usize| {
            [g.n_u, g.n_v, wu, wv, nv, g.u.spans.len()]
                .iter()
                .all(|&x| x == n)
                && terms == TERMS.len()
                && bv_orders == 3
        };
        if square(5) {
            return grid_square::<5>(g, net, out);
        }
        if square(4) {
            return grid_square::<4>(g, net, out);
        }
        if square(3) {
            return grid_square::<3>(g, net, out);
        }
        let len = g.n_u * nv * 3;
        let mut on_stack = [_mm256_setzero_pd(); STACK_TERMS];
        let mut on_heap = Vec::new();
        let tmp: &mut [__m256d] = if len <= STACK_TERMS {
            &mut on_stack[..len]
        } else {
            on_heap.resize(len, _mm256_setzero_pd());
            &mut on_heap
        };
        assert!(net.len() >= g.n_u * g.n_v && out.len() >= g.rows() * terms * 3);
        let net = net.as_ptr() as *const f64;
        // The v-contraction: for each grid column and order, up to CHAINS net rows at once.
        for c in 0..nv {
            let (j0, _) = g.v.factors(c, 0);
            assert!(j0 + wv <= g.n_v);
            for b in 0..bv_orders {
                let (_, bv) = g.v.factors(c, b);
                for i0 in (0..g.n_u).step_by(CHAINS) {
                    let rows = CHAINS.min(g.n_u - i0);
                    let mut acc = [_mm256_setzero_pd(); CHAINS];
                    for (j, &w) in bv.iter().enumerate() {
                        let w = _mm256_set1_pd(w);
                        for (di, a) in acc.iter_mut().enumerate().take(rows) {
                            let p = net.add(4 * ((i0 + di) * g.n_v + j0 + j));
                            *a = _mm256_fmadd_pd(w, _mm256_loadu_pd(p), *a);
                        }
                    }
                    for (di, a) in acc.iter().enumerate().take(rows) {
                        tmp[((i0 + di) * nv + c) * 3 + b] = *a;
                    }
                }
            }
        }
        // The u-contraction: all terms of a grid point at once.
        let end = g.rows() * terms * 3;
        let out = out.as_mut_ptr();
        for r in 0..g.rows() {
            let (ru, c) = (r / nv, r % nv);
            let (i0, _) = g.u.factors(ru, 0);
            let bu = &g.u.ders[ru * 3 * wu..(ru + 1) * 3 * wu];
            let mut acc = [_mm256_setzero_pd(); TERMS.len()];
            for di in 0..wu {
                let t = &tmp[((i0 + di) * nv + c) * 3..((i0 + di) * nv + c) * 3 + 3];
                for (k, &(a, b)) in TERMS.iter().enumerate().take(terms) {
                    acc[k] = _mm256_fmadd_pd(_mm256_set1_pd(bu[a * wu + di]), t[b], acc[k]);
                }
            }
            for (k, &a) in acc.iter().enumerate().take(terms) {
                store3(out, (r * terms + k) * 3, end, a);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bspline::greville_abscissae;

    #[test]
    fn grid_derivatives_equal_direct_evaluation() {
        for (p, q, nu, nv) in [(4, 4, 5, 5), (3, 2, 7, 4), (1, 2, 3, 5), (2, 1, 4, 2)] {
            let tu = KnotVector::open_uniform(nu, p, 0.0, 1.0).unwrap();
            let tv = KnotVector::open_uniform(nv, q, 0.0, 1.0).unwrap();
            let c: Vec<f64> = (0..nu * nv * 3)
                .map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0)
                .collect();
            let s = TensorSurface::new(tu.clone(), tv.clone(), c, 3).unwrap();
            let us = [0.0, 0.21, 0.5, 0.77, 1.0];
            let vs = [0.0, 0.33, 0.9, 1.0];
            let g = GridDesign::new(&tu, &tv, &us, &vs).unwrap();
            let mut got = vec![0.0; g.rows() * 18];
            s.grid_derivatives(&g, 2, &mut got).unwrap();
            let mut values = vec![0.0; g.rows() * 3];
            s.grid_derivatives(&g, 0, &mut values).unwrap();
            let (u, v): (Vec<f64>, Vec<f64>) = us
                .iter()
                .flat_map(|&a| vs.iter().map(move |&b| (a, b)))
                .unzip();
            let want = s.derivatives(&u, &v, 2).unwrap();
            for (a, b) in got.iter().zip(&want) {
                assert!(
                    (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                    "{a} vs {b} (p={p}, q={q})"
                );
            }
            for (r, x) in values.chunks_exact(3).enumerate() {
                assert_eq!(x, &got[r * 18..r * 18 + 3]);
            }
        }
    }

    #[test]
    fn mismatched_surface_or_buffer_is_an_error() {
        let tu = KnotVector::open_uniform(5, 4, 0.0, 1.0).unwrap();
        let g = GridDesign::new(&tu, &tu, &[0.5], &[0.5]).unwrap();
        let tv = KnotVector::open_uniform(6, 4, 0.0, 1.0).unwrap();
        let s = TensorSurface::new(tu.clone(), tv, vec![0.0; 5 * 6 * 3], 3).unwrap();
        assert!(s.grid_derivatives(&g, 2, &mut [0.0; 18]).is_err());
        let s = TensorSurface::new(tu.clone(), tu.clone(), vec![0.0; 75], 3).unwrap();
        assert!(s.grid_derivatives(&g, 2, &mut [0.0; 17]).is_err());
        assert!(GridDesign::new(&tu, &tu, &[1.5], &[0.5]).is_err());
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_build_gives_the_same_bits() {
        if !crate::simd::cpu_has_avx2_fma() {
            return;
        }
        // A general grid (rows of 7 control points, a refined net), and the Greville grids of
        // single elements, which run builds specialised at compile time; all orders.
        let knots = |n: usize, k: usize| KnotVector::open_uniform(n, k, 0.0, 1.0).unwrap();
        let cases = [
            (
                knots(5, 4),
                knots(7, 4),
                vec![0.0, 0.3, 0.61, 1.0],
                vec![0.1, 0.5, 0.93],
            ),
            (
                knots(5, 4),
                knots(5, 4),
                greville_abscissae(&knots(5, 4)),
                greville_abscissae(&knots(5, 4)),
            ),
            (
                knots(4, 3),
                knots(4, 3),
                greville_abscissae(&knots(4, 3)),
                greville_abscissae(&knots(4, 3)),
            ),
            (
                knots(3, 2),
                knots(3, 2),
                greville_abscissae(&knots(3, 2)),
                greville_abscissae(&knots(3, 2)),
            ),
        ];
        for (tu, tv, us, vs) in cases {
            let g = GridDesign::new(&tu, &tv, &us, &vs).unwrap();
            let net = crate::bspline::derivative_design::test_net(tu.n_coef() * tv.n_coef());
            for (terms, orders) in [(6, 3), (1, 1)] {
                let (mut a, mut b) = (
                    vec![0.0; g.rows() * terms * 3],
                    vec![0.0; g.rows() * terms * 3],
                );
                kernels::grid(&g, &net, terms, orders, &mut a);
                // SAFETY: AVX2 and FMA are available (checked above).
                unsafe { intrinsics::grid_x(&g, &net, terms, orders, &mut b) };
                assert_eq!(a, b, "{} x {} grid, {terms} terms", us.len(), vs.len());
            }
        }
    }
}
