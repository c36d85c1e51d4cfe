//! Jacobi-preconditioned Krylov solvers: BiCGSTAB for the general systems of the implicit diffusion
//! and semi-implicit flow steps (their matrices are not symmetric), and [`solve_shifted`] for
//! the reaction–diffusion systems `(alpha I - coef L + u v^T) x = b`. Deterministic reductions.

use rayon::prelude::*;

use super::csr::CsrMatrix;
use super::reduce::{dot, norm};
use crate::error::{LbError, LbResult};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    pub iterations: usize,
    /// Final `||b - A x|| / ||b||`.
    pub relative_residual: f64,
}

fn jacobi(a: &CsrMatrix) -> LbResult<Vec<f64>> {
    a.diagonal()
        .into_iter()
        .enumerate()
        .map(|(i, d)| {
            if d != 0.0 && d.is_finite() {
                Ok(1.0 / d)
            } else {
                Err(LbError::Numerical(format!(
                    "zero or non-finite diagonal entry {d} in row {i}: the system cannot be preconditioned"
                )))
            }
        })
        .collect()
}

fn check(a: &CsrMatrix, b: &[f64], x: &[f64]) -> LbResult<()> {
    if a.n_rows != a.n_cols || b.len() != a.n_rows || x.len() != a.n_rows {
        return Err(LbError::invalid(
            "b",
            format!(
                "shape mismatch: matrix {}x{}, rhs {}, initial guess {}",
                a.n_rows,
                a.n_cols,
                b.len(),
                x.len()
            ),
        ));
    }
    Ok(())
}

fn failure(name: &str, it: usize, res: f64, tol: f64) -> LbError {
    LbError::Numerical(format!(
        "{name} did not converge: relative residual {res:.3e} after {it} iterations (tolerance \
         {tol:.1e}); the matrix may be indefinite or the time step too large"
    ))
}

/// Default stopping rule of the shifted solves that the fields' implicit steps run: a relative
/// residual of 1e-13 (near the rounding floor of the sparse products) within 5000 iterations.
pub const SHIFTED_TOL: f64 = 1e-13;
pub const SHIFTED_MAX_ITER: usize = 5000;

/// Solve `A x = b` for a general square `A` (right Jacobi preconditioning).
pub fn bicgstab(
    a: &CsrMatrix,
    b: &[f64],
    x: &mut [f64],
    tol: f64,
    max_iter: usize,
) -> LbResult<SolveReport> {
    check(a, b, x)?;
    let minv = jacobi(a)?;
    bicgstab_op(&|v, out| a.matvec_into(v, out), &minv, b, x, tol, max_iter)
}

/// BiCGSTAB on the operator `apply` (`out = A v`) with the inverse diagonal `minv` as right
/// preconditioner.
fn bicgstab_op(
    apply: &(dyn Fn(&[f64], &mut [f64]) + Sync),
    minv: &[f64],
    b: &[f64],
    x: &mut [f64],
    tol: f64,
    max_iter: usize,
) -> LbResult<SolveReport> {
    let n = b.len();
    let bnorm = norm(b).max(f64::MIN_POSITIVE);
    let mut r = vec![0.0; n];
    apply(x, &mut r);
    for (ri, bi) in r.iter_mut().zip(b) {
        *ri = bi - *ri;
    }
    let r0 = r.clone();
    let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
    let mut v = vec![0.0; n];
    let mut p = vec![0.0; n];
    let mut y = vec![0.0; n];
    let mut zz = vec![0.0; n];
    let mut s = vec![0.0; n];
    let mut t = vec![0.0; n];
    for it in 0..=max_iter {
        let res = norm(&r) / bnorm;
        if res <= tol {
            return Ok(SolveReport {
                iterations: it,
                relative_residual: res,
            });
        }
        if it == max_iter || !res.is_finite() {
            return Err(failure("BiCGSTAB", it, res, tol));
        }
        let rho_new = dot(&r0, &r);
        if rho_new == 0.0 || omega == 0.0 {
            return Err(failure("BiCGSTAB (breakdown)", it, res, tol));
        }
        let beta = (rho_new / rho) * (alpha / omega);
        rho = rho_new;
        for i in 0..n {
            p[i] = r[i] + beta * (p[i] - omega * v[i]);
            y[i] = p[i] * minv[i];
        }
        apply(&y, &mut v);
        alpha = rho / dot(&r0, &v);
        for i in 0..n {
            s[i] = r[i] - alpha * v[i];
            zz[i] = s[i] * minv[i];
        }
        apply(&zz, &mut t);
        let tt = dot(&t, &t);
        omega = if tt > 0.0 { dot(&t, &s) / tt } else { 0.0 };
        for i in 0..n {
            x[i] += alpha * y[i] + omega * zz[i];
            r[i] = s[i] - omega * t[i];
        }
    }
    unreachable!()
}

/// Solve `(alpha I - coef_k (L + u v^T)) x_k = b_k` for every right-hand side `b_k` (BiCGSTAB with
/// Jacobi preconditioning on the diagonal of the whole matrix), the systems in parallel. This is
/// the implicit diffusion step of IMEX schemes (`alpha` = 1 for backward Euler, 3 for SBDF2,
/// `coef_k` = `dt D_k` or `2 dt D_k` per field); the optional rank-one term carries a
/// mass-conserving correction of `L`. `x0` gives initial guesses (default `b / alpha`). Each
/// system is solved on one thread (its products row by row, its reductions chunked in a fixed
/// order), so the result does not depend on the number of threads. Returns the solutions and the
/// largest iteration count and residual.
#[allow(clippy::too_many_arguments)]
pub fn solve_shifted(
    l: &CsrMatrix,
    alpha: f64,
    coefs: &[f64],
    rank_one: Option<(&[f64], &[f64])>,
    rhs: &[Vec<f64>],
    x0: Option<&[Vec<f64>]>,
    tol: f64,
    max_iter: usize,
) -> LbResult<(Vec<Vec<f64>>, SolveReport)> {
    let n = l.n_rows;
    if l.n_cols != n {
        return Err(LbError::invalid(
            "matrix",
            format!("must be square, got {}x{}", l.n_rows, l.n_cols),
        ));
    }
    if !(alpha.is_finite() && alpha > 0.0) {
        return Err(LbError::invalid(
            "alpha",
            format!("must be positive and finite, got {alpha}"),
        ));
    }
    if coefs.len() != rhs.len() {
        return Err(LbError::invalid(
            "coefs",
            format!("one per right-hand side: {} for {}", coefs.len(), rhs.len()),
        ));
    }
    if let Some(c) = coefs.iter().find(|c| !(c.is_finite() && **c >= 0.0)) {
        return Err(LbError::invalid(
            "coefs",
            format!("must be finite and >= 0, got {c}"),
        ));
    }
    if !(tol > 0.0 && tol < 1.0) {
        return Err(LbError::invalid(
            "tol",
            format!("must be in (0, 1), got {tol}"),
        ));
    }
    if let Some(k) = rhs.iter().position(|b| b.len() != n) {
        return Err(LbError::invalid(
            "rhs",
            format!("row {k} has {} values, the matrix {n} rows", rhs[k].len()),
        ));
    }
    if let Some(x0) = x0 {
        if x0.len() != rhs.len() || x0.iter().any(|x| x.len() != n) {
            return Err(LbError::invalid("x0", "must have the shape of rhs"));
        }
    }
    if let Some((u, v)) = rank_one {
        if u.len() != n || v.len() != n {
            return Err(LbError::invalid(
                "rank_one",
                format!("u and v need {n} values, got {} and {}", u.len(), v.len()),
            ));
        }
    }
    let finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
    if !finite(&l.data) || !rank_one.is_none_or(|(u, v)| finite(u) && finite(v)) {
        return Err(LbError::invalid(
            "matrix",
            "the matrix and the rank-one term must be finite",
        ));
    }
    if let Some(k) = rhs.iter().position(|b| !finite(b)) {
        return Err(LbError::invalid(
            "rhs",
            format!("row {k} has non-finite values"),
        ));
    }
    // Diagonal of L + u v^T.
    let mut ldiag = l.diagonal();
    if let Some((u, v)) = rank_one {
        for ((d, ui), vi) in ldiag.iter_mut().zip(u).zip(v) {
            *d += ui * vi;
        }
    }
    let solve_one = |k: usize| -> LbResult<(Vec<f64>, SolveReport)> {
        let (b, coef) = (&rhs[k], coefs[k]);
        let minv: Vec<f64> = ldiag
            .iter()
            .enumerate()
            .map(|(i, &d)| {
                let a = alpha - coef * d;
                if a != 0.0 && a.is_finite() {
                    Ok(1.0 / a)
                } else {
                    Err(LbError::Numerical(format!(
                        "zero diagonal entry in row {i} of alpha I - coef L: the system cannot be preconditioned"
                    )))
                }
            })
            .collect::<LbResult<_>>()?;
        let apply = |x: &[f64], y: &mut [f64]| {
            let s = rank_one.map_or(0.0, |(_, v)| x.iter().zip(v).map(|(p, q)| p * q).sum());
            for (r, yr) in y.iter_mut().enumerate() {
                let (lo, hi) = (l.indptr[r], l.indptr[r + 1]);
                let lx: f64 = l.indices[lo..hi]
                    .iter()
                    .zip(&l.data[lo..hi])
                    .map(|(&c, &w)| w * x[c])
                    .sum();
                let uv = rank_one.map_or(0.0, |(u, _)| u[r] * s);
                *yr = alpha * x[r] - coef * (lx + uv);
            }
        };
        let mut x = match x0 {
            Some(x0) => x0[k].clone(),
            None => b.iter().map(|v| v / alpha).collect(),
        };
        let rep = bicgstab_op(&apply, &minv, b, &mut x, tol, max_iter)?;
        Ok((x, rep))
    };
    let solved: Vec<(Vec<f64>, SolveReport)> = (0..rhs.len())
        .into_par_iter()
        .map(solve_one)
        .collect::<LbResult<_>>()?;
    let mut worst = SolveReport {
        iterations: 0,
        relative_residual: 0.0,
    };
    let mut out = Vec::with_capacity(solved.len());
    for (x, rep) in solved {
        worst.iterations = worst.iterations.max(rep.iterations);
        worst.relative_residual = worst.relative_residual.max(rep.relative_residual);
        out.push(x);
    }
    Ok((out, worst))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1-D Laplacian plus a shift: SPD, and a non-symmetric variant with an advection term.
    fn system(n: usize, advect: f64) -> CsrMatrix {
        let rows = (0..n)
            .map(|i| {
                let mut row = vec![(i, 2.5)];
                if i > 0 {
                    row.push((i - 1, -1.0 - advect));
                }
                if i + 1 < n {
                    row.push((i + 1, -1.0 + advect));
                }
                row
            })
            .collect();
        CsrMatrix::from_rows(n, rows).unwrap()
    }

    #[test]
    fn bicgstab_solves_symmetric_and_advective_systems() {
        let n = 5000;
        let xs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.01).sin()).collect();
        for advect in [0.0, 0.3] {
            let a = system(n, advect);
            let b = a.matvec(&xs);
            let mut x = vec![0.0; n];
            let rep = bicgstab(&a, &b, &mut x, 1e-12, 500).unwrap();
            assert!(rep.relative_residual <= 1e-12);
            let err = x
                .iter()
                .zip(&xs)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-9, "err {err}");
        }
    }

    #[test]
    fn solve_shifted_matches_a_dense_reference_and_any_thread_count() {
        let n = 300;
        // A negative definite, non-symmetric "Laplacian" like the surface operators'.
        let l = system(n, 0.2).shifted(0.0, -1.0).unwrap();
        // alpha I - coef_k (L + u v^T), applied to known solutions.
        let alpha = 3.0;
        let coefs = [0.7, 0.0, 7.0];
        let u: Vec<f64> = (0..n).map(|i| 0.01 * (i as f64).cos()).collect();
        let v: Vec<f64> = (0..n).map(|i| 1.0 + (i % 7) as f64 * 0.1).collect();
        let xs: Vec<Vec<f64>> = (0..3)
            .map(|k| (0..n).map(|i| ((i + 13 * k) as f64 * 0.05).sin()).collect())
            .collect();
        let rhs: Vec<Vec<f64>> = xs
            .iter()
            .zip(coefs)
            .map(|(x, coef)| {
                let lx = l.matvec(x);
                let vx: f64 = v.iter().zip(x).map(|(a, b)| a * b).sum();
                (0..n)
                    .map(|i| alpha * x[i] - coef * (lx[i] + u[i] * vx))
                    .collect()
            })
            .collect();
        let uv = Some((u.as_slice(), v.as_slice()));
        let (got, rep) = solve_shifted(&l, alpha, &coefs, uv, &rhs, None, 1e-13, 500).unwrap();
        assert!(rep.relative_residual <= 1e-13);
        for (g, x) in got.iter().zip(&xs) {
            let err = g
                .iter()
                .zip(x)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-10, "err {err}");
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let one = pool
            .install(|| solve_shifted(&l, alpha, &coefs, uv, &rhs, None, 1e-13, 500))
            .unwrap();
        assert_eq!(one.0, got);
        // Bad input: errors, not panics.
        let b1 = &rhs[..1];
        let bad = |alpha: f64, c: &[f64], uv, b: &[Vec<f64>]| {
            solve_shifted(&l, alpha, c, uv, b, None, 1e-13, 500).is_err()
        };
        assert!(bad(0.0, &[0.7], None, b1));
        assert!(bad(alpha, &[-1.0], None, b1));
        assert!(bad(alpha, &[0.7, 0.7], None, b1));
        assert!(bad(alpha, &[0.7], None, &[vec![1.0; n - 1]]));
        assert!(bad(alpha, &[0.7], None, &[vec![f64::NAN; n]]));
        assert!(bad(alpha, &[0.7], Some((&u[1..], &v)), b1));
    }
}
