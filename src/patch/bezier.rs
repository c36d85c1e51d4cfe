//! Fast path of the weighted least-squares height fit (section 3.3) for one Bézier element, the
//! default `n_ctrl = degree + 1`: sizes fixed at compile time, buffers reused per thread, and the
//! two pairs of independent triangular solves (fit and first inverse-iteration step; refinement
//! and second step) done in one pass each. It performs the same floating-point operations in the
//! same order as [`super::lsq::weighted_lsq`], so the results are bit-identical (checked in the
//! tests); only the schedule changes.

use std::cell::RefCell;

use super::frame::ParamMap;
use super::lsq::{bernstein, dot};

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
    b.bu.clear();
    b.bv.clear();
    b.vals.clear();
    let (mut tu, mut tv) = ([0.0; W], [0.0; W]);
    for q in xy {
        let [u, v] = map.apply(q);
        bernstein(W - 1, u, &mut tu);
        bernstein(W - 1, v, &mut tv);
        b.bu.extend_from_slice(&tu[..W]);
        b.bv.extend_from_slice(&tv[..W]);
        for a in 0..W {
            for c in 0..W {
                b.vals.push(tu[a] * tv[c]);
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
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { solve_avx2::<W, NC, PP>(bu, bv, vals, pu, qv, z, w) };
        }
    }
    solve_all::<W, NC, PP>(bu, bv, vals, pu, qv, z, w)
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

/// `B_r c` for a dense tensor row (`Rows::apply` with `first = 0`, `n = W`).
#[inline(always)]
fn apply<const W: usize>(v: &[f64], c: &[f64]) -> f64 {
    let mut s = 0.0;
    for a in 0..W {
        s += dot(&v[a * W..(a + 1) * W], &c[a * W..(a + 1) * W]);
    }
    s
}

#[inline(always)]
fn norm(x: &[f64]) -> f64 {
    x.iter().map(|a| a * a).sum::<f64>().sqrt()
}

/// Forward and back substitution with `L L^T` for two right-hand sides at once (each one exactly
/// as `lsq::solve` does it).
#[inline(always)]
fn solve2<const NC: usize>(l: &[[f64; NC]; NC], x: &mut [f64; NC], y: &mut [f64; NC]) {
    for i in 0..NC {
        let li = &l[i][..i];
        let sx = x[i] - dot(li, &x[..i]);
        let sy = y[i] - dot(li, &y[..i]);
        x[i] = sx / l[i][i];
        y[i] = sy / l[i][i];
    }
    for i in (0..NC).rev() {
        let xi = x[i] / l[i][i];
        let yi = y[i] / l[i][i];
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
    // Right-looking Cholesky G = U^T U on the upper triangle, then L = U^T mirrored (as `factor`).
    let tol = 1e-14 * diag_max;
    for k in 0..NC {
        let s = g[k][k];
        if !(s > tol) {
            return None;
        }
        let d = s.sqrt();
        g[k][k] = d;
        for x in g[k][k + 1..].iter_mut() {
            *x /= d;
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
    solve2(l, &mut c, &mut x);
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
        let res = wt[r] * (z[r] - apply::<W>(v, &c));
        for (d, &b) in delta.iter_mut().zip(v) {
            *d += b * res;
        }
    }
    let n0b = norm(&x);
    solve2(l, &mut delta, &mut x);
    let n1b = norm(&x);
    let lmin_inv = n1b / n0b;
    let _ = n1 / n0; // the first step's ratio, overwritten by the second as in `weighted_lsq`
    if delta.iter().all(|x| x.is_finite()) {
        for (ci, di) in c.iter_mut().zip(&delta) {
            *ci += di;
        }
    }
    // lambda_max(G) by three steps of power iteration with G x = L (L^T x).
    let matvec = |x: &[f64; NC], y: &mut [f64; NC]| {
        let mut t = [0.0f64; NC];
        for i in 0..NC {
            let xi = x[i];
            for (tk, lik) in t[..=i].iter_mut().zip(&l[i][..=i]) {
                *tk += lik * xi;
            }
        }
        for i in 0..NC {
            y[i] = dot(&l[i][..=i], &t[..=i]);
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
        .map(|r| (apply::<W>(&vals[r * NC..(r + 1) * NC], &c) - z[r]).powi(2))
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
    fn bit_identical_to_the_general_fit() {
        // Scattered points, a curved height with noise-like terms, uneven weights.
        for p in 1..=5usize {
            for seed in 0..20u64 {
                let m = (p + 1) * (p + 1) + 5 + (seed as usize * 7) % 30;
                let mut s = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let mut rnd = || {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (s >> 11) as f64 / (1u64 << 53) as f64
                };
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
                assert_eq!(want.1.to_bits(), got.1.to_bits(), "kappa p={p} seed={seed}");
                assert_eq!(
                    want.2.to_bits(),
                    got.2.to_bits(),
                    "residual p={p} seed={seed}"
                );
                for (a, b) in want.0.iter().zip(&got.0) {
                    assert_eq!(a.to_bits(), b.to_bits(), "coefficients p={p} seed={seed}");
                }
            }
        }
    }
}
