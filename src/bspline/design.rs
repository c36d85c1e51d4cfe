//! Design (collocation) matrix of a tensor-product basis at scattered `(u, v)`: the matrix `M` of
//! the paper's eq. interp_system, `M[r, i*n_v + j] = N_i^p(u_r) M_j^q(v_r)`, kept compact as
//! per-point spans plus the `(p+1)(q+1)` non-zero values of each row.

use rayon::prelude::*;

use super::basis::basis_derivatives_at;
use super::knots::{KnotVector, MAX_DEGREE};
use crate::error::{LbError, LbResult};

const W: usize = MAX_DEGREE + 1;

#[derive(Debug, Clone)]
pub struct SurfaceDesign {
    pub p: usize,
    pub q: usize,
    pub n_u: usize,
    pub n_v: usize,
    /// `(span_u, span_v)` of each row.
    pub spans: Vec<(usize, usize)>,
    /// Row-major `(rows, (p+1)*(q+1))`; entry `a*(q+1) + b` belongs to column
    /// `(span_u - p + a) * n_v + (span_v - q + b)`.
    pub values: Vec<f64>,
}

impl SurfaceDesign {
    /// Rows of the derivative `(du, dv)` of the tensor basis at every `(u, v)`.
    pub fn new(
        tu: &KnotVector,
        tv: &KnotVector,
        u: &[f64],
        v: &[f64],
        du: usize,
        dv: usize,
    ) -> LbResult<Self> {
        if u.len() != v.len() {
            return Err(LbError::invalid(
                "v",
                format!(
                    "u and v must have the same length, got {} and {}",
                    u.len(),
                    v.len()
                ),
            ));
        }
        for (i, &x) in u.iter().enumerate() {
            tu.check_parameter(x, "u", i)?;
        }
        for (i, &x) in v.iter().enumerate() {
            tv.check_parameter(x, "v", i)?;
        }
        let (p, q) = (tu.degree(), tv.degree());
        let (wu, wv) = (p + 1, q + 1);
        let nnz = wu * wv;
        let mut spans = vec![(0, 0); u.len()];
        let mut values = vec![0.0; u.len() * nnz];
        values
            .par_chunks_mut(nnz)
            .zip(spans.par_iter_mut())
            .zip(u.par_iter().zip(v.par_iter()))
            .with_min_len(256)
            .for_each(|((row, span), (&x, &y))| {
                let (su, sv) = (tu.find_span(x), tv.find_span(y));
                *span = (su, sv);
                if du > p || dv > q {
                    row.fill(0.0);
                    return;
                }
                let mut small = [0.0; 2 * 3 * W];
                let mut large = Vec::new();
                let (bu, bv) = if du <= 2 && dv <= 2 {
                    small.split_at_mut(3 * W)
                } else {
                    large.resize(2 * W * W, 0.0);
                    large.split_at_mut(W * W)
                };
                basis_derivatives_at(tu, su, x, du, bu);
                basis_derivatives_at(tv, sv, y, dv, bv);
                for a in 0..wu {
                    for b in 0..wv {
                        row[a * wv + b] = bu[du * wu + a] * bv[dv * wv + b];
                    }
                }
            });
        Ok(SurfaceDesign {
            p,
            q,
            n_u: tu.n_coef(),
            n_v: tv.n_coef(),
            spans,
            values,
        })
    }

    pub fn rows(&self) -> usize {
        self.spans.len()
    }

    /// Column index of non-zero `e` in row `r`.
    #[inline]
    pub fn column(&self, r: usize, e: usize) -> usize {
        let wv = self.q + 1;
        let (su, sv) = self.spans[r];
        (su - self.p + e / wv) * self.n_v + (sv - self.q + e % wv)
    }

    /// Dense row-major `(rows, n_u * n_v)` matrix.
    pub fn dense(&self) -> Vec<f64> {
        let cols = self.n_u * self.n_v;
        let nnz = (self.p + 1) * (self.q + 1);
        let mut out = vec![0.0; self.rows() * cols];
        for r in 0..self.rows() {
            for e in 0..nnz {
                out[r * cols + self.column(r, e)] = self.values[r * nnz + e];
            }
        }
        out
    }
}
