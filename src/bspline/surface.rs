//! Tensor-product B-spline surfaces `S(u, v) = sum_ij P_ij N_i^p(u) M_j^q(v)` (paper eq.
//! bspline_surface) with their partial derivatives.

use rayon::prelude::*;

use super::basis::basis_derivatives_at;
use super::knots::{KnotVector, MAX_DEGREE};
use crate::error::{LbError, LbResult};

const W: usize = MAX_DEGREE + 1;

/// Partial-derivative orders `(a, b)` with `a + b <= order`, sorted by total order and then by
/// decreasing `a`: for `order = 2` that is S, S_u, S_v, S_uu, S_uv, S_vv.
pub fn derivative_orders(order: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for total in 0..=order {
        for a in (0..=total).rev() {
            out.push((a, total - a));
        }
    }
    out
}

/// Knots `tu` (degree p) and `tv` (degree q); control points `c` row-major `(n_u, n_v, dim)`.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorSurface {
    pub tu: KnotVector,
    pub tv: KnotVector,
    pub c: Vec<f64>,
    pub dim: usize,
}

impl TensorSurface {
    pub fn new(tu: KnotVector, tv: KnotVector, c: Vec<f64>, dim: usize) -> LbResult<Self> {
        let (nu, nv) = (tu.n_coef(), tv.n_coef());
        if dim == 0 || c.len() != nu * nv * dim {
            return Err(LbError::invalid(
                "c",
                format!(
                    "expected control points of shape ({nu}, {nv}, dim) from the knot vectors, \
                     got {} values for dim = {dim}",
                    c.len()
                ),
            ));
        }
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(LbError::invalid(
                "c",
                format!(
                    "control points must be finite, found {} at flat index {i}",
                    c[i]
                ),
            ));
        }
        Ok(TensorSurface { tu, tv, c, dim })
    }

    pub fn shape(&self) -> (usize, usize) {
        (self.tu.n_coef(), self.tv.n_coef())
    }

    fn check(&self, u: &[f64], v: &[f64]) -> LbResult<()> {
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
            self.tu.check_parameter(x, "u", i)?;
        }
        for (i, &x) in v.iter().enumerate() {
            self.tv.check_parameter(x, "v", i)?;
        }
        Ok(())
    }

    /// All partial derivatives of total order `<= order` at every `(u, v)`, row-major
    /// `(len(u), n_terms, dim)` with terms in [`derivative_orders`] order.
    pub fn derivatives(&self, u: &[f64], v: &[f64], order: usize) -> LbResult<Vec<f64>> {
        self.check(u, v)?;
        let terms = derivative_orders(order);
        let stride = terms.len() * self.dim;
        let mut out = vec![0.0; u.len() * stride];
        out.par_chunks_mut(stride)
            .zip(u.par_iter().zip(v.par_iter()))
            .with_min_len(256)
            .for_each(|(row, (&x, &y))| self.derivatives_at(x, y, order, &terms, row));
        Ok(out)
    }

    /// [`TensorSurface::derivatives`] on the calling thread, for the few points of one patch
    /// (callers already run in parallel across patches). Parameters must be in the domain.
    pub fn derivatives_serial(&self, u: &[f64], v: &[f64], order: usize) -> LbResult<Vec<f64>> {
        self.check(u, v)?;
        let terms = derivative_orders(order);
        let stride = terms.len() * self.dim;
        let mut out = vec![0.0; u.len() * stride];
        for ((row, &x), &y) in out.chunks_mut(stride).zip(u).zip(v) {
            self.derivatives_at(x, y, order, &terms, row);
        }
        Ok(out)
    }

    /// One derivative `d^{du+dv} S / du^du dv^dv` at every `(u, v)`, row-major `(len(u), dim)`.
    pub fn evaluate(&self, u: &[f64], v: &[f64], du: usize, dv: usize) -> LbResult<Vec<f64>> {
        self.check(u, v)?;
        let terms = [(du, dv)];
        let dim = self.dim;
        let mut out = vec![0.0; u.len() * dim];
        out.par_chunks_mut(dim)
            .zip(u.par_iter().zip(v.par_iter()))
            .with_min_len(256)
            .for_each(|(row, (&x, &y))| self.derivatives_at(x, y, du.max(dv), &terms, row));
        Ok(out)
    }

    /// Sum the tensor product for the requested `terms` at one parameter pair into `row`.
    fn derivatives_at(
        &self,
        x: f64,
        y: f64,
        order: usize,
        terms: &[(usize, usize)],
        row: &mut [f64],
    ) {
        let (p, q) = (self.tu.degree(), self.tv.degree());
        let (wu, wv) = (p + 1, q + 1);
        let (su, sv) = (self.tu.find_span(x), self.tv.find_span(y));
        // Up to second order (the geometry's case) the scratch fits a small stack array.
        let (ou, ov) = (order.min(p), order.min(q));
        let mut small = [0.0; 2 * 3 * W];
        let mut large = Vec::new();
        let (bu, bv) = if ou <= 2 && ov <= 2 {
            small.split_at_mut(3 * W)
        } else {
            large.resize(2 * W * W, 0.0);
            large.split_at_mut(W * W)
        };
        basis_derivatives_at(&self.tu, su, x, ou, bu);
        basis_derivatives_at(&self.tv, sv, y, ov, bv);
        let nv = self.tv.n_coef();
        let dim = self.dim;
        row.fill(0.0);
        for (t, &(a, b)) in terms.iter().enumerate() {
            if a > p || b > q {
                continue;
            }
            let acc = &mut row[t * dim..(t + 1) * dim];
            for i in 0..wu {
                let ba = bu[a * wu + i];
                if ba == 0.0 {
                    continue;
                }
                for j in 0..wv {
                    let w = ba * bv[b * wv + j];
                    let base = ((su - p + i) * nv + (sv - q + j)) * dim;
                    for (a, &c) in acc.iter_mut().zip(&self.c[base..base + dim]) {
                        *a += w * c;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_bilinear_and_derivatives() {
        // Control points at Greville abscissae reproduce S(u, v) = (u, v, u*v) exactly.
        let tu = KnotVector::open_uniform(5, 3, 0.0, 1.0).unwrap();
        let tv = KnotVector::open_uniform(4, 2, 0.0, 1.0).unwrap();
        let gu = crate::bspline::greville_abscissae(&tu);
        let gv = crate::bspline::greville_abscissae(&tv);
        let mut c = Vec::new();
        for &a in &gu {
            for &b in &gv {
                c.extend_from_slice(&[a, b, a * b]);
            }
        }
        let s = TensorSurface::new(tu, tv, c, 3).unwrap();
        let u = [0.0, 0.3, 0.77, 1.0];
        let v = [1.0, 0.1, 0.5, 0.0];
        let d = s.derivatives(&u, &v, 2).unwrap();
        for m in 0..4 {
            let r = &d[m * 18..(m + 1) * 18];
            let (x, y) = (u[m], v[m]);
            let want = [
                x,
                y,
                x * y, // S
                1.0,
                0.0,
                y, // S_u
                0.0,
                1.0,
                x, // S_v
                0.0,
                0.0,
                0.0, // S_uu
                0.0,
                0.0,
                1.0, // S_uv
                0.0,
                0.0,
                0.0, // S_vv
            ];
            for (g, w) in r.iter().zip(want.iter()) {
                assert!((g - w).abs() < 1e-13, "{g} vs {w}");
            }
        }
        let e = s.evaluate(&u, &v, 1, 1).unwrap();
        assert!((e[2] - 1.0).abs() < 1e-13);
    }
}
