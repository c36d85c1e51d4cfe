//! The cached least-squares restoration of a single-element patch (eq. least_squares_min, direct
//! solver). With `r = x - M c` (the interpolation error of eq. interpolation_error, measured on
//! the way) the restored net is `c + (M^T W M + eps I)^{-1} M^T W r`, exactly the solution of the
//! ridge-regularised normal equations `(M^T W M + eps I) c' = M^T W x + eps c` that take the moved
//! net as the ridge's prior. The design is kept as its 1-D factors and the inverse as a dense
//! matrix, so that a stage streams about `(p+q+2) m + n^2` values per patch through the kernels
//! of [`crate::linalg::small_dense`].

use super::Patch;
use crate::bspline::basis_values_at;
use crate::geometry::Vec3;
use crate::linalg::small_dense::{
    max_norm3, padded, sub_mul3, sub_tensor_apply, tensor_transpose_apply,
};
use crate::simd::{start_of, Starts};

#[derive(Debug, Clone)]
pub struct Projector {
    /// Members, and members padded to whole blocks of four.
    m: usize,
    rows: usize,
    /// Control points, and control points padded.
    n: usize,
    cols: usize,
    /// Basis factors of the members, column-major: `bu[a * rows + i] = U_a(u_i)`.
    bu: Vec<f64>,
    bv: Vec<f64>,
    /// Fit weights, zero on the padding.
    weights: Vec<f64>,
    /// `(M^T W M + eps I)^{-1}`, symmetric, columns padded to `cols`.
    inverse: Vec<f64>,
}

/// Interpolation errors of one restoration: before, and after when the net was refined.
pub struct Restoration {
    pub before: f64,
    pub after: Option<f64>,
}

impl Projector {
    /// `None` unless the patch is one Bézier element per direction with a factored system.
    pub fn new(p: &Patch) -> Option<Self> {
        let (l, _) = p.factor.as_ref()?;
        let (tu, tv) = (&p.surface.tu, &p.surface.tv);
        let (wu, wv) = (tu.degree() + 1, tv.degree() + 1);
        if tu.n_coef() != wu || tv.n_coef() != wv {
            return None;
        }
        let (m, n) = (p.members.len(), p.normal.n);
        let (rows, cols) = (padded(m), padded(n));
        let (mut bu, mut bv) = (vec![0.0; wu * rows], vec![0.0; wv * rows]);
        let mut scratch = vec![0.0; wu.max(wv)];
        for (i, &[u, v]) in p.uv.iter().enumerate() {
            basis_values_at(tu, tu.find_span(u), u, &mut scratch[..wu]);
            for (a, &x) in scratch[..wu].iter().enumerate() {
                bu[a * rows + i] = x;
            }
            basis_values_at(tv, tv.find_span(v), v, &mut scratch[..wv]);
            for (b, &x) in scratch[..wv].iter().enumerate() {
                bv[b * rows + i] = x;
            }
        }
        let mut weights = p.weights.clone();
        weights.resize(rows, 0.0);
        let mut inverse = vec![0.0; n * cols];
        let mut e = vec![0.0; n];
        for j in 0..n {
            e.fill(0.0);
            e[j] = 1.0;
            crate::linalg::cholesky::solve(l, n, &mut e);
            inverse[j * cols..j * cols + n].copy_from_slice(&e);
        }
        Some(Projector {
            m,
            rows,
            n,
            cols,
            bu,
            bv,
            weights,
            inverse,
        })
    }

    /// Where the arrays that [`Projector::restore`] reads begin.
    pub fn starts(&self) -> Starts<4> {
        [
            start_of(&self.bu),
            start_of(&self.bv),
            start_of(&self.weights),
            start_of(&self.inverse),
        ]
    }

    /// Measure the interpolation error of `net` against the members' `points`; above `threshold`
    /// move the net to its least-squares fit and measure again. With `nearest`, also find the
    /// nearest member of each core point on the way (section 3.6's density measure, see
    /// [`super::knn::nearest_among`]). `scratch` is reused storage.
    pub fn restore(
        &self,
        net: &mut [f64],
        points: &[Vec3],
        members: &[u32],
        threshold: f64,
        nearest: Option<&mut [(f64, u32)]>,
        scratch: &mut Vec<f64>,
    ) -> Restoration {
        let (rows, cols, n) = (self.rows, self.cols, self.n);
        let (bu, bv) = (&self.bu[..], &self.bv[..]);
        scratch.clear();
        scratch.resize(3 * rows + 6 * cols + 3 * n, 0.0);
        let (r, rest) = scratch.split_at_mut(3 * rows);
        let (delta, rest) = rest.split_at_mut(3 * cols);
        let (rhs_soa, rhs) = rest.split_at_mut(3 * cols);
        let [r0, r1, r2] = split3(r);
        for (i, &m) in members.iter().enumerate() {
            let x = points[m as usize];
            (r0[i], r1[i], r2[i]) = (x[0], x[1], x[2]);
        }
        if let Some(out) = nearest {
            super::knn::nearest_among(members, |b| [r0[b], r1[b], r2[b]], out);
        }
        sub_tensor_apply(bu, bv, rows, net, [&mut *r0, &mut *r1, &mut *r2]);
        let before = max_norm3([r0, r1, r2], self.m);
        if before <= threshold {
            return Restoration {
                before,
                after: None,
            };
        }
        tensor_transpose_apply(bu, bv, rows, &self.weights, [r0, r1, r2], rhs);
        let [d0, d1, d2] = split3(delta);
        let [b0, b1, b2] = split3(rhs_soa);
        for (k, b) in rhs.chunks_exact(3).enumerate() {
            (b0[k], b1[k], b2[k]) = (b[0], b[1], b[2]);
        }
        // delta = -(0 - A^-1 rhs)
        let b = [&b0[..n], &b1[..n], &b2[..n]];
        sub_mul3(&self.inverse, cols, b, [&mut *d0, &mut *d1, &mut *d2]);
        for (k, (p, q)) in net
            .chunks_exact_mut(3)
            .zip(rhs.chunks_exact_mut(3))
            .enumerate()
        {
            let dk = [-d0[k], -d1[k], -d2[k]];
            for (x, dx) in p.iter_mut().zip(dk) {
                *x += dx;
            }
            q.copy_from_slice(&dk);
        }
        sub_tensor_apply(bu, bv, rows, rhs, [&mut *r0, &mut *r1, &mut *r2]);
        Restoration {
            before,
            after: Some(max_norm3([r0, r1, r2], self.m)),
        }
    }
}

/// Three equal consecutive parts of a buffer.
fn split3(buf: &mut [f64]) -> [&mut [f64]; 3] {
    let k = buf.len() / 3;
    let (a, rest) = buf.split_at_mut(k);
    let (b, c) = rest.split_at_mut(k);
    [a, b, c]
}
