//! The B-spline layer (paper sections 2.2 and 3.4): knot vectors, the Cox–de Boor basis with
//! derivatives, Greville abscissae, tensor-product surfaces, design matrices and knot insertion.
//!
//! Conventions follow scipy.interpolate: knots `t`, coefficients `c`, degree `k`; a knot vector of
//! length `n + k + 1` carries `n` basis functions on the base interval `[t[k], t[n]]`.

pub mod basis;
pub mod bernstein;
pub mod curve;
pub mod derivative_design;
pub mod design;
pub mod greville;
pub mod grid_design;
pub mod insertion;
pub mod knots;
pub mod normal_equations;
pub mod surface;
pub mod tangents;

pub use basis::{basis_derivatives_at, basis_values_at, BasisTable};
pub use curve::Curve;
pub use derivative_design::DerivativeDesign;
pub use design::SurfaceDesign;
pub use greville::greville_abscissae;
pub use grid_design::GridDesign;
pub use insertion::{insert_knot_curve, insert_knot_surface, SurfaceDirection};
pub use knots::{KnotVector, MAX_DEGREE};
pub use normal_equations::{
    apply_design, for_each_entry, max_residual_3d, weighted_transpose_apply,
};
pub use surface::{derivative_orders, TensorSurface};
