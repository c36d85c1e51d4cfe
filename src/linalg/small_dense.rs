//! Small dense kernels of every stage's net restoration (the evolution's projector): products
//! with the three coordinate columns of a 3-D net or cloud, and with the tensor design of a
//! single-element patch (`M[i][(a, b)] = U_a(u_i) V_b(v_i)`) kept as its 1-D factors. Matrices are
//! stored column by column with rows padded to whole blocks of four and the coordinates as
//! separate vectors, so that four rows are updated with one vector operation (AVX2 + FMA where the
//! CPU has it: the same fused multiply-adds in the same order as the portable builds, so the
//! results are identical on every machine and for every thread count). The factors take
//! `(p+1) + (q+1)` values per point instead of `(p+1)(q+1)`. Each sum has only `p + 1` terms, so
//! the vector builds interleave independent sums: measured, their latency (not the arithmetic or
//! the memory traffic) was what bounded one-sum-at-a-time loops (BENCHMARKS.md, "Evolver (issue
//! 4)", "Latency, not arithmetic").

/// Rows rounded up to whole blocks of four.
pub fn padded(rows: usize) -> usize {
    rows.div_ceil(4) * 4
}

macro_rules! kernels {
    ($($attr:meta)?; $($unsafe_:ident)?) => {
        /// `y_d -= A x_d` for `d = 0, 1, 2`, with `A` column-major (`a[k * rows + i]`, `rows` a
        /// multiple of four) and `x_d` of length `a.len() / rows`.
        $(#[$attr])?
        pub(super) $($unsafe_)? fn sub_mul3(a: &[f64], rows: usize, x: [&[f64]; 3], y: [&mut [f64]; 3]) {
            let cols = x[0].len();
            let [y0, y1, y2] = y;
            for b in (0..rows).step_by(4) {
                let mut acc = [[0.0f64; 4]; 3];
                for k in 0..cols {
                    let col: &[f64; 4] = a[k * rows + b..k * rows + b + 4].try_into().unwrap();
                    let (x0, x1, x2) = (x[0][k], x[1][k], x[2][k]);
                    for l in 0..4 {
                        acc[0][l] = col[l].mul_add(x0, acc[0][l]);
                        acc[1][l] = col[l].mul_add(x1, acc[1][l]);
                        acc[2][l] = col[l].mul_add(x2, acc[2][l]);
                    }
                }
                for l in 0..4 {
                    y0[b + l] -= acc[0][l];
                    y1[b + l] -= acc[1][l];
                    y2[b + l] -= acc[2][l];
                }
            }
        }

        /// `r_d -= M c_d` for the tensor design with column-major factors `bu[a * rows + i]`,
        /// `bv[b * rows + i]`; `c` interleaved `(a * wv + b) * 3 + d` (a 3-D net).
        $(#[$attr])?
        pub(super) $($unsafe_)? fn sub_tensor_apply(
            bu: &[f64],
            bv: &[f64],
            rows: usize,
            c: &[f64],
            r: [&mut [f64]; 3],
        ) {
            let (wu, wv) = (bu.len() / rows, bv.len() / rows);
            let [r0, r1, r2] = r;
            for blk in (0..rows).step_by(4) {
                let mut acc = [[0.0f64; 4]; 3];
                for a in 0..wu {
                    let mut t = [[0.0f64; 4]; 3];
                    for b in 0..wv {
                        let v: &[f64; 4] = bv[b * rows + blk..b * rows + blk + 4].try_into().unwrap();
                        let cc: &[f64; 3] = c[(a * wv + b) * 3..(a * wv + b) * 3 + 3].try_into().unwrap();
                        for l in 0..4 {
                            t[0][l] = v[l].mul_add(cc[0], t[0][l]);
                            t[1][l] = v[l].mul_add(cc[1], t[1][l]);
                            t[2][l] = v[l].mul_add(cc[2], t[2][l]);
                        }
                    }
                    let u: &[f64; 4] = bu[a * rows + blk..a * rows + blk + 4].try_into().unwrap();
                    for l in 0..4 {
                        acc[0][l] = u[l].mul_add(t[0][l], acc[0][l]);
                        acc[1][l] = u[l].mul_add(t[1][l], acc[1][l]);
                        acc[2][l] = u[l].mul_add(t[2][l], acc[2][l]);
                    }
                }
                for l in 0..4 {
                    r0[blk + l] -= acc[0][l];
                    r1[blk + l] -= acc[1][l];
                    r2[blk + l] -= acc[2][l];
                }
            }
        }

        /// `out[(a * wv + b) * 3 + d] = sum_i U_a(u_i) V_b(v_i) w_i r_d[i]` (`M^T W r`, interleaved
        /// like a net), partial sums per lane of four rows then added lane by lane.
        $(#[$attr])?
        pub(super) $($unsafe_)? fn tensor_transpose_apply(
            bu: &[f64],
            bv: &[f64],
            rows: usize,
            w: &[f64],
            r: [&[f64]; 3],
            out: &mut [f64],
        ) {
            let (wu, wv) = (bu.len() / rows, bv.len() / rows);
            let mut lanes = [[[0.0f64; 4]; 3]; MAX_TERMS];
            for blk in (0..rows).step_by(4) {
                let wt: &[f64; 4] = w[blk..blk + 4].try_into().unwrap();
                let mut wr = [[0.0f64; 4]; 3];
                for d in 0..3 {
                    let rd: &[f64; 4] = r[d][blk..blk + 4].try_into().unwrap();
                    for l in 0..4 {
                        wr[d][l] = wt[l] * rd[l];
                    }
                }
                for a in 0..wu {
                    let u: &[f64; 4] = bu[a * rows + blk..a * rows + blk + 4].try_into().unwrap();
                    let mut g = [[0.0f64; 4]; 3];
                    for d in 0..3 {
                        for l in 0..4 {
                            g[d][l] = u[l] * wr[d][l];
                        }
                    }
                    for b in 0..wv {
                        let v: &[f64; 4] = bv[b * rows + blk..b * rows + blk + 4].try_into().unwrap();
                        let acc = &mut lanes[a * wv + b];
                        for d in 0..3 {
                            for l in 0..4 {
                                acc[d][l] = g[d][l].mul_add(v[l], acc[d][l]);
                            }
                        }
                    }
                }
            }
            for (k, acc) in lanes.iter().take(wu * wv).enumerate() {
                for d in 0..3 {
                    out[k * 3 + d] = (acc[d][0] + acc[d][1]) + (acc[d][2] + acc[d][3]);
                }
            }
        }
    };
}

/// Most factors per direction a kernel handles (B-spline degree + 1; the spline layer asserts that
/// its largest degree fits).
pub const MAX_WIDTH: usize = 11;

/// Most tensor terms a kernel handles: `MAX_WIDTH^2`.
pub const MAX_TERMS: usize = MAX_WIDTH * MAX_WIDTH;

mod generic {
    use super::MAX_TERMS;
    kernels!(;);
}

#[cfg(target_arch = "x86_64")]
#[allow(dead_code)] // the macro's builds of the two kernels written with intrinsics below
mod avx2 {
    use super::MAX_TERMS;
    kernels!(target_feature(enable = "avx2,fma"); unsafe);
    pub(super) use super::intrinsics::{sub_mul3_x, sub_tensor_apply_x, tensor_transpose_apply_x};
}

/// Hand-written AVX2 builds of the two hottest kernels (the compiler spills the generic ones'
/// accumulators): the same fused multiply-adds in the same order as [`generic`], so the results
/// are the same bits.
#[cfg(target_arch = "x86_64")]
mod intrinsics {
    use std::arch::x86_64::*;

    /// Most factors per direction of the specialised builds.
    const MAX_W: usize = super::MAX_WIDTH;

    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn sub_tensor_apply_x(
        bu: &[f64],
        bv: &[f64],
        rows: usize,
        c: &[f64],
        r: [&mut [f64]; 3],
    ) {
        match (bu.len() / rows, bv.len() / rows) {
            (5, 5) => tensor_apply_rows(bu, bv, rows, (5, 5), c, r),
            (4, 4) => tensor_apply_rows(bu, bv, rows, (4, 4), c, r),
            (3, 3) => tensor_apply_rows(bu, bv, rows, (3, 3), c, r),
            w => tensor_apply_rows(bu, bv, rows, w, c, r),
        }
    }

    /// `r_d -= M c_d` on one block of four rows, all `(p+1) x 3` inner sums interleaved (each
    /// is short, so their latency, not the multiply-adds, would bound a sum-by-sum loop).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn tensor_apply_block(
        bu: *const f64,
        bv: *const f64,
        rows: usize,
        (wu, wv): (usize, usize),
        c: *const f64,
        blk: usize,
    ) -> [__m256d; 3] {
        let mut t = [[_mm256_setzero_pd(); 3]; MAX_W];
        for b in 0..wv {
            let v = _mm256_loadu_pd(bv.add(b * rows + blk));
            for (a, ta) in t.iter_mut().enumerate().take(wu) {
                let cc = c.add((a * wv + b) * 3);
                for (d, td) in ta.iter_mut().enumerate() {
                    *td = _mm256_fmadd_pd(v, _mm256_set1_pd(*cc.add(d)), *td);
                }
            }
        }
        let mut acc = [_mm256_setzero_pd(); 3];
        for (a, ta) in t.iter().enumerate().take(wu) {
            let u = _mm256_loadu_pd(bu.add(a * rows + blk));
            for (acc, &td) in acc.iter_mut().zip(ta) {
                *acc = _mm256_fmadd_pd(u, td, *acc);
            }
        }
        acc
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn subtract_block(r: &mut [&mut [f64]; 3], blk: usize, acc: [__m256d; 3]) {
        for (y, acc) in r.iter_mut().zip(acc) {
            let at = y.as_mut_ptr().add(blk);
            _mm256_storeu_pd(at, _mm256_sub_pd(_mm256_loadu_pd(at), acc));
        }
    }

    /// All row blocks; inlined into [`sub_tensor_apply_x`] so that its constant factor counts
    /// unroll the inner sums.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn tensor_apply_rows(
        bu: &[f64],
        bv: &[f64],
        rows: usize,
        (wu, wv): (usize, usize),
        c: &[f64],
        mut r: [&mut [f64]; 3],
    ) {
        assert!(wu <= MAX_W);
        for blk in (0..rows).step_by(4) {
            let acc = tensor_apply_block(bu.as_ptr(), bv.as_ptr(), rows, (wu, wv), c.as_ptr(), blk);
            subtract_block(&mut r, blk, acc);
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn tensor_transpose_apply_x(
        bu: &[f64],
        bv: &[f64],
        rows: usize,
        w: &[f64],
        r: [&[f64]; 3],
        out: &mut [f64],
    ) {
        match (bu.len() / rows, bv.len() / rows) {
            (5, 5) => transpose_w::<5, 5>(bu, bv, rows, w, r, out),
            (4, 4) => transpose_w::<4, 4>(bu, bv, rows, w, r, out),
            (3, 3) => transpose_w::<3, 3>(bu, bv, rows, w, r, out),
            _ => super::avx2::tensor_transpose_apply(bu, bv, rows, w, r, out),
        }
    }

    /// Control points of one pass of `transpose_w` (three coordinates each, in registers).
    const PASS: usize = 3;

    /// [`super::generic::tensor_transpose_apply`] with the sums of `PASS` control points in
    /// registers across all row blocks (the same products and sums in the same order).
    #[target_feature(enable = "avx2,fma")]
    unsafe fn transpose_w<const WU: usize, const WV: usize>(
        bu: &[f64],
        bv: &[f64],
        rows: usize,
        w: &[f64],
        r: [&[f64]; 3],
        out: &mut [f64],
    ) {
        assert!(bu.len() == WU * rows && bv.len() == WV * rows && w.len() == rows);
        assert!(r.iter().all(|x| x.len() == rows) && out.len() == WU * WV * 3);
        let (bu, bv) = (bu.as_ptr(), bv.as_ptr());
        for a in 0..WU {
            for b0 in (0..WV).step_by(PASS) {
                let nb = PASS.min(WV - b0);
                let mut acc = [[_mm256_setzero_pd(); 3]; PASS];
                for blk in (0..rows).step_by(4) {
                    let wt = _mm256_loadu_pd(w.as_ptr().add(blk));
                    let u = _mm256_loadu_pd(bu.add(a * rows + blk));
                    let g = [0, 1, 2].map(|d| {
                        _mm256_mul_pd(
                            u,
                            _mm256_mul_pd(wt, _mm256_loadu_pd(r[d].as_ptr().add(blk))),
                        )
                    });
                    for (db, ab) in acc.iter_mut().enumerate().take(nb) {
                        let v = _mm256_loadu_pd(bv.add((b0 + db) * rows + blk));
                        for (ad, &gd) in ab.iter_mut().zip(&g) {
                            *ad = _mm256_fmadd_pd(gd, v, *ad);
                        }
                    }
                }
                for (db, ab) in acc.iter().enumerate().take(nb) {
                    for (d, &ad) in ab.iter().enumerate() {
                        let mut l = [0.0f64; 4];
                        _mm256_storeu_pd(l.as_mut_ptr(), ad);
                        out[(a * WV + b0 + db) * 3 + d] = (l[0] + l[1]) + (l[2] + l[3]);
                    }
                }
            }
        }
    }

    /// Row blocks of `sub_mul3_x` accumulated together (three coordinates each).
    const BLOCKS: usize = 4;

    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn sub_mul3_x(a: &[f64], rows: usize, x: [&[f64]; 3], y: [&mut [f64]; 3]) {
        let mut y = y;
        let mut b = 0;
        while b < rows {
            match (rows - b) / 4 {
                1 => mul3_blocks::<1>(a, rows, &x, &mut y, b),
                2 => mul3_blocks::<2>(a, rows, &x, &mut y, b),
                3 => mul3_blocks::<3>(a, rows, &x, &mut y, b),
                _ => mul3_blocks::<BLOCKS>(a, rows, &x, &mut y, b),
            }
            b += 4 * BLOCKS.min((rows - b) / 4);
        }
    }

    /// `G` blocks of four rows from row `b`: `3 G` independent sums over the columns.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn mul3_blocks<const G: usize>(
        a: &[f64],
        rows: usize,
        x: &[&[f64]; 3],
        y: &mut [&mut [f64]; 3],
        b: usize,
    ) {
        let cols = x[0].len();
        assert!(b + 4 * G <= rows && a.len() >= cols * rows);
        let (a, x0, x1, x2) = (a.as_ptr(), x[0].as_ptr(), x[1].as_ptr(), x[2].as_ptr());
        let mut s = [[_mm256_setzero_pd(); 3]; G];
        for k in 0..cols {
            let w = [*x0.add(k), *x1.add(k), *x2.add(k)].map(|v| _mm256_set1_pd(v));
            for (g, sg) in s.iter_mut().enumerate() {
                let col = _mm256_loadu_pd(a.add(k * rows + b + 4 * g));
                for (sd, &wd) in sg.iter_mut().zip(&w) {
                    *sd = _mm256_fmadd_pd(col, wd, *sd);
                }
            }
        }
        for (g, sg) in s.into_iter().enumerate() {
            subtract_block(y, b + 4 * g, sg);
        }
    }
}

/// Run the AVX2 build of a kernel where the CPU has it, the baseline build elsewhere.
macro_rules! dispatch {
    ($f:ident($($a:expr),*)) => {
        dispatch!($f($($a),*) else $f)
    };
    ($f:ident($($a:expr),*) else $g:ident) => {
        crate::simd::dispatch!(avx2_fma: avx2::$f($($a),*), else generic::$g($($a),*))
    };
}

/// `y_d -= A x_d` for the three coordinates (see the module doc for the layout).
pub fn sub_mul3(a: &[f64], rows: usize, x: [&[f64]; 3], y: [&mut [f64]; 3]) {
    assert!(rows % 4 == 0 && x.iter().all(|v| a.len() == rows * v.len()));
    assert!(y.iter().all(|v| v.len() == rows));
    dispatch!(sub_mul3_x(a, rows, x, y) else sub_mul3)
}

/// Checks shared by the tensor kernels: factor tables of whole row blocks, at most
/// [`MAX_TERMS`] terms, a net of `(p+1)(q+1)` 3-D points.
fn check_tensor(bu: &[f64], bv: &[f64], rows: usize, net: usize) {
    assert!(rows % 4 == 0 && rows > 0 && bu.len() % rows == 0 && bv.len() % rows == 0);
    let terms = (bu.len() / rows) * (bv.len() / rows);
    assert!(terms <= MAX_TERMS && net == 3 * terms);
}

/// `r_d -= M c_d` for a single-element tensor design given by its column-major factors.
pub fn sub_tensor_apply(bu: &[f64], bv: &[f64], rows: usize, c: &[f64], r: [&mut [f64]; 3]) {
    check_tensor(bu, bv, rows, c.len());
    assert!(r.iter().all(|v| v.len() == rows));
    dispatch!(sub_tensor_apply_x(bu, bv, rows, c, r) else sub_tensor_apply)
}

/// `M^T W r` for a single-element tensor design, interleaved like a 3-D net.
pub fn tensor_transpose_apply(
    bu: &[f64],
    bv: &[f64],
    rows: usize,
    w: &[f64],
    r: [&[f64]; 3],
    out: &mut [f64],
) {
    check_tensor(bu, bv, rows, out.len());
    assert!(w.len() == rows && r.iter().all(|v| v.len() == rows));
    dispatch!(tensor_transpose_apply_x(bu, bv, rows, w, r, out) else tensor_transpose_apply)
}

/// Largest `sqrt(y0^2 + y1^2 + y2^2)` over the first `n` rows; a NaN anywhere gives NaN.
pub fn max_norm3(y: [&[f64]; 3], n: usize) -> f64 {
    let mut worst: f64 = 0.0;
    for ((a, b), c) in y[0][..n].iter().zip(&y[1][..n]).zip(&y[2][..n]) {
        let d2 = a * a + b * b + c * c;
        // `max` that keeps a NaN (a NaN residual must surface as divergence).
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(d2 <= worst) {
            worst = d2;
        }
    }
    worst.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_plain_product() {
        let (m, n) = (7, 5);
        let rows = padded(m);
        let a_of = |i: usize, k: usize| ((i * 31 + k * 17) % 13) as f64 / 7.0 - 0.9;
        let mut a = vec![0.0; rows * n];
        for k in 0..n {
            for i in 0..m {
                a[k * rows + i] = a_of(i, k);
            }
        }
        let x: Vec<Vec<f64>> = (0..3)
            .map(|d| (0..n).map(|k| (k + d) as f64 * 0.3 - 1.0).collect())
            .collect();
        let mut y: Vec<Vec<f64>> = (0..3).map(|d| vec![d as f64; rows]).collect();
        let [y0, y1, y2] = &mut y[..] else {
            unreachable!()
        };
        sub_mul3(&a, rows, [&x[0], &x[1], &x[2]], [y0, y1, y2]);
        for d in 0..3 {
            for i in 0..rows {
                let want = if i < m {
                    d as f64 - (0..n).map(|k| a_of(i, k) * x[d][k]).sum::<f64>()
                } else {
                    d as f64
                };
                assert!((y[d][i] - want).abs() < 1e-13, "{} vs {want}", y[d][i]);
            }
        }
        assert_eq!(max_norm3([&y[0], &y[1], &y[2]], 0), 0.0);
        let nan = vec![f64::NAN; rows];
        assert!(max_norm3([&y[0], &nan, &y[2]], 2).is_nan());
    }

    #[test]
    fn tensor_kernels_match_the_dense_design() {
        let (m, wu, wv) = (9, 3, 4);
        let rows = padded(m);
        let mut bu = vec![0.0; wu * rows];
        let mut bv = vec![0.0; wv * rows];
        for i in 0..m {
            for a in 0..wu {
                bu[a * rows + i] = ((i * 7 + a * 3) % 11) as f64 / 5.0 - 1.0;
            }
            for b in 0..wv {
                bv[b * rows + i] = ((i * 5 + b * 13) % 9) as f64 / 4.0 - 1.0;
            }
        }
        let dense = |i: usize, k: usize| bu[(k / wv) * rows + i] * bv[(k % wv) * rows + i];
        let c: Vec<f64> = (0..wu * wv * 3)
            .map(|j| (j % 7) as f64 * 0.25 - 0.6)
            .collect();
        let mut r: Vec<Vec<f64>> = (0..3).map(|_| vec![0.0; rows]).collect();
        {
            let [r0, r1, r2] = &mut r[..] else {
                unreachable!()
            };
            sub_tensor_apply(&bu, &bv, rows, &c, [r0, r1, r2]);
        }
        for d in 0..3 {
            for i in 0..m {
                let want: f64 = -(0..wu * wv)
                    .map(|k| dense(i, k) * c[k * 3 + d])
                    .sum::<f64>();
                assert!((r[d][i] - want).abs() < 1e-13);
            }
        }
        let w: Vec<f64> = (0..rows)
            .map(|i| if i < m { 0.5 + i as f64 * 0.1 } else { 0.0 })
            .collect();
        let mut out = vec![0.0; wu * wv * 3];
        tensor_transpose_apply(&bu, &bv, rows, &w, [&r[0], &r[1], &r[2]], &mut out);
        for k in 0..wu * wv {
            for d in 0..3 {
                let want: f64 = (0..m).map(|i| dense(i, k) * w[i] * r[d][i]).sum();
                assert!((out[k * 3 + d] - want).abs() < 1e-12);
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn intrinsics_give_the_generic_bits() {
        if !crate::simd::cpu_has_avx2_fma() {
            return;
        }
        // The builds specialised for biquartic, bicubic and biquadratic factors, a general one,
        // and every grouping of row blocks in the dense product (28 rows: 4 + 3 blocks).
        for (rows, wu, wv, cols) in [
            (12, 5, 5, 7),
            (28, 5, 5, 25),
            (8, 4, 4, 16),
            (16, 3, 3, 9),
            (20, 3, 4, 9),
        ] {
            let f = |i: usize| ((i * 7919) % 1013) as f64 / 317.0 - 1.3;
            let bu: Vec<f64> = (0..wu * rows).map(f).collect();
            let bv: Vec<f64> = (0..wv * rows).map(|i| f(i + 5)).collect();
            let c: Vec<f64> = (0..wu * wv * 3).map(|i| f(i + 11)).collect();
            let mut got: Vec<Vec<f64>> = (0..3)
                .map(|d| (0..rows).map(|i| f(i + d)).collect())
                .collect();
            let mut want = got.clone();
            {
                let [g0, g1, g2] = &mut got[..] else {
                    unreachable!()
                };
                let [w0, w1, w2] = &mut want[..] else {
                    unreachable!()
                };
                // SAFETY: AVX2 is available (checked above).
                unsafe { intrinsics::sub_tensor_apply_x(&bu, &bv, rows, &c, [g0, g1, g2]) };
                generic::sub_tensor_apply(&bu, &bv, rows, &c, [w0, w1, w2]);
            }
            assert_eq!(got, want);
            let a: Vec<f64> = (0..rows * cols).map(|i| f(i + 3)).collect();
            let x: Vec<Vec<f64>> = (0..3)
                .map(|d| (0..cols).map(|k| f(k * 3 + d)).collect())
                .collect();
            {
                let [g0, g1, g2] = &mut got[..] else {
                    unreachable!()
                };
                let [w0, w1, w2] = &mut want[..] else {
                    unreachable!()
                };
                // SAFETY: as above.
                unsafe { intrinsics::sub_mul3_x(&a, rows, [&x[0], &x[1], &x[2]], [g0, g1, g2]) };
                generic::sub_mul3(&a, rows, [&x[0], &x[1], &x[2]], [w0, w1, w2]);
            }
            assert_eq!(got, want);
            let w: Vec<f64> = (0..rows).map(|i| f(i + 7).abs()).collect();
            let (mut fast, mut portable) = (vec![0.0; wu * wv * 3], vec![0.0; wu * wv * 3]);
            let r = [&got[0][..], &got[1][..], &got[2][..]];
            // SAFETY: as above.
            unsafe { intrinsics::tensor_transpose_apply_x(&bu, &bv, rows, &w, r, &mut fast) };
            generic::tensor_transpose_apply(&bu, &bv, rows, &w, r, &mut portable);
            assert_eq!(fast, portable);
        }
    }
}
