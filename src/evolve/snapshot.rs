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
    pub resampled_spacing: f64,
    /// Per point (`Evolver::reference_scale`); checkpoints written before it have none (an even
    /// start's scales, all 1).
    pub reference_scale: Vec<f64>,
    /// Per point (`Evolver::start_spacing`); checkpoints written before it have none (each
    /// point's reference scale, which leaves removal and insertion as they were).
    pub start_spacing: Vec<f64>,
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

/// One named array of a checkpoint: float64 or int64 values and their shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    F64(Vec<f64>, Vec<usize>),
    I64(Vec<i64>, Vec<usize>),
}

impl Stats {
    /// The counters' names, in the order of [`Stats::values`] (the checkpoint's `stats` array and
    /// the Python `stats` dict).
    pub const NAMES: [&'static str; 12] = [
        "gauss_seidel_patches",
        "gauss_seidel_sweeps",
        "max_interp_error",
        "knot_insertions",
        "points_removed",
        "points_inserted",
        "repatches",
        "substeps",
        "reparameterizations",
        "implicit_steps",
        "collapses_thinned",
        "least_area",
    ];

    pub fn values(&self) -> [f64; 12] {
        [
            self.gauss_seidel_patches as f64,
            self.gauss_seidel_sweeps as f64,
            self.max_interp_error,
            self.knot_insertions as f64,
            self.points_removed as f64,
            self.points_inserted as f64,
            self.repatches as f64,
            self.substeps as f64,
            self.reparameterizations as f64,
            self.implicit_steps as f64,
            self.collapses_thinned as f64,
            self.least_area,
        ]
    }

    /// From [`Stats::values`]; a checkpoint written before `implicit_steps`, `collapses_thinned`
    /// or `least_area` existed has the first nine, ten or eleven (and counted no such event; its
    /// least area is measured anew from the next MCF step).
    pub fn from_values(v: &[f64]) -> Option<Stats> {
        let v: [f64; 12] = match v.len() {
            9..=11 => std::array::from_fn(|i| if i < v.len() { v[i] } else { 0.0 }),
            _ => v.try_into().ok()?,
        };
        Some(Stats {
            gauss_seidel_patches: v[0] as u64,
            gauss_seidel_sweeps: v[1] as u64,
            max_interp_error: v[2],
            knot_insertions: v[3] as u64,
            points_removed: v[4] as u64,
            points_inserted: v[5] as u64,
            repatches: v[6] as u64,
            substeps: v[7] as u64,
            reparameterizations: v[8] as u64,
            implicit_steps: v[9] as u64,
            collapses_thinned: v[10] as u64,
            least_area: v[11],
        })
    }
}

/// Names of the checkpoint's `scalars` array, in order.
/// (Checkpoints written before `resampled_spacing` have the first five; it was the spacing then.)
pub const SCALARS: [&str; 6] = [
    "time",
    "step_count",
    "spacing",
    "degree",
    "current_spacing",
    "resampled_spacing",
];

impl Snapshot {
    /// The checkpoint's named arrays (the one codec of the format; `from_columns` reads it).
    pub fn columns(&self) -> Vec<(&'static str, Column)> {
        let f = |v: Vec<f64>| {
            let n = v.len();
            Column::F64(v, vec![n])
        };
        let i = |v: &[usize]| Column::I64(v.iter().map(|&x| x as i64).collect(), vec![v.len()]);
        vec![
            (
                "points",
                Column::F64(
                    self.points.iter().flatten().copied().collect(),
                    vec![self.points.len(), 3],
                ),
            ),
            (
                "scalars",
                f(vec![
                    self.time,
                    self.step_count as f64,
                    self.spacing,
                    self.degree as f64,
                    self.current_spacing,
                    self.resampled_spacing,
                ]),
            ),
            ("member_offsets", i(&self.member_offsets)),
            (
                "members",
                Column::I64(
                    self.members.iter().map(|&m| m as i64).collect(),
                    vec![self.members.len()],
                ),
            ),
            (
                "uv",
                Column::F64(
                    self.uv.iter().flatten().copied().collect(),
                    vec![self.uv.len(), 2],
                ),
            ),
            ("weights", f(self.weights.clone())),
            ("n_core", i(&self.n_core)),
            ("knot_offsets_u", i(&self.knot_offsets_u)),
            ("knots_u", f(self.knots_u.clone())),
            ("knot_offsets_v", i(&self.knot_offsets_v)),
            ("knots_v", f(self.knots_v.clone())),
            ("ctrl_offsets", i(&self.ctrl_offsets)),
            ("ctrl", f(self.ctrl.clone())),
            ("sign", f(self.sign.clone())),
            ("radius", f(self.radius.clone())),
            ("fit_error", f(self.fit_error.clone())),
            ("frame", f(self.frame.clone())),
            ("map", f(self.map.clone())),
            ("stats", f(self.stats.values().to_vec())),
            ("reference_scale", f(self.reference_scale.clone())),
            ("start_spacing", f(self.start_spacing.clone())),
        ]
    }

    /// The snapshot of named arrays as [`Snapshot::columns`] writes them; `get` returns the
    /// values of a name (float64 arrays as `F64`, index arrays as `I64`), `None` where the
    /// checkpoint has no such array. Shapes are checked by `from_snapshot`'s consistency checks.
    pub fn from_columns(
        mut get: impl FnMut(&str) -> LbResult<Option<Column>>,
    ) -> LbResult<Snapshot> {
        let bad = |what: String| LbError::invalid("state", format!("malformed checkpoint: {what}"));
        let mut get = |k: &str| -> LbResult<Option<Column>> { get(k) };
        let mut optional = |k: &str| match get(k)? {
            None => Ok(None),
            Some(Column::F64(v, _)) => Ok(Some(v)),
            Some(Column::I64(..)) => Err(bad(format!("{k:?} must hold floats"))),
        };
        let reference_scale = optional("reference_scale")?;
        let start_spacing = optional("start_spacing")?;
        let mut get =
            |k: &str| get(k)?.ok_or_else(|| LbError::invalid("state", format!("missing {k:?}")));
        let mut f = |k: &str| match get(k)? {
            Column::F64(v, _) => Ok(v),
            Column::I64(..) => Err(bad(format!("{k:?} must hold floats"))),
        };
        let points = f("points")?;
        let uv = f("uv")?;
        let scalars = f("scalars")?;
        let stats = f("stats")?;
        let (weights, knots_u, knots_v, ctrl) =
            (f("weights")?, f("knots_u")?, f("knots_v")?, f("ctrl")?);
        let (sign, radius, fit_error) = (f("sign")?, f("radius")?, f("fit_error")?);
        let (frame, map) = (f("frame")?, f("map")?);
        let mut idx = |k: &str| match get(k)? {
            Column::I64(v, _) => v
                .into_iter()
                .map(|x| usize::try_from(x).map_err(|_| bad(format!("negative entry in {k:?}"))))
                .collect::<LbResult<Vec<usize>>>(),
            Column::F64(..) => Err(bad(format!("{k:?} must hold integers"))),
        };
        let old = scalars.len() == SCALARS.len() - 1;
        if !(scalars.len() == SCALARS.len() || old) || points.len() % 3 != 0 || uv.len() % 2 != 0 {
            return Err(bad("the scalars, points or uv have the wrong size".into()));
        }
        if let Some(i) = points.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("point {} is not finite", i / 3)));
        }
        let members = idx("members")?;
        if members.iter().any(|&m| m > u32::MAX as usize) {
            return Err(bad("member index out of range".into()));
        }
        Ok(Snapshot {
            points: points.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            time: scalars[0],
            step_count: scalars[1] as u64,
            spacing: scalars[2],
            degree: scalars[3] as usize,
            current_spacing: scalars[4],
            resampled_spacing: if old { scalars[2] } else { scalars[5] },
            start_spacing: start_spacing
                .or_else(|| reference_scale.clone())
                .unwrap_or_else(|| vec![1.0; points.len() / 3]),
            reference_scale: reference_scale.unwrap_or_else(|| vec![1.0; points.len() / 3]),
            member_offsets: idx("member_offsets")?,
            members: members.into_iter().map(|m| m as u32).collect(),
            uv: uv.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
            weights,
            n_core: idx("n_core")?,
            knot_offsets_u: idx("knot_offsets_u")?,
            knots_u,
            knot_offsets_v: idx("knot_offsets_v")?,
            knots_v,
            ctrl_offsets: idx("ctrl_offsets")?,
            ctrl,
            sign,
            radius,
            fit_error,
            frame,
            map,
            stats: Stats::from_values(&stats)
                .ok_or_else(|| bad("the stats have the wrong size".into()))?,
        })
    }
}

impl Evolver {
    pub fn snapshot(&self) -> Snapshot {
        let mut s = Snapshot {
            points: self.points.clone(),
            time: self.time,
            step_count: self.step_count,
            spacing: self.spacing,
            current_spacing: self.current_spacing,
            resampled_spacing: self.resampled_spacing,
            reference_scale: self.reference_scale.clone(),
            start_spacing: self.start_spacing.clone(),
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
            && s.weights.len() == s.members.len()
            && s.reference_scale.len() == s.points.len()
            && s.start_spacing.len() == s.points.len();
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
            resampled_spacing: s.resampled_spacing,
            reference_scale: s.reference_scale,
            start_spacing: s.start_spacing,
            stats: s.stats,
            fields: Vec::new(),
            defer_density: false,
            neighbours: None,
            crossings: Vec::new(),
            facing: Vec::new(),
            points_at_step: 0,
            area_check: false,
        };
        ev.reindex();
        if ev.core_of.contains(&u32::MAX) {
            return Err(bad("a point belongs to no core"));
        }
        Ok(ev)
    }
}
