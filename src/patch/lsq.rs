//! Allocation-light kernels for the per-patch height fit: tensor basis rows, weighted normal
//! equations with an in-place Cholesky, a cheap `kappa_2` estimate, and point evaluation of the
//! height and its derivatives. These run once per patch (or per point), so they avoid the
//! general-purpose (rayon, validated) paths of the B-spline layer.

use crate::bspline::bernstein::{bernstein, bernstein_ders2, is_unit_bezier};
use crate::bspline::{
    basis_derivatives_at, basis_values_at, KnotVector, TensorSurface, MAX_DEGREE,
};
use crate::linalg::cholesky::{dot, factor, solve};

const W: usize = MAX_DEGREE + 1;

/// Compact tensor-product rows: `(first column, values)` per point for a knot vector shared by u
/// and v; entry `a * (p + 1) + b` belongs to column `first + a * n + b`.
pub struct Rows {
    pub p: usize,
    pub n: usize,
    pub first: Vec<usize>,
    pub vals: Vec<f64>,
    /// The `p + 1` non-zero univariate values in u and in v of every row (`vals` is their
    /// tensor product).
    pub bu: Vec<f64>,
    pub bv: Vec<f64>,
}

impl Rows {
    pub fn new(kv: &KnotVector, uv: impl Iterator<Item = [f64; 2]>) -> Rows {
        let p = kv.degree();
        let n = kv.n_coef();
        let w = p + 1;
        let cap = uv.size_hint().0;
        let mut first = Vec::with_capacity(cap);
        let mut vals = Vec::with_capacity(cap * w * w);
        let (mut us, mut vs) = (Vec::with_capacity(cap * w), Vec::with_capacity(cap * w));
        let (mut bu, mut bv) = ([0.0; W], [0.0; W]);
        let bezier = is_unit_bezier(kv);
        for [u, v] in uv {
            let (su, sv) = if bezier {
                bernstein(p, u, &mut bu);
                bernstein(p, v, &mut bv);
                (p, p)
            } else {
                let (su, sv) = (kv.find_span(u), kv.find_span(v));
                basis_values_at(kv, su, u, &mut bu);
                basis_values_at(kv, sv, v, &mut bv);
                (su, sv)
            };
            first.push((su - p) * n + (sv - p));
            us.extend_from_slice(&bu[..w]);
            vs.extend_from_slice(&bv[..w]);
            for a in 0..w {
                for b in 0..w {
                    vals.push(bu[a] * bv[b]);
                }
            }
        }
        Rows {
            p,
            n,
            first,
            vals,
            bu: us,
            bv: vs,
        }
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

/// Run a kernel built for AVX2 where the CPU has it (wider vectors, same operations in the same
/// order, so bit-identical results), the baseline build elsewhere.
macro_rules! simd {
    ($f:ident $(::<$c:literal>)? ($($a:expr),*)) => {
        crate::simd::dispatch!(avx2: avx2::$f$(::<$c>)?($($a),*),
            else generic::$f$(::<$c>)?($($a),*))
    };
}

/// The kernels, compiled once for the baseline target and once with AVX2 enabled.
macro_rules! kernels {
    ($($attr:meta)?; $($unsafe_:ident)?) => {
        /// `G = A^T A` (upper triangle) and `rhs = A^T W^1/2 z` for dense rows `vals` (`m` rows of
        /// `nnz` entries), `A = W^1/2 B`: the columns of `A` are gathered as contiguous rows.
        $(#[$attr])?
        pub(super) $($unsafe_)? fn gram_dense(
            vals: &[f64],
            m: usize,
            nnz: usize,
            z: &[f64],
            w: &[f64],
            g: &mut [f64],
            rhs: &mut [f64],
        ) {
            let mut at = vec![0.0f64; nnz * m + m];
            let (at, wz) = at.split_at_mut(nnz * m);
            for r in 0..m {
                let s = w[r].sqrt();
                wz[r] = s * z[r];
                for (e, &ve) in vals[r * nnz..(r + 1) * nnz].iter().enumerate() {
                    at[e * m + r] = s * ve;
                }
            }
            for i in 0..nnz {
                let ai = &at[i * m..(i + 1) * m];
                rhs[i] = super::dot(ai, wz);
                for j in i..nnz {
                    g[i * nnz + j] = super::dot(ai, &at[j * m..(j + 1) * m]);
                }
            }
        }

        /// `G = A^T A` (upper triangle) and `rhs = A^T W^1/2 z` for tensor rows `bu ⊗ bv` of
        /// width `w` (one Bézier element), using the Kronecker symmetry of
        /// `G[(a,b),(c,d)] = sum_r w_r U_a U_c V_b V_d`: only the `P = w(w+1)/2` pairs `a <= c` and
        /// `b <= d` are summed, as the `P x P` product `H = (W U⊗U)^T (V⊗V)` (`PP >= P` padded).
        $(#[$attr])?
        #[allow(clippy::too_many_arguments)]
        pub(super) $($unsafe_)? fn gram_kron<const PP: usize>(
            bu: &[f64],
            bv: &[f64],
            m: usize,
            w: usize,
            z: &[f64],
            wt: &[f64],
            g: &mut [f64],
            rhs: &mut [f64],
        ) {
            let np = w * (w + 1) / 2;
            let mut pair = [[0usize; super::W]; super::W];
            let mut k = 0;
            for a in 0..w {
                for c in a..w {
                    pair[a][c] = k;
                    pair[c][a] = k;
                    k += 1;
                }
            }
            // Column (a, c) of W U⊗U, contiguous over rows; row r of V⊗V, padded with zeros.
            let (mut pu, mut qv) = (vec![0.0f64; np * m], vec![[0.0f64; PP]; m]);
            for r in 0..m {
                let (u, v) = (&bu[r * w..(r + 1) * w], &bv[r * w..(r + 1) * w]);
                let wr = wt[r];
                let mut k = 0;
                for a in 0..w {
                    for c in a..w {
                        pu[k * m + r] = wr * u[a] * u[c];
                        qv[r][k] = v[a] * v[c];
                        k += 1;
                    }
                }
                let wz = wr * z[r];
                for a in 0..w {
                    let s = wz * u[a];
                    for b in 0..w {
                        rhs[a * w + b] += s * v[b];
                    }
                }
            }
            let mut h = [[0.0f64; PP]; PP]; // PP >= np
            for (k, hk) in h[..np].iter_mut().enumerate() {
                let mut acc = [0.0f64; PP];
                for (s, q) in pu[k * m..(k + 1) * m].iter().zip(&qv) {
                    for l in 0..PP {
                        acc[l] += s * q[l];
                    }
                }
                *hk = acc;
            }
            let nc = w * w;
            for i in 0..nc {
                let (a, b) = (i / w, i % w);
                for j in i..nc {
                    let (c, d) = (j / w, j % w);
                    g[i * nc + j] = h[pair[a][c]][pair[b][d]];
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

/// Weighted least squares `min sum w_r (B_r c - z_r)^2`: coefficients, `kappa_2(W^1/2 B)`
/// (power and inverse iteration, a few steps: an estimate) and the RMS residual. `None` when the
/// normal equations are not positive definite.
pub fn weighted_lsq(rows: &Rows, z: &[f64], w: &[f64]) -> Option<(Vec<f64>, f64, f64)> {
    let nc = rows.n * rows.n;
    let wdt = rows.p + 1;
    let nnz = wdt * wdt;
    let mut g = vec![0.0f64; nc * nc + 3 * nc];
    let mut rhs = vec![0.0f64; nc];
    let single = rows.n == wdt; // one Bézier element: every row is dense and columns are 0..nc
    if single {
        let m = rows.len();
        let (bu, bv) = (&rows.bu[..], &rows.bv[..]);
        let (g, rhs) = (&mut g[..], &mut rhs[..]);
        match wdt {
            1 | 2 => simd!(gram_kron::<4>(bu, bv, m, wdt, z, w, g, rhs)),
            3 => simd!(gram_kron::<8>(bu, bv, m, wdt, z, w, g, rhs)),
            4 => simd!(gram_kron::<12>(bu, bv, m, wdt, z, w, g, rhs)),
            5 => simd!(gram_kron::<16>(bu, bv, m, wdt, z, w, g, rhs)),
            6 => simd!(gram_kron::<24>(bu, bv, m, wdt, z, w, g, rhs)),
            _ => simd!(gram_dense(&rows.vals, m, nnz, z, w, g, rhs)),
        }
    } else {
        for r in 0..rows.len() {
            let v = &rows.vals[r * nnz..(r + 1) * nnz];
            let wr = w[r];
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
    solve(&g[..nc * nc], nc, &mut c);
    if !c.iter().all(|x| x.is_finite()) {
        return None;
    }
    // One step of refinement with the residual of the least-squares problem itself (corrected
    // semi-normal equations): the normal equations square kappa, and on ill-conditioned patches
    // rounding then showed in H (figures: BENCHMARKS.md, "Rust core comments"); the correction
    // brings the solution to what the residual of B c (not of G c) allows.
    let mut delta = vec![0.0; nc];
    let w1 = rows.p + 1;
    for r in 0..rows.len() {
        let res = w[r] * (z[r] - rows.apply(r, &c));
        let v = &rows.vals[r * nnz..(r + 1) * nnz];
        for a in 0..w1 {
            let base = rows.first[r] + a * rows.n;
            for (d, &b) in delta[base..base + w1]
                .iter_mut()
                .zip(&v[a * w1..(a + 1) * w1])
            {
                *d += b * res;
            }
        }
    }
    solve(&g[..nc * nc], nc, &mut delta);
    if delta.iter().all(|x| x.is_finite()) {
        for (ci, di) in c.iter_mut().zip(&delta) {
            *ci += di;
        }
    }
    // kappa(G): lambda_max by power iteration with G x = L (L^T x), lambda_min by inverse
    // iteration with the factor; kappa_2(W^1/2 B) = sqrt(kappa(G)).
    let (g, work) = g.split_at_mut(nc * nc);
    let (scratch, work) = work.split_at_mut(nc);
    let (x, y) = work.split_at_mut(nc);
    let mut matvec = |x: &[f64], y: &mut [f64]| {
        // t = L^T x by rows of L, then y = L t.
        let t = &mut scratch[..];
        t.fill(0.0);
        for i in 0..nc {
            let xi = x[i];
            for (tk, lik) in t[..=i].iter_mut().zip(&g[i * nc..i * nc + i + 1]) {
                *tk += lik * xi;
            }
        }
        for i in 0..nc {
            y[i] = dot(&g[i * nc..i * nc + i + 1], &t[..i + 1]);
        }
    };
    let norm = |x: &[f64]| x.iter().map(|a| a * a).sum::<f64>().sqrt();
    for (i, xi) in x.iter_mut().enumerate() {
        *xi = 1.0 + 0.1 * i as f64;
    }
    let mut lmax = 0.0;
    for _ in 0..3 {
        matvec(x, y);
        lmax = norm(y) / norm(x);
        let s = norm(y);
        for (a, b) in x.iter_mut().zip(y.iter()) {
            *a = b / s;
        }
    }
    for (i, xi) in x.iter_mut().enumerate() {
        *xi = if i % 2 == 0 { 1.0 } else { -0.7 };
    }
    let mut lmin_inv = 0.0;
    for _ in 0..2 {
        let n0 = norm(x);
        solve(g, nc, x);
        let n1 = norm(x);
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
    if is_unit_bezier(&s.tu) {
        bernstein_ders2(p, u, &mut bu);
    } else {
        basis_derivatives_at(&s.tu, su, u, 2, &mut bu);
    }
    if is_unit_bezier(&s.tv) {
        bernstein_ders2(q, v, &mut bv);
    } else {
        basis_derivatives_at(&s.tv, sv, v, 2, &mut bv);
    }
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
        }
    }

    #[test]
    fn avx2_gram_kernels_give_the_generic_bits() {
        if !crate::simd::cpu_has_avx2_fma() {
            return;
        }
        let f = |i: usize| ((i as f64 * 12.9898).sin() * 43758.5453).fract();
        for (m, wdt) in [(9usize, 2usize), (31, 3), (40, 4), (57, 5), (70, 6)] {
            let nnz = wdt * wdt;
            let bu: Vec<f64> = (0..wdt * m).map(f).collect();
            let bv: Vec<f64> = (0..wdt * m).map(|i| f(i + 100_003)).collect();
            let vals: Vec<f64> = (0..m)
                .flat_map(|r| {
                    let (bu, bv) = (&bu[r * wdt..(r + 1) * wdt], &bv[r * wdt..(r + 1) * wdt]);
                    (0..nnz).map(move |e| bu[e / wdt] * bv[e % wdt])
                })
                .collect();
            let z: Vec<f64> = (0..m).map(|i| f(i + 11)).collect();
            let w: Vec<f64> = (0..m).map(|i| f(i + 17).abs() + 0.1).collect();
            let run = |fast: bool, kron: bool| {
                let (mut g, mut rhs) = (vec![0.0; nnz * nnz + 3 * nnz], vec![0.0; nnz]);
                // SAFETY: AVX2 is available (checked above).
                match (fast, kron, wdt) {
                    (true, false, _) => unsafe {
                        avx2::gram_dense(&vals, m, nnz, &z, &w, &mut g, &mut rhs)
                    },
                    (false, false, _) => {
                        generic::gram_dense(&vals, m, nnz, &z, &w, &mut g, &mut rhs)
                    }
                    (true, true, 2) => unsafe {
                        avx2::gram_kron::<4>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    },
                    (false, true, 2) => {
                        generic::gram_kron::<4>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    }
                    (true, true, 3) => unsafe {
                        avx2::gram_kron::<8>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    },
                    (false, true, 3) => {
                        generic::gram_kron::<8>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    }
                    (true, true, 4) => unsafe {
                        avx2::gram_kron::<12>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    },
                    (false, true, 4) => {
                        generic::gram_kron::<12>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    }
                    (true, true, 5) => unsafe {
                        avx2::gram_kron::<16>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    },
                    (false, true, 5) => {
                        generic::gram_kron::<16>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    }
                    (true, true, _) => unsafe {
                        avx2::gram_kron::<24>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    },
                    (false, true, _) => {
                        generic::gram_kron::<24>(&bu, &bv, m, wdt, &z, &w, &mut g, &mut rhs)
                    }
                }
                (g, rhs)
            };
            for kron in [false, true] {
                let (a, b) = (run(true, kron), run(false, kron));
                assert!(
                    a.1.iter().any(|&x| x != 0.0),
                    "m={m} wdt={wdt}: empty system"
                );
                assert_eq!(a, b, "m={m} wdt={wdt} kron={kron}");
            }
        }
    }

    #[test]
    fn bernstein_matches_cox_de_boor() {
        for p in 1..=MAX_DEGREE {
            let kv = KnotVector::open_uniform(p + 1, p, 0.0, 1.0).unwrap();
            assert!(is_unit_bezier(&kv));
            for k in 0..=20 {
                let x = k as f64 / 20.0;
                let (mut a, mut b) = ([0.0; W], [0.0; W]);
                basis_values_at(&kv, kv.find_span(x), x, &mut a);
                bernstein(p, x, &mut b);
                for i in 0..=p {
                    assert!((a[i] - b[i]).abs() < 1e-13, "p={p} x={x} i={i}");
                }
            }
        }
        assert!(!is_unit_bezier(
            &KnotVector::open_uniform(6, 3, 0.0, 1.0).unwrap()
        ));
        for p in 0..=MAX_DEGREE {
            let kv = KnotVector::open_uniform(p + 1, p, 0.0, 1.0).unwrap();
            for k in 0..=20 {
                let x = k as f64 / 20.0;
                let (mut a, mut b) = ([0.0; 3 * W], [0.0; 3 * W]);
                basis_derivatives_at(&kv, kv.find_span(x), x, 2, &mut a);
                bernstein_ders2(p, x, &mut b);
                for i in 0..3 * (p + 1) {
                    assert!(
                        (a[i] - b[i]).abs() < 1e-10 * (1.0 + a[i].abs()),
                        "p={p} x={x} i={i}"
                    );
                }
            }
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
