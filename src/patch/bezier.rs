//! Fast path of the weighted least-squares height fit (section 3.3) for one Bézier element, the
//! default `n_ctrl = degree + 1`: sizes fixed at compile time, buffers reused per thread, no
//! allocation. The algorithm is that of [`super::lsq::weighted_lsq`] — normal equations by
//! Cholesky, one corrected-semi-normal-equations refinement step, `kappa_2` from three power
//! steps and two inverse-iteration steps — with a cheaper schedule:
//! - the two pairs of independent triangular solves (fit with the first inverse-iteration step,
//!   refinement with the second) share one pass each;
//! - a row `B_r c` is one dot product over the `W^2` tensor entries;
//! - the power steps multiply by a copy of `G` instead of `L (L^T x)`;
//! - pivots are inverted once (multiplications instead of divisions).
//!
//! The results therefore agree with `weighted_lsq` up to rounding (checked in the tests: the
//! same estimator, the same solution to ~1e-13 relative on well-conditioned patches).

use std::cell::RefCell;

use super::frame::ParamMap;
use crate::bspline::bernstein::{bernstein, bernstein_ders2};
use crate::linalg::cholesky::dot;

/// Reused per-thread row buffers: the Bernstein values of every row in u and v, the tensor rows
/// and the two factors of the Kronecker Gram product.
#[derive(Default)]
struct Buffers {
    bu: Vec<f64>,
    bv: Vec<f64>,
    vals: Vec<f64>,
    pu: Vec<f64>,
    qv: Vec<f64>,
}

thread_local! {
    static BUFFERS: RefCell<Buffers> = RefCell::new(Buffers::default());
}

/// Whether [`weighted_lsq_bezier`] handles degree `p` (the degrees the Python API accepts).
pub fn supported(p: usize) -> bool {
    (1..=5).contains(&p)
}

/// Weighted least squares of the height `z` over the local points `xy` mapped by `map`, for the
/// single Bézier element of degree `p` on `[0, 1]^2` (see [`supported`]): coefficients,
/// `kappa_2` estimate and RMS residual exactly as [`super::lsq::weighted_lsq`] returns them.
pub fn weighted_lsq_bezier(
    p: usize,
    map: &ParamMap,
    xy: &[[f64; 2]],
    z: &[f64],
    w: &[f64],
) -> Option<(Vec<f64>, f64, f64)> {
    BUFFERS.with(|b| {
        let mut b = b.borrow_mut();
        match p {
            1 => run::<2, 4, 4>(&mut b, map, xy, z, w),
            2 => run::<3, 9, 8>(&mut b, map, xy, z, w),
            3 => run::<4, 16, 12>(&mut b, map, xy, z, w),
            4 => run::<5, 25, 16>(&mut b, map, xy, z, w),
            5 => run::<6, 36, 24>(&mut b, map, xy, z, w),
            _ => panic!("weighted_lsq_bezier: unsupported degree {p}"),
        }
    })
}

/// `[z, z_u, z_v, z_uu, z_uv, z_vv]` of the single Bézier element of degree `p` (see
/// [`supported`]) with coefficients `c` at `(u, v)`: the same operations as
/// [`super::lsq::height_at`] without the span search.
pub fn height_at_bezier(p: usize, c: &[f64], u: f64, v: f64) -> [f64; 6] {
    match p {
        1 => height::<2, 6>(c, u, v),
        2 => height::<3, 9>(c, u, v),
        3 => height::<4, 12>(c, u, v),
        4 => height::<5, 15>(c, u, v),
        5 => height::<6, 18>(c, u, v),
        _ => panic!("height_at_bezier: unsupported degree {p}"),
    }
}

/// The height alone of [`height_at_bezier`] (the same bits as its first entry: the same
/// Bernstein values, products and order), for the residuals of a whole patch.
pub fn value_at_bezier(p: usize, c: &[f64], u: f64, v: f64) -> f64 {
    match p {
        1 => value::<2>(c, u, v),
        2 => value::<3>(c, u, v),
        3 => value::<4>(c, u, v),
        4 => value::<5>(c, u, v),
        5 => value::<6>(c, u, v),
        _ => panic!("value_at_bezier: unsupported degree {p}"),
    }
}

#[inline(always)]
fn value<const W: usize>(c: &[f64], u: f64, v: f64) -> f64 {
    let (mut bu, mut bv) = ([0.0; W], [0.0; W]);
    bernstein(W - 1, u, &mut bu);
    bernstein(W - 1, v, &mut bv);
    let mut out = 0.0;
    for i in 0..W {
        let row = &c[i * W..(i + 1) * W];
        for j in 0..W {
            out += bu[i] * bv[j] * row[j];
        }
    }
    out
}

#[inline(always)]
fn height<const W: usize, const W3: usize>(c: &[f64], u: f64, v: f64) -> [f64; 6] {
    let (mut bu, mut bv) = ([0.0; W3], [0.0; W3]);
    bernstein_ders2(W - 1, u, &mut bu);
    bernstein_ders2(W - 1, v, &mut bv);
    let terms = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)];
    let mut out = [0.0; 6];
    for i in 0..W {
        let row = &c[i * W..(i + 1) * W];
        for j in 0..W {
            let cij = row[j];
            for (t, &(a, b)) in terms.iter().enumerate() {
                out[t] += bu[a * W + i] * bv[b * W + j] * cij;
            }
        }
    }
    out
}

fn run<const W: usize, const NC: usize, const PP: usize>(
    b: &mut Buffers,
    map: &ParamMap,
    xy: &[[f64; 2]],
    z: &[f64],
    w: &[f64],
) -> Option<(Vec<f64>, f64, f64)> {
    let m = xy.len();
    let np = W * (W + 1) / 2;
    // Basis rows (as `Rows::new` builds them for a unit Bézier element).
    b.bu.resize(W * m, 0.0);
    b.bv.resize(W * m, 0.0);
    b.vals.resize(NC * m, 0.0);
    for (r, q) in xy.iter().enumerate() {
        let [u, v] = map.apply(q);
        let (tu, tv) = (&mut b.bu[r * W..(r + 1) * W], &mut b.bv[r * W..(r + 1) * W]);
        bernstein(W - 1, u, tu);
        bernstein(W - 1, v, tv);
        let row = &mut b.vals[r * NC..(r + 1) * NC];
        for a in 0..W {
            for c in 0..W {
                row[a * W + c] = tu[a] * tv[c];
            }
        }
    }
    b.pu.resize(np * m, 0.0);
    b.qv.resize(PP * m, 0.0);
    let Buffers {
        bu,
        bv,
        vals,
        pu,
        qv,
    } = b;
    crate::simd::dispatch!(avx2: solve_avx2::<W, NC, PP>(bu, bv, vals, pu, qv, z, w),
        else solve_all::<W, NC, PP>(bu, bv, vals, pu, qv, z, w))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn solve_avx2<const W: usize, const NC: usize, const PP: usize>(
    bu: &[f64],
    bv: &[f64],
    vals: &[f64],
    pu: &mut [f64],
    qv: &mut [f64],
    z: &[f64],
    w: &[f64],
) -> Option<(Vec<f64>, f64, f64)> {
    solve_all::<W, NC, PP>(bu, bv, vals, pu, qv, z, w)
}

/// `B_r c` for a dense tensor row.
#[inline(always)]
fn apply<const NC: usize>(v: &[f64], c: &[f64; NC]) -> f64 {
    dot(&v[..NC], c)
}

#[inline(always)]
fn norm(x: &[f64]) -> f64 {
    x.iter().map(|a| a * a).sum::<f64>().sqrt()
}

/// Forward and back substitution with `L L^T` for two right-hand sides at once; `inv[i]` is
/// `1 / L_ii`.
#[inline(always)]
fn solve2<const NC: usize>(
    l: &[[f64; NC]; NC],
    inv: &[f64; NC],
    x: &mut [f64; NC],
    y: &mut [f64; NC],
) {
    for i in 0..NC {
        let li = &l[i][..i];
        let sx = x[i] - dot(li, &x[..i]);
        let sy = y[i] - dot(li, &y[..i]);
        x[i] = sx * inv[i];
        y[i] = sy * inv[i];
    }
    for i in (0..NC).rev() {
        let xi = x[i] * inv[i];
        let yi = y[i] * inv[i];
        x[i] = xi;
        y[i] = yi;
        for k in 0..i {
            x[k] -= l[i][k] * xi;
            y[k] -= l[i][k] * yi;
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn solve_all<const W: usize, const NC: usize, const PP: usize>(
    bu: &[f64],
    bv: &[f64],
    vals: &[f64],
    pu: &mut [f64],
    qv: &mut [f64],
    z: &[f64],
    wt: &[f64],
) -> Option<(Vec<f64>, f64, f64)> {
    let m = z.len();
    let np = W * (W + 1) / 2;
    // Gram matrix by the Kronecker symmetry (as `gram_kron`).
    let mut pair = [[0usize; W]; W];
    let mut k = 0;
    for a in 0..W {
        for c in a..W {
            pair[a][c] = k;
            pair[c][a] = k;
            k += 1;
        }
    }
    let mut rhs = [0.0f64; NC];
    for r in 0..m {
        let (u, v) = (&bu[r * W..(r + 1) * W], &bv[r * W..(r + 1) * W]);
        let wr = wt[r];
        let q = &mut qv[r * PP..(r + 1) * PP];
        let mut k = 0;
        for a in 0..W {
            for c in a..W {
                pu[k * m + r] = wr * u[a] * u[c];
                q[k] = v[a] * v[c];
                k += 1;
            }
        }
        q[np..].fill(0.0); // padding lanes (never read back)
        let wz = wr * z[r];
        for a in 0..W {
            let s = wz * u[a];
            for c in 0..W {
                rhs[a * W + c] += s * v[c];
            }
        }
    }
    let mut h = [[0.0f64; PP]; PP];
    for (k, hk) in h[..np].iter_mut().enumerate() {
        let mut acc = [0.0f64; PP];
        for (s, q) in pu[k * m..(k + 1) * m].iter().zip(qv.chunks_exact(PP)) {
            for l in 0..PP {
                acc[l] += s * q[l];
            }
        }
        *hk = acc;
    }
    let mut g = [[0.0f64; NC]; NC];
    for i in 0..NC {
        let (a, b) = (i / W, i % W);
        for j in i..NC {
            let (c, d) = (j / W, j % W);
            g[i][j] = h[pair[a][c]][pair[b][d]];
        }
    }
    let diag_max = (0..NC).map(|i| g[i][i]).fold(0.0, f64::max);
    if !(diag_max > 0.0) || !diag_max.is_finite() {
        return None;
    }
    // G itself (full) for the power steps of the kappa estimate.
    let mut gf = g;
    for i in 0..NC {
        for j in 0..i {
            gf[i][j] = gf[j][i];
        }
    }
    // Right-looking Cholesky G = U^T U on the upper triangle, then L = U^T mirrored (as `factor`).
    let tol = 1e-14 * diag_max;
    let mut inv = [0.0f64; NC];
    for k in 0..NC {
        let s = g[k][k];
        if !(s > tol) {
            return None;
        }
        let d = s.sqrt();
        g[k][k] = d;
        inv[k] = 1.0 / d;
        let id = inv[k];
        for x in g[k][k + 1..].iter_mut() {
            *x *= id;
        }
        let rk = g[k];
        for i in k + 1..NC {
            let f = rk[i];
            for (x, y) in g[i][i..].iter_mut().zip(&rk[i..]) {
                *x -= f * y;
            }
        }
    }
    for i in 0..NC {
        for j in 0..i {
            g[i][j] = g[j][i];
        }
    }
    let l = &g;
    // Fit, together with the first inverse-iteration step of the kappa estimate.
    let mut c = rhs;
    let mut x = [0.0f64; NC];
    for (i, xi) in x.iter_mut().enumerate() {
        *xi = if i % 2 == 0 { 1.0 } else { -0.7 };
    }
    let n0 = norm(&x);
    solve2(l, &inv, &mut c, &mut x);
    if !c.iter().all(|x| x.is_finite()) {
        return None;
    }
    let n1 = norm(&x);
    for a in x.iter_mut() {
        *a /= n1;
    }
    // One refinement step with the least-squares residual (corrected semi-normal equations),
    // together with the second inverse-iteration step.
    let mut delta = [0.0f64; NC];
    for r in 0..m {
        let v = &vals[r * NC..(r + 1) * NC];
        let res = wt[r] * (z[r] - apply::<NC>(v, &c));
        for (d, &b) in delta.iter_mut().zip(v) {
            *d += b * res;
        }
    }
    let n0b = norm(&x);
    solve2(l, &inv, &mut delta, &mut x);
    let n1b = norm(&x);
    let lmin_inv = n1b / n0b;
    let _ = n1 / n0; // the first step's ratio; the estimate keeps the second, as weighted_lsq does
    if delta.iter().all(|x| x.is_finite()) {
        for (ci, di) in c.iter_mut().zip(&delta) {
            *ci += di;
        }
    }
    // lambda_max(G) by three steps of power iteration.
    let matvec = |x: &[f64; NC], y: &mut [f64; NC]| {
        for i in 0..NC {
            y[i] = dot(&gf[i], x);
        }
    };
    let mut x = [0.0f64; NC];
    let mut y = [0.0f64; NC];
    for (i, xi) in x.iter_mut().enumerate() {
        *xi = 1.0 + 0.1 * i as f64;
    }
    let mut lmax = 0.0;
    for _ in 0..3 {
        matvec(&x, &mut y);
        lmax = norm(&y) / norm(&x);
        let s = norm(&y);
        for (a, b) in x.iter_mut().zip(y.iter()) {
            *a = b / s;
        }
    }
    let kappa = (lmax * lmin_inv).sqrt();
    let res = (0..m)
        .map(|r| (apply::<NC>(&vals[r * NC..(r + 1) * NC], &c) - z[r]).powi(2))
        .sum::<f64>()
        / m as f64;
    Some((c.to_vec(), kappa, res.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bspline::KnotVector;
    use crate::patch::lsq::{weighted_lsq, Rows};

    #[test]
    fn avx2_solve_gives_the_portable_bits() {
        if !crate::simd::cpu_has_avx2_fma() {
            return;
        }
        fn both<const W: usize, const NC: usize, const PP: usize>(m: usize) {
            let xy: Vec<[f64; 2]> = (0..m)
                .map(|i| {
                    let t = i as f64 * 0.618_033_988_749_895;
                    [2.0 * (t.fract()) - 1.0, 2.0 * ((t * 1.37).fract()) - 1.0]
                })
                .collect();
            let map = ParamMap::fit(&xy, 0.0).unwrap();
            let z: Vec<f64> = xy
                .iter()
                .map(|p| 0.3 * p[0] * p[0] - 0.2 * p[0] * p[1])
                .collect();
            let w: Vec<f64> = (0..m).map(|i| 1.0 / (1.0 + i as f64 * 0.01)).collect();
            let mut b = Buffers::default();
            let _ = run::<W, NC, PP>(&mut b, &map, &xy, &z, &w);
            let Buffers {
                bu,
                bv,
                vals,
                pu,
                qv,
            } = &mut b;
            let (mut pu2, mut qv2) = (pu.clone(), qv.clone());
            // SAFETY: AVX2 is available (checked above).
            let fast = unsafe { solve_avx2::<W, NC, PP>(bu, bv, vals, pu, qv, &z, &w) };
            let portable = solve_all::<W, NC, PP>(bu, bv, vals, &mut pu2, &mut qv2, &z, &w);
            assert!(fast.is_some());
            assert_eq!(fast, portable, "W = {W}");
        }
        both::<3, 9, 8>(40);
        both::<4, 16, 12>(60);
        both::<5, 25, 16>(80);
    }

    #[test]
    fn height_matches_the_general_evaluation_bit_for_bit() {
        for p in 1..=5usize {
            let kv = KnotVector::open_uniform(p + 1, p, 0.0, 1.0).unwrap();
            let c: Vec<f64> = (0..(p + 1) * (p + 1))
                .map(|i| ((i * 7) % 5) as f64 * 0.2 - 0.3)
                .collect();
            let s = crate::bspline::TensorSurface::new(kv.clone(), kv, c.clone(), 1).unwrap();
            for k in 0..30 {
                let (u, v) = ((k as f64 * 0.618).fract(), (k as f64 * 0.377).fract());
                let want = crate::patch::lsq::height_at(&s, u, v);
                let got = height_at_bezier(p, &c, u, v);
                assert_eq!(want.map(f64::to_bits), got.map(f64::to_bits), "p={p} k={k}");
                assert_eq!(want[0].to_bits(), value_at_bezier(p, &c, u, v).to_bits());
            }
        }
    }

    #[test]
    fn agrees_with_the_general_fit() {
        // Scattered points, a curved height with noise-like terms, uneven weights.
        for p in 1..=5usize {
            for seed in 0..20u64 {
                let m = (p + 1) * (p + 1) + 5 + (seed as usize * 7) % 30;
                let mut rnd = crate::geometry::uniform_stream(crate::geometry::lcg_next(seed));
                let xy: Vec<[f64; 2]> = (0..m).map(|_| [rnd() * 2.0 - 1.0, rnd() - 0.3]).collect();
                let z: Vec<f64> = xy
                    .iter()
                    .map(|q| 0.3 * q[0] * q[0] - 0.2 * q[0] * q[1] + 0.01 * (7.0 * q[1]).sin())
                    .collect();
                let w: Vec<f64> = (0..m).map(|_| (-3.0 * rnd()).exp()).collect();
                let map = ParamMap::fit(&xy, 0.0).unwrap();
                let kv = KnotVector::open_uniform(p + 1, p, 0.0, 1.0).unwrap();
                let rows = Rows::new(&kv, xy.iter().map(|q| map.apply(q)));
                let want = weighted_lsq(&rows, &z, &w).unwrap();
                let got = weighted_lsq_bezier(p, &map, &xy, &z, &w).unwrap();
                // Rounding differences are amplified by kappa (up to ~1e3 here).
                let tol = 1e-14 * want.1 * want.1;
                assert!(
                    (want.1 - got.1).abs() <= tol.max(1e-12) * want.1,
                    "kappa p={p} seed={seed}: {} vs {}",
                    want.1,
                    got.1
                );
                assert!(
                    (want.2 - got.2).abs() <= tol.max(1e-13) * (1.0 + want.2),
                    "residual p={p}"
                );
                let scale = want.0.iter().fold(0.0f64, |a, b| a.max(b.abs()));
                for (a, b) in want.0.iter().zip(&got.0) {
                    assert!(
                        (a - b).abs() <= tol.max(1e-13) * scale,
                        "p={p} seed={seed}: {a} vs {b}"
                    );
                }
                // The coefficients solve the least-squares problem: B^T W (B c - z) ~ 0.
                let nc = (p + 1) * (p + 1);
                let mut grad = vec![0.0; nc];
                for r in 0..m {
                    let res = w[r] * (rows.apply(r, &got.0) - z[r]);
                    for (e, gr) in grad.iter_mut().enumerate() {
                        *gr += rows.vals[r * nc + e] * res;
                    }
                }
                let gmax = grad.iter().fold(0.0f64, |a, b| a.max(b.abs()));
                assert!(
                    gmax < 1e-12,
                    "normal-equation residual {gmax} p={p} seed={seed}"
                );
            }
        }
    }
}
