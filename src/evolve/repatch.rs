//! Rebuilding an evolving state's patches from its current cloud, the point-to-core index, and
//! the geometry of every point from its core patch.

use super::init::build_patches;
use super::state::Evolver;
use crate::error::LbResult;
use crate::geometry::{PointGeometry, Vec3};

impl Evolver {
    /// Rebuild every patch from the current cloud (new cores, frames, parameters and fits).
    pub fn repatch(&mut self) -> LbResult<()> {
        let normals: Vec<Vec3> = self.geometry()?.iter().map(|g| g.normal).collect();
        let (patches, _) = build_patches(&self.points, &normals, &self.options.patch)?;
        self.patches = patches;
        self.stats.repatches += 1;
        self.reindex();
        Ok(())
    }

    /// Recompute `core_of` and `core_slot` from the patches.
    pub fn reindex(&mut self) {
        let n = self.points.len();
        self.core_of = vec![u32::MAX; n];
        self.core_slot = vec![u32::MAX; n];
        for (k, p) in self.patches.iter().enumerate() {
            for (s, &m) in p.members[..p.n_core].iter().enumerate() {
                self.core_of[m as usize] = k as u32;
                self.core_slot[m as usize] = s as u32;
            }
        }
    }

    /// Outward unit normal of every point from its core patch (the normals of
    /// [`Evolver::geometry`], computed without the rest of it).
    pub fn normals(&self) -> LbResult<Vec<Vec3>> {
        self.per_core([f64::NAN; 3], super::stage::core_normals)
    }

    /// [`Evolver::normals`] for the collapse check: NaN where a point's core patch stands steep
    /// over its plane (`stage::core_facing_normals`), so that no facing pair rests on such a
    /// normal.
    pub fn facing_normals(&self) -> LbResult<Vec<Vec3>> {
        self.per_core([f64::NAN; 3], super::stage::core_facing_normals)
    }

    /// Geometry of every point from its core patch.
    pub fn geometry(&self) -> LbResult<Vec<PointGeometry>> {
        self.per_core(PointGeometry::NAN, super::stage::core_geometry)
    }

    /// `of(patch)` (one value per core point) gathered in point order; `none` where a point is in
    /// no core.
    fn per_core<T: Copy + Send>(
        &self,
        none: T,
        of: fn(&super::state::EvolvingPatch) -> LbResult<Vec<T>>,
    ) -> LbResult<Vec<T>> {
        use rayon::prelude::*;
        let mut out = vec![none; self.points.len()];
        let per: Vec<LbResult<Vec<T>>> = self.patches.par_iter().map(of).collect();
        for (p, g) in self.patches.iter().zip(per) {
            for (&m, gi) in p.members[..p.n_core].iter().zip(g?) {
                out[m as usize] = gi;
            }
        }
        Ok(out)
    }
}
