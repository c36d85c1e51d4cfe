//! Linear algebra shared by the evolution and the surface operators: deterministic parallel
//! reductions, a CSR matrix, a Krylov solver (BiCGSTAB), dense Cholesky and Gauss–Seidel on small normal
//! equations (paper eqs. least_squares_min / gauss_seidel_update).
//!
//! Every parallel reduction sums fixed-size chunks and then the chunk sums in order, so results are
//! bit-for-bit identical whatever the number of rayon threads.

pub mod cholesky;
pub mod csr;
pub mod gauss_seidel;
pub mod krylov;
pub mod reduce;
pub mod small_dense;

pub use csr::CsrMatrix;

pub use gauss_seidel::{gauss_seidel, NormalEquations, SweepReport};
pub use krylov::{bicgstab, solve_shifted, SolveReport, SHIFTED_MAX_ITER, SHIFTED_TOL};
