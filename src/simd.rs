//! The one home of the vector-kernel plumbing: CPU feature checks, the dispatch macro that picks a
//! kernel's AVX2 build or its portable build, the 4-lane store and the cache prefetch hints
//! (docs/architecture.md, "SIMD"). A leaf: it names no other module of the crate.
//!
//! Every kernel has a portable build and an AVX2 build (`#[target_feature]`) that performs the same
//! floating-point operations in the same order (fused multiply-adds are explicit, `f64::mul_add`
//! in the portable builds), so both give the same bits; each pair has a bit-identity test. The
//! cargo feature `portable` makes [`avx2`] and [`avx2_fma`] answer `false`, so that every dispatch
//! takes the portable build: CI runs the Rust tests once with it and once without.

/// Whether the AVX2 builds of the kernels run here (`false` with the `portable` feature or on
/// other architectures).
#[inline]
pub fn avx2() -> bool {
    #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(all(target_arch = "x86_64", not(feature = "portable"))))]
    {
        false
    }
}

/// Whether the AVX2 + FMA builds of the kernels run here (`false` with the `portable` feature or
/// on other architectures).
#[inline]
pub fn avx2_fma() -> bool {
    #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(all(target_arch = "x86_64", not(feature = "portable"))))]
    {
        false
    }
}

/// Whether the CPU could run the AVX2 + FMA builds, whatever the `portable` feature says: the
/// bit-identity tests call both builds directly and need only the hardware.
#[inline]
pub fn cpu_has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `dispatch!(avx2: fast_call, else portable_call)` (or `avx2_fma:`): the value of the kernel's
/// AVX2 build where [`avx2`] (or [`avx2_fma`]) holds, of its portable build otherwise. `fast_call`
/// is an `unsafe` call of a `#[target_feature]` function and is compiled on x86-64 only.
macro_rules! dispatch {
    ($level:ident: $fast:expr, else $portable:expr) => {
        'dispatch: {
            #[cfg(target_arch = "x86_64")]
            if $crate::simd::$level() {
                // SAFETY: the CPU has the features the fast build was compiled for (checked by the
                // condition); each kernel states and asserts its own bounds.
                #[allow(unused_unsafe)]
                break 'dispatch unsafe { $fast };
            }
            $portable
        }
    };
}
pub(crate) use dispatch;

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
/// memory (the line count is measured in BENCHMARKS.md, "Evolver (issue 4)", the prefetch item).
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
