//! Exact, plain-array form of an [`Evolver`] for checkpoints: everything that influences later
//! steps is stored, and the derived linear algebra (design, normal matrices, factors) is rebuilt
//! deterministically, so save → load → continue equals an uninterrupted run bit for bit.

use super::state::{EvolveOptions, Evolver, EvolvingPatch, Stats};
use crate::bspline::{KnotVector, SurfaceDesign, TensorSurface};
use crate::error::{LbError, LbResult};
use crate::geometry::Vec3;
use crate::linalg::NormalEquations;
use crate::patch::frame::{Frame, ParamMap};
use crate::patch::Patch;

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Snapshot {
    pub points: Vec<Vec3>,
    pub time: f64,
    pub step_count: u64,
    pub spacing: f64,
    pub current_spacing: f64,
    pub degree: usize,
    /// Per patch `k`: members `members[member_offsets[k]..member_offsets[k+1]]` (core first).
    pub member_offsets: Vec<usize>,
    pub members: Vec<u32>,
    pub uv: Vec<[f64; 2]>,
    pub weights: Vec<f64>,
    pub n_core: Vec<usize>,
    pub knot_offsets_u: Vec<usize>,
    pub knots_u: Vec<f64>,
    pub knot_offsets_v: Vec<usize>,
    pub knots_v: Vec<f64>,
    pub ctrl_offsets: Vec<usize>,
    pub ctrl: Vec<f64>,
    pub sign: Vec<f64>,
    pub radius: Vec<f64>,
    pub fit_error: Vec<f64>,
    /// origin (3) + axes (9) per patch.
    pub frame: Vec<f64>,
    /// a (4) + b (2) + omega (1) per patch.
    pub map: Vec<f64>,
    pub stats: Stats,
}

impl Evolver {
    pub fn snapshot(&self) -> Snapshot {
        let mut s = Snapshot {
            points: self.points.clone(),
            time: self.time,
            step_count: self.step_count,
            spacing: self.spacing,
            current_spacing: self.current_spacing,
            degree: self.options.patch.fit.degree,
            stats: self.stats.clone(),
            member_offsets: vec![0],
            knot_offsets_u: vec![0],
            knot_offsets_v: vec![0],
            ctrl_offsets: vec![0],
            ..Default::default()
        };
        for p in &self.patches {
            s.members.extend_from_slice(&p.members);
            s.member_offsets.push(s.members.len());
            s.uv.extend_from_slice(&p.uv);
            s.weights.extend_from_slice(&p.weights);
            s.n_core.push(p.n_core);
            s.knots_u.extend_from_slice(p.surface.tu.knots());
            s.knot_offsets_u.push(s.knots_u.len());
            s.knots_v.extend_from_slice(p.surface.tv.knots());
            s.knot_offsets_v.push(s.knots_v.len());
            s.ctrl.extend_from_slice(&p.surface.c);
            s.ctrl_offsets.push(s.ctrl.len());
            s.sign.push(p.sign);
            s.radius.push(p.radius);
            s.fit_error.push(p.fit_error);
            s.frame.extend_from_slice(&p.frame.origin);
            for a in &p.frame.axes {
                s.frame.extend_from_slice(a);
            }
            s.map.extend_from_slice(&[
                p.map.a[0][0],
                p.map.a[0][1],
                p.map.a[1][0],
                p.map.a[1][1],
                p.map.b[0],
                p.map.b[1],
                p.map.omega,
            ]);
        }
        s
    }

    /// Rebuild an evolver from a snapshot taken with the same options.
    pub fn from_snapshot(s: Snapshot, options: EvolveOptions) -> LbResult<Self> {
        let bad =
            |what: &str| LbError::invalid("state", format!("inconsistent checkpoint: {what}"));
        let n_patches = s.n_core.len();
        let lens_ok = s.member_offsets.len() == n_patches + 1
            && s.knot_offsets_u.len() == n_patches + 1
            && s.knot_offsets_v.len() == n_patches + 1
            && s.ctrl_offsets.len() == n_patches + 1
            && s.sign.len() == n_patches
            && s.radius.len() == n_patches
            && s.fit_error.len() == n_patches
            && s.frame.len() == 12 * n_patches
            && s.map.len() == 7 * n_patches
            && s.uv.len() == s.members.len()
            && s.weights.len() == s.members.len();
        if !lens_ok {
            return Err(bad("array lengths do not match the number of patches"));
        }
        let n = s.points.len();
        let mut patches = Vec::with_capacity(n_patches);
        for k in 0..n_patches {
            let r = s.member_offsets[k]..s.member_offsets[k + 1];
            let members = s
                .members
                .get(r.clone())
                .ok_or_else(|| bad("member offsets"))?
                .to_vec();
            if members.iter().any(|&m| m as usize >= n) || s.n_core[k] > members.len() {
                return Err(bad("member indices"));
            }
            let uv = s.uv[r.clone()].to_vec();
            let weights = s.weights[r].to_vec();
            let tu = KnotVector::new(
                s.knots_u
                    .get(s.knot_offsets_u[k]..s.knot_offsets_u[k + 1])
                    .ok_or_else(|| bad("knots"))?
                    .to_vec(),
                s.degree,
            )?;
            let tv = KnotVector::new(
                s.knots_v
                    .get(s.knot_offsets_v[k]..s.knot_offsets_v[k + 1])
                    .ok_or_else(|| bad("knots"))?
                    .to_vec(),
                s.degree,
            )?;
            let c = s
                .ctrl
                .get(s.ctrl_offsets[k]..s.ctrl_offsets[k + 1])
                .ok_or_else(|| bad("control points"))?
                .to_vec();
            let surface = TensorSurface::new(tu, tv, c, 3)?;
            let (u, v): (Vec<f64>, Vec<f64>) = uv.iter().map(|q| (q[0], q[1])).unzip();
            let design = SurfaceDesign::new(&surface.tu, &surface.tv, &u, &v, 0, 0)?;
            let targets: Vec<f64> = members.iter().flat_map(|&m| s.points[m as usize]).collect();
            let normal = NormalEquations::from_design(&design, &weights, &targets, 3)?;
            let f = &s.frame[12 * k..12 * k + 12];
            let m = &s.map[7 * k..7 * k + 7];
            let mut p = Patch {
                n_core: s.n_core[k],
                members,
                uv,
                weights,
                surface,
                design,
                normal,
                factor: None,
                fit_error: s.fit_error[k],
                sign: s.sign[k],
                frame: Frame {
                    origin: [f[0], f[1], f[2]],
                    axes: [[f[3], f[4], f[5]], [f[6], f[7], f[8]], [f[9], f[10], f[11]]],
                },
                map: ParamMap {
                    a: [[m[0], m[1]], [m[2], m[3]]],
                    b: [m[4], m[5]],
                    omega: m[6],
                },
                radius: s.radius[k],
            };
            p.factorize();
            patches.push(EvolvingPatch::new(p)?);
        }
        let mut ev = Evolver {
            points: s.points,
            patches,
            core_of: Vec::new(),
            core_slot: Vec::new(),
            time: s.time,
            step_count: s.step_count,
            options,
            spacing: s.spacing,
            current_spacing: s.current_spacing,
            stats: s.stats,
            fields: Vec::new(),
            defer_density: false,
        };
        ev.reindex();
        if ev.core_of.contains(&u32::MAX) {
            return Err(bad("a point belongs to no core"));
        }
        Ok(ev)
    }
}
