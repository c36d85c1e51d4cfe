//! Starting an evolution (the t = 0 half, paper sections 3.1–3.3): the options checked, the static
//! estimate's outward normals, the patches of `crate::patch::net` wrapped with the stages' caches.

use rayon::prelude::*;

use super::state::EvolvingPatch;
use crate::error::{LbError, LbResult};
use crate::geometry::Vec3;
use crate::patch::{Options as PatchOptions, Patch};

impl EvolvingPatch {
    /// Wrap a patch with the caches of the stages ([`super::refine::prepare`] without a new
    /// factor: [`Patch::build`] and [`Patch::refresh`] leave it current).
    pub fn new(patch: Patch) -> LbResult<EvolvingPatch> {
        let start_error = patch.fit_error;
        let mut p = EvolvingPatch {
            patch,
            stage_basis: Default::default(),
            greville_basis: Default::default(),
            projector: None,
            start_error,
        };
        super::refine::rebase(&mut p)?;
        Ok(p)
    }
}

/// The evolving patches of a cloud ([`crate::patch::build_patches`] wrapped for the stages).
pub fn build_patches(
    points: &[Vec3],
    normals: &[Vec3],
    opts: &PatchOptions,
) -> LbResult<(Vec<EvolvingPatch>, Vec<u32>)> {
    let (patches, core_of) = crate::patch::build_patches(points, normals, opts)?;
    let patches = patches
        .into_par_iter()
        .with_min_len(8)
        .map(EvolvingPatch::new)
        .collect::<LbResult<Vec<_>>>()?;
    Ok((patches, core_of))
}

impl super::state::Evolver {
    /// Build the patches of `points` and prepare an evolution with `options`.
    pub fn new(points: Vec<Vec3>, options: super::state::EvolveOptions) -> LbResult<Self> {
        Self::with_normals(points, None, options)
    }

    /// [`Self::new`] with the points' outward normals given (the public `Evolver` passes
    /// `estimate_geometry`'s, whose orientation holds on thin parts): they orient the patches
    /// and keep them on one sheet (`crate::patch::sheet`). Without them the static estimate
    /// of the flow's own patches gives them.
    pub fn with_normals(
        points: Vec<Vec3>,
        normals: Option<Vec<Vec3>>,
        options: super::state::EvolveOptions,
    ) -> LbResult<Self> {
        let o = &options;
        if !(o.dt > 0.0 && o.dt.is_finite()) {
            return Err(LbError::invalid(
                "dt",
                format!("must be a positive finite number, got {}", o.dt),
            ));
        }
        if !(o.deviation_tol > 0.0) {
            return Err(LbError::invalid(
                "deviation_tol",
                format!(
                    "must be a positive number (infinity: no knot insertion), got {}",
                    o.deviation_tol
                ),
            ));
        }
        for (name, value) in [("interp_tol", o.interp_tol)] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(LbError::invalid(
                    name,
                    format!("must be a positive finite number, got {value}"),
                ));
            }
        }
        if !(o.stability >= 0.0 && o.stability.is_finite()) {
            return Err(LbError::invalid(
                "stability",
                format!("must be a finite number >= 0, got {}", o.stability),
            ));
        }
        if o.gs_max_iter == 0 {
            return Err(LbError::invalid("gs_max_iter", "must be at least 1"));
        }
        if let Some((lo, hi)) = o.density {
            if !(lo > 0.0 && hi > lo && hi.is_finite()) {
                return Err(LbError::invalid(
                    "density",
                    format!("needs 0 < d_min < d_max, got ({lo}, {hi})"),
                ));
            }
        }
        crate::patch::validate(&points, &o.patch)?;
        let normals: Vec<Vec3> = match normals {
            Some(n) => {
                crate::patch::sheet::check_normals(points.len(), &n)?;
                n
            }
            None => {
                let statics = crate::patch::estimate(&points, &o.patch)?;
                statics.geometry.iter().map(|g| g.normal).collect()
            }
        };
        let (patches, core_of) = build_patches(&points, &normals, &o.patch)?;
        let spacing = super::neighbours::mean_spacing(&points);
        let mut ev = super::state::Evolver {
            points,
            patches,
            core_of,
            core_slot: Vec::new(),
            time: 0.0,
            step_count: 0,
            options,
            spacing,
            current_spacing: spacing,
            resampled_spacing: spacing,
            reference_scale: Vec::new(),
            start_spacing: Vec::new(),
            stats: Default::default(),
            fields: Vec::new(),
            defer_density: false,
            neighbours: None,
            crossings: Vec::new(),
            facing: Vec::new(),
            points_at_step: 0,
            area_check: false,
        };
        ev.reindex();
        ev.reference_scale = super::reference::reference_scale(&ev);
        ev.start_spacing = super::reference::start_spacing(&ev, &ev.reference_scale);
        Ok(ev)
    }
}
