//! One explicit stage: geometry at the data points (from their core patch) and at the Greville
//! points of every patch, then the velocities of the points and of the control nets.

use rayon::prelude::*;

use super::law::{ExternalLaw, Law, StageGeometry, Velocities};
use super::state::{Evolver, EvolvingPatch};
use crate::bspline::{greville_abscissae, DerivativeDesign, GridDesign};
use crate::error::{LbError, LbResult};
use crate::geometry::{curvatures_from_derivatives, from_derivatives, PointGeometry, Vec3};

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

/// Geometry at a patch's core points from the patch net and the cached basis. (Measured:
/// refitting with weights recentred on each core point did not remove the spurious growing modes
/// at N = 1500, largest rate 9.8 against 2, so the single fit per patch is kept.)
pub fn core_geometry(p: &EvolvingPatch) -> LbResult<Vec<PointGeometry>> {
    let mut d = vec![0.0; p.stage_basis.rows() * 18];
    p.surface.derivatives_cached(&p.stage_basis, &mut d)?;
    Ok(geometry_of_rows(p, &d))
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

/// Core geometry and control-point velocities of one patch under a closed-form law.
fn patch_velocities(p: &EvolvingPatch, law: &Law) -> LbResult<(Vec<PointGeometry>, Vec<f64>)> {
    let core = core_geometry(p)?;
    let controls = if law.is_spatial() {
        p.surface
            .c
            .chunks_exact(3)
            .flat_map(|c| law.velocity(&[c[0], c[1], c[2]], &PointGeometry::NAN))
            .collect()
    } else {
        // Eq. moving_controlpoints: the velocity at the Greville point of each control point.
        greville_derivatives(p)?
            .chunks_exact(18)
            .flat_map(|row| {
                let g = oriented(p, row, curvatures_from_derivatives);
                law.velocity(&[row[0], row[1], row[2]], &g)
            })
            .collect()
    };
    Ok((core, controls))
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
    let n = ev.points.len();
    let mut geometry = vec![PointGeometry::NAN; n];
    let scatter = |geometry: &mut [PointGeometry], p: &EvolvingPatch, core: &[PointGeometry]| {
        for (&m, g) in p.members[..p.n_core].iter().zip(core) {
            geometry[m as usize] = *g;
        }
    };
    let degenerate = |geometry: &[PointGeometry]| -> LbResult<()> {
        match geometry.iter().position(|g| !g.mean.is_finite()) {
            Some(i) => Err(LbError::Numerical(format!(
                "the surface is degenerate at point {i} (patch {}): its normal or curvature is not finite",
                ev.core_of[i]
            ))),
            None => Ok(()),
        }
    };
    let (Law::External, Some(callback)) = (law, external) else {
        let per: Vec<(Vec<PointGeometry>, Vec<f64>)> = ev
            .patches
            .par_iter()
            .with_min_len(8)
            .map(|p| patch_velocities(p, law))
            .collect::<LbResult<_>>()?;
        let mut controls = Vec::with_capacity(per.len());
        for (p, (core, c)) in ev.patches.iter().zip(per) {
            scatter(&mut geometry, p, &core);
            controls.push(c);
        }
        degenerate(&geometry)?;
        let points = ev
            .points
            .iter()
            .zip(&geometry)
            .map(|(x, g)| law.velocity(x, g))
            .collect();
        return Ok(StageVelocity {
            points,
            controls,
            geometry,
        });
    };
    let stages = evaluate(ev)?;
    for (p, s) in ev.patches.iter().zip(&stages) {
        scatter(&mut geometry, p, &s.core);
    }
    degenerate(&geometry)?;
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
    Ok(StageVelocity {
        points,
        controls,
        geometry,
    })
}
