//! B-spline curves `C(x) = sum_i c_i N_{i,k}(x)` with vector-valued coefficients.

use rayon::prelude::*;

use super::basis::basis_derivatives_at;
use super::knots::KnotVector;
use crate::error::{LbError, LbResult};

/// Knots `t` with coefficients `c` stored row-major as `(n, dim)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub t: KnotVector,
    pub c: Vec<f64>,
    pub dim: usize,
}

impl Curve {
    pub fn new(t: KnotVector, c: Vec<f64>, dim: usize) -> LbResult<Self> {
        let n = t.n_coef();
        if dim == 0 || c.len() != n * dim {
            return Err(LbError::invalid(
                "c",
                format!(
                    "expected {n} coefficients (len(t) - k - 1) of dimension {dim}, got {} values",
                    c.len()
                ),
            ));
        }
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(LbError::invalid(
                "c",
                format!(
                    "coefficients must be finite, found {} at flat index {i}",
                    c[i]
                ),
            ));
        }
        Ok(Curve { t, c, dim })
    }

    /// Derivative of order `nu` at every `x`, row-major `(len(x), dim)`.
    pub fn evaluate(&self, x: &[f64], nu: usize) -> LbResult<Vec<f64>> {
        let k = self.t.degree();
        for (i, &xi) in x.iter().enumerate() {
            self.t.check_parameter(xi, "x", i)?;
        }
        let dim = self.dim;
        let mut out = vec![0.0; x.len() * dim];
        if nu > k {
            return Ok(out);
        }
        out.par_chunks_mut(dim)
            .zip(x.par_iter())
            .with_min_len(512)
            .for_each(|(row, &xi)| {
                let span = self.t.find_span(xi);
                let mut ders = [0.0; (super::MAX_DEGREE + 1) * (super::MAX_DEGREE + 1)];
                basis_derivatives_at(&self.t, span, xi, nu, &mut ders);
                let w = k + 1;
                for j in 0..w {
                    let b = ders[nu * w + j];
                    let ci = &self.c[(span - k + j) * dim..(span - k + j + 1) * dim];
                    for d in 0..dim {
                        row[d] += b * ci[d];
                    }
                }
            });
        Ok(out)
    }
}
