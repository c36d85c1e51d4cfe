//! Surface operators on the cloud from the patch fits (issue 5): the surface gradient, divergence
//! and Laplace–Beltrami operator of a field given at the points, as sparse matrices, and per-point
//! area weights for integrals.
//!
//! A patch fit is linear in the data ([`weights`]): at a core point the derivatives of the fitted
//! field are fixed combinations of the values at the patch's members, and the operators are fixed
//! combinations of those derivatives with coefficients from the patch metric ([`metric`]):
//! `Delta f = (1/sqrt g) d_i (sqrt g g^{ij} d_j f)` and `grad f = g^{ij} f_j S_i` in the patch
//! parameters (paper section 2.3's fundamental forms). Each point's row comes from its core
//! patch; rows sum to zero exactly (constants are in the kernel). The patches are the shared
//! [`crate::patch::Patch`] (a static cloud's, or an evolving state's): Gaussian-weighted
//! least-squares fits, which is what keeps the spectrum clean (docs/architecture.md,
//! "Conventions").

pub mod area;
pub mod hourglass;
pub mod limiter;
pub mod metric;
pub mod weights;

use rayon::prelude::*;

use crate::error::{LbError, LbResult};
use crate::geometry::Vec3;
use crate::linalg::CsrMatrix;
use crate::patch::{build_patches, Evaluation, Options as PatchOptions, Patch, Weighting};
use metric::{Jet, Metric};
use weights::{BasisJet, FieldFit, FitParts};

/// How the operator rows are built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorOptions {
    /// `Patch`: every core point uses its patch's fit (weights around the patch centre);
    /// `Point`: one fit per core point with the Gaussian weights recentred on it.
    pub evaluation: Evaluation,
    /// Width of the recentred weights relative to the patch radius (`Point` only).
    pub sigma: f64,
    /// Quadrature cells per parameter direction for the area weights (6 x 6 Gauss points each);
    /// 0 skips the area weights (`area` is then empty).
    pub area_cells: usize,
    /// Stabilise the Laplacian rows: the hourglass penalty ([`hourglass`]), then unsafe rows
    /// blended towards positive stencils ([`limiter`]); what keeps the spectrum free of growing
    /// modes on uneven and real samplings. `false`: the fitted rows as they are (the gradient rows
    /// are never changed).
    pub stabilize: bool,
}

impl Default for OperatorOptions {
    fn default() -> Self {
        OperatorOptions {
            evaluation: Evaluation::Point,
            sigma: 0.3,
            area_cells: 4,
            stabilize: true,
        }
    }
}

/// The operators of one state of the cloud.
#[derive(Debug, Clone)]
pub struct SurfaceOperators {
    /// `(N, N)` Laplace–Beltrami matrix.
    pub laplacian: CsrMatrix,
    /// `(N, N)` matrices of the x, y and z components of the surface gradient.
    pub gradient: [CsrMatrix; 3],
    /// Per-point area weights: `int f dA ~ sum_i area[i] f_i`.
    pub area: Vec<f64>,
    pub n_patches: usize,
}

/// Rows of one core point: `(point, laplacian row, gradient rows)` over global indices.
type PointRows = (u32, Vec<(usize, f64)>, [Vec<(usize, f64)>; 3]);

fn jet_at(p: &Patch, uv: [f64; 2]) -> LbResult<Jet> {
    let d = p.surface.derivatives_serial(&[uv[0]], &[uv[1]], 2)?;
    let t = |k: usize| -> Vec3 { [d[3 * k], d[3 * k + 1], d[3 * k + 2]] };
    Ok([t(1), t(2), t(3), t(4), t(5)])
}

/// Row sums to zero exactly: move the rounding (or ridge) residue onto the diagonal.
fn zero_sum(row: &mut [(usize, f64)], diag: usize) {
    let s: f64 = row.iter().map(|e| e.1).sum();
    if let Some(e) = row.iter_mut().find(|e| e.0 == diag) {
        e.1 -= s;
    }
}

/// Stabilise core point `i`'s Laplacian row `lap` (docs/architecture.md, Stability): the hourglass
/// penalty with the value of the point's own `fit`, then the row limiter. `pts` are the patch's
/// member positions, `basis` and `jet` the basis and surface derivatives at the point; the
/// limiter's positive stencil chooses among the members of every patch that holds the point
/// (`neighbourhood`), so that it can surround a point at its own patch's edge.
#[allow(clippy::too_many_arguments)]
fn stabilize_row(
    lap: &mut Vec<(usize, f64)>,
    p: &Patch,
    pts: &[Vec3],
    i: usize,
    neighbourhood: &Neighbourhood<'_>,
    fit: &FieldFit<'_>,
    basis: &BasisJet,
    jet: &Jet,
) {
    let me = p.members[i] as usize;
    let mut value = vec![0.0; p.normal.n];
    basis.add_value(1.0, &mut value);
    let (mut nearest, mut sum) = (f64::INFINITY, 0.0);
    for (b, q) in pts.iter().enumerate() {
        if b != i {
            let d = crate::geometry::distance(q, &pts[i]);
            nearest = nearest.min(d);
            sum += d;
        }
    }
    let mean = sum / pts.len().saturating_sub(1).max(1) as f64;
    hourglass::stabilize(lap, me, &fit.row(&value), nearest, mean);
    zero_sum(lap, me);
    let theta = limiter::blend(limiter::negative_ratio(lap, me));
    if theta > 0.0 {
        let others = neighbourhood.around(me);
        let pos = limiter::positive_stencil(&pts[i], &jet[0], &jet[1], &others);
        if !pos.is_empty() {
            limiter::limit(lap, me, &pos, theta);
        }
    }
}

/// Rows of a patch's core points. `dense` is the patch's design (`p.design.dense()`), `shared` its
/// own fit if the caller has it (built here for `Evaluation::Patch` otherwise); with
/// `gradient = false` the gradient rows are left empty (the implicit MCF step needs the Laplacian
/// alone). The cloud's points come with `neighbourhood` (the limiter's candidates).
fn patch_rows(
    p: &Patch,
    dense: &[f64],
    shared: Option<&FieldFit<'_>>,
    fits: Fits<'_>,
    o: &OperatorOptions,
    gradient: bool,
    neighbourhood: &Neighbourhood<'_>,
) -> LbResult<(Vec<PointRows>, Vec<FitParts>)> {
    let points = neighbourhood.points;
    let (tu, tv) = (&p.surface.tu, &p.surface.tv);
    let nc = p.normal.n;
    let singular = |m: u32| {
        LbError::Numerical(format!(
            "the patch fit around point {m} is singular: its points do not span a surface"
        ))
    };
    // Current patch radius about the core's centroid (the construction radius goes stale as the
    // surface moves): the length scale of the recentred weights.
    let pts: Vec<Vec3> = p.members.iter().map(|&m| points[m as usize]).collect();
    let mut c = [0.0; 3];
    for q in &pts[..p.n_core] {
        for d in 0..3 {
            c[d] += q[d] / p.n_core as f64;
        }
    }
    let radius = pts
        .iter()
        .map(|q| crate::geometry::distance(q, &c))
        .fold(0.0, f64::max);
    // `Evaluation::Patch`: one fit serves every core point (the shared one when the caller built
    // it for the area weights).
    let patch_fit;
    let whole_patch = match (o.evaluation, shared) {
        (Evaluation::Point, _) => None,
        (Evaluation::Patch, Some(shared)) => Some(shared),
        (Evaluation::Patch, None) => {
            patch_fit = FieldFit::new(p, None, dense).ok_or_else(|| singular(p.members[0]))?;
            Some(&patch_fit)
        }
    };
    let mut out = Vec::with_capacity(p.n_core);
    let mut kept = Vec::new();
    for i in 0..p.n_core {
        let me = p.members[i];
        let mut own = None;
        let fit: &FieldFit<'_> = match (whole_patch, fits) {
            (Some(fit), _) => fit,
            (None, Fits::Reuse(parts)) => own.insert(FieldFit::with_parts(p, dense, &parts[i])),
            (None, _) => {
                let mut w = vec![1.0; pts.len()];
                crate::patch::gaussian(
                    &mut w,
                    &pts,
                    &pts[i],
                    Weighting::Gaussian { sigma: o.sigma },
                    radius,
                );
                own.insert(FieldFit::new(p, Some(w), dense).ok_or_else(|| singular(me))?)
            }
        };
        let jet = jet_at(p, p.uv[i])?;
        let metric = Metric::new(&jet).ok_or_else(|| singular(me))?;
        let basis = BasisJet::new(tu, tv, p.uv[i][0], p.uv[i][1], 2);
        let mut ell = vec![0.0; nc];
        basis.add_derivatives(&metric.laplacian(), 1.0, &mut ell);
        let global = |r: Vec<f64>| -> Vec<(usize, f64)> {
            p.members.iter().map(|&m| m as usize).zip(r).collect()
        };
        let mut lap = global(fit.row(&ell));
        zero_sum(&mut lap, me as usize);
        if o.stabilize {
            stabilize_row(&mut lap, p, &pts, i, neighbourhood, fit, &basis, &jet);
        }
        if !gradient {
            out.push((me, lap, Default::default()));
        } else {
            let (a, b) = metric.gradient();
            let grad = [0, 1, 2].map(|d| {
                let mut ell = vec![0.0; nc];
                basis.add_derivatives(&[a[d], b[d], 0.0, 0.0, 0.0], 1.0, &mut ell);
                let mut row = global(fit.row(&ell));
                zero_sum(&mut row, me as usize);
                row
            });
            out.push((me, lap, grad));
        }
        if let (Fits::Keep, Some(own)) = (fits, own) {
            kept.push(own.into_parts());
        }
    }
    Ok((out, kept))
}

/// The candidates of the row limiter's positive stencil: for every point, the patches whose
/// members include it. A point's own patch can end at the point: on the fine side of a 3:1
/// density seam a core point's patch members all lay on its side, its limited row was one-sided and
/// missed `Delta x` by up to 5 times its size (BENCHMARKS.md, "The limiter at a density seam").
/// The members of all the patches that hold it (one-sheet patches, so on its own sheet) reach
/// round it.
struct Neighbourhood<'a> {
    points: &'a [Vec3],
    patches: &'a [&'a Patch],
    /// Patches holding point `i`: `holding[start[i]..start[i + 1]]`, ascending.
    start: Vec<usize>,
    holding: Vec<u32>,
}

impl<'a> Neighbourhood<'a> {
    /// Empty (never asked) unless `stabilize`.
    fn new(points: &'a [Vec3], patches: &'a [&'a Patch], stabilize: bool) -> Self {
        let n = points.len();
        let mut start = vec![0usize; n + 1];
        let mut holding = Vec::new();
        if stabilize {
            for p in patches {
                for &m in &p.members {
                    start[m as usize + 1] += 1;
                }
            }
            for i in 0..n {
                start[i + 1] += start[i];
            }
            let mut fill = start.clone();
            holding = vec![0u32; start[n]];
            for (k, p) in patches.iter().enumerate() {
                for &m in &p.members {
                    holding[fill[m as usize]] = k as u32;
                    fill[m as usize] += 1;
                }
            }
        }
        Neighbourhood {
            points,
            patches,
            start,
            holding,
        }
    }

    /// The distinct members, other than `i`, of the patches holding point `i`, ascending by
    /// index, with their positions.
    fn around(&self, i: usize) -> Vec<(usize, Vec3)> {
        let mut near: Vec<usize> = self.holding[self.start[i]..self.start[i + 1]]
            .iter()
            .flat_map(|&k| self.patches[k as usize].members.iter().map(|&m| m as usize))
            .filter(|&m| m != i)
            .collect();
        near.sort_unstable();
        near.dedup();
        near.into_iter().map(|m| (m, self.points[m])).collect()
    }
}

/// What a build does with its per-point fits (`Evaluation::Point`).
#[derive(Clone, Copy)]
enum Fits<'c> {
    /// Assemble and factor them, then drop them.
    Fresh,
    /// Assemble and factor them, and keep them in a [`FitCache`].
    Keep,
    /// Take them over from a cache of the same patch (one per core point).
    Reuse(&'c [FitParts]),
}

/// The designs and per-point fits (weights and factors) of one Laplacian build, for another
/// build of the same patches with moved nets: the implicit step's half-step state takes the fits
/// of the step's start (docs/architecture.md, Data flow of a time step). The weights are then those
/// of the start's positions, which differ from the moved ones by `O(dt)` and weigh a
/// least-squares fit that is consistent with any positive weights.
pub struct FitCache {
    designs: Vec<Vec<f64>>,
    fits: Vec<Vec<FitParts>>,
}

/// Operators of a cloud whose patches (core first in each member list) are given.
pub fn from_patches<P: AsRef<Patch> + Sync>(
    points: &[Vec3],
    patches: &[P],
    o: &OperatorOptions,
) -> LbResult<SurfaceOperators> {
    build(points, patches, o, true, None)
}

/// The Laplace–Beltrami matrix alone (the rows of [`from_patches`], without the gradient and
/// area weights).
pub fn laplacian_from_patches<P: AsRef<Patch> + Sync>(
    points: &[Vec3],
    patches: &[P],
    o: &OperatorOptions,
) -> LbResult<CsrMatrix> {
    laplacian_reusing(points, patches, o, None)
}

/// [`laplacian_from_patches`], with a cache: an empty one is filled with this build's designs and
/// per-point fits, a full one (from the same patches, whatever their nets) is used instead of
/// assembling them again. A cache that does not match the patches is refilled.
pub fn laplacian_reusing<P: AsRef<Patch> + Sync>(
    points: &[Vec3],
    patches: &[P],
    o: &OperatorOptions,
    cache: Option<&mut Option<FitCache>>,
) -> LbResult<CsrMatrix> {
    let o = OperatorOptions {
        area_cells: 0,
        ..*o
    };
    Ok(build(points, patches, &o, false, cache)?.laplacian)
}

fn build<P: AsRef<Patch> + Sync>(
    points: &[Vec3],
    patches: &[P],
    o: &OperatorOptions,
    gradient: bool,
    mut cache: Option<&mut Option<FitCache>>,
) -> LbResult<SurfaceOperators> {
    let n = points.len();
    if o.area_cells > 64 {
        return Err(LbError::invalid(
            "area_cells",
            "must be in 1..=64 (0: no area weights)",
        ));
    }
    if !(o.sigma > 0.0 && o.sigma.is_finite()) {
        return Err(LbError::invalid(
            "sigma",
            format!("must be a positive finite number, got {}", o.sigma),
        ));
    }
    let patches: Vec<&Patch> = patches.iter().map(|p| p.as_ref()).collect();
    // A cache made on these patches: one design of the same size and one fit per core point each.
    let point_fits = o.evaluation == Evaluation::Point;
    let matches = |c: &FitCache| {
        c.designs.len() == patches.len()
            && patches
                .iter()
                .zip(&c.designs)
                .zip(&c.fits)
                .all(|((p, d), f)| {
                    d.len() == p.members.len() * p.normal.n && (!point_fits || f.len() == p.n_core)
                })
    };
    if let Some(slot) = cache.as_mut() {
        if slot.as_ref().is_some_and(|c| !matches(c)) {
            **slot = None;
        }
    }
    let reuse: Option<&FitCache> = cache.as_ref().and_then(|slot| slot.as_ref());
    let designs_now: Option<Vec<Vec<f64>>> = match reuse {
        Some(_) => None,
        None => Some(patches.par_iter().map(|p| p.design.dense()).collect()),
    };
    let designs: &[Vec<f64>] = designs_now
        .as_deref()
        .or(reuse.map(|c| c.designs.as_slice()))
        .unwrap_or(&[]);
    // Each patch's own fit, for the area weights (and then shared with the rows of
    // `Evaluation::Patch`, which otherwise build it themselves).
    let fits: Vec<FieldFit<'_>> = if o.area_cells > 0 {
        patches
            .par_iter()
            .zip(designs.par_iter())
            .map(|(p, dense)| {
                FieldFit::new(p, None, dense).ok_or_else(|| {
                    LbError::Numerical(format!(
                        "the patch fit around point {} is singular",
                        p.members[0]
                    ))
                })
            })
            .collect::<LbResult<_>>()?
    } else {
        Vec::new()
    };
    let keep = cache.is_some() && reuse.is_none() && point_fits;
    let neighbourhood = Neighbourhood::new(points, &patches, o.stabilize);
    let (per_patch, kept): (Vec<Vec<PointRows>>, Vec<Vec<FitParts>>) = patches
        .par_iter()
        .zip(designs.par_iter())
        .enumerate()
        .with_min_len(4)
        .map(|(k, (p, dense))| {
            let mode = match reuse {
                Some(c) if point_fits => Fits::Reuse(&c.fits[k]),
                _ if keep => Fits::Keep,
                _ => Fits::Fresh,
            };
            patch_rows(p, dense, fits.get(k), mode, o, gradient, &neighbourhood)
        })
        .collect::<LbResult<Vec<_>>>()?
        .into_iter()
        .unzip();
    let mut lap: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    let mut grad: [Vec<Vec<(usize, f64)>>; 3] = Default::default();
    for g in grad.iter_mut() {
        g.resize(n, Vec::new());
    }
    let mut seen = vec![false; n];
    for rows in per_patch {
        for (i, l, g) in rows {
            let i = i as usize;
            seen[i] = true;
            lap[i] = l;
            for (d, r) in g.into_iter().enumerate() {
                grad[d][i] = r;
            }
        }
    }
    if let Some(i) = seen.iter().position(|s| !s) {
        return Err(LbError::Numerical(format!("point {i} is in no core patch")));
    }
    let area = if o.area_cells == 0 {
        Vec::new()
    } else {
        area::area_weights(n, &patches, &fits, o.area_cells)
    };
    if let (true, Some(slot), Some(designs)) = (keep, cache, designs_now) {
        *slot = Some(FitCache {
            designs,
            fits: kept,
        });
    }
    let [gx, gy, gz] = grad;
    Ok(SurfaceOperators {
        laplacian: CsrMatrix::from_rows(n, lap)?,
        gradient: [
            CsrMatrix::from_rows(n, gx)?,
            CsrMatrix::from_rows(n, gy)?,
            CsrMatrix::from_rows(n, gz)?,
        ],
        area,
        n_patches: patches.len(),
    })
}

/// Operators of a point cloud: patches as the Evolver builds them (weighted least-squares
/// height fits turned into 3-D nets), then [`from_patches`].
/// With the points' oriented `normals` the patches keep to one sheet where a thin part is thinner
/// than their reach (`crate::patch::sheet`); without them they are ball patches.
pub fn for_cloud(
    points: &[Vec3],
    normals: Option<&[Vec3]>,
    patch: &PatchOptions,
    o: &OperatorOptions,
) -> LbResult<SurfaceOperators> {
    crate::patch::validate(points, patch)?;
    if let Some(n) = normals {
        crate::patch::sheet::check_normals(points.len(), n)?;
    }
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // Orientation does not enter the operators, only the sheets: NaN normals give ball
        // patches.
        let normals = match normals {
            Some(n) => n.to_vec(),
            None => vec![[f64::NAN; 3]; points.len()],
        };
        let (patches, _) = build_patches(points, &normals, patch)?;
        from_patches(points, &patches, o)
    }))
    .unwrap_or_else(|_| {
        Err(LbError::Numerical(
            "internal error while building the surface operators".into(),
        ))
    })
}

/// `f()`, with a panic turned into a numerical error instead of crossing the FFI boundary.
pub fn guarded<T>(f: impl FnOnce() -> LbResult<T>) -> LbResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|_| {
        Err(LbError::Numerical(
            "internal error while building the surface operators".into(),
        ))
    })
}

#[cfg(test)]
mod tests;
