//! Cox–de Boor basis functions and their derivatives (Piegl & Tiller, algorithms A2.2/A2.3):
//! only the `k + 1` functions that are non-zero on the knot span are computed.

use rayon::prelude::*;

use super::knots::{KnotVector, MAX_DEGREE};
use crate::error::{LbError, LbResult};

const W: usize = MAX_DEGREE + 1;

/// Values `N_{i-k..=i}(x)` on span `i` into `out[..k+1]`.
#[inline]
pub fn basis_values_at(kv: &KnotVector, span: usize, x: f64, out: &mut [f64]) {
    let t = kv.knots();
    let k = kv.degree();
    let mut left = [0.0; W];
    let mut right = [0.0; W];
    out[0] = 1.0;
    for j in 1..=k {
        left[j] = x - t[span + 1 - j];
        right[j] = t[span + j] - x;
        let mut saved = 0.0;
        for r in 0..j {
            // Denominator t[span+r+1] - t[span+1-j+r] >= t[span+1] - t[span] > 0.
            let temp = out[r] / (right[r + 1] + left[j - r]);
            out[r] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        out[j] = saved;
    }
}

/// Values and derivatives up to order `n` of the `k + 1` non-zero functions on span `i`:
/// `out[r * (k + 1) + j] = d^r/dx^r N_{i-k+j}(x)`; orders above `k` are zero.
pub fn basis_derivatives_at(kv: &KnotVector, span: usize, x: f64, n: usize, out: &mut [f64]) {
    // Scratch tables sized by the degree (W = k + 1) so that small degrees do not pay for
    // zeroing MAX_DEGREE-sized arrays at every parameter.
    match kv.degree() {
        0 => ders_sized::<1>(kv, span, x, n, out),
        1 => ders_sized::<2>(kv, span, x, n, out),
        2 => ders_sized::<3>(kv, span, x, n, out),
        3 => ders_sized::<4>(kv, span, x, n, out),
        4 => ders_sized::<5>(kv, span, x, n, out),
        5 => ders_sized::<6>(kv, span, x, n, out),
        _ => ders_sized::<W>(kv, span, x, n, out),
    }
}

/// Piegl & Tiller A2.3 with scratch arrays of width `S >= k + 1`.
fn ders_sized<const S: usize>(kv: &KnotVector, span: usize, x: f64, n: usize, out: &mut [f64]) {
    let t = kv.knots();
    let p = kv.degree();
    let w = p + 1;
    let du = n.min(p);
    let mut ndu = [[0.0f64; S]; S];
    let mut left = [0.0; S];
    let mut right = [0.0; S];
    ndu[0][0] = 1.0;
    for j in 1..=p {
        left[j] = x - t[span + 1 - j];
        right[j] = t[span + j] - x;
        let mut saved = 0.0;
        for r in 0..j {
            // Lower triangle: knot differences; upper triangle: basis values (A2.3).
            ndu[j][r] = right[r + 1] + left[j - r];
            let temp = ndu[r][j - 1] / ndu[j][r];
            ndu[r][j] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        ndu[j][j] = saved;
    }
    for j in 0..=p {
        out[j] = ndu[j][p];
    }
    let mut a = [[0.0f64; S]; 2];
    for r in 0..=p {
        let (mut s1, mut s2) = (0usize, 1usize);
        a[0][0] = 1.0;
        for kk in 1..=du {
            let mut d = 0.0;
            let rk = r as isize - kk as isize;
            let pk = p - kk;
            if r >= kk {
                let rk = rk as usize;
                a[s2][0] = a[s1][0] / ndu[pk + 1][rk];
                d = a[s2][0] * ndu[rk][pk];
            }
            let j1: usize = if rk >= -1 { 1 } else { (-rk) as usize };
            let j2: usize = if r as isize - 1 <= pk as isize {
                kk - 1
            } else {
                p - r
            };
            for j in j1..=j2 {
                let idx = (rk + j as isize) as usize;
                a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][idx];
                d += a[s2][j] * ndu[idx][pk];
            }
            if r <= pk {
                a[s2][kk] = -a[s1][kk - 1] / ndu[pk + 1][r];
                d += a[s2][kk] * ndu[r][pk];
            }
            out[kk * w + r] = d;
            std::mem::swap(&mut s1, &mut s2);
        }
    }
    let mut factor = p as f64;
    for kk in 1..=du {
        for j in 0..=p {
            out[kk * w + j] *= factor;
        }
        factor *= (p - kk) as f64;
    }
    for kk in du + 1..=n {
        out[kk * w..(kk + 1) * w].fill(0.0);
    }
}

/// Basis values and derivatives at many parameters: for parameter `m`, `spans[m]` is its knot
/// span `i` and `values[(m * (nu + 1) + r) * (k + 1) + j]` is `d^r N_{i-k+j}(x_m)`.
#[derive(Debug, Clone)]
pub struct BasisTable {
    pub k: usize,
    pub nu: usize,
    pub spans: Vec<usize>,
    pub values: Vec<f64>,
}

/// Parameters below this count are evaluated on one thread (rayon's overhead dominates).
const PAR_MIN_LEN: usize = 2048;

impl BasisTable {
    /// Evaluate derivatives `0..=nu` at every `x` (rayon across parameters; the result does not
    /// depend on the thread count). `name` names `x` in error messages.
    pub fn evaluate(kv: &KnotVector, x: &[f64], nu: usize, name: &str) -> LbResult<Self> {
        let k = kv.degree();
        if nu > k {
            return Err(LbError::invalid(
                "nu",
                format!("derivative order must be in 0..=k = {k}, got {nu}"),
            ));
        }
        for (i, &xi) in x.iter().enumerate() {
            kv.check_parameter(xi, name, i)?;
        }
        let w = k + 1;
        let stride = (nu + 1) * w;
        let mut spans = vec![0usize; x.len()];
        let mut values = vec![0.0f64; x.len() * stride];
        let eval = |(xi, span, out): (&f64, &mut usize, &mut [f64])| {
            *span = kv.find_span(*xi);
            if nu == 0 {
                basis_values_at(kv, *span, *xi, out);
            } else {
                basis_derivatives_at(kv, *span, *xi, nu, out);
            }
        };
        if x.len() < PAR_MIN_LEN {
            x.iter()
                .zip(spans.iter_mut())
                .zip(values.chunks_mut(stride))
                .map(|((a, b), c)| (a, b, c))
                .for_each(eval);
        } else {
            x.par_iter()
                .zip(spans.par_iter_mut())
                .zip(values.par_chunks_mut(stride))
                .with_min_len(PAR_MIN_LEN / 4)
                .map(|((a, b), c)| (a, b, c))
                .for_each(eval);
        }
        Ok(BasisTable {
            k,
            nu,
            spans,
            values,
        })
    }

    /// Dense `(len(x), n)` matrix of derivative order `r`: scipy's `BSpline.design_matrix`, densified.
    pub fn dense(&self, n_coef: usize, r: usize) -> Vec<f64> {
        let w = self.k + 1;
        let mut dense = vec![0.0; self.spans.len() * n_coef];
        for (m, &span) in self.spans.iter().enumerate() {
            let base = (m * (self.nu + 1) + r) * w;
            for j in 0..w {
                dense[m * n_coef + span - self.k + j] = self.values[base + j];
            }
        }
        dense
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive_basis(t: &[f64], i: usize, k: usize, x: f64, last: bool) -> f64 {
        if k == 0 {
            let inside = t[i] <= x && x < t[i + 1];
            // the closed right end belongs to the last non-empty interval
            let end = last && x == t[i + 1] && t[i] < t[i + 1];
            return if inside || end { 1.0 } else { 0.0 };
        }
        let mut v = 0.0;
        if t[i + k] > t[i] {
            v += (x - t[i]) / (t[i + k] - t[i]) * naive_basis(t, i, k - 1, x, last);
        }
        if t[i + k + 1] > t[i + 1] {
            v += (t[i + k + 1] - x) / (t[i + k + 1] - t[i + 1])
                * naive_basis(t, i + 1, k - 1, x, last);
        }
        v
    }

    #[test]
    fn matches_naive_recursion_and_sums_to_one() {
        let kv = KnotVector::new(
            vec![0.0, 0.0, 0.0, 0.0, 0.2, 0.2, 0.5, 0.7, 1.0, 1.0, 1.0, 1.0],
            3,
        )
        .unwrap();
        let mut out = [0.0; 4];
        for s in 0..=40 {
            let x = s as f64 / 40.0;
            let span = kv.find_span(x);
            basis_values_at(&kv, span, x, &mut out);
            assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            for j in 0..4 {
                let last = x == 1.0;
                let want = if last {
                    // evaluate the limit from the left at the right end
                    naive_basis(kv.knots(), span - 3 + j, 3, x - 1e-13, false)
                } else {
                    naive_basis(kv.knots(), span - 3 + j, 3, x, false)
                };
                assert!((out[j] - want).abs() < 1e-9, "x={x} j={j}");
            }
        }
    }

    #[test]
    fn derivatives_sum_to_zero_and_match_differences() {
        let kv = KnotVector::open_uniform(9, 4, 0.0, 1.0).unwrap();
        let n = 4;
        let mut d = vec![0.0; (n + 1) * 5];
        let mut lo = [0.0; 5];
        let mut hi = [0.0; 5];
        for s in 1..20 {
            let x = s as f64 / 20.0 + 0.013;
            let span = kv.find_span(x);
            basis_derivatives_at(&kv, span, x, n, &mut d);
            for r in 1..=n {
                assert!(d[r * 5..(r + 1) * 5].iter().sum::<f64>().abs() < 1e-9);
            }
            let h = 1e-6;
            basis_values_at(&kv, span, x - h, &mut lo);
            basis_values_at(&kv, span, x + h, &mut hi);
            for j in 0..5 {
                let fd = (hi[j] - lo[j]) / (2.0 * h);
                assert!((d[5 + j] - fd).abs() < 1e-6 * (1.0 + fd.abs()));
            }
        }
    }

    #[test]
    fn table_is_thread_count_independent() {
        let kv = KnotVector::open_uniform(12, 3, 0.0, 1.0).unwrap();
        let x: Vec<f64> = (0..10_000).map(|i| i as f64 / 9_999.0).collect();
        let a = BasisTable::evaluate(&kv, &x, 2, "x").unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(|| BasisTable::evaluate(&kv, &x, 2, "x").unwrap());
        assert_eq!(a.values, b.values);
        assert_eq!(a.spans, b.spans);
    }

    #[test]
    fn rejects_parameters_outside_domain() {
        let kv = KnotVector::open_uniform(5, 2, 0.0, 1.0).unwrap();
        assert!(BasisTable::evaluate(&kv, &[0.5, 1.5], 0, "x").is_err());
        assert!(BasisTable::evaluate(&kv, &[f64::NAN], 0, "x").is_err());
        assert!(BasisTable::evaluate(&kv, &[0.5], 3, "x").is_err());
    }
}
