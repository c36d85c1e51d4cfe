//! Allocation-light kernels for the per-patch height fit: tensor basis rows, weighted normal
//! equations with an in-place Cholesky, a cheap `kappa_2` estimate, and point evaluation of the
//! height and its derivatives. These run once per patch (or per point), so they avoid the
//! general-purpose (rayon, validated) paths of the B-spline layer.

use crate::bspline::{
    basis_derivatives_at, basis_values_at, KnotVector, TensorSurface, MAX_DEGREE,
};

const W: usize = MAX_DEGREE + 1;

/// Compact tensor-product rows: `(first column, values)` per point for a knot vector shared by u
/// and v; entry `a * (p + 1) + b` belongs to column `first + a * n + b`.
pub struct Rows {
    pub p: usize,
    pub n: usize,
    pub first: Vec<usize>,
    pub vals: Vec<f64>,
}

impl Rows {
    pub fn new(kv: &KnotVector, uv: impl Iterator<Item = [f64; 2]>) -> Rows {
        let p = kv.degree();
        let n = kv.n_coef();
        let w = p + 1;
        let mut first = Vec::new();
        let mut vals = Vec::new();
        let (mut bu, mut bv) = ([0.0; W], [0.0; W]);
        for [u, v] in uv {
            let (su, sv) = (kv.find_span(u), kv.find_span(v));
            basis_values_at(kv, su, u, &mut bu);
            basis_values_at(kv, sv, v, &mut bv);
            first.push((su - p) * n + (sv - p));
            for a in 0..w {
                for b in 0..w {
                    vals.push(bu[a] * bv[b]);
                }
            }
        }
        Rows { p, n, first, vals }
    }

    pub fn len(&self) -> usize {
        self.first.len()
    }

    pub fn is_empty(&self) -> bool {
        self.first.is_empty()
    }

    #[inline]
    fn col(&self, r: usize, e: usize) -> usize {
        let w = self.p + 1;
        self.first[r] + (e / w) * self.n + e % w
    }

    /// `B c` at row `r`.
    pub fn apply(&self, r: usize, c: &[f64]) -> f64 {
        let w = self.p + 1;
        let nnz = w * w;
        let v = &self.vals[r * nnz..(r + 1) * nnz];
        let mut s = 0.0;
        for a in 0..w {
            let base = self.first[r] + a * self.n;
            s += dot(&v[a * w..(a + 1) * w], &c[base..base + w]);
        }
        s
    }
}

/// Dot product with four accumulators (vectorises; bounds checks hoisted).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let chunks = n / 4;
    for k in 0..chunks {
        for l in 0..4 {
            acc[l] += a[4 * k + l] * b[4 * k + l];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for k in 4 * chunks..n {
        s += a[k] * b[k];
    }
    s
}

/// In-place Cholesky `G = L L^T` of a row-major SPD matrix whose upper triangle is filled; the
/// lower triangle receives `L`. `false` when a pivot is not above `tol`.
pub(crate) fn factor(g: &mut [f64], nc: usize, tol: f64) -> bool {
    // Mirror the upper triangle into the lower one, then factor row by row.
    for i in 0..nc {
        for j in 0..i {
            g[i * nc + j] = g[j * nc + i];
        }
    }
    for i in 0..nc {
        for j in 0..=i {
            let (ri, rj) = (i * nc, j * nc);
            let s = g[ri + j] - dot(&g[ri..ri + j], &g[rj..rj + j]);
            if i == j {
                if !(s > tol) {
                    return false;
                }
                g[ri + i] = s.sqrt();
            } else {
                g[ri + j] = s / g[rj + j];
            }
        }
    }
    true
}

/// Solve `L L^T x = b` in place.
pub(crate) fn solve(l: &[f64], nc: usize, x: &mut [f64]) {
    for i in 0..nc {
        let s = x[i] - dot(&l[i * nc..i * nc + i], &x[..i]);
        x[i] = s / l[i * nc + i];
    }
    for i in (0..nc).rev() {
        let mut s = x[i];
        for k in i + 1..nc {
            s -= l[k * nc + i] * x[k];
        }
        x[i] = s / l[i * nc + i];
    }
}

/// Weighted least squares `min sum w_r (B_r c - z_r)^2`: coefficients, `kappa_2(W^1/2 B)`
/// (power and inverse iteration, a few steps: an estimate) and the RMS residual. `None` when the
/// normal equations are not positive definite.
pub fn weighted_lsq(rows: &Rows, z: &[f64], w: &[f64]) -> Option<(Vec<f64>, f64, f64)> {
    let nc = rows.n * rows.n;
    let wdt = rows.p + 1;
    let nnz = wdt * wdt;
    let mut g = vec![0.0f64; nc * nc];
    let mut rhs = vec![0.0f64; nc];
    let single = rows.n == wdt; // one Bézier element: every row is dense and columns are 0..nc
    for r in 0..rows.len() {
        let v = &rows.vals[r * nnz..(r + 1) * nnz];
        let wr = w[r];
        if single {
            for e1 in 0..nnz {
                let wv = wr * v[e1];
                rhs[e1] += wv * z[r];
                let row = &mut g[e1 * nc + e1..(e1 + 1) * nc];
                for (gij, &vj) in row.iter_mut().zip(&v[e1..]) {
                    *gij += wv * vj;
                }
            }
        } else {
            for e1 in 0..nnz {
                let c1 = rows.col(r, e1);
                let wv = wr * v[e1];
                rhs[c1] += wv * z[r];
                for e2 in 0..nnz {
                    let c2 = rows.col(r, e2);
                    if c2 >= c1 {
                        g[c1 * nc + c2] += wv * v[e2];
                    }
                }
            }
        }
    }
    let diag_max = (0..nc).map(|i| g[i * nc + i]).fold(0.0, f64::max);
    if !(diag_max > 0.0) || !diag_max.is_finite() {
        return None;
    }
    if !factor(&mut g, nc, 1e-14 * diag_max) {
        return None;
    }
    let mut c = rhs;
    solve(&g, nc, &mut c);
    if !c.iter().all(|x| x.is_finite()) {
        return None;
    }
    // kappa(G): lambda_max by power iteration with G x = L (L^T x), lambda_min by inverse
    // iteration with the factor; kappa_2(W^1/2 B) = sqrt(kappa(G)).
    let mut scratch = vec![0.0f64; nc];
    let mut matvec = |x: &[f64], y: &mut [f64]| {
        let t = &mut scratch[..];
        for (k, tk) in t.iter_mut().enumerate() {
            *tk = (k..nc).map(|i| g[i * nc + k] * x[i]).sum();
        }
        for i in 0..nc {
            y[i] = dot(&g[i * nc..i * nc + i + 1], &t[..i + 1]);
        }
    };
    let norm = |x: &[f64]| x.iter().map(|a| a * a).sum::<f64>().sqrt();
    let mut x: Vec<f64> = (0..nc).map(|i| 1.0 + 0.1 * i as f64).collect();
    let mut y = vec![0.0; nc];
    let mut lmax = 0.0;
    for _ in 0..3 {
        matvec(&x, &mut y);
        lmax = norm(&y) / norm(&x);
        let s = norm(&y);
        for (a, b) in x.iter_mut().zip(&y) {
            *a = b / s;
        }
    }
    let mut x: Vec<f64> = (0..nc)
        .map(|i| if i % 2 == 0 { 1.0 } else { -0.7 })
        .collect();
    let mut lmin_inv = 0.0;
    for _ in 0..2 {
        let n0 = norm(&x);
        solve(&g, nc, &mut x);
        let n1 = norm(&x);
        lmin_inv = n1 / n0;
        for a in x.iter_mut() {
            *a /= n1;
        }
    }
    let kappa = (lmax * lmin_inv).sqrt();
    let res = (0..rows.len())
        .map(|r| (rows.apply(r, &c) - z[r]).powi(2))
        .sum::<f64>()
        / rows.len() as f64;
    Some((c, kappa, res.sqrt()))
}

/// `[z, z_u, z_v, z_uu, z_uv, z_vv]` of a scalar tensor surface at one `(u, v)` in `[0, 1]^2`.
pub fn height_at(s: &TensorSurface, u: f64, v: f64) -> [f64; 6] {
    let (p, q) = (s.tu.degree(), s.tv.degree());
    let (wu, wv) = (p + 1, q + 1);
    let (su, sv) = (s.tu.find_span(u), s.tv.find_span(v));
    let mut bu = [0.0; 3 * W];
    let mut bv = [0.0; 3 * W];
    basis_derivatives_at(&s.tu, su, u, 2, &mut bu);
    basis_derivatives_at(&s.tv, sv, v, 2, &mut bv);
    let nv = s.tv.n_coef();
    let terms = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)];
    let mut out = [0.0; 6];
    for i in 0..wu {
        let row = &s.c[(su - p + i) * nv + (sv - q)..];
        for j in 0..wv {
            let cij = row[j];
            for (t, &(a, b)) in terms.iter().enumerate() {
                out[t] += bu[a * wu + i] * bv[b * wv + j] * cij;
            }
        }
    }
    out
}

/// The height value only.
pub fn value_at(s: &TensorSurface, u: f64, v: f64) -> f64 {
    let (p, q) = (s.tu.degree(), s.tv.degree());
    let (su, sv) = (s.tu.find_span(u), s.tv.find_span(v));
    let (mut bu, mut bv) = ([0.0; W], [0.0; W]);
    basis_values_at(&s.tu, su, u, &mut bu);
    basis_values_at(&s.tv, sv, v, &mut bv);
    let nv = s.tv.n_coef();
    let mut z = 0.0;
    for i in 0..=p {
        for j in 0..=q {
            z += bu[i] * bv[j] * s.c[(su - p + i) * nv + (sv - q + j)];
        }
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_general_surface_evaluation() {
        let kv = KnotVector::open_uniform(6, 3, 0.0, 1.0).unwrap();
        let c: Vec<f64> = (0..36).map(|i| ((i * 7) % 5) as f64 * 0.2 - 0.3).collect();
        let s = TensorSurface::new(kv.clone(), kv, c, 1).unwrap();
        for k in 0..20 {
            let (u, v) = ((k as f64 * 0.618).fract(), (k as f64 * 0.377).fract());
            let want = s.derivatives(&[u], &[v], 2).unwrap();
            let got = height_at(&s, u, v);
            for t in 0..6 {
                assert!((want[t] - got[t]).abs() < 1e-12);
            }
            assert!((value_at(&s, u, v) - want[0]).abs() < 1e-12);
        }
    }

    #[test]
    fn least_squares_reproduces_the_spline_space() {
        let kv = KnotVector::open_uniform(6, 3, 0.0, 1.0).unwrap();
        let uv: Vec<[f64; 2]> = (0..80)
            .map(|k| [(k as f64 * 0.618).fract(), (k as f64 * 0.377).fract()])
            .collect();
        let rows = Rows::new(&kv, uv.iter().copied());
        let z: Vec<f64> = uv
            .iter()
            .map(|p| p[0].powi(3) - p[0] * p[1] + 2.0)
            .collect();
        let w: Vec<f64> = (0..80).map(|k| 0.5 + (k % 3) as f64).collect();
        let (_, kappa, res) = weighted_lsq(&rows, &z, &w).unwrap();
        assert!(res < 1e-12 && kappa > 1.0 && kappa.is_finite());
    }
}
