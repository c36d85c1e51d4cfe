//! Linear algebra shared by the evolution and the surface operators: deterministic parallel
//! reductions, a CSR matrix, Krylov solvers (CG, BiCGSTAB) and Gauss–Seidel on small normal
//! equations (paper eqs. least_squares_min / gauss_seidel_update).
//!
//! Every parallel reduction sums fixed-size chunks and then the chunk sums in order, so results are
//! bit-for-bit identical whatever the number of rayon threads.

pub mod csr;
pub mod gauss_seidel;
pub mod krylov;
pub mod reduce;
pub mod small_dense;

pub use csr::CsrMatrix;

/// Whether the vector kernels' AVX2 + FMA builds can run here. Every kernel accumulates with
/// fused multiply-adds (`f64::mul_add` in the portable builds), so both builds give the same bits.
#[cfg(target_arch = "x86_64")]
pub fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}
pub use gauss_seidel::{
    apply_design, for_each_entry, gauss_seidel, max_residual_3d, weighted_transpose_apply,
    NormalEquations, SweepReport,
};
pub use krylov::{bicgstab, conjugate_gradient, solve_shifted, SolveReport};
