//! Least-squares operations of a compact design matrix ([`SurfaceDesign`]): the weighted normal
//! equations `(M^T W M) P = M^T W X` of a patch's net (paper eq. least_squares_min), the rows
//! `M P`, the interpolation error `max_r |X_r - (M P)_r|` (eq. interpolation_error) and `M^T W f`.

use super::design::SurfaceDesign;
use crate::error::{LbError, LbResult};
use crate::linalg::NormalEquations;

impl NormalEquations {
    /// Assemble `A = M^T W M` and `B = M^T W X` from a compact design matrix, per-row weights
    /// and row-major targets `X (rows, dim)`.
    pub fn from_design(
        design: &SurfaceDesign,
        weights: &[f64],
        targets: &[f64],
        dim: usize,
    ) -> LbResult<Self> {
        let rows = design.rows();
        if weights.len() != rows || targets.len() != rows * dim {
            return Err(LbError::invalid(
                "weights",
                format!(
                    "expected {rows} weights and {} target values, got {} and {}",
                    rows * dim,
                    weights.len(),
                    targets.len()
                ),
            ));
        }
        let n = design.n_u * design.n_v;
        let nnz = (design.p + 1) * (design.q + 1);
        let mut a = vec![0.0; n * n];
        let mut b = vec![0.0; n * dim];
        if nnz == n {
            // One element (the evolving patches' Bézier nets): every row covers every column in
            // order, so the upper triangle is a dense rank-one update per row, mirrored at the end.
            for r in 0..rows {
                let w = weights[r];
                let vals = &design.values[r * n..(r + 1) * n];
                for e in 0..n {
                    let wv = w * vals[e];
                    for (a, &vf) in a[e * n + e..(e + 1) * n].iter_mut().zip(&vals[e..]) {
                        *a += wv * vf;
                    }
                    for d in 0..dim {
                        b[e * dim + d] += wv * targets[r * dim + d];
                    }
                }
            }
            for e in 0..n {
                for f in 0..e {
                    a[e * n + f] = a[f * n + e];
                }
            }
            return Ok(NormalEquations { n, dim, a, b });
        }
        let mut cols = vec![0usize; nnz];
        for r in 0..rows {
            let w = weights[r];
            if w == 0.0 {
                continue;
            }
            let vals = &design.values[r * nnz..(r + 1) * nnz];
            for (e, c) in cols.iter_mut().enumerate() {
                *c = design.column(r, e);
            }
            for e in 0..nnz {
                let wv = w * vals[e];
                if wv == 0.0 {
                    continue;
                }
                let ce = cols[e];
                for f in 0..nnz {
                    a[ce * n + cols[f]] += wv * vals[f];
                }
                for d in 0..dim {
                    b[ce * dim + d] += wv * targets[r * dim + d];
                }
            }
        }
        Ok(NormalEquations { n, dim, a, b })
    }
}

impl NormalEquations {
    /// Replace the right-hand side by `M^T W X` for new targets (the matrix is unchanged).
    pub fn set_rhs(&mut self, design: &SurfaceDesign, weights: &[f64], targets: &[f64]) {
        let dim = self.dim;
        self.b.fill(0.0);
        if dim == 3 {
            // The evolving nets' case, on fixed-size rows.
            let (wu, wv) = (design.p + 1, design.q + 1);
            for (((&(su, sv), row), t), &w) in design
                .spans
                .iter()
                .zip(design.values.chunks_exact(wu * wv))
                .zip(targets.chunks_exact(3))
                .zip(weights)
            {
                let first = (su - design.p) * design.n_v + (sv - design.q);
                let wt = [w * t[0], w * t[1], w * t[2]];
                for a in 0..wu {
                    let cols = &mut self.b
                        [(first + a * design.n_v) * 3..(first + a * design.n_v + wv) * 3];
                    for (m, b) in row[a * wv..(a + 1) * wv]
                        .iter()
                        .zip(cols.chunks_exact_mut(3))
                    {
                        b[0] += m * wt[0];
                        b[1] += m * wt[1];
                        b[2] += m * wt[2];
                    }
                }
            }
            return;
        }
        for_each_entry(design, |r, c, value| {
            let wv = weights[r] * value;
            for d in 0..dim {
                self.b[c * dim + d] += wv * targets[r * dim + d];
            }
        });
    }
}

/// Rows `M P` of a compact design matrix applied to coefficients `p (n, dim)`.
pub fn apply_design(design: &SurfaceDesign, p: &[f64], dim: usize) -> Vec<f64> {
    let mut out = vec![0.0; design.rows() * dim];
    for_each_entry(design, |r, c, value| {
        for d in 0..dim {
            out[r * dim + d] += value * p[c * dim + d];
        }
    });
    out
}

/// `max_r |targets_r - (M P)_r|` for a 3-D net, without forming `M P` (the interpolation error of
/// eq. interpolation_error).
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn max_residual_3d(design: &SurfaceDesign, p: &[f64], targets: &[f64]) -> f64 {
    let (wu, wv) = (design.p + 1, design.q + 1);
    let mut worst: f64 = 0.0;
    for ((&(su, sv), row), t) in design
        .spans
        .iter()
        .zip(design.values.chunks_exact(wu * wv))
        .zip(targets.chunks_exact(3))
    {
        let first = (su - design.p) * design.n_v + (sv - design.q);
        let mut s = [0.0f64; 3];
        for a in 0..wu {
            let cols = &p[(first + a * design.n_v) * 3..(first + a * design.n_v + wv) * 3];
            for (w, c) in row[a * wv..(a + 1) * wv].iter().zip(cols.chunks_exact(3)) {
                s[0] += w * c[0];
                s[1] += w * c[1];
                s[2] += w * c[2];
            }
        }
        let d2 = (t[0] - s[0]).powi(2) + (t[1] - s[1]).powi(2) + (t[2] - s[2]).powi(2);
        // `max` that keeps a NaN (a NaN residual must surface as divergence).
        if !(d2 <= worst) {
            worst = d2;
        }
    }
    worst.sqrt()
}

/// `M^T W f` for one value per row (`f` scalar data on the design's points).
pub fn weighted_transpose_apply(design: &SurfaceDesign, weights: &[f64], f: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; design.n_u * design.n_v];
    for_each_entry(design, |r, c, value| out[c] += value * weights[r] * f[r]);
    out
}

/// Visit the non-zeros `(row, column, value)` of a compact design matrix in row order (the
/// columns of a row are `(span_u - p + a) * n_v + span_v - q + b`, no index arithmetic per entry).
#[inline]
pub fn for_each_entry(design: &SurfaceDesign, mut f: impl FnMut(usize, usize, f64)) {
    let (wu, wv) = (design.p + 1, design.q + 1);
    for (r, (&(su, sv), row)) in design
        .spans
        .iter()
        .zip(design.values.chunks_exact(wu * wv))
        .enumerate()
    {
        let first = (su - design.p) * design.n_v + (sv - design.q);
        for a in 0..wu {
            for b in 0..wv {
                f(r, first + a * design.n_v + b, row[a * wv + b]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bspline::KnotVector;
    use crate::linalg::gauss_seidel;
    use nalgebra::{DMatrix, DVector};

    #[test]
    fn converges_to_weighted_least_squares() {
        let tu = KnotVector::open_uniform(5, 3, 0.0, 1.0).unwrap();
        let tv = KnotVector::open_uniform(5, 3, 0.0, 1.0).unwrap();
        let m = 60;
        let u: Vec<f64> = (0..m).map(|i| (i as f64 * 0.618_034).fract()).collect();
        let v: Vec<f64> = (0..m)
            .map(|i| (i as f64 * 0.414_214 + 0.1).fract())
            .collect();
        let w: Vec<f64> = (0..m).map(|i| 0.2 + (i % 7) as f64 * 0.1).collect();
        let x: Vec<f64> = u
            .iter()
            .zip(&v)
            .map(|(a, b)| (3.0 * a).sin() * b + a * a)
            .collect();
        let design = SurfaceDesign::new(&tu, &tv, &u, &v, 0, 0).unwrap();
        let ne = NormalEquations::from_design(&design, &w, &x, 1).unwrap();
        // Reference: solve the weighted problem densely.
        let dense = DMatrix::from_row_slice(m, 25, &design.dense());
        let wsqrt = DMatrix::from_diagonal(&DVector::from_iterator(m, w.iter().map(|a| a.sqrt())));
        let lhs = &wsqrt * &dense;
        let rhs = &wsqrt * DVector::from_column_slice(&x);
        let reference = lhs.svd(true, true).solve(&rhs, 1e-14).unwrap();
        let mut p = vec![0.0; 25];
        let rep = gauss_seidel(&ne, &mut p, 1e-13, 20_000);
        assert!(rep.last_update <= 1e-13, "{rep:?}");
        for i in 0..25 {
            assert!(
                (p[i] - reference[i]).abs() < 1e-8,
                "{} vs {}",
                p[i],
                reference[i]
            );
        }
    }

    #[test]
    fn assembles_the_dense_normal_equations() {
        // One Bézier element (the dense fast path) and several elements (the scatter path), against
        // M^T W M and M^T W X formed from the dense design.
        for (n, k) in [(5, 4), (4, 3), (7, 3)] {
            let t = KnotVector::open_uniform(n, k, 0.0, 1.0).unwrap();
            let m = 40;
            let u: Vec<f64> = (0..m).map(|i| (i as f64 * 0.618_034).fract()).collect();
            let v: Vec<f64> = (0..m).map(|i| (i as f64 * 0.414_214).fract()).collect();
            let w: Vec<f64> = (0..m)
                .map(|i| {
                    if i % 9 == 0 {
                        0.0
                    } else {
                        0.1 + (i % 5) as f64 * 0.2
                    }
                })
                .collect();
            let x: Vec<f64> = (0..2 * m).map(|i| (i as f64 * 0.37).sin()).collect();
            let design = SurfaceDesign::new(&t, &t, &u, &v, 0, 0).unwrap();
            let ne = NormalEquations::from_design(&design, &w, &x, 2).unwrap();
            let dense = DMatrix::from_row_slice(m, n * n, &design.dense());
            let wm = DMatrix::from_diagonal(&DVector::from_column_slice(&w));
            let a = dense.transpose() * &wm * &dense;
            let b = dense.transpose() * &wm * DMatrix::from_row_slice(m, 2, &x);
            for i in 0..n * n {
                for j in 0..n * n {
                    assert!(
                        (ne.a[i * n * n + j] - a[(i, j)]).abs() < 1e-13,
                        "A[{i},{j}], n = {n}"
                    );
                }
                for d in 0..2 {
                    assert!(
                        (ne.b[i * 2 + d] - b[(i, d)]).abs() < 1e-13,
                        "B[{i},{d}], n = {n}"
                    );
                }
            }
        }
    }
}
