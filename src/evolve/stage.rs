//! One explicit stage: geometry at the data points (from their core patch) and at the Greville
//! points of every patch, then the velocities of the points and of the control nets.

use rayon::prelude::*;

use super::law::{ExternalLaw, Law, StageGeometry, Velocities};
use super::state::{Evolver, EvolvingPatch};
use crate::bspline::{greville_abscissae, DerivativeDesign};
use crate::error::{LbError, LbResult};
use crate::geometry::{from_derivatives, PointGeometry, Vec3};

/// Positions and oriented geometry from rows of `S, S_u, S_v, S_uu, S_uv, S_vv` (dim 3).
fn geometry_of_rows(p: &EvolvingPatch, d: &[f64]) -> (Vec<Vec3>, Vec<PointGeometry>) {
    let rows = d.len() / 18;
    let mut pos = Vec::with_capacity(rows);
    let mut geo = Vec::with_capacity(rows);
    for row in d.chunks_exact(18) {
        let t = |k: usize| -> Vec3 { [row[3 * k], row[3 * k + 1], row[3 * k + 2]] };
        pos.push(t(0));
        let g = from_derivatives(&t(1), &t(2), &t(3), &t(4), &t(5)).unwrap_or(PointGeometry::NAN);
        geo.push(if p.sign < 0.0 { g.flipped() } else { g });
    }
    (pos, geo)
}

/// Geometry of `surface` at `(u, v)` pairs, oriented by the patch sign.
pub fn patch_geometry(
    p: &EvolvingPatch,
    uv: &[[f64; 2]],
) -> LbResult<(Vec<Vec3>, Vec<PointGeometry>)> {
    let (u, v): (Vec<f64>, Vec<f64>) = uv.iter().map(|q| (q[0], q[1])).unzip();
    let d = p.surface.derivatives_serial(&u, &v, 2)?;
    Ok(geometry_of_rows(p, &d))
}

/// The basis at a patch's core parameters followed by its Greville grid.
pub fn stage_basis(p: &EvolvingPatch) -> LbResult<DerivativeDesign> {
    let mut uv = p.uv[..p.n_core].to_vec();
    uv.extend(greville_grid(p));
    DerivativeDesign::new(&p.surface.tu, &p.surface.tv, &uv)
}

/// Geometry at the core points and at the Greville grid from the cached basis.
fn cached_geometry(p: &EvolvingPatch) -> LbResult<(Vec<Vec3>, Vec<PointGeometry>)> {
    let mut d = vec![0.0; p.stage_basis.rows() * 18];
    p.surface.derivatives_cached(&p.stage_basis, &mut d)?;
    Ok(geometry_of_rows(p, &d))
}

/// Greville parameter pairs of a patch, row-major over the control net.
pub fn greville_grid(p: &EvolvingPatch) -> Vec<[f64; 2]> {
    let gu = greville_abscissae(&p.surface.tu);
    let gv = greville_abscissae(&p.surface.tv);
    gu.iter()
        .flat_map(|&a| gv.iter().map(move |&b| [a, b]))
        .collect()
}

/// Per-patch geometry of one stage.
pub struct PatchStage {
    pub core: Vec<PointGeometry>,
    pub greville_pos: Vec<Vec3>,
    pub greville: Vec<PointGeometry>,
}

/// Geometry at a patch's core points from the patch net. (Measured: refitting with weights
/// recentred on each core point did not remove the spurious growing modes at N = 1500, largest
/// rate 9.8 against 2, so the single fit per patch is kept.)
pub fn core_geometry(_ev: &Evolver, p: &EvolvingPatch) -> LbResult<Vec<PointGeometry>> {
    let (_, mut geo) = cached_geometry(p)?;
    geo.truncate(p.n_core);
    Ok(geo)
}

pub fn evaluate(ev: &Evolver) -> LbResult<Vec<PatchStage>> {
    ev.patches
        .par_iter()
        .with_min_len(8)
        .map(|p| {
            let (mut greville_pos, mut greville) = cached_geometry(p)?;
            let core = greville.drain(..p.n_core).collect();
            greville_pos.drain(..p.n_core);
            Ok(PatchStage {
                core,
                greville_pos,
                greville,
            })
        })
        .collect()
}

/// Velocities of the data points and of every patch's control points (flattened like `c`).
pub struct StageVelocity {
    pub points: Vec<Vec3>,
    pub controls: Vec<Vec<f64>>,
    pub geometry: Vec<PointGeometry>,
}

/// Evaluate the law on the current state.
pub fn velocities(
    ev: &Evolver,
    law: &Law,
    external: Option<&mut ExternalLaw<'_>>,
) -> LbResult<StageVelocity> {
    let stages = evaluate(ev)?;
    let n = ev.points.len();
    let mut geometry = vec![PointGeometry::NAN; n];
    for (p, s) in ev.patches.iter().zip(&stages) {
        for (&m, g) in p.members[..p.n_core].iter().zip(&s.core) {
            geometry[m as usize] = *g;
        }
    }
    if let Some(i) = geometry.iter().position(|g| !g.mean.is_finite()) {
        return Err(LbError::Numerical(format!(
            "the surface is degenerate at point {i} (patch {}): its normal or curvature is not finite",
            ev.core_of[i]
        )));
    }
    if let (Law::External, Some(callback)) = (law, external) {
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
        return Ok(StageVelocity {
            points,
            controls,
            geometry,
        });
    }
    let points: Vec<Vec3> = ev
        .points
        .iter()
        .zip(&geometry)
        .map(|(x, g)| law.velocity(x, g))
        .collect();
    let controls = ev
        .patches
        .par_iter()
        .zip(stages.par_iter())
        .map(|(p, s)| {
            if law.is_spatial() {
                p.surface
                    .c
                    .chunks(3)
                    .flat_map(|c| law.velocity(&[c[0], c[1], c[2]], &PointGeometry::NAN))
                    .collect()
            } else {
                s.greville_pos
                    .iter()
                    .zip(&s.greville)
                    .flat_map(|(x, g)| law.velocity(x, g))
                    .collect()
            }
        })
        .collect();
    Ok(StageVelocity {
        points,
        controls,
        geometry,
    })
}
