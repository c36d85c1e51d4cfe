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

/// Write lanes x, y, z of `v` at `out[at..at + 3]` (`end`: the buffer's length): one 4-lane
/// store that the next value overwrites, except at the end of the buffer (the vector kernels'
/// 3-D outputs, without narrower reloads of a wide store).
///
/// # Safety
/// `out[at..at + 3]` must be valid for writes, and `out[at..end]` when `at + 4 <= end`; the CPU
/// must support AVX2.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn store3(out: *mut f64, at: usize, end: usize, v: std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    if at + 4 <= end {
        _mm256_storeu_pd(out.add(at), v);
    } else {
        _mm_storeu_pd(out.add(at), _mm256_castpd256_pd128(v));
        _mm_store_sd(out.add(at + 2), _mm256_extractf128_pd(v, 1));
    }
}

/// Start addresses of the arrays that one patch's work reads.
pub type Starts<const K: usize> = [usize; K];

/// Start address of a slice.
pub fn start_of<T>(s: &[T]) -> usize {
    s.as_ptr() as usize
}

/// Ask the CPU to bring the first four cache lines of each array into cache: a hint that reads
/// nothing and cannot fault. Passes over patches call it for a patch ahead, because each patch's
/// arrays are separate small allocations and the first touch of each would otherwise wait for
/// memory (the hardware prefetcher follows the rest; measured at 10^5 points, 2, 4, 8 and 16
/// lines: 4 to 8 were best, 5% below no prefetch).
#[inline]
pub fn prefetch_starts(starts: &[usize]) {
    #[cfg(target_arch = "x86_64")]
    for &at in starts {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: prefetching is a hint and never faults, whatever the address.
        for line in 0..4 {
            unsafe { _mm_prefetch(at.wrapping_add(64 * line) as *const i8, _MM_HINT_T0) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = starts;
}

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
