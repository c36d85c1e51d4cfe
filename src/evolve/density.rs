//! Density control (paper section 3.6): points closer than `d_min` to their nearest neighbour are
//! removed, and a point is inserted at the parameter midpoint `S((u_i + u_j) / 2, ...)` between
//! a point and its nearest core neighbour farther than `d_max`. Patches that lose too many points
//! for their fit trigger a re-patching of the cloud (counted in the stats).

use std::num::NonZero;

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;

use super::init::{build_patches, weights_around};
use super::stage::patch_geometry;
use super::state::{Evolver, EvolvingPatch};
use crate::bspline::SurfaceDesign;
use crate::error::LbResult;
use crate::geometry::{PointGeometry, Vec3};
use crate::linalg::NormalEquations;
use crate::patch::patching::Tree;

/// Mean distance of each point to its nearest other point.
pub fn mean_spacing(points: &[Vec3]) -> f64 {
    let d = nearest_distances(points);
    d.iter().sum::<f64>() / d.len().max(1) as f64
}

/// Distance of every point to its nearest other point (and that neighbour).
pub fn nearest(points: &[Vec3]) -> Vec<(f64, u32)> {
    let tree: Tree = ImmutableKdTree::new_from_slice(points);
    let two = NonZero::new(2).unwrap();
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            tree.nearest_n::<SquaredEuclidean>(p, two)
                .into_iter()
                .find(|n| n.item as usize != i)
                .map(|n| (n.distance.sqrt(), n.item))
                .unwrap_or((f64::INFINITY, i as u32))
        })
        .collect()
}

fn nearest_distances(points: &[Vec3]) -> Vec<f64> {
    nearest(points).into_iter().map(|(d, _)| d).collect()
}

/// Apply removal and insertion; rebuild the patches when they no longer hold enough points.
pub fn control(ev: &mut Evolver) -> LbResult<()> {
    if ev.options.density.is_none() && ev.options.stability <= 0.0 {
        return Ok(());
    }
    let near = nearest(&ev.points);
    ev.current_spacing = near.iter().map(|&(d, _)| d).sum::<f64>() / near.len().max(1) as f64;
    let Some((lo, hi)) = ev.options.density else {
        return Ok(());
    };
    let (d_min, d_max) = (lo * ev.spacing, hi * ev.spacing);
    let n = ev.points.len();
    // Removal (section 3.6), in index order: drop i when its nearest surviving neighbour is
    // closer than d_min (never both points of a pair).
    let mut removed = vec![false; n];
    let mut n_removed = 0usize;
    for i in 0..n {
        let (d, j) = near[i];
        if d < d_min && !removed[j as usize] {
            removed[i] = true;
            n_removed += 1;
        }
    }
    // Insertion at parameter midpoints between core neighbours that are too far apart.
    let mut inserted: Vec<(usize, [f64; 2])> = Vec::new();
    for i in 0..n {
        let (d, j) = near[i];
        if d > d_max
            && (i as u32) < j
            && !removed[i]
            && !removed[j as usize]
            && ev.core_of[i] == ev.core_of[j as usize]
        {
            let k = ev.core_of[i] as usize;
            let (a, b) = (ev.core_slot[i] as usize, ev.core_slot[j as usize] as usize);
            let uv = &ev.patches[k].uv;
            inserted.push((
                k,
                [(uv[a][0] + uv[b][0]) / 2.0, (uv[a][1] + uv[b][1]) / 2.0],
            ));
        }
    }
    if n_removed == 0 && inserted.is_empty() {
        return Ok(());
    }
    ev.stats.points_removed += n_removed as u64;
    ev.stats.points_inserted += inserted.len() as u64;
    // Compact the point array and remap every patch.
    let mut new_index = vec![u32::MAX; n];
    let mut points = Vec::with_capacity(n - n_removed + inserted.len());
    for i in 0..n {
        if !removed[i] {
            new_index[i] = points.len() as u32;
            points.push(ev.points[i]);
        }
    }
    let mut added_to: Vec<Vec<(u32, [f64; 2])>> = vec![Vec::new(); ev.patches.len()];
    for (k, uv) in inserted {
        let (pos, _) = patch_geometry(&ev.patches[k], &[uv])?;
        added_to[k].push((points.len() as u32, uv));
        points.push(pos[0]);
    }
    let unknowns = ev.options.patch.fit.unknowns();
    let min_members = (ev.options.repatch_below * unknowns as f64).ceil() as usize;
    let mut need_repatch = false;
    let opts = ev.options.patch.clone();
    let mut patches = Vec::with_capacity(ev.patches.len());
    for (k, p) in ev.patches.iter().enumerate() {
        let keep = |m: &u32| !removed[*m as usize];
        let core: Vec<u32> = p.members[..p.n_core]
            .iter()
            .filter(|m| keep(m))
            .map(|&m| new_index[m as usize])
            .collect();
        let core_uv: Vec<[f64; 2]> = p.members[..p.n_core]
            .iter()
            .zip(&p.uv)
            .filter(|(m, _)| keep(m))
            .map(|(_, uv)| *uv)
            .collect();
        if core.is_empty() && added_to[k].is_empty() {
            continue;
        }
        let rest: Vec<u32> = p.members[p.n_core..]
            .iter()
            .filter(|m| keep(m))
            .map(|&m| new_index[m as usize])
            .collect();
        let rest_uv: Vec<[f64; 2]> = p.members[p.n_core..]
            .iter()
            .zip(&p.uv[p.n_core..])
            .filter(|(m, _)| keep(m))
            .map(|(_, uv)| *uv)
            .collect();
        let mut members = core;
        let mut uv = core_uv;
        for &(m, q) in &added_to[k] {
            members.push(m);
            uv.push(q);
        }
        let n_core = members.len();
        members.extend(rest);
        uv.extend(rest_uv);
        if members.len() < min_members {
            need_repatch = true;
        }
        let mut q = p.clone();
        q.members = members;
        q.n_core = n_core;
        q.uv = uv;
        patches.push(q);
    }
    if need_repatch {
        let mut trial = ev.clone();
        trial.points = points;
        trial.patches = patches;
        trial.repatch()?;
        *ev = trial;
        return Ok(());
    }
    // Same surfaces, new member sets: refresh the weights, design and normal matrices.
    for p in patches.iter_mut() {
        refresh(p, &points, &opts)?;
    }
    ev.points = points;
    ev.patches = patches;
    ev.reindex();
    Ok(())
}

/// Recompute a patch's weights (around its core point nearest the core centroid, as in section
/// 3.1), design and normal matrices for its current members, keeping its evolved net and
/// Lagrangian parameters.
pub fn refresh(
    p: &mut EvolvingPatch,
    points: &[Vec3],
    opts: &crate::patch::Options,
) -> LbResult<()> {
    let pts: Vec<Vec3> = p.members.iter().map(|&m| points[m as usize]).collect();
    let core = &pts[..p.n_core.max(1)];
    let mut mean = [0.0; 3];
    for q in core {
        for d in 0..3 {
            mean[d] += q[d] / core.len() as f64;
        }
    }
    let dist =
        |q: &Vec3| (q[0] - mean[0]).powi(2) + (q[1] - mean[1]).powi(2) + (q[2] - mean[2]).powi(2);
    let center = *core
        .iter()
        .min_by(|a, b| dist(a).total_cmp(&dist(b)))
        .unwrap_or(&pts[0]);
    p.weights = weights_around(&pts, &center, opts.weights, p.radius);
    let (u, v): (Vec<f64>, Vec<f64>) = p.uv.iter().map(|q| (q[0], q[1])).unzip();
    p.design = SurfaceDesign::new(&p.surface.tu, &p.surface.tv, &u, &v, 0, 0)?;
    let targets: Vec<f64> = pts.iter().flat_map(|x| x.iter().copied()).collect();
    p.normal = NormalEquations::from_design(&p.design, &p.weights, &targets, 3)?;
    super::refine::prepare(p)?;
    p.fit_error = super::refine::interpolation_error(p, &targets);
    Ok(())
}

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

    /// Geometry of every point from its core patch.
    pub fn geometry(&self) -> LbResult<Vec<PointGeometry>> {
        let mut out = vec![PointGeometry::NAN; self.points.len()];
        let per: Vec<LbResult<Vec<PointGeometry>>> = {
            use rayon::prelude::*;
            self.patches
                .par_iter()
                .map(|p| super::stage::core_geometry(self, p))
                .collect()
        };
        for (p, g) in self.patches.iter().zip(per) {
            for (&m, gi) in p.members[..p.n_core].iter().zip(g?) {
                out[m as usize] = gi;
            }
        }
        Ok(out)
    }
}
