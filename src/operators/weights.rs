//! A patch fit is linear in the data: the weighted least-squares coefficients of a field `f` given
//! at the patch's members are `c = G^{-1} B^T W f` with `G = B^T W B` (the normal matrix of the
//! geometry fit, eqs. least_squares_min). Any linear functional `l . c` of the fitted field (a
//! derivative combination at a core point, an integral) is therefore the fixed combination
//! `sum_m r_m f_m` of the member values with `r = W B G^{-1} l` — one small solve per functional.

use std::borrow::Cow;

use crate::bspline::{basis_derivatives_at, KnotVector, MAX_DEGREE};
use crate::linalg::cholesky::{ridge_factor, solve};
use crate::patch::Patch;

const W: usize = MAX_DEGREE + 1;

/// Factored normal matrix of one patch's field fit with the weights it was assembled with.
pub struct FieldFit<'a> {
    pub patch: &'a Patch,
    pub weights: Cow<'a, [f64]>,
    /// Dense design matrix `B` of the patch's members, row-major `(members, nc)`.
    dense: &'a [f64],
    /// Cholesky factor of `G` (row-major, `L` in the lower triangle).
    chol: Cow<'a, [f64]>,
    nc: usize,
}

/// The weights and factor of a [`FieldFit`], owned: what a later fit on the same patch (the same
/// parameters and design, the net moved) takes over instead of assembling and factoring again.
#[derive(Debug, Clone)]
pub struct FitParts {
    weights: Vec<f64>,
    chol: Vec<f64>,
}

impl<'a> FieldFit<'a> {
    /// The fit with the patch's own weights (`weights = None`) or with other per-member weights
    /// (e.g. recentred on one core point); `dense` is `patch.design.dense()`. `None` when the
    /// normal matrix is not positive definite even after a tiny ridge.
    pub fn new(
        patch: &'a Patch,
        weights: Option<Vec<f64>>,
        dense: &'a [f64],
    ) -> Option<FieldFit<'a>> {
        let nc = patch.normal.n;
        let (weights, mut g) = match weights {
            None => (patch.weights.clone(), patch.normal.a.clone()),
            Some(w) => {
                let g = normal_matrix(dense, &w, nc);
                (w, g)
            }
        };
        // Control points without data in their support: a ridge keeps them at zero (the fitted
        // field then reproduces constants only to about the ridge's size).
        let (chol, _) = ridge_factor(std::mem::take(&mut g), nc, 1e-10, Some(1e-14))?;
        Some(FieldFit {
            patch,
            weights: Cow::Owned(weights),
            dense,
            chol: Cow::Owned(chol),
            nc,
        })
    }

    /// The fit of `parts` (taken from a fit on the same patch and design) on `patch`.
    pub fn with_parts(patch: &'a Patch, dense: &'a [f64], parts: &'a FitParts) -> FieldFit<'a> {
        FieldFit {
            patch,
            weights: Cow::Borrowed(&parts.weights),
            dense,
            chol: Cow::Borrowed(&parts.chol),
            nc: patch.normal.n,
        }
    }

    /// The weights and factor, owned.
    pub fn into_parts(self) -> FitParts {
        FitParts {
            weights: self.weights.into_owned(),
            chol: self.chol.into_owned(),
        }
    }

    /// The dense design matrix the fit was built from.
    pub fn dense(&self) -> &'a [f64] {
        self.dense
    }

    /// Member weights `r = W B G^{-1} l` of the functional `l` (dense over the control points).
    pub fn row(&self, ell: &[f64]) -> Vec<f64> {
        let mut s = ell.to_vec();
        solve(&self.chol, self.nc, &mut s);
        self.dense
            .chunks_exact(self.nc)
            .zip(self.weights.iter())
            .map(|(b, &w)| w * b.iter().zip(&s).map(|(x, y)| x * y).sum::<f64>())
            .collect()
    }
}

/// Upper triangle of `B^T W B` from the dense rows of `B` (the factor mirrors it), on AVX2 where
/// the CPU has it: the same products and sums in the same order (no fused multiply-adds), so the
/// same bits, four columns at a time.
fn normal_matrix(dense: &[f64], w: &[f64], nc: usize) -> Vec<f64> {
    let mut g = vec![0.0; nc * nc];
    crate::simd::dispatch!(avx2: accumulate_avx2(&mut g, dense, w, nc),
        else accumulate(&mut g, dense, w, nc));
    g
}

/// Blocks of four columns of `G` summed together in registers by [`accumulate_avx2`].
#[cfg(target_arch = "x86_64")]
const BLOCKS: usize = 7;

/// [`accumulate`] with each entry's sum over the members kept in a register (the generic loop
/// reloads and stores the row of `G` for every member): the same products added in the same
/// member order, hence the same bits. A row's last block ends at the last column (overlapping
/// the one before it, whose sums it recomputes identically); rows shorter than a block are summed
/// one entry at a time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn accumulate_avx2(g: &mut [f64], dense: &[f64], w: &[f64], nc: usize) {
    let rows = w.len().min(dense.len() / nc);
    assert!(g.len() >= nc * nc && dense.len() >= rows * nc);
    let at = dense.as_ptr();
    let mut starts = Vec::with_capacity(nc / 4 + 1);
    for i in 0..nc {
        if nc - i < 4 {
            for j in i..nc {
                let mut sum = 0.0;
                for (m, &wm) in w.iter().enumerate().take(rows) {
                    let wi = wm * dense[m * nc + i];
                    if wi != 0.0 {
                        sum += wi * dense[m * nc + j];
                    }
                }
                g[i * nc + j] = sum;
            }
            continue;
        }
        starts.clear();
        starts.extend((i..nc - 4).step_by(4));
        starts.push(nc - 4);
        for chunk in starts.chunks(BLOCKS) {
            let out = g.as_mut_ptr().add(i * nc);
            match chunk.len() {
                1 => row_blocks::<1>(at, w, rows, nc, i, chunk, out),
                2 => row_blocks::<2>(at, w, rows, nc, i, chunk, out),
                3 => row_blocks::<3>(at, w, rows, nc, i, chunk, out),
                4 => row_blocks::<4>(at, w, rows, nc, i, chunk, out),
                5 => row_blocks::<5>(at, w, rows, nc, i, chunk, out),
                6 => row_blocks::<6>(at, w, rows, nc, i, chunk, out),
                _ => row_blocks::<BLOCKS>(at, w, rows, nc, i, chunk, out),
            }
        }
    }
}

/// `B` blocks of four entries of row `i` of `G`, from the columns `starts`, summed over the
/// members in registers (a fixed count, so that the accumulators are not spilled). Safety: `at`
/// holds `rows` rows of `nc` values, `out` row `i` of `G`, and every start is at most `nc - 4`.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn row_blocks<const B: usize>(
    at: *const f64,
    w: &[f64],
    rows: usize,
    nc: usize,
    i: usize,
    starts: &[usize],
    out: *mut f64,
) {
    use std::arch::x86_64::*;
    let starts: &[usize; B] = starts.try_into().unwrap();
    let mut acc = [_mm256_setzero_pd(); B];
    for (m, &wm) in w.iter().enumerate().take(rows) {
        let row = at.add(m * nc);
        let wi = wm * *row.add(i);
        if wi == 0.0 {
            continue;
        }
        let wv = _mm256_set1_pd(wi);
        for b in 0..B {
            acc[b] = _mm256_add_pd(
                acc[b],
                _mm256_mul_pd(wv, _mm256_loadu_pd(row.add(starts[b]))),
            );
        }
    }
    for b in 0..B {
        _mm256_storeu_pd(out.add(starts[b]), acc[b]);
    }
}

fn accumulate(g: &mut [f64], dense: &[f64], w: &[f64], nc: usize) {
    for (row, &wm) in dense.chunks_exact(nc).zip(w) {
        for i in 0..nc {
            let wi = wm * row[i];
            if wi == 0.0 {
                continue;
            }
            for (gij, &bj) in g[i * nc + i..(i + 1) * nc].iter_mut().zip(&row[i..]) {
                *gij += wi * bj;
            }
        }
    }
}

/// Basis functions of a tensor space at one `(u, v)` with derivatives up to order `order`
/// (at most 2): `(first column in u, first in v, values)`, values indexed `[t][a * wv + b]` for
/// the terms `t` of [`crate::bspline::derivative_orders`] (`1, d_u, d_v, d_uu, d_uv, d_vv`).
pub struct BasisJet {
    pub first_u: usize,
    pub first_v: usize,
    pub n_v: usize,
    pub wu: usize,
    pub wv: usize,
    pub values: [[f64; W * W]; 6],
}

impl BasisJet {
    pub fn new(tu: &KnotVector, tv: &KnotVector, u: f64, v: f64, order: usize) -> BasisJet {
        let (p, q) = (tu.degree(), tv.degree());
        let (wu, wv) = (p + 1, q + 1);
        let (su, sv) = (tu.find_span(u), tv.find_span(v));
        let mut bu = [0.0; 3 * W];
        let mut bv = [0.0; 3 * W];
        basis_derivatives_at(tu, su, u, order, &mut bu);
        basis_derivatives_at(tv, sv, v, order, &mut bv);
        let terms = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)];
        let mut values = [[0.0; W * W]; 6];
        for (t, &(a, b)) in terms.iter().enumerate() {
            if a + b > order {
                continue;
            }
            for i in 0..wu {
                for j in 0..wv {
                    values[t][i * wv + j] = bu[a * wu + i] * bv[b * wv + j];
                }
            }
        }
        BasisJet {
            first_u: su - p,
            first_v: sv - q,
            n_v: tv.n_coef(),
            wu,
            wv,
            values,
        }
    }

    #[inline]
    pub fn column(&self, i: usize, j: usize) -> usize {
        (self.first_u + i) * self.n_v + self.first_v + j
    }

    /// Add `scale * B_j` (the basis values) to the dense functional `ell`: the value of the fit.
    pub fn add_value(&self, scale: f64, ell: &mut [f64]) {
        for i in 0..self.wu {
            for j in 0..self.wv {
                ell[self.column(i, j)] += scale * self.values[0][i * self.wv + j];
            }
        }
    }

    /// Add `scale * sum_t coef[t] * D_t B_j` to the dense functional `ell` (terms `t = 1..6` of
    /// the derivative list: `d_u, d_v, d_uu, d_uv, d_vv`).
    pub fn add_derivatives(&self, coef: &[f64; 5], scale: f64, ell: &mut [f64]) {
        for i in 0..self.wu {
            for j in 0..self.wv {
                let e = i * self.wv + j;
                let s: f64 = (0..5).map(|t| coef[t] * self.values[t + 1][e]).sum();
                ell[self.column(i, j)] += scale * s;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_normal_matrix_gives_the_generic_bits() {
        if !crate::simd::cpu_has_avx2_fma() {
            return;
        }
        // Biquartic, two elements of it (more blocks than registers), bicubic and odd sizes, with
        // zero weights and zero basis values mixed in.
        for (m, nc) in [(38, 25), (40, 36), (30, 16), (13, 9), (7, 5), (20, 3)] {
            let f = |i: usize| ((i * 7919) % 1013) as f64 / 1013.0;
            let dense: Vec<f64> = (0..m * nc)
                .map(|i| if i % 11 == 3 { 0.0 } else { f(i) })
                .collect();
            let w: Vec<f64> = (0..m)
                .map(|i| if i % 5 == 2 { 0.0 } else { f(i + 17) })
                .collect();
            let mut want = vec![0.0; nc * nc];
            accumulate(&mut want, &dense, &w, nc);
            let mut got = vec![0.0; nc * nc];
            // SAFETY: AVX2 is available (checked above).
            unsafe { accumulate_avx2(&mut got, &dense, &w, nc) };
            for i in 0..nc {
                for j in i..nc {
                    assert_eq!(
                        got[i * nc + j].to_bits(),
                        want[i * nc + j].to_bits(),
                        "({m}, {nc}) entry ({i}, {j})"
                    );
                }
            }
        }
    }
}
