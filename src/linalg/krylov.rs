//! Jacobi-preconditioned Krylov solvers: CG for symmetric positive definite systems, BiCGSTAB for
//! general ones (the implicit diffusion and semi-implicit flow steps). Deterministic reductions.

use super::csr::CsrMatrix;
use super::reduce::{axpy, dot, norm};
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

/// Solve `A x = b` (A SPD) from the initial guess in `x` to relative residual `tol`.
pub fn conjugate_gradient(
    a: &CsrMatrix,
    b: &[f64],
    x: &mut [f64],
    tol: f64,
    max_iter: usize,
) -> LbResult<SolveReport> {
    check(a, b, x)?;
    let minv = jacobi(a)?;
    let bnorm = norm(b).max(f64::MIN_POSITIVE);
    let mut r: Vec<f64> = b.iter().zip(a.matvec(x)).map(|(bi, ax)| bi - ax).collect();
    let mut z: Vec<f64> = r.iter().zip(&minv).map(|(ri, mi)| ri * mi).collect();
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut ap = vec![0.0; b.len()];
    for it in 0..=max_iter {
        let res = norm(&r) / bnorm;
        if res <= tol {
            return Ok(SolveReport {
                iterations: it,
                relative_residual: res,
            });
        }
        if it == max_iter || !res.is_finite() {
            return Err(failure("CG", it, res, tol));
        }
        a.matvec_into(&p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            return Err(LbError::Numerical(format!(
                "CG found a direction of non-positive curvature (p^T A p = {pap:.3e}) at iteration {it}: the matrix is not positive definite"
            )));
        }
        let alpha = rz / pap;
        axpy(alpha, &p, x);
        axpy(-alpha, &ap, &mut r);
        for ((zi, ri), mi) in z.iter_mut().zip(&r).zip(&minv) {
            *zi = ri * mi;
        }
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for (pi, zi) in p.iter_mut().zip(&z) {
            *pi = zi + beta * *pi;
        }
    }
    unreachable!()
}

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
    let n = b.len();
    let bnorm = norm(b).max(f64::MIN_POSITIVE);
    let mut r: Vec<f64> = b.iter().zip(a.matvec(x)).map(|(bi, ax)| bi - ax).collect();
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
        a.matvec_into(&y, &mut v);
        alpha = rho / dot(&r0, &v);
        for i in 0..n {
            s[i] = r[i] - alpha * v[i];
            zz[i] = s[i] * minv[i];
        }
        a.matvec_into(&zz, &mut t);
        let tt = dot(&t, &t);
        omega = if tt > 0.0 { dot(&t, &s) / tt } else { 0.0 };
        for i in 0..n {
            x[i] += alpha * y[i] + omega * zz[i];
            r[i] = s[i] - omega * t[i];
        }
    }
    unreachable!()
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
    fn cg_and_bicgstab_solve() {
        let n = 5000;
        let xs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.01).sin()).collect();
        for (advect, use_cg) in [(0.0, true), (0.0, false), (0.3, false)] {
            let a = system(n, advect);
            let b = a.matvec(&xs);
            let mut x = vec![0.0; n];
            let rep = if use_cg {
                conjugate_gradient(&a, &b, &mut x, 1e-12, 500).unwrap()
            } else {
                bicgstab(&a, &b, &mut x, 1e-12, 500).unwrap()
            };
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
    fn cg_reports_indefinite_matrices() {
        let a = CsrMatrix::from_rows(2, vec![vec![(0, 1.0)], vec![(1, -1.0)]]).unwrap();
        let mut x = vec![0.0; 2];
        assert!(conjugate_gradient(&a, &[1.0, 1.0], &mut x, 1e-12, 10).is_err());
    }
}
