//! lbspline_rs: localized tensor-product B-spline patches for point-cloud geometry and evolution.
//!
//! The numerical core (`bspline`, `patch`, `geometry`, `evolve`, `linalg`) is plain Rust; the
//! PyO3 bindings live in `python` behind the `python` cargo feature that maturin enables.

pub mod bspline;
pub mod error;
pub mod evolve;
pub mod geometry;
pub mod linalg;
pub mod operators;
pub mod patch;
pub mod simd;

#[cfg(feature = "python")]
mod python;

pub use error::{LbError, LbResult};
