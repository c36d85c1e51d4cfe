//! One explicit stage: geometry at the data points (from their core patch) and at the Greville
//! points of every patch, then the velocities of the points and of the control nets.

use rayon::prelude::*;

use super::law::{ExternalLaw, Law, StageGeometry, Velocities};
use super::state::{Evolver, EvolvingPatch};
use crate::bspline::{greville_abscissae, DerivativeDesign, GridDesign};
use crate::error::{LbError, LbResult};
use crate::geometry::{curvatures_from_derivatives, from_derivatives, PointGeometry, Vec3};
use crate::simd::prefetch_starts;

/// Oriented geometry (full, with principal directions) from rows of `S, S_u, S_v, S_uu, S_uv,
/// S_vv` (dim 3).
fn geometry_of_rows(p: &EvolvingPatch, d: &[f64]) -> Vec<PointGeometry> {
    d.chunks_exact(18)
        .map(|row| oriented(p, row, from_derivatives))
        .collect()
}

type FromDerivatives = fn(&Vec3, &Vec3, &Vec3, &Vec3, &Vec3) -> Option<PointGeometry>;

/// Geometry of one row of 18 derivative values, oriented by the patch sign.
#[inline]
fn oriented(p: &EvolvingPatch, row: &[f64], geometry: FromDerivatives) -> PointGeometry {
    let t = |k: usize| -> Vec3 { [row[3 * k], row[3 * k + 1], row[3 * k + 2]] };
    let g = geometry(&t(1), &t(2), &t(3), &t(4), &t(5)).unwrap_or(PointGeometry::NAN);
    if p.sign < 0.0 {
        g.flipped()
    } else {
        g
    }
}

/// Position and geometry of `surface` at `(u, v)` pairs, oriented by the patch sign.
pub fn patch_geometry(
    p: &EvolvingPatch,
    uv: &[[f64; 2]],
) -> LbResult<(Vec<Vec3>, Vec<PointGeometry>)> {
    let (u, v): (Vec<f64>, Vec<f64>) = uv.iter().map(|q| (q[0], q[1])).unzip();
    let d = p.surface.derivatives_serial(&u, &v, 2)?;
    let pos = d.chunks_exact(18).map(|r| [r[0], r[1], r[2]]).collect();
    Ok((pos, geometry_of_rows(p, &d)))
}

/// The bases where every stage evaluates a patch: the derivative design at its core
/// parameters and the tensor design of its Greville grid.
pub fn stage_bases(p: &EvolvingPatch) -> LbResult<(DerivativeDesign, GridDesign)> {
    let (tu, tv) = (&p.surface.tu, &p.surface.tv);
    let core = DerivativeDesign::new(tu, tv, &p.uv[..p.n_core])?;
    let grid = GridDesign::new(tu, tv, &greville_abscissae(tu), &greville_abscissae(tv))?;
    Ok((core, grid))
}

/// Geometry at a patch's core points from the patch net and the cached basis. (Refitting with
/// weights recentred on each core point did not remove the spurious growing modes, so the single
/// fit per patch is kept; figures: BENCHMARKS.md, "Rust core comments".)
pub fn core_geometry(p: &EvolvingPatch) -> LbResult<Vec<PointGeometry>> {
    Ok(geometry_of_rows(p, &core_rows(p)?))
}

/// Rows of `S, S_u, S_v, S_uu, S_uv, S_vv` at a patch's core parameters (the cached basis).
fn core_rows(p: &EvolvingPatch) -> LbResult<Vec<f64>> {
    let mut d = vec![0.0; p.stage_basis.rows() * 18];
    p.surface.derivatives_cached(&p.stage_basis, &mut d)?;
    Ok(d)
}

/// Outward unit normals of a patch's core points: [`core_geometry`]'s normals, without the
/// principal directions (the collapse check needs the normals alone at every step's start).
pub fn core_normals(p: &EvolvingPatch) -> LbResult<Vec<Vec3>> {
    Ok(core_rows(p)?
        .chunks_exact(18)
        .map(|row| oriented(p, row, curvatures_from_derivatives).normal)
        .collect())
}

/// A normal more than 60° off its patch's construction plane (`e_1 x e_2` of the frame) is no
/// estimate of the surface's for the collapse check (below).
const STEEP_COS: f64 = 0.5;

/// [`core_normals`], NaN where the patch stands steep over its frame's plane at the point
/// (`S_u x S_v` more than 60° from `e_1 x e_2`, [`STEEP_COS`]). A patch starts as a graph over
/// that plane, its in-plane coordinates affine in `(u, v)`, so `S_u x S_v . (e_1 x e_2)` starts
/// constant and positive; where the surface turns steeply over the plane (a tip thinner than the
/// patch, fitted badly) the normals there can lie 140° apart within one patch. On the vertex
/// clouds of the development meshes such normals paired points of one sheet as facing faces, and
/// the collapse check reported a thin part collapsing in the first step (diplodocus: a patch of fit
/// error 1.8 spacings whose core normals lay 67–79° off its plane; collapse.rs).
pub fn core_facing_normals(p: &EvolvingPatch) -> LbResult<Vec<Vec3>> {
    let up = crate::geometry::cross(&p.frame.axes[0], &p.frame.axes[1]);
    Ok(core_rows(p)?
        .chunks_exact(18)
        .map(|row| {
            let raw = crate::geometry::cross(&[row[3], row[4], row[5]], &[row[6], row[7], row[8]]);
            if crate::geometry::dot(&raw, &up) > STEEP_COS * crate::geometry::norm(&raw) {
                oriented(p, row, curvatures_from_derivatives).normal
            } else {
                [f64::NAN; 3]
            }
        })
        .collect())
}

/// Rows of `S, S_u, S_v, S_uu, S_uv, S_vv` on the Greville grid (row-major over the net).
fn greville_derivatives(p: &EvolvingPatch) -> LbResult<Vec<f64>> {
    let mut d = vec![0.0; p.greville_basis.rows() * 18];
    p.surface.grid_derivatives(&p.greville_basis, 2, &mut d)?;
    Ok(d)
}

/// Geometry of one patch for a stage: its core points, and position and curvatures (no
/// principal directions) at its Greville points.
pub struct PatchStage {
    pub core: Vec<PointGeometry>,
    pub greville_pos: Vec<Vec3>,
    pub greville: Vec<PointGeometry>,
}

pub fn evaluate(ev: &Evolver) -> LbResult<Vec<PatchStage>> {
    ev.patches
        .par_iter()
        .with_min_len(8)
        .map(|p| {
            let d = greville_derivatives(p)?;
            Ok(PatchStage {
                core: core_geometry(p)?,
                greville_pos: d.chunks_exact(18).map(|r| [r[0], r[1], r[2]]).collect(),
                greville: d
                    .chunks_exact(18)
                    .map(|row| oriented(p, row, curvatures_from_derivatives))
                    .collect(),
            })
        })
        .collect()
}

/// The parts of the state that a step changes in place: saved before a step (or a trial motion,
/// such as the implicit step's half-step matrix) and put back when it fails or is done with.
pub struct Moving {
    points: Vec<Vec3>,
    nets: Nets,
    fit_errors: Vec<f64>,
    stats: super::state::Stats,
    pub time: f64,
    pub step_count: u64,
    spacings: (f64, f64),
}

impl Moving {
    pub fn save(ev: &Evolver) -> Self {
        Moving {
            points: ev.points.clone(),
            nets: Nets::save(&ev.patches),
            fit_errors: ev.patches.iter().map(|p| p.fit_error).collect(),
            stats: ev.stats.clone(),
            time: ev.time,
            step_count: ev.step_count,
            spacings: (ev.current_spacing, ev.resampled_spacing),
        }
    }

    pub fn restore(self, ev: &mut Evolver) {
        ev.points = self.points;
        self.nets.restore(&mut ev.patches);
        for (p, e) in ev.patches.iter_mut().zip(self.fit_errors) {
            p.fit_error = e;
        }
        ev.stats = self.stats;
        ev.time = self.time;
        ev.step_count = self.step_count;
        (ev.current_spacing, ev.resampled_spacing) = self.spacings;
    }
}

/// Control nets of all patches in one buffer (the start of a multi-stage step, or the state to
/// fall back to): one allocation instead of one per patch.
#[derive(Debug, Clone, Default)]
pub struct Nets {
    values: Vec<f64>,
    offsets: Vec<usize>,
}

impl Nets {
    pub fn save(patches: &[EvolvingPatch]) -> Self {
        let mut offsets = Vec::with_capacity(patches.len() + 1);
        offsets.push(0);
        for p in patches {
            offsets.push(offsets.last().unwrap() + p.surface.c.len());
        }
        let mut values = vec![0.0; *offsets.last().unwrap()];
        let slots = split_by(&mut values, patches.iter().map(|p| p.surface.c.len()));
        patches
            .par_iter()
            .zip(slots)
            .with_min_len(64)
            .for_each(|(p, slot)| slot.copy_from_slice(&p.surface.c));
        Nets { values, offsets }
    }

    pub fn net(&self, k: usize) -> &[f64] {
        &self.values[self.offsets[k]..self.offsets[k + 1]]
    }

    pub fn restore(&self, patches: &mut [EvolvingPatch]) {
        patches
            .par_iter_mut()
            .enumerate()
            .for_each(|(k, p)| p.surface.c.copy_from_slice(self.net(k)));
    }
}

/// A closed-form law's stage, fused per patch: the velocities of the core points from the net as
/// it is, then the net moved to `a c0 + b (c + dt V)` with `V` the law at the Greville point of
/// each control point (eq. moving_controlpoints; at the control point itself for rigid
/// motions), `c0` the stage's start (`None` when `a = 0`). Returns every point's velocity. With
/// `nets = false` only the velocities are computed (the last stage before a re-patch).
pub fn move_nets(
    ev: &mut Evolver,
    law: &Law,
    start: Option<&Nets>,
    (a, b, dt): (f64, f64, f64),
    nets: bool,
) -> LbResult<Vec<Vec3>> {
    let total: usize = ev.patches.iter().map(|p| p.n_core).sum();
    let mut cores = vec![[0.0; 3]; total];
    let slots = split_by(&mut cores, ev.patches.iter().map(|p| p.n_core));
    let points = &ev.points;
    // The law at a point of the surface from its row of derivatives (mean curvature flow takes
    // whole blocks of rows, `Law::mean_curvature_velocities`).
    let at_row = |p: &EvolvingPatch, x: &Vec3, row: &[f64]| -> Vec3 {
        law.velocity(x, &oriented(p, row, curvatures_from_derivatives))
    };
    // The arrays of each patch's stage, fetched while the patches before it are evaluated.
    let ahead: Vec<_> = ev.patches.iter().map(EvolvingPatch::stage_starts).collect();
    ev.patches
        .par_iter_mut()
        .zip(slots)
        .enumerate()
        .with_min_len(8)
        .map_init(
            || (Vec::new(), Vec::new()),
            |(buf, velocities): &mut (Vec<f64>, Vec<Vec3>), (k, (p, slot))| -> LbResult<()> {
                if let Some(next) = ahead.get(k + 2) {
                    prefetch_starts(next);
                }
                let core = &p.members[..p.n_core];
                let c0 = start.map(|n| n.net(k));
                let step = |j: usize, c: &mut f64, v: f64| {
                    let from = c0.map_or(0.0, |c0| a * c0[j]);
                    *c = from + b * (*c + dt * v);
                };
                if law.is_spatial() {
                    for (v, &m) in slot.iter_mut().zip(core) {
                        *v = law.velocity(&points[m as usize], &PointGeometry::NAN);
                    }
                    if !nets {
                        return Ok(());
                    }
                    for (i, c) in p.surface.c.chunks_exact_mut(3).enumerate() {
                        let v = law.velocity(&[c[0], c[1], c[2]], &PointGeometry::NAN);
                        for d in 0..3 {
                            step(3 * i + d, &mut c[d], v[d]);
                        }
                    }
                    return Ok(());
                }
                buf.resize(p.stage_basis.rows().max(p.greville_basis.rows()) * 18, 0.0);
                let d = &mut buf[..p.stage_basis.rows() * 18];
                p.surface.derivatives_cached(&p.stage_basis, d)?;
                if !law.mean_curvature_velocities(d, slot) {
                    for ((v, &m), row) in slot.iter_mut().zip(core).zip(d.chunks_exact(18)) {
                        *v = at_row(p, &points[m as usize], row);
                    }
                }
                if !nets {
                    return Ok(());
                }
                let d = &mut buf[..p.greville_basis.rows() * 18];
                p.surface.grid_derivatives(&p.greville_basis, 2, d)?;
                velocities.resize(p.greville_basis.rows(), [0.0; 3]);
                if !law.mean_curvature_velocities(d, velocities) {
                    for (v, row) in velocities.iter_mut().zip(d.chunks_exact(18)) {
                        *v = at_row(p, &[row[0], row[1], row[2]], row);
                    }
                }
                for (i, v) in velocities.iter().enumerate() {
                    for (dim, &vd) in v.iter().enumerate() {
                        step(3 * i + dim, &mut p.surface.c[3 * i + dim], vd);
                    }
                }
                Ok(())
            },
        )
        .collect::<LbResult<()>>()?;
    let velocity = gather_cores(ev, &cores);
    if let Some(i) = velocity
        .par_iter()
        .with_min_len(4096)
        .position_first(|v| !v.iter().all(|x| x.is_finite()))
    {
        return Err(degenerate_at(ev, i));
    }
    Ok(velocity)
}

/// Consecutive parts of `buf` of the given lengths (one per patch), for parallel writes.
pub fn split_by<T>(buf: &mut [T], lengths: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut parts = Vec::new();
    let mut rest = buf;
    for n in lengths {
        let (part, tail) = std::mem::take(&mut rest).split_at_mut(n);
        parts.push(part);
        rest = tail;
    }
    parts
}

/// Per-point values from values listed core by core (patch order), in parallel.
pub fn gather_cores<T: Copy + Send + Sync>(ev: &Evolver, cores: &[T]) -> Vec<T> {
    let mut offsets = Vec::with_capacity(ev.patches.len());
    let mut at = 0;
    for p in &ev.patches {
        offsets.push(at);
        at += p.n_core;
    }
    ev.core_of
        .par_iter()
        .zip(&ev.core_slot)
        .with_min_len(4096)
        .map(|(&k, &s)| cores[offsets[k as usize] + s as usize])
        .collect()
}

fn degenerate_at(ev: &Evolver, i: usize) -> LbError {
    LbError::Numerical(format!(
        "the surface is degenerate at point {i} (patch {}): its normal or curvature is not finite",
        ev.core_of[i]
    ))
}

/// A clear error at the first point whose geometry is not finite.
fn degenerate(ev: &Evolver, geometry: &[PointGeometry]) -> LbResult<()> {
    match geometry.iter().position(|g| !g.mean.is_finite()) {
        Some(i) => Err(degenerate_at(ev, i)),
        None => Ok(()),
    }
}

/// Velocities of the data points and of every patch's control points (flattened like `c`).
pub struct StageVelocity {
    pub points: Vec<Vec3>,
    pub controls: Vec<Vec<f64>>,
}

/// Evaluate an external (callback) law on the current state.
pub fn velocities(ev: &Evolver, callback: &mut ExternalLaw<'_>) -> LbResult<StageVelocity> {
    let n = ev.points.len();
    let mut geometry = vec![PointGeometry::NAN; n];
    let stages = evaluate(ev)?;
    for (p, s) in ev.patches.iter().zip(&stages) {
        for (&m, g) in p.members[..p.n_core].iter().zip(&s.core) {
            geometry[m as usize] = *g;
        }
    }
    degenerate(ev, &geometry)?;
    let mut sg = StageGeometry {
        n_points: n,
        ..Default::default()
    };
    sg.positions = ev.points.clone();
    let push = |sg: &mut StageGeometry, g: &PointGeometry| {
        sg.normals.push(g.normal);
        sg.mean.push(g.mean);
        sg.gaussian.push(g.gaussian);
    };
    geometry.iter().for_each(|g| push(&mut sg, g));
    for s in &stages {
        sg.positions.extend_from_slice(&s.greville_pos);
        s.greville.iter().for_each(|g| push(&mut sg, g));
    }
    let vel: Vec<Vec3> = match callback(ev.time, &sg)? {
        Velocities::NormalSpeed(s) => s
            .iter()
            .zip(&sg.normals)
            .map(|(&a, n)| [a * n[0], a * n[1], a * n[2]])
            .collect(),
        Velocities::Vector(v) => v,
    };
    if vel.len() != sg.positions.len() {
        return Err(LbError::invalid(
            "velocity",
            format!(
                "the velocity law returned {} values, expected {}",
                vel.len(),
                sg.positions.len()
            ),
        ));
    }
    let points = vel[..n].to_vec();
    let mut controls = Vec::with_capacity(stages.len());
    let mut at = n;
    for s in &stages {
        let g = s.greville.len();
        controls.push(
            vel[at..at + g]
                .iter()
                .flat_map(|v| v.iter().copied())
                .collect(),
        );
        at += g;
    }
    Ok(StageVelocity { points, controls })
}
