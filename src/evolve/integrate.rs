//! Time integration: forward Euler (eq. moving_datavelocity / moving_controlpoints) and the
//! three-stage strong-stability-preserving Runge–Kutta scheme of Shu and Osher. Every stage moves
//! the data points and the control nets with the same combination, then restores the nets.

use rayon::prelude::*;

use super::density;
use super::law::{ExternalLaw, Law};
use super::refine::{restore, worst_growth};
use super::stage::{move_nets, velocities, Moving, Nets};
use super::state::{Evolver, Integrator};
use crate::error::{LbError, LbResult};
use crate::geometry::Vec3;

/// The divergence indicator's bound (integrate.rs `advance`): a patch's fit error may grow by
/// this many spacings over its first fit's within a step's stages.
pub const DIVERGENCE_SPACINGS: f64 = 0.25;

/// The part of a patch's first fit error that the divergence indicator allows for, in spacings:
/// the bear's vertices start with 43 of 3374 patches above a quarter spacing (up to 0.50), which
/// evolve; the cow's and the dino's start with most of them up to 7 spacings off, which are no
/// fit of the surface to step from.
pub const START_ERROR_CAP: f64 = 1.0;

/// A closed cloud needs at least this many times a patch's points: with fewer, one patch spans
/// half the surface and no fit or flow of it means anything (the paper's ellipsoid ended so with
/// 66 points of 38-point patches, the 1200-point sphere with 11 points flung off the surface).
pub const MIN_PATCH_MULTIPLE: usize = 2;

/// Halvings of a step in which a thin part collapsed ([`Evolver::step`]): the collapse is
/// located to within `dt / 16`.
const COLLAPSE_HALVINGS: u32 = 4;

/// Times a step is taken again after parts finer than the sampling were thinned in it
/// ([`Evolver::step_thinning`]); the dino's vertices needed 4 in their first step of 1e-4.
const THINNED_RETRIES: u32 = 8;

/// A collapse (collapse.rs) as the error of step `step` from `time`: no time-step advice.
fn collapsed_at(step: u64, time: f64, msg: &str) -> LbError {
    LbError::Numerical(format!("step {step} (t = {time:.6}): {msg}"))
}

/// What to change after an explicit step failed: a smaller step, or the next safer integrator.
fn advice(integrator: Integrator, dt: f64) -> String {
    match integrator {
        Integrator::Euler => format!("try a smaller dt (now {dt}) or the 'ssprk3' integrator"),
        _ => format!(
            "try a smaller dt (now {dt}) or, for mean curvature flow, the 'semi-implicit' integrator"
        ),
    }
}

impl Integrator {
    /// Shu–Osher stages `u <- a u0 + b (u + dt L(u))`.
    fn stages(self) -> &'static [(f64, f64)] {
        match self {
            Integrator::Euler => &[(0.0, 1.0)],
            Integrator::Ssprk3 => &[(0.0, 1.0), (0.75, 0.25), (1.0 / 3.0, 2.0 / 3.0)],
            // Stepped by implicit.rs, never by `advance`.
            Integrator::SemiImplicitEuler | Integrator::SemiImplicit => &[],
        }
    }
}

impl Evolver {
    /// One step of length `dt` instead of `options.dt` (the shortened last step of a run that must
    /// end at a given time); `options.dt` is kept for the steps after it.
    pub fn step_by(
        &mut self,
        dt: f64,
        law: &Law,
        external: Option<&mut ExternalLaw<'_>>,
    ) -> LbResult<()> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(LbError::invalid(
                "dt",
                format!("must be a positive finite number, got {dt}"),
            ));
        }
        let full = std::mem::replace(&mut self.options.dt, dt);
        let out = self.step(law, external);
        self.options.dt = full;
        out
    }

    /// Advance one time step; on error the state is left as it was before the step, except at a
    /// collapse, where it is the last good state that halving the step found
    /// ([`Self::locate_collapse`]).
    pub fn step(&mut self, law: &Law, mut external: Option<&mut ExternalLaw<'_>>) -> LbResult<()> {
        self.points_at_step = self.points.len();
        self.area_check = matches!(law, Law::MeanCurvature { .. });
        let out = match self.step_thinning(law, external.as_deref_mut()) {
            Err(LbError::Numerical(msg)) if msg.contains(super::collapse::COLLAPSED) => {
                self.locate_collapse(law, external, msg)
            }
            other => other,
        };
        self.points_at_step = 0;
        // A deferred step's density control is still part of it (`control_density`).
        self.area_check = self.area_check && self.defer_density && out.is_ok();
        out
    }

    /// `collapse::check` of a step's `crossings` (of its start's `facing` pairs); where it refuses
    /// the step as a collapse both are kept for `density::unresolved_crossings`.
    pub(super) fn check_crossings(
        &mut self,
        crossings: Vec<super::collapse::Facing>,
        facing: Vec<super::collapse::Facing>,
        time: f64,
        dt: f64,
    ) -> LbResult<()> {
        let out = super::collapse::check(&crossings, time, dt, self.current_spacing);
        if out.is_err() {
            self.crossings = crossings;
            self.facing = facing;
        }
        out
    }

    /// The area of the state as the least one reached where none is yet (the first step of
    /// mean curvature flow, or of a checkpoint written before the least area was kept).
    pub(super) fn seed_least_area(&mut self) {
        if self.stats.least_area == 0.0 {
            let shares = super::tearing::areas(&self.patches);
            let mut least = 0.0;
            // (a first measurement only sets the least area: it cannot fail)
            let _ = super::tearing::check(
                &mut least,
                &self.patches,
                &self.points,
                &shares,
                self.time,
                "",
                false,
            );
            self.stats.least_area = least;
        }
    }

    /// The moved state of MCF step number `step` (from 1), which started from `start` at `time`,
    /// against the least area reached (tearing.rs), where the step carried a point far or every
    /// [`super::tearing::AREA_EVERY`] steps.
    pub(super) fn check_area(&mut self, time: f64, start: &[Vec3], step: u64) -> LbResult<()> {
        if !(step % super::tearing::AREA_EVERY == 0
            || super::tearing::moved_far(start, &self.points, self.current_spacing))
        {
            return Ok(());
        }
        let shares = super::tearing::areas(&self.patches);
        let mut least = self.stats.least_area;
        super::tearing::check(
            &mut least,
            &self.patches,
            &self.points,
            &shares,
            time,
            "the step's motion",
            true,
        )?;
        self.stats.least_area = least;
        Ok(())
    }

    /// [`Self::step_once`], taken again after density control removed a part finer than the
    /// sampling whose faces crossed in it (`density::thin_collapsing`), up to
    /// [`THINNED_RETRIES`] times; a collapse of a part the sampling resolves is returned at once.
    fn step_thinning(
        &mut self,
        law: &Law,
        mut external: Option<&mut ExternalLaw<'_>>,
    ) -> LbResult<()> {
        let mut retries = 0;
        loop {
            self.crossings.clear();
            self.facing.clear();
            match self.step_once(law, external.as_deref_mut()) {
                Err(LbError::Numerical(msg)) if msg.contains(super::collapse::COLLAPSED) => {
                    let thinned = retries < THINNED_RETRIES
                        && density::unresolved_crossings(self)
                            .is_some_and(|gone| density::thin_collapsing(self, &gone));
                    if !thinned {
                        return Err(LbError::Numerical(msg));
                    }
                    retries += 1;
                }
                other => return other,
            }
        }
    }

    /// After a step of `dt` found a thin part collapsed (the state is back at the step's start):
    /// march on in steps of `dt / 2`, halving the step at each failure and short of the step's
    /// end, down to `dt / 2^COLLAPSE_HALVINGS`, so that the last good state (and the reported
    /// time) lies within that much of the collapse, not a whole step before it. A cloud whose
    /// thin parts vanish in the first step of 1e-3 (the cow's) then stops near where they do (a
    /// tube of radius r at r²/2), where libigl's mesh flow still has states to compare.
    ///
    /// Where the shorter steps thinned parts finer than the sampling away
    /// (`density::thin_collapsing`), the cloud is no longer the one whose whole step collapsed:
    /// the march goes on to the step's end, and the step counts as one. (The dino's claws, finer
    /// than its vertices' spacing, crossed more often within a step of 1e-4 than the retries of
    /// one step allow, and the whole step's crossings included pairs farther apart than
    /// `d_min`, which shorter steps thinned as they came nearer.)
    fn locate_collapse(
        &mut self,
        law: &Law,
        mut external: Option<&mut ExternalLaw<'_>>,
        first: String,
    ) -> LbResult<()> {
        let dt = self.options.dt;
        let end = self.time + dt;
        let (count0, thinned0) = (self.step_count, self.stats.collapses_thinned);
        // Down to dt / 16, or below that to half the time in which a part at the resolution
        // that density control holds vanishes (faces `d_min` apart, a tube of radius d_min / 2:
        // (d_min / 2)^2 / 2), so that such a part's faces are seen nearing, and it is thinned
        // (`density::unresolved_crossings`), before they cross: the dino's vertices at dt = 4e-4
        // stopped at t = 0 with the march at dt / 16 and went on with steps of 1.25e-5.
        let resolution = density::d_min(self).map_or(f64::INFINITY, |d| d * d / 16.0);
        let finest = (dt / f64::from(1u32 << COLLAPSE_HALVINGS)).min(resolution);
        let mut h = dt / 2.0;
        // Shorter steps may see the faces cross earlier (each takes the facing pairs anew) or
        // another check fail first nearer to it (density control's resampling off the surface, a
        // fit error): both halve the step, and the last is named with the collapse.
        let mut nearer: Option<String> = None;
        let result = loop {
            if h < finest * (1.0 - 1e-9) {
                let also = nearer.map_or(String::new(), |m| {
                    format!("; the last shorter step that failed: {m}")
                });
                break Err(LbError::Numerical(format!(
                    "{first} (located by halving the step of {dt} down to {finest:.3e}: the state kept \
                     is the last good one, at t = {:.6}, before the collapse by t = {end:.6}{also})",
                    self.time
                )));
            }
            // The collapse happened before `end` (the whole step saw its faces cross), even where
            // shorter steps would not see it: the march stops short of `end`, unless what
            // collapsed was finer than the sampling and has been thinned since.
            let through = self.stats.collapses_thinned > thinned0;
            let last = self.time + h >= end - 1e-9 * dt;
            if last && !through {
                h /= 2.0;
                continue;
            }
            self.options.dt = if last { end - self.time } else { h };
            match self.step_thinning(law, external.as_deref_mut()) {
                Ok(()) if last => {
                    self.time = end;
                    self.step_count = count0 + 1;
                    break Ok(());
                }
                Ok(()) => {}
                Err(LbError::Numerical(msg)) => {
                    // Its first sentence (what and where; the advice is the collapse's).
                    let cut = msg.find(". ").map_or(msg.len(), |i| i + 1);
                    nearer = Some(msg[..cut].to_string());
                    h /= 2.0;
                }
                Err(e) => break Err(e),
            }
        };
        self.options.dt = dt;
        result
    }

    fn step_once(&mut self, law: &Law, external: Option<&mut ExternalLaw<'_>>) -> LbResult<()> {
        let least =
            MIN_PATCH_MULTIPLE * (self.options.patch.core_size + self.options.patch.overlap);
        if self.points.len() < least {
            return Err(LbError::Numerical(format!(
                "step {} (t = {:.6}) refused: the cloud has shrunk to {} points, fewer than its patches need ({least}: \
                 twice a patch's {} points); a shrinking surface ends so near its extinction, where \
                 density control has thinned it to a few patches. The last good state is kept",
                self.step_count + 1,
                self.time,
                self.points.len(),
                self.options.patch.core_size + self.options.patch.overlap,
            )));
        }
        if let Some(order) = self.options.integrator.implicit_order() {
            let Law::MeanCurvature { scale } = *law else {
                return Err(LbError::invalid(
                    "integrator",
                    format!(
                        "{:?} is for mean curvature flow (velocity='mcf') only",
                        self.options.integrator.name()
                    ),
                ));
            };
            return self.semi_implicit_kept(scale, order);
        }
        // Mean curvature flow whose explicit step proved unsafe stays semi-implicit.
        if let (true, Law::MeanCurvature { scale }) = (self.stats.implicit_steps > 0, law) {
            return self.implicit_instead(*scale);
        }
        // Only the moving parts change before density control, which replaces the structure
        // atomically at its end: saving them suffices to restore the last good state.
        let saved = Moving::save(self);
        match self.step_inner(law, external) {
            Ok(()) => Ok(()),
            Err(e) => {
                let (step, time) = (saved.step_count + 1, saved.time);
                saved.restore(self);
                // An explicit MCF step that diverged (a stiff or badly fitted start: real
                // meshes' vertices, noise) is replaced by the semi-implicit step, which has no
                // stability limit; a collapse is a singularity of the flow, not of the scheme.
                if let (LbError::Numerical(msg), Law::MeanCurvature { scale }) = (&e, law) {
                    if !msg.starts_with(super::collapse::COLLAPSED) {
                        return self.implicit_instead(*scale).map_err(|e2| match e2 {
                            LbError::Numerical(m) if m.starts_with(super::collapse::COLLAPSED) => {
                                collapsed_at(step, time, &m)
                            }
                            e2 => LbError::Numerical(format!(
                                "step {step} (t = {time:.6}) failed: {msg}; the semi-implicit step \
                                 that replaces an unsafe explicit one failed too: {e2}"
                            )),
                        });
                    }
                }
                Err(match e {
                    LbError::Numerical(msg) if msg.starts_with(super::collapse::COLLAPSED) => {
                        collapsed_at(step, time, &msg)
                    }
                    LbError::Numerical(msg) => LbError::Numerical(format!(
                        "step {step} (t = {time:.6}) failed: {msg}. The last good state is kept; {}",
                        advice(self.options.integrator, self.options.dt)
                    )),
                    other => other,
                })
            }
        }
    }

    /// One semi-implicit MCF step (order 2) in place of the explicit integrator's, counted in
    /// `stats.implicit_steps` (from the first, every later MCF step is taken so).
    fn implicit_instead(&mut self, scale: f64) -> LbResult<()> {
        self.semi_implicit_kept(scale, 2)?;
        self.stats.implicit_steps += 1;
        Ok(())
    }

    /// A semi-implicit step of `order`; on error (its density control included) the state is
    /// left as it was before the step.
    fn semi_implicit_kept(&mut self, scale: f64, order: u8) -> LbResult<()> {
        let saved = Moving::save(self);
        match self.step_semi_implicit(scale, super::state::IMPLICIT_TOL, order) {
            Ok(_) => Ok(()),
            Err(e) => {
                saved.restore(self);
                Err(e)
            }
        }
    }

    fn step_inner(
        &mut self,
        law: &Law,
        mut external: Option<&mut ExternalLaw<'_>>,
    ) -> LbResult<()> {
        let dt = self.options.dt;
        let time0 = self.time;
        let limit = self.options.stability * self.current_spacing * self.current_spacing;
        let substeps = if limit > 0.0 {
            (dt / limit).ceil().max(1.0) as usize
        } else {
            1
        };
        let h = dt / substeps as f64;
        // Facing faces of thin parts at the step's start (collapse.rs): checked for a crossing
        // after the substeps, before anything rebuilds the patches.
        let normals = self.facing_normals()?;
        let facing = super::collapse::facing_pairs(&self.points, &normals, &mut self.neighbours);
        // MCF shrinks the area: the first step measures its start (tearing.rs).
        let start = self.area_check.then(|| {
            self.seed_least_area();
            self.points.clone()
        });
        // Density control measures every core point's nearest neighbour; the last restoration
        // of the step gathers the same positions, so it measures them on the way.
        let density_now = !self.options.refit_always
            && !self.defer_density
            && (self.options.density.is_some() || self.options.stability > 0.0);
        let mut nearest = None;
        for sub in 0..substeps {
            // Before a re-patch (the traditional method) the last substep moves the points only.
            let keep_nets = !(self.options.refit_always && sub + 1 == substeps);
            nearest = self.advance(
                law,
                external.as_deref_mut(),
                time0 + sub as f64 * h,
                h,
                keep_nets,
                density_now && sub + 1 == substeps,
            )?;
        }
        self.stats.substeps += substeps as u64;
        self.time = time0 + dt;
        self.step_count += 1;
        if let Some(i) = self
            .points
            .par_iter()
            .with_min_len(4096)
            .position_first(|x| !x.iter().all(|v| v.is_finite()))
        {
            return Err(LbError::Numerical(format!("point {i} is no longer finite")));
        }
        if !facing.is_empty() {
            let crossings = super::collapse::crossed(&facing, &normals, &self.points);
            self.check_crossings(crossings, facing, time0, dt)?;
        }
        if let Some(start) = &start {
            self.check_area(time0, start, self.step_count)?;
        }
        if !(self.stats.max_interp_error.is_finite()) {
            return Err(LbError::Numerical(
                "the interpolation error is no longer finite".into(),
            ));
        }
        if self.options.refit_always {
            self.repatch()?;
        } else {
            // Parameters that no longer suit their points, then section 3.4 (refine nets that
            // deviate), then 3.6 (keep the sampling density).
            super::reparameterize::reparameterize_where_needed(self)?;
            super::knots::insert_where_deviating(self)?;
            if !self.defer_density {
                density::control_with(self, nearest)?;
            }
        }
        Ok(())
    }

    /// One explicit step of length `dt` from time `time0` (all stages, each followed by the
    /// restoration of the nets). With `nearest`, the last restoration also measures the nearest
    /// neighbour of every point within its core patch (returned, in point order).
    fn advance(
        &mut self,
        law: &Law,
        mut external: Option<&mut ExternalLaw<'_>>,
        time0: f64,
        dt: f64,
        keep_nets: bool,
        nearest: bool,
    ) -> LbResult<Option<Vec<(f64, u32)>>> {
        let stages = self.options.integrator.stages();
        // The stage's start is needed only by stages that combine it with the current state.
        let multi = stages.iter().any(|&(a, _)| a != 0.0);
        let x0: Vec<Vec3> = if multi {
            self.points.clone()
        } else {
            Vec::new()
        };
        let c0 = multi.then(|| Nets::save(&self.patches));
        // A single-stage step whose nets are rebuilt afterwards needs neither their motion nor
        // their restoration (closed-form laws; callbacks also see the Greville points).
        let points_only = !keep_nets && !multi && !matches!(law, Law::External);
        let mut measured = None;
        let stage_times = match self.options.integrator {
            Integrator::Euler => [0.0, 0.0, 0.0],
            Integrator::Ssprk3 => [0.0, 1.0, 0.5],
            Integrator::SemiImplicitEuler | Integrator::SemiImplicit => [0.0; 3],
        };
        for (s, &(a, b)) in stages.iter().enumerate() {
            self.time = time0 + stage_times[s] * dt;
            let from = |i: usize, d: usize| if multi { a * x0[i][d] } else { 0.0 };
            match (law, external.as_deref_mut()) {
                (Law::External, Some(callback)) => {
                    let vel = velocities(self, callback)?;
                    for (i, x) in self.points.iter_mut().enumerate() {
                        for d in 0..3 {
                            x[d] = from(i, d) + b * (x[d] + dt * vel.points[i][d]);
                        }
                    }
                    for (k, p) in self.patches.iter_mut().enumerate() {
                        let c0 = c0.as_ref().map(|n| n.net(k));
                        for (j, c) in p.surface.c.iter_mut().enumerate() {
                            let start = c0.map_or(0.0, |c0| a * c0[j]);
                            *c = start + b * (*c + dt * vel.controls[k][j]);
                        }
                    }
                }
                _ => {
                    let velocity = move_nets(self, law, c0.as_ref(), (a, b, dt), !points_only)?;
                    self.points
                        .par_iter_mut()
                        .zip(&velocity)
                        .enumerate()
                        .with_min_len(4096)
                        .for_each(|(i, (x, v))| {
                            for d in 0..3 {
                                x[d] = from(i, d) + b * (x[d] + dt * v[d]);
                            }
                        });
                }
            }
            if points_only {
                continue;
            }
            let tol = self.interp_tolerance();
            let last = s + 1 == stages.len();
            let mut cores = (nearest && last).then(|| {
                let total = self.patches.iter().map(|p| p.n_core).sum();
                vec![(f64::INFINITY, 0u32); total]
            });
            let spacing = self.current_spacing.min(self.spacing);
            let rep = restore(
                &self.points,
                &mut self.patches,
                tol,
                self.options.solver,
                self.options.gs_max_iter,
                !self.options.refit_always,
                cores.as_deref_mut(),
            );
            if let Some(cores) = cores {
                measured = Some(super::stage::gather_cores(self, &cores));
            }
            self.stats.gauss_seidel_patches += rep.patches_refined;
            self.stats.gauss_seidel_sweeps += rep.sweeps;
            self.stats.max_interp_error = self.stats.max_interp_error.max(rep.max_error_before);
            // Divergence indicator: after the solve every patch's data must still lie on a surface
            // of its spline space to within a fraction of the spacing (a torn or folded cloud
            // does not), beyond what its first fit already missed by (a hard start: uneven mesh
            // vertices, noise), up to `START_ERROR_CAP` spacings of that. Non-finite errors
            // count as divergence too.
            let bound = DIVERGENCE_SPACINGS * spacing;
            let (growth, after, start) = worst_growth(&self.patches, START_ERROR_CAP * spacing);
            // (written so that a NaN error also counts as divergence)
            if rep.max_error_after.is_nan() || growth.is_nan() || growth > bound {
                let msg = if start > START_ERROR_CAP * spacing {
                    format!(
                        "the fit error {after:.3e} of a patch is more than a quarter of the point \
                         spacing ({bound:.3e}) above {START_ERROR_CAP} spacing(s): its first fit \
                         already missed its points by {start:.3e}, so the cloud is too coarse or too \
                         noisy there for the patches to follow (noise, a part thinner than the \
                         spacing, or a sharp edge)"
                    )
                } else {
                    format!(
                        "the fit error {after:.3e} of a patch grew by more than a quarter of the \
                         point spacing ({bound:.3e}) over the {start:.3e} of its first fit: the cloud \
                         no longer resembles a smooth surface"
                    )
                };
                return Err(LbError::Numerical(msg));
            }
        }
        Ok(measured)
    }
}
