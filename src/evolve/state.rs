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
    pub projector: Option<crate::patch::projector::Projector>,
    /// Fit error of the patch's first fit (at its construction; a reparameterized patch keeps its
    /// predecessor's, a loaded one takes its saved fit error): the divergence indicator allows
    /// growth over it, not over zero (integrate.rs, `START_ERROR_CAP`).
    pub start_error: f64,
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

/// A time integrator: the explicit ones' stages are in integrate.rs, the linearly implicit mean
/// curvature flow steps in implicit.rs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    /// Forward Euler (the paper's eqs. moving_datavelocity / moving_controlpoints).
    Euler,
    /// Three-stage strong-stability-preserving Runge–Kutta (Shu and Osher).
    Ssprk3,
    /// Linearly implicit Euler on `x_t = s Delta x` (mean curvature flow only), order 1.
    SemiImplicitEuler,
    /// Its smoothed Richardson extrapolation, order 2.
    SemiImplicit,
}

impl Integrator {
    /// The public names, in the order of the variants.
    pub const NAMES: [&'static str; 4] =
        ["euler", "ssprk3", "semi-implicit-euler", "semi-implicit"];

    /// The integrator of a public name.
    pub fn from_name(name: &str) -> Option<Integrator> {
        match name {
            "euler" => Some(Integrator::Euler),
            "ssprk3" => Some(Integrator::Ssprk3),
            "semi-implicit-euler" => Some(Integrator::SemiImplicitEuler),
            "semi-implicit" => Some(Integrator::SemiImplicit),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// Time order of a linearly implicit integrator; `None` for the explicit ones.
    pub fn implicit_order(self) -> Option<u8> {
        match self {
            Integrator::SemiImplicitEuler => Some(1),
            Integrator::SemiImplicit => Some(2),
            Integrator::Euler | Integrator::Ssprk3 => None,
        }
    }

    /// The default substep limit factor `c` of `dt_sub <= c h^2` (h: current mean spacing) for
    /// patches of `degree` (docs/architecture.md, Stability): the most negative eigenvalue of the
    /// linearised curvature operator scales as `-a / h^2` with `a` larger for biquartic than for
    /// biquadratic patches, forward Euler is stable for `dt |lambda| <= 2` and SSP-RK3 for `<= 2.51`,
    /// and the factors keep a 20% margin (the measurements: BENCHMARKS.md, "Figures behind the
    /// defaults and docstrings", "Evolver"). The implicit steps have no explicit stages to
    /// split: 0.
    pub fn default_stability(self, degree: usize) -> f64 {
        match (self, degree <= 2) {
            (Integrator::Euler, true) => 1.6,
            (Integrator::Ssprk3, true) => 2.0,
            (Integrator::Euler, false) => 0.37,
            (Integrator::Ssprk3, false) => 0.47,
            (Integrator::SemiImplicitEuler | Integrator::SemiImplicit, _) => 0.0,
        }
    }
}

/// Density bounds of `density="auto"` as multiples of the initial mean nearest-neighbour spacing.
pub const AUTO_DENSITY: (f64, f64) = (0.7, 2.0);

/// Relative residual at which the implicit steps' linear solves stop.
pub const IMPLICIT_TOL: f64 = 1e-10;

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

impl Default for EvolveOptions {
    /// The public defaults of `lbspline_rs.Evolver` (their one home; the bindings and the Python
    /// signatures take them from here). `dt` has none: it is NaN here and must be set.
    fn default() -> Self {
        let patch = PatchOptions::flow();
        let integrator = Integrator::Euler;
        EvolveOptions {
            dt: f64::NAN,
            integrator,
            stability: integrator.default_stability(patch.fit.degree),
            patch,
            interp_tol: 1e-6,
            // Knot insertion off: the added control points are held only by the fit's weak
            // far-field weights, which makes the flow unstable (BENCHMARKS.md, "Figures behind
            // the defaults and docstrings", "Evolver").
            deviation_tol: f64::INFINITY,
            gs_max_iter: 200,
            solver: Solver::Direct,
            density: Some(AUTO_DENSITY),
            refit_always: false,
            repatch_below: 1.2,
        }
    }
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
    /// Mean curvature flow steps of an explicit integrator taken by the semi-implicit scheme
    /// instead, where the explicit step was unsafe (integrate.rs).
    pub implicit_steps: u64,
    /// Steps retried after the faces of a part finer than `d_min` crossed and density control
    /// removed the crossing points (density.rs `thin_collapsing`).
    pub collapses_thinned: u64,
    /// The least area of the patched surface that mean curvature flow has reached (tearing.rs:
    /// a state far above it is torn); 0 before the first MCF step.
    pub least_area: f64,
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
    /// Mean nearest-neighbour spacing after the last resampling of density control (the initial
    /// spacing before any): what growth insertion restores (density.rs). A relaxed cloud is more
    /// even than most starts, so its spacing, not the start's, is the resolution to hold.
    pub resampled_spacing: f64,
    /// Every point's reference spacing as a multiple of `spacing` (reference.rs): 1 on an even
    /// start, the local spacing where the start's density varies; density control holds each
    /// point to its own.
    pub reference_scale: Vec<f64>,
    /// Every point's own nearest-neighbour distance at the start, as a multiple of `spacing`
    /// (reference.rs; 1 on an even start, the reference scale for inserted points): removal and
    /// insertion take the smaller and the larger of it and `reference_scale`.
    pub start_spacing: Vec<f64>,
    pub stats: Stats,
    /// Scalar fields carried by the points (one value per point each): density control drops the
    /// values of removed points and gives moved and inserted points the value of the patch fit of
    /// the field at their new parameters. Owned by the caller between steps (not checkpointed here).
    pub fields: Vec<Vec<f64>>,
    /// Leave density control to an explicit [`Evolver::control_density`] call after the step (a
    /// field solver updates its fields on the moved points first).
    pub defer_density: bool,
    /// Nearest-point lists of the collapse check, kept between steps (collapse.rs; rebuilt
    /// whenever they may have gone stale, not checkpointed).
    pub neighbours: Option<super::collapse::Neighbours>,
    /// The facing pairs that crossed in the last step refused as a collapse (collapse.rs), for
    /// the thinning of parts finer than the sampling (density.rs `thin_collapsing`); transient.
    pub crossings: Vec<super::collapse::Facing>,
    /// Every facing pair at the start of that step (the thin parts, of which the crossing pairs
    /// are the collapsing places); transient.
    pub facing: Vec<super::collapse::Facing>,
    /// The number of points when the current [`Evolver::step`] began (0: none running), against
    /// which density control bounds the growth of the cloud within one step (density.rs
    /// `INSERT_LIMIT`); transient.
    pub points_at_step: usize,
    /// Whether the current [`Evolver::step`] is one of mean curvature flow, whose states are
    /// checked against `stats.least_area` (tearing.rs), density control's included (also in the
    /// `control_density` that follows a deferred step); transient.
    pub area_check: bool,
}
