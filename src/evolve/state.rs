//! The evolving state: the cloud, its patches (each with a 3-D control net over fixed parameters)
//! and the counters reported to users.

use crate::bspline::{DerivativeDesign, GridDesign};
use crate::geometry::Vec3;
use crate::patch::{Options as PatchOptions, Patch};
use crate::simd::{start_of, Starts};

/// One patch carried along by the flow: the shared [`Patch`] with the caches of the stages.
#[derive(Debug, Clone)]
pub struct EvolvingPatch {
    pub patch: Patch,
    /// Bases at the core parameters and on the Greville grid, where every stage evaluates the
    /// geometry (rebuilt by `refine::prepare` whenever knots or members change).
    pub stage_basis: DerivativeDesign,
    pub greville_basis: GridDesign,
    /// The least-squares projection of the direct solver, built on the first restoration after
    /// `refine::prepare` (in-place evolution only; `refit="always"` rebuilds the patches
    /// every step and solves with the factor).
    pub projector: Option<super::projector::Projector>,
}

impl std::ops::Deref for EvolvingPatch {
    type Target = Patch;
    fn deref(&self) -> &Patch {
        &self.patch
    }
}

impl std::ops::DerefMut for EvolvingPatch {
    fn deref_mut(&mut self) -> &mut Patch {
        &mut self.patch
    }
}

impl AsRef<Patch> for EvolvingPatch {
    fn as_ref(&self) -> &Patch {
        &self.patch
    }
}

impl EvolvingPatch {
    /// Where the arrays that a stage reads begin (members, net, both bases), for
    /// [`crate::simd::prefetch_starts`].
    pub fn stage_starts(&self) -> Starts<9> {
        let [a, b, c] = self.stage_basis.starts();
        let [d, e, f, g] = self.greville_basis.starts();
        let (m, n) = (start_of(&self.members), start_of(&self.surface.c));
        [m, n, a, b, c, d, e, f, g]
    }

    /// Where the arrays that a restoration through the cached projector reads begin.
    pub fn restore_starts(&self) -> Starts<6> {
        let [a, b, c, d] = self.projector.as_ref().map_or([0; 4], |q| q.starts());
        [
            start_of(&self.members),
            start_of(&self.surface.c),
            a,
            b,
            c,
            d,
        ]
    }
}

/// An explicit time integrator (its stages are in integrate.rs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    Euler,
    Ssprk3,
}

/// How a control net is pulled back to its data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// Gauss–Seidel sweeps on the weighted normal equations (paper eq. gauss_seidel_update).
    GaussSeidel,
    /// Cached Cholesky factor of the same normal equations (exact in one solve).
    Direct,
}

/// Options of an evolution (validated by [`Evolver::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EvolveOptions {
    pub dt: f64,
    pub integrator: Integrator,
    pub patch: PatchOptions,
    /// Gauss–Seidel runs where the interpolation error exceeds `interp_tol * h` (h: mean spacing).
    pub interp_tol: f64,
    /// Knots are inserted where the Greville deviation exceeds `deviation_tol * radius`.
    pub deviation_tol: f64,
    pub gs_max_iter: usize,
    pub solver: Solver,
    /// Density bounds as multiples of the initial mean nearest-neighbour spacing; `None`: off.
    pub density: Option<(f64, f64)>,
    /// Rebuild all patches every step (the traditional method of section 3.7).
    pub refit_always: bool,
    /// Re-patch when a patch holds fewer than `repatch_below * n_ctrl^2` points.
    pub repatch_below: f64,
    /// Explicit stages are split into substeps of at most `stability * h^2` (h: current mean
    /// spacing), the measured stability limit of the stiff curvature operator; 0 disables.
    pub stability: f64,
}

/// Counters and maxima of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    pub gauss_seidel_patches: u64,
    pub gauss_seidel_sweeps: u64,
    pub max_interp_error: f64,
    pub knot_insertions: u64,
    pub points_removed: u64,
    pub points_inserted: u64,
    pub repatches: u64,
    pub substeps: u64,
    /// Single patches rebuilt because their fit error grew (reparameterize.rs).
    pub reparameterizations: u64,
}

/// The evolving cloud.
#[derive(Debug, Clone)]
pub struct Evolver {
    pub points: Vec<Vec3>,
    pub patches: Vec<EvolvingPatch>,
    /// Core patch of every point.
    pub core_of: Vec<u32>,
    /// Row of every point inside its core patch's member list.
    pub core_slot: Vec<u32>,
    pub time: f64,
    pub step_count: u64,
    pub options: EvolveOptions,
    /// Mean nearest-neighbour spacing at construction.
    pub spacing: f64,
    /// Mean nearest-neighbour spacing now (refreshed by density control).
    pub current_spacing: f64,
    pub stats: Stats,
    /// Scalar fields carried by the points (one value per point each): density control drops the
    /// values of removed points and gives moved and inserted points the value of the patch fit of
    /// the field at their new parameters. Owned by the caller between steps (not checkpointed here).
    pub fields: Vec<Vec<f64>>,
    /// Leave density control to an explicit [`Evolver::control_density`] call after the step (a
    /// field solver updates its fields on the moved points first).
    pub defer_density: bool,
}
