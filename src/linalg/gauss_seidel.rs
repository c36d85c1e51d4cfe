//! Gauss–Seidel refinement of a patch's control net (paper eqs. least_squares_min and
//! gauss_seidel_update): instead of the paper's gradient step with a step size, each sweep solves
//! the weighted normal equations `(M^T W M) P = M^T W X` for one control point at a time, which
//! converges for any symmetric positive (semi-)definite system and needs no step size.

/// Dense weighted normal equations of a small least-squares problem with `dim` right-hand sides
/// (assembled from a design matrix by the spline layer, `bspline/normal_equations.rs`).
#[derive(Debug, Clone, PartialEq)]
pub struct NormalEquations {
    pub n: usize,
    pub dim: usize,
    /// Row-major `(n, n)`, symmetric.
    pub a: Vec<f64>,
    /// Row-major `(n, dim)`.
    pub b: Vec<f64>,
}

/// Result of [`gauss_seidel`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepReport {
    pub sweeps: usize,
    /// Largest change of any control-point coordinate in the last sweep.
    pub last_update: f64,
}

/// Gauss–Seidel sweeps on `A P = B` from the current `p (n, dim)` until the largest coordinate
/// update is `<= tol` or `max_sweeps` is reached. Unknowns with a zero diagonal (no data in their
/// support) are left unchanged.
pub fn gauss_seidel(
    ne: &NormalEquations,
    p: &mut [f64],
    tol: f64,
    max_sweeps: usize,
) -> SweepReport {
    let (n, dim) = (ne.n, ne.dim);
    let mut last_update = 0.0;
    for sweep in 1..=max_sweeps {
        last_update = 0.0f64;
        for i in 0..n {
            let aii = ne.a[i * n + i];
            if aii <= 0.0 {
                continue;
            }
            let row = &ne.a[i * n..(i + 1) * n];
            for d in 0..dim {
                let mut s = ne.b[i * dim + d];
                for (j, &aij) in row.iter().enumerate() {
                    if aij != 0.0 {
                        s -= aij * p[j * dim + d];
                    }
                }
                let delta = s / aii;
                p[i * dim + d] += delta;
                last_update = last_update.max(delta.abs());
            }
        }
        if last_update <= tol {
            return SweepReport {
                sweeps: sweep,
                last_update,
            };
        }
    }
    SweepReport {
        sweeps: max_sweeps,
        last_update,
    }
}
