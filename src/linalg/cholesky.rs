//! Dense Cholesky factorisation of the small symmetric positive definite systems of the patch
//! fits (the static fit's normal equations, the nets' direct solver, the operators' field fits):
//! in-place `G = L L^T`, the two triangular solves, and the ridge that keeps control points without
//! data in their support where they are. Compiled once portable and once for AVX2 (the same
//! operations in the same order, so the same bits: `crate::simd`).

/// Dot product with four accumulators (one vector register with AVX2; bounds checks hoisted).
#[inline(always)]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        let x: &[f64; 4] = x.try_into().unwrap();
        let y: &[f64; 4] = y.try_into().unwrap();
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// The kernels, compiled once for the baseline target and once with AVX2 enabled.
macro_rules! kernels {
    ($($attr:meta)?; $($unsafe_:ident)?) => {
        /// See [`super::factor`]: right-looking (outer-product) Cholesky `G = U^T U` on the upper
        /// triangle, whose updates are contiguous row operations, then `L = U^T` mirrored below.
        $(#[$attr])?
        pub(super) $($unsafe_)? fn factor(g: &mut [f64], nc: usize, tol: f64) -> bool {
            for k in 0..nc {
                let s = g[k * nc + k];
                if !(s > tol) {
                    return false;
                }
                let d = s.sqrt();
                let (top, bottom) = g.split_at_mut((k + 1) * nc);
                let rk = &mut top[k * nc..];
                rk[k] = d;
                for x in rk[k + 1..].iter_mut() {
                    *x /= d;
                }
                for i in k + 1..nc {
                    let f = rk[i];
                    let ri = &mut bottom[(i - k - 1) * nc..(i - k) * nc];
                    for (x, y) in ri[i..].iter_mut().zip(&rk[i..]) {
                        *x -= f * y;
                    }
                }
            }
            for i in 0..nc {
                for j in 0..i {
                    g[i * nc + j] = g[j * nc + i];
                }
            }
            true
        }

        /// See [`super::solve`].
        $(#[$attr])?
        pub(super) $($unsafe_)? fn solve(l: &[f64], nc: usize, x: &mut [f64]) {
            for i in 0..nc {
                let s = x[i] - super::dot(&l[i * nc..i * nc + i], &x[..i]);
                x[i] = s / l[i * nc + i];
            }
            // Back substitution with L^T by rows of L (contiguous): once x_i is final, remove
            // its contribution from the equations above.
            for i in (0..nc).rev() {
                let xi = x[i] / l[i * nc + i];
                x[i] = xi;
                for (xk, lik) in x[..i].iter_mut().zip(&l[i * nc..i * nc + i]) {
                    *xk -= lik * xi;
                }
            }
        }
    };
}

mod generic {
    kernels!(;);
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    kernels!(target_feature(enable = "avx2"); unsafe);
}

/// In-place Cholesky `G = L L^T` of a row-major SPD matrix whose upper triangle is filled; the
/// lower triangle receives `L`. `false` when a pivot is not above `tol`.
pub fn factor(g: &mut [f64], nc: usize, tol: f64) -> bool {
    // Mirror the upper triangle into the lower one, then factor row by row.
    crate::simd::dispatch!(avx2: avx2::factor(g, nc, tol), else generic::factor(g, nc, tol))
}

/// Solve `L L^T x = b` in place.
pub fn solve(l: &[f64], nc: usize, x: &mut [f64]) {
    crate::simd::dispatch!(avx2: avx2::solve(l, nc, x), else generic::solve(l, nc, x))
}

/// Factor `a + eps I` (row-major SPD, `n x n`) into `L` (lower triangle): with `plain = Some(rel)`
/// first without a ridge (pivots above `rel * max diag`), and only where that fails with the ridge
/// `eps = ridge * max diag`; with `plain = None` always with it. Returns the factor and the `eps`
/// used (0 when the plain factor succeeded); `None` when even the ridged matrix is not positive
/// definite (or, with `plain`, when its diagonal is not positive and finite).
pub fn ridge_factor(
    a: Vec<f64>,
    n: usize,
    ridge: f64,
    plain: Option<f64>,
) -> Option<(Vec<f64>, f64)> {
    let mut g = a;
    let diag_max = (0..n).map(|i| g[i * n + i]).fold(0.0, f64::max);
    if let Some(rel) = plain {
        if diag_max.is_nan() || diag_max <= 0.0 || !diag_max.is_finite() {
            return None;
        }
        let keep = g.clone();
        if factor(&mut g, n, rel * diag_max) {
            return Some((g, 0.0));
        }
        g = keep;
    }
    let eps = ridge * diag_max;
    for i in 0..n {
        g[i * n + i] += eps;
    }
    factor(&mut g, n, 0.0).then_some((g, eps))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random symmetric positive definite matrix (`B^T B + I`), row-major.
    fn spd(n: usize) -> Vec<f64> {
        let f = |i: usize| ((i as f64 * 12.9898).sin() * 43758.5453).fract();
        let b: Vec<f64> = (0..n * n).map(f).collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| b[k * n + i] * b[k * n + j]).sum::<f64>()
                    + if i == j { 1.0 } else { 0.0 };
            }
        }
        a
    }

    #[test]
    fn factor_and_solve_invert_the_matrix() {
        for n in [1usize, 4, 9, 25, 36] {
            let a = spd(n);
            let mut l = a.clone();
            assert!(factor(&mut l, n, 0.0));
            let x: Vec<f64> = (0..n).map(|i| i as f64 - 1.5).collect();
            let mut b: Vec<f64> = (0..n).map(|i| dot(&a[i * n..(i + 1) * n], &x)).collect();
            solve(&l, n, &mut b);
            for (u, v) in b.iter().zip(&x) {
                assert!(
                    (u - v).abs() < 1e-9 * (1.0 + v.abs()),
                    "n = {n}: {u} vs {v}"
                );
            }
        }
    }

    #[test]
    fn avx2_builds_give_the_portable_bits() {
        if !crate::simd::cpu_has_avx2_fma() {
            return;
        }
        for n in [4usize, 9, 16, 25, 36] {
            let a = spd(n);
            let (mut fast, mut portable) = (a.clone(), a.clone());
            // SAFETY: AVX2 is available (checked above).
            let ok_fast = unsafe { avx2::factor(&mut fast, n, 0.0) };
            assert!(ok_fast && generic::factor(&mut portable, n, 0.0));
            assert_eq!(fast, portable, "factor, n = {n}");
            let mut x_fast: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
            let mut x_portable = x_fast.clone();
            // SAFETY: as above.
            unsafe { avx2::solve(&fast, n, &mut x_fast) };
            generic::solve(&portable, n, &mut x_portable);
            assert_eq!(x_fast, x_portable, "solve, n = {n}");
        }
    }

    #[test]
    fn the_ridge_is_added_only_where_the_plain_factor_fails() {
        let n = 4;
        let a = spd(n);
        let (_, eps) = ridge_factor(a.clone(), n, 1e-10, Some(1e-14)).unwrap();
        assert_eq!(eps, 0.0);
        let (_, eps) = ridge_factor(a.clone(), n, 1e-10, None).unwrap();
        assert!(eps > 0.0);
        // A singular matrix (a zero row and column) factors only with the ridge.
        let mut s = a;
        for k in 0..n {
            s[n + k] = 0.0;
            s[k * n + 1] = 0.0;
        }
        let (l, eps) = ridge_factor(s.clone(), n, 1e-10, Some(1e-14)).unwrap();
        assert!(eps > 0.0 && l[n + 1] > 0.0);
        assert!(ridge_factor(vec![0.0; n * n], n, 1e-10, Some(1e-14)).is_none());
    }
}
