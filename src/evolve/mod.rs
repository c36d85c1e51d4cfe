//! Lagrangian evolution of a point cloud with its B-spline patches carried along (paper sections
//! 3.5–3.7, Algorithm 1 extended to surfaces).
//!
//! Each step: velocities at the data points from their core patch and at the control points from
//! the same patch at the Greville abscissae (eq. moving_controlpoints); both move (eq.
//! moving_datavelocity); every patch whose interpolation error (eq. interpolation_error) exceeds
//! `interp_tol` is pulled back to its data by Gauss–Seidel sweeps on the weighted normal equations
//! (eqs. least_squares_min / gauss_seidel_update); the Greville deviation triggers knot insertion;
//! patches whose fit error grows are re-parameterized; density control (section 3.6) thins and
//! inserts points and spreads them evenly along the surface. Points keep their patch parameters
//! `(u, v)` while they move.

// `!(x <= bound)` is deliberate throughout: it is also true for NaN (a NaN error must act).
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod bounds;
pub mod collapse;
pub mod density;
pub mod fields;
pub mod implicit;
pub mod init;
pub mod integrate;
pub mod knots;
pub mod law;
pub mod neighbours;
pub mod operators;
pub mod redistribute;
pub mod reference;
pub mod refine;
pub mod reparameterize;
pub mod repatch;
pub mod snapshot;
pub mod stage;
pub mod state;
pub mod tearing;

pub use law::{Law, StageGeometry, Velocities};
pub use state::{EvolveOptions, Evolver, Integrator, Solver, Stats};

#[cfg(test)]
pub(crate) mod tests;
