//! Localized B-spline patches over a point cloud (paper sections 3.1–3.4) and the per-point
//! geometry they give (section 2.3): patching → local frame → conditioning-aware weighted fit →
//! Greville deviation and knot insertion → fundamental forms → consistent, outward orientation.
//! Rayon runs across patches; every patch is computed independently and collected in order, so the
//! results do not depend on the number of threads.

// `!(x > tol)` is deliberate: it is also true for NaN. Index loops mirror the paper's sums.
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    clippy::needless_range_loop,
    clippy::type_complexity
)]

pub mod bezier;
pub mod blend;
pub mod closest;
pub mod coarse;
pub mod confidence;
pub mod crease;
pub mod facets;
pub mod fit;
pub mod frame;
pub mod knn;
pub mod layers;
pub mod lsq;
pub mod net;
pub mod orient;
pub mod parity;
pub mod patching;
pub mod projector;
pub mod refine;
pub mod reorient;
pub mod sheet;
pub mod vote;
pub mod winding;

pub use closest::closest_point_uv;
pub use net::{build_patches, Patch};

use rayon::prelude::*;

use crate::bspline::MAX_DEGREE;
use crate::error::{LbError, LbResult};
use crate::geometry::{dot, from_height, PointGeometry, Vec3};
use fit::{fit_height, FitMode, FitOptions};
use frame::Frame;

/// Weights of the least-squares fit (the square system interpolates and ignores them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Weighting {
    /// `w = exp(-d^2 / (2 (sigma rho)^2))`, `d` the distance to the evaluation point and `rho` the
    /// patch radius. The default: unweighted fits make curvature flows unstable (docs/architecture.md, Conventions).
    Gaussian {
        sigma: f64,
    },
    Uniform,
}

/// Where the weights of a fit are centred.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evaluation {
    /// One fit per patch, weighted around its center, evaluated at every core point (the paper).
    Patch,
    /// One fit per core point, weighted around it (same patch points, frame and basis).
    Point,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Orientation {
    /// Consistent, then outward by the signed volume of each connected component.
    Outward,
    Inward,
    /// Consistent across the patch graph, global sign as it comes.
    Consistent,
    /// Each normal towards this point (`n . (viewpoint - x) >= 0`).
    Viewpoint(Vec3),
    /// Each normal on the side of the given reference normal.
    Reference(Vec<Vec3>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub core_size: usize,
    pub overlap: usize,
    pub fit: FitOptions,
    pub weights: Weighting,
    pub evaluation: Evaluation,
    /// Refine while the Greville deviation exceeds `refine_tol` times the patch diameter.
    pub refine_tol: f64,
    pub max_refine: usize,
    pub orientation: Orientation,
    /// Point-by-point refit of the patches that span a large angle ([`coarse`]); on for the static
    /// estimate, off for the Evolver's and the operators' patches ([`Options::flow`]).
    pub coarse: Option<coarse::CoarseRefit>,
    /// One-sided fits at sharp edges ([`crease`]); on for the static estimate, off for the
    /// Evolver's and the operators' patches.
    pub crease: Option<crease::Crease>,
    /// `(sample, clean_below)`: at the end, on a clean cloud (every point's patch residual at
    /// most `clean_below` spacings), [`reorient::check_signs_in`] at about `sample` points with
    /// the estimate's own kd-tree (its side tests only for an outward or inward orientation):
    /// the caller's check of a clean cloud's patch signs (docs/architecture.md, Orientation).
    pub sign_check: Option<(usize, f64)>,
}

impl Default for Options {
    /// The public defaults of `lbspline_rs.estimate_geometry` (their one home; the bindings and
    /// the Python signature take them from here).
    fn default() -> Self {
        Options {
            core_size: 8,
            overlap: 30,
            fit: FitOptions {
                degree: 4,
                n_ctrl: 5,
                mode: FitMode::LeastSquares,
                sweep_above: FitOptions::default_sweep_above(FitMode::LeastSquares),
                sweep_steps: 12,
                sigma_min_tol: 1e-8,
                kappa_max: 1e4,
            },
            weights: Weighting::Gaussian { sigma: 0.35 },
            evaluation: Evaluation::Patch,
            refine_tol: 0.05,
            max_refine: 2,
            orientation: Orientation::Outward,
            coarse: Some(coarse::CoarseRefit::default()),
            crease: Some(crease::Crease::default()),
            sign_check: None,
        }
    }
}

impl Options {
    /// The patches of the evolution and of the surface operators (the public defaults of
    /// `lbspline_rs.Evolver` and `lbspline_rs.surface_operators`): cores of 4 with 34 neighbours
    /// and narrower weights (sigma 0.3), which keep the linearised curvature operator free of
    /// spurious growing modes (docs/architecture.md, Conventions), and no coarse refit, so that
    /// every point keeps the patch whose net moves with it.
    pub fn flow() -> Self {
        Options {
            core_size: 4,
            overlap: 34,
            weights: Weighting::Gaussian { sigma: 0.3 },
            coarse: None,
            crease: None,
            ..Options::default()
        }
    }
}

/// Per-point record of the fit that produced its geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quality {
    pub patch: u32,
    pub kappa: f64,
    pub residual: f64,
    pub least_squares: bool,
    pub swept: bool,
    /// Knot insertions of the patch's refinement.
    pub refinements: u32,
    /// False where the patch was degenerate (geometry is NaN there).
    pub ok: bool,
    /// The patch spanned a large angle and its core points were refitted one by one ([`coarse`]).
    pub pointwise: bool,
    /// The patch straddles a sharp edge ([`crease`]).
    pub crease: bool,
    /// The patch took both faces of a thin part and was fitted once per face ([`layers`]).
    pub two_sheets: bool,
}

#[derive(Debug, Clone)]
pub struct GeometryResult {
    pub geometry: Vec<PointGeometry>,
    pub quality: Vec<Quality>,
    /// Distance of every point to its nearest neighbour among its patch's points (the cloud's
    /// nearest neighbour wherever that lies in the patch: the local sampling scale).
    pub spacing: Vec<f64>,
    /// The point's geometry comes from a neighbouring patch on its own face ([`crease`]).
    pub one_sided: Vec<bool>,
    /// The straddling fit's normal at each one-sided point (in point order, on the side of its
    /// final normal; empty without creases). Signs propagate over these there (a one-sided
    /// normal turns sharply at the edge, and a tree of neighbour signs would be cut there).
    pub smoothed: Vec<Vec3>,
    /// Connected component of every point's patch in the patch graph (`0..n_components`, in
    /// the order of their lowest patch): the sets of points whose signs were propagated as one.
    pub component: Vec<u32>,
    /// The check of the final signs that [`Options::sign_check`] asked for.
    pub sign_check: Option<reorient::SignCheck>,
    pub n_patches: usize,
    pub n_components: usize,
}

struct PatchOut {
    geos: Vec<PointGeometry>,
    /// Nearest-neighbour distance of every core point among the patch's points.
    spacing: Vec<f64>,
    quality: Quality,
    axis: Vec3,
    neighbours: Vec<u32>,
    area: f64,
    /// The noise gate's measures of a patch thicker than `coarse.above` ([`coarse::bias_ratio`]).
    coarse_ratio: Option<coarse::Thick>,
    /// Per core point: its geometry was taken from a one-sided neighbouring patch ([`crease`]).
    one_sided: Vec<bool>,
    /// Per core point of a patch at a crease: the patch's own normal there (else empty).
    smoothed: Vec<Vec3>,
}

/// Check a cloud and patch options before any patch is built (every caller: the static estimate,
/// the Evolver, the surface operators).
pub fn validate(points: &[Vec3], o: &Options) -> LbResult<()> {
    if o.core_size < 1 {
        return Err(LbError::invalid("core_size", "must be at least 1"));
    }
    if o.fit.degree < 1 || o.fit.degree > MAX_DEGREE {
        return Err(LbError::invalid(
            "degree",
            format!("must be in 1..={MAX_DEGREE}, got {}", o.fit.degree),
        ));
    }
    if o.fit.n_ctrl < o.fit.degree + 1 || o.fit.n_ctrl > 40 {
        return Err(LbError::invalid(
            "n_ctrl",
            format!(
                "control points per direction must be in degree + 1 = {}..=40, got {}",
                o.fit.degree + 1,
                o.fit.n_ctrl
            ),
        ));
    }
    let unknowns = o.fit.unknowns();
    if o.overlap + 1 < unknowns {
        return Err(LbError::invalid(
            "overlap",
            format!(
                "a patch (core + overlap) must hold at least the n_ctrl^2 = {unknowns} unknowns of the fit; \
                 use overlap >= {} (got {})",
                unknowns - 1,
                o.overlap
            ),
        ));
    }
    let need = (o.overlap + 1).max(unknowns).max(o.core_size);
    if points.len() < need {
        return Err(LbError::invalid(
            "points",
            format!(
                "need at least {need} points for core_size={}, overlap={} and degree={} (got {})",
                o.core_size,
                o.overlap,
                o.fit.degree,
                points.len()
            ),
        ));
    }
    if points.len() >= u32::MAX as usize {
        return Err(LbError::invalid("points", "more than 2^32 - 1 points"));
    }
    if let Some(i) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(LbError::invalid(
            "points",
            format!("coordinates must be finite, row {i} is {:?}", points[i]),
        ));
    }
    if let Weighting::Gaussian { sigma } = o.weights {
        if !(sigma > 0.0 && sigma.is_finite()) {
            return Err(LbError::invalid(
                "sigma",
                format!("must be a positive finite number, got {sigma}"),
            ));
        }
    }
    if let Some(c) = &o.coarse {
        if !(c.above >= 0.0) {
            return Err(LbError::invalid(
                "refit_above",
                format!("must be a number >= 0, got {}", c.above),
            ));
        }
        if !(c.residual >= 0.0) {
            return Err(LbError::invalid(
                "refit_residual",
                format!("must be a number >= 0, got {}", c.residual),
            ));
        }
        if c.overlap + 1 < unknowns {
            return Err(LbError::invalid(
                "refit_overlap",
                format!(
                    "a point's own patch must hold the n_ctrl^2 = {unknowns} unknowns of the fit: \
                     use refit_overlap >= {} (got {})",
                    unknowns - 1,
                    c.overlap
                ),
            ));
        }
        if !(c.sigma > 0.0 && c.sigma.is_finite()) {
            return Err(LbError::invalid(
                "refit_sigma",
                format!("must be a positive finite number, got {}", c.sigma),
            ));
        }
    }
    if !(o.refine_tol > 0.0) {
        return Err(LbError::invalid(
            "refine_tol",
            format!("must be positive, got {}", o.refine_tol),
        ));
    }
    match &o.orientation {
        Orientation::Viewpoint(v) if !v.iter().all(|x| x.is_finite()) => {
            return Err(LbError::invalid("orient", "the viewpoint must be finite"))
        }
        Orientation::Reference(r) => {
            if r.len() != points.len() {
                return Err(LbError::invalid(
                    "orient",
                    format!(
                        "reference normals must have shape ({}, 3), got ({}, 3)",
                        points.len(),
                        r.len()
                    ),
                ));
            }
            if r.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
                return Err(LbError::invalid(
                    "orient",
                    "reference normals must be finite",
                ));
            }
        }
        _ => {}
    }
    Ok(())
}

/// Fit weights of `pts` around `at`: `exp(-d^2 / (2 (sigma rho)^2))`, or all ones when unweighted.
pub fn gaussian(w: &mut [f64], pts: &[Vec3], at: &Vec3, weights: Weighting, rho: f64) {
    match weights {
        Weighting::Uniform => w.fill(1.0),
        Weighting::Gaussian { sigma } => {
            let s2 = 2.0 * (sigma * rho) * (sigma * rho);
            for (wi, p) in w.iter_mut().zip(pts) {
                let d2 = crate::geometry::distance2(p, at);
                *wi = (-d2 / s2).exp();
            }
        }
    }
}

/// A patch's members in its frame: local `xy`, heights `z` and fit weights `w`.
#[derive(Default)]
struct Local {
    xy: Vec<[f64; 2]>,
    z: Vec<f64>,
    w: Vec<f64>,
}

/// Per-thread buffers of `process_patch`, reused across patches.
#[derive(Default)]
struct Scratch {
    idx: Vec<u32>,
    pts: Vec<Vec3>,
    local: Local,
    /// The patch's points in the order of `x` ([`core_spacing`]).
    order: Vec<u32>,
}

/// Nearest-neighbour distance of each of the first `n_core` of `pts` among all of them. Wide
/// patches (hundreds of points and tens of core points) scan outwards from each core point in
/// the points' order along the patch's longest coordinate axis (not the one along its normal)
/// and stop where that coordinate alone is farther than the best so far; the minimum of the same
/// distances, so the same bits as the direct double loop of small patches.
fn core_spacing(pts: &[Vec3], n_core: usize, order: &mut Vec<u32>) -> Vec<f64> {
    let direct = |a: usize, p: &Vec3| {
        pts.iter()
            .enumerate()
            .filter(|&(b, _)| b != a)
            .map(|(_, q)| crate::geometry::distance2(p, q))
            .fold(f64::INFINITY, f64::min)
    };
    if n_core * pts.len() <= 1024 {
        return pts[..n_core]
            .iter()
            .enumerate()
            .map(|(a, p)| direct(a, p).sqrt())
            .collect();
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in pts {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let x = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    order.clear();
    order.extend(0..pts.len() as u32);
    order.sort_unstable_by(|&a, &b| {
        pts[a as usize][x]
            .total_cmp(&pts[b as usize][x])
            .then(a.cmp(&b))
    });
    let mut rank = vec![0usize; n_core];
    for (r, &b) in order.iter().enumerate() {
        if (b as usize) < n_core {
            rank[b as usize] = r;
        }
    }
    (0..n_core)
        .map(|a| {
            let p = &pts[a];
            let mut best = f64::INFINITY;
            let r = rank[a];
            for &b in order[r + 1..].iter() {
                let q = &pts[b as usize];
                let dx = q[x] - p[x];
                if dx * dx > best {
                    break;
                }
                best = best.min(crate::geometry::distance2(p, q));
            }
            for &b in order[..r].iter().rev() {
                let q = &pts[b as usize];
                let dx = p[x] - q[x];
                if dx * dx > best {
                    break;
                }
                best = best.min(crate::geometry::distance2(p, q));
            }
            best.sqrt()
        })
        .collect()
}

/// The members of patch `k` into `sc.idx` (core first) and their points into `sc.pts`; returns
/// the patch's center and radius.
fn members_into(
    points: &[Vec3],
    tree: &knn::KnnTree,
    patches: &patching::Patches,
    k: usize,
    o: &Options,
    sc: &mut Scratch,
) -> (Vec3, f64) {
    patching::patch_points_into(points, tree, patches, k, o.overlap, &mut sc.idx);
    sc.pts.clear();
    sc.pts.extend(sc.idx.iter().map(|&i| points[i as usize]));
    let center = points[patches.center[k] as usize];
    // sqrt is monotone: the root of the largest squared distance is the largest distance.
    let rho = sc
        .pts
        .iter()
        .map(|p| crate::geometry::distance2(p, &center))
        .fold(0.0, f64::max)
        .sqrt();
    (center, rho)
}

/// The local coordinates of `pts` in `frame`, and their weights around `center`, into `l`.
fn local_into(frame: &Frame, center: &Vec3, rho: f64, o: &Options, pts: &[Vec3], l: &mut Local) {
    l.xy.clear();
    l.z.clear();
    for p in pts {
        let q = frame.to_local(p);
        l.xy.push([q[0], q[1]]);
        l.z.push(q[2]);
    }
    l.w.clear();
    l.w.resize(pts.len(), 1.0);
    gaussian(&mut l.w, pts, center, o.weights, rho);
}

/// The points a square fit interpolates (the first `unknowns`), where the mode asks for one.
fn square_set(o: &Options, n_core: usize, n_pts: usize) -> Option<Vec<usize>> {
    let unknowns = o.fit.unknowns();
    (o.fit.mode != FitMode::LeastSquares && n_core <= unknowns && n_pts >= unknowns)
        .then(|| (0..unknowns).collect())
}

fn process_patch(
    points: &[Vec3],
    tree: &knn::KnnTree,
    patches: &patching::Patches,
    k: usize,
    o: &Options,
    grev: &refine::GrevilleRows,
    sc: &mut Scratch,
) -> PatchOut {
    let (center, rho) = members_into(points, tree, patches, k, o, sc);
    let idx = &sc.idx;
    let n_core = patches.core(k).len();
    let pts = &sc.pts;
    // The distinct cores of the overlap points (a handful), ascending.
    let mut neighbours: Vec<u32> = Vec::with_capacity(16);
    for &i in &idx[n_core..] {
        let c = patches.core_of[i as usize];
        if !neighbours.contains(&c) {
            neighbours.push(c);
        }
    }
    neighbours.sort_unstable();
    let area = std::f64::consts::PI * rho * rho / pts.len() as f64;
    let spacing = core_spacing(pts, n_core, &mut sc.order);
    let fail = |axis: Vec3| PatchOut {
        geos: vec![PointGeometry::NAN; n_core],
        spacing: spacing.clone(),
        quality: Quality {
            patch: k as u32,
            kappa: f64::NAN,
            residual: f64::NAN,
            least_squares: true,
            swept: false,
            refinements: 0,
            ok: false,
            pointwise: false,
            crease: false,
            two_sheets: false,
        },
        axis,
        neighbours: neighbours.clone(),
        area,
        coarse_ratio: None,
        one_sided: vec![false; n_core],
        smoothed: Vec::new(),
    };
    let frame = match Frame::pca(pts) {
        Some(f) => f,
        None => return fail([0.0, 0.0, 1.0]),
    };
    local_into(&frame, &center, rho, o, pts, &mut sc.local);
    let (xy, z, w) = (&sc.local.xy, &sc.local.z, &sc.local.w);
    let fit = match fit_height(
        xy,
        z,
        w,
        square_set(o, n_core, pts.len()).as_deref(),
        &o.fit,
    ) {
        Some(f) => f,
        None => return fail(frame.axes[2]),
    };
    let refinements =
        refine::insertions(&fit.surface, o.refine_tol * 2.0 * rho, o.max_refine, grev);
    let rot = frame.matrix();
    let geometry_at = |surface: &crate::bspline::TensorSurface, map: &frame::ParamMap, i: usize| {
        geometry_of(o, surface, map, &rot, &xy[i])
    };
    // Two sheets in one patch (layers.rs): each core point takes the fit of its own face.
    let layered = two_sheets(points, tree, &frame, &center, xy, z, &fit, &spacing, o);
    let per_point = o.evaluation == Evaluation::Point
        && fit.least_squares
        && matches!(o.weights, Weighting::Gaussian { .. });
    let geos: Vec<PointGeometry> = (0..n_core)
        .map(|i| {
            if let Some((sp, res, fits)) = &layered {
                let f = &fits[(res[i] > sp.threshold) as usize];
                geometry_at(&f.surface, &f.map, i)
            } else if per_point && idx[i] != patches.center[k] {
                let mut wi = vec![1.0; pts.len()];
                gaussian(&mut wi, pts, &pts[i], o.weights, rho);
                let lsq = FitOptions {
                    mode: FitMode::LeastSquares,
                    ..o.fit
                };
                match fit_height(xy, z, &wi, None, &lsq) {
                    Some(f) => geometry_at(&f.surface, &f.map, i),
                    None => PointGeometry::NAN,
                }
            } else {
                // Knot insertion leaves the surface unchanged (Lemma "knot insertion"): the
                // single-element fit evaluates faster than its refined copy.
                geometry_at(&fit.surface, &fit.map, i)
            }
        })
        .collect();
    // Coarse sampling ([`coarse`]): the bias indicator of a thick patch; the refit itself runs
    // after all fits, once the cloud is known to be smooth (`coarse_pass`).
    // (A layered patch is no thick patch of one sheet: the coarse refit would take both faces.)
    let coarse_ratio = o
        .coarse
        .as_ref()
        .filter(|_| layered.is_none())
        .and_then(|c| coarse::bias_ratio(c, xy, z, fit.residual, rho));
    let residual = match &layered {
        Some((_, _, fits)) => fits[0].residual.max(fits[1].residual),
        None => fit.residual,
    };
    let ok = geos.iter().all(|g| g.mean.is_finite());
    PatchOut {
        geos,
        spacing,
        quality: Quality {
            patch: k as u32,
            kappa: fit.kappa,
            residual,
            least_squares: fit.least_squares,
            swept: fit.swept,
            refinements: refinements as u32,
            ok,
            pointwise: false,
            crease: false,
            two_sheets: layered.is_some(),
        },
        axis: frame.axes[2],
        neighbours,
        area,
        coarse_ratio,
        one_sided: vec![false; n_core],
        smoothed: Vec::new(),
    }
}

/// Height and its first and second parameter derivatives of a patch's fit at `uv`.
fn heights_at(o: &Options, surface: &crate::bspline::TensorSurface, uv: [f64; 2]) -> [f64; 6] {
    if o.fit.n_ctrl == o.fit.degree + 1 && bezier::supported(o.fit.degree) {
        bezier::height_at_bezier(o.fit.degree, &surface.c, uv[0], uv[1])
    } else {
        lsq::height_at(surface, uv[0], uv[1])
    }
}

/// The height alone of a patch's fit at `uv` (the same bits as [`heights_at`]'s first entry).
fn height_value(o: &Options, surface: &crate::bspline::TensorSurface, uv: [f64; 2]) -> f64 {
    if o.fit.n_ctrl == o.fit.degree + 1 && bezier::supported(o.fit.degree) {
        bezier::value_at_bezier(o.fit.degree, &surface.c, uv[0], uv[1])
    } else {
        lsq::height_at(surface, uv[0], uv[1])[0]
    }
}

/// The geometry of a patch's height fit (`surface` over `map`, frame rotation `rot`) at the
/// local point `xy`, in world coordinates.
fn geometry_of(
    o: &Options,
    surface: &crate::bspline::TensorSurface,
    map: &frame::ParamMap,
    rot: &[[f64; 3]; 3],
    xy: &[f64; 2],
) -> PointGeometry {
    let d = heights_at(o, surface, map.apply(xy));
    let h = map.height_derivatives(d[1], d[2], d[3], d[4], d[5]);
    from_height(h[0], h[1], h[2], h[3], h[4])
        .map(|g| g.rotated(rot))
        .unwrap_or(PointGeometry::NAN)
}

/// The two layers of a patch that spans both faces of a thin part ([`layers`]): the split of
/// the first fit's residuals, those residuals, and one least-squares fit per layer (in the
/// patch's frame, over each face's nearest points). `None` for a patch on one sheet.
#[allow(clippy::too_many_arguments)]
fn two_sheets(
    points: &[Vec3],
    tree: &knn::KnnTree,
    frame: &Frame,
    center: &Vec3,
    xy: &[[f64; 2]],
    z: &[f64],
    fit: &fit::HeightFit,
    spacing: &[f64],
    o: &Options,
) -> Option<(layers::Split, Vec<f64>, [fit::HeightFit; 2])> {
    let finite: Vec<f64> = spacing.iter().copied().filter(|d| d.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    let h = finite.iter().sum::<f64>() / finite.len() as f64;
    // No split reaches `GAP h` when the residuals are all below half of it, and the fit's RMS
    // residual bounds them (`|r_i| <= sqrt(n) RMS`, over all the points for least squares): a
    // clean patch skips their recomputation and sort (a fifth of a clean cloud's fine pass),
    // with the same outcome. The slack covers the two evaluations' rounding.
    let bound = 2.0 * (xy.len() as f64).sqrt() * fit.residual + 1e-9 * h;
    if fit.least_squares && bound < layers::GAP * h {
        return None;
    }
    let res: Vec<f64> = xy
        .iter()
        .zip(z)
        .map(|(p, &zi)| {
            // (The single-element fast path where it applies: the general evaluation with its
            // span search took a seventh of a noisy cloud's wide pass.)
            zi - height_value(o, &fit.surface, fit.map.apply(p))
        })
        .collect();
    let sp = layers::split(&res, h)?;
    let sides = layers::members(points, tree, frame, center, xy, z, &res, sp, xy.len())?;
    let lsq = FitOptions {
        mode: FitMode::LeastSquares,
        ..o.fit
    };
    let fit_side = |m: &[u32]| -> Option<fit::HeightFit> {
        if m.len() < lsq.unknowns() + 1 {
            return None;
        }
        let pts: Vec<Vec3> = m.iter().map(|&i| points[i as usize]).collect();
        let local: Vec<Vec3> = pts.iter().map(|p| frame.to_local(p)).collect();
        let lxy: Vec<[f64; 2]> = local.iter().map(|l| [l[0], l[1]]).collect();
        let lz: Vec<f64> = local.iter().map(|l| l[2]).collect();
        let rho = pts
            .iter()
            .map(|p| crate::geometry::distance2(p, center))
            .fold(0.0, f64::max)
            .sqrt();
        let mut lw = vec![1.0; pts.len()];
        gaussian(&mut lw, &pts, center, o.weights, rho);
        fit_height(&lxy, &lz, &lw, None, &lsq)
    };
    let below = fit_side(&sides[0])?;
    let above = fit_side(&sides[1])?;
    Some((sp, res, [below, above]))
}

/// Refit the core points of the thick patches one by one ([`coarse`]) when the median of their
/// bias ratios shows a smooth cloud (at most `c.residual`); a noisy cloud keeps its wide fits.
fn coarse_pass(
    points: &[Vec3],
    tree: &knn::KnnTree,
    patches: &patching::Patches,
    o: &Options,
    c: &coarse::CoarseRefit,
    outs: &mut [PatchOut],
) {
    let thick: Vec<coarse::Thick> = outs.iter().filter_map(|p| p.coarse_ratio).collect();
    if thick.is_empty() {
        return;
    }
    let median = |get: fn(&coarse::Thick) -> f64| {
        let mut v: Vec<f64> = thick.iter().map(get).collect();
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    if !(median(|t| t.bias) <= c.residual && median(|t| t.unexplained) <= c.unexplained) {
        return;
    }
    outs.par_iter_mut()
        .enumerate()
        .with_min_len(4)
        .for_each_init(coarse::Buffers::default, |b, (k, p)| {
            if p.coarse_ratio.is_none() || !p.quality.ok || p.quality.crease {
                return;
            }
            for (g, &i) in p.geos.iter_mut().zip(patches.core(k)) {
                if let Some(r) =
                    coarse::refit_point(points, tree, i as usize, &p.axis, c, &o.fit, b)
                {
                    *g = r;
                }
            }
            p.quality.pointwise = true;
        });
}

/// Mean of the finite core spacings of a patch (NaN if none).
fn mean_spacing(p: &PatchOut) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for &d in p.spacing.iter().filter(|d| d.is_finite()) {
        sum += d;
        n += 1;
    }
    sum / n as f64
}

/// One-sided geometry for the core points of the patches that straddle a sharp edge
/// ([`crease`]): each takes the best-fitting neighbouring patch (`ratio` times better at least)
/// whose surface passes through it, evaluated at the point, on its own patch's side.
fn crease_pass(
    points: &[Vec3],
    tree: &knn::KnnTree,
    patches: &patching::Patches,
    o: &Options,
    c: &crease::Crease,
    outs: &mut [PatchOut],
) {
    // Decided on the fits as they came (no patch's choice depends on another's outcome); thin
    // parts' layered fits are no straddling patches and no stand-ins.
    let usable: Vec<bool> = outs
        .iter()
        .map(|p| p.quality.ok && !p.quality.two_sheets)
        .collect();
    let residual: Vec<f64> = outs.iter().map(|p| p.quality.residual).collect();
    let spacing: Vec<f64> = outs.iter().map(mean_spacing).collect();
    // Small fits are sought only in a cloud where some patch lies on one face, or a small fit
    // at one of 64 straddling patches' centers does (a bar a few spacings thick has no patch on
    // one face): under noise none does, and they would cost a few fits per point for nothing.
    let has_faces = (0..outs.len()).any(|k| usable[k] && residual[k] <= c.face * spacing[k]) || {
        let candidates: Vec<usize> = (0..outs.len())
            .filter(|&k| usable[k] && c.straddles(residual[k], spacing[k]))
            .collect();
        let step = candidates.len().div_ceil(64).max(1);
        let mut sf = SmallFit::default();
        candidates.iter().step_by(step).any(|&k| {
            let i = patches.center[k] as usize;
            sf.one_sided(points, tree, i, c, spacing[k], None).is_some()
        })
    };
    // A patch straddles a crease where it fits badly and a neighbour fits much better, or a
    // small fit at one of its core points does (a face narrower than the patches: a gear's
    // teeth): on a smooth coarse sampling (a thin torus' tube) both fit about as badly.
    let straddle: Vec<usize> = (0..outs.len())
        .into_par_iter()
        .with_min_len(64)
        .map_init(SmallFit::default, |sf, k| {
            let candidate = usable[k] && c.straddles(residual[k], spacing[k]);
            let by_neighbour = || {
                outs[k].neighbours.iter().any(|&b| {
                    let b = b as usize;
                    usable[b] && c.better(residual[b], spacing[b], residual[k])
                })
            };
            let mut at_core = || {
                let center = patches.center[k];
                let core = patches.core(k);
                std::iter::once(center)
                    .chain(core.iter().copied().filter(|&i| i != center))
                    .any(|i| {
                        sf.one_sided(points, tree, i as usize, c, spacing[k], None)
                            .is_some()
                    })
            };
            (candidate && (by_neighbour() || (has_faces && at_core()))).then_some(k)
        })
        .flatten()
        .collect();
    if !straddle.is_empty() {
        stand_in(
            points, tree, patches, o, c, outs, &straddle, &usable, &residual, &spacing,
        );
    }
    exact_faces(points, tree, patches, c, outs, &usable, &residual, &spacing);
}

/// Patches that fit well but not exactly, in a cloud with exactly sampled faces (a CAD mesh's
/// resampling): where a small fit at a core point is exact ([`crease::Crease::exact`]), it
/// replaces the patch's geometry there (`one_sided`), which bends by hundredths of a degree
/// where the patch nears an edge. Only a cloud with an exact patch that is flat
/// ([`crease::Crease::flat`]) runs it: dense exact samples of smooth shapes fit exactly as well
/// (from about 10^5 points of a unit shape), and on 10^6 points of an ellipsoid the small fits
/// of every other patch's core points, none of them exact, took half of the estimate's time.
#[allow(clippy::too_many_arguments)]
fn exact_faces(
    points: &[Vec3],
    tree: &knn::KnnTree,
    patches: &patching::Patches,
    c: &crease::Crease,
    outs: &mut [PatchOut],
    usable: &[bool],
    residual: &[f64],
    spacing: &[f64],
) {
    let exact = |k: usize| c.is_exact(residual[k], spacing[k]);
    if !(0..outs.len()).any(|k| usable[k] && c.exact_face(residual[k], spacing[k], &outs[k].geos)) {
        return;
    }
    let low: Vec<usize> = (0..outs.len())
        .filter(|&k| {
            usable[k]
                && !outs[k].quality.crease
                && !exact(k)
                && !c.straddles(residual[k], spacing[k])
        })
        .collect();
    let outs_ro: &[PatchOut] = outs;
    let found: Vec<Vec<Option<PointGeometry>>> = low
        .par_iter()
        .map_init(SmallFit::default, |sf, &k| {
            patches
                .core(k)
                .iter()
                .enumerate()
                .map(|(j, &i)| {
                    let own = &outs_ro[k].geos[j].normal;
                    sf.one_sided(points, tree, i as usize, c, spacing[k], Some(own))
                })
                .collect()
        })
        .collect();
    for (&k, got) in low.iter().zip(found) {
        if got.iter().any(Option::is_some) {
            take_one_sided(&mut outs[k], got);
        }
    }
}

/// Put the one-sided geometry `got` (per core point, `None`: keep the patch's) into `p`,
/// keeping the patch's own normals for the point signs (`smoothed`).
fn take_one_sided(p: &mut PatchOut, got: Vec<Option<PointGeometry>>) {
    p.smoothed = p.geos.iter().map(|g| g.normal).collect();
    for (j, g) in got.into_iter().enumerate() {
        if let Some(g) = g {
            p.geos[j] = g;
            p.one_sided[j] = true;
        }
    }
}

/// The stand-ins of the straddling patches' core points (see [`crease_pass`]).
#[allow(clippy::too_many_arguments)]
fn stand_in(
    points: &[Vec3],
    tree: &knn::KnnTree,
    patches: &patching::Patches,
    o: &Options,
    c: &crease::Crease,
    outs: &mut [PatchOut],
    straddle: &[usize],
    usable: &[bool],
    residual: &[f64],
    spacing: &[f64],
) {
    let outs_ro: &[PatchOut] = outs;
    let found: Vec<Vec<Option<PointGeometry>>> = straddle
        .par_iter()
        .map_init(Scratch::default, |sc, &k| {
            // The neighbours and theirs: near a corner, or a spacing from an edge, the nearest
            // patches on one face are often a ring out.
            let mut donors: Vec<u32> = outs_ro[k].neighbours.clone();
            for &b in &outs_ro[k].neighbours {
                donors.extend_from_slice(&outs_ro[b as usize].neighbours);
            }
            donors.sort_unstable();
            donors.dedup();
            donors.retain(|&b| {
                let b = b as usize;
                b != k && usable[b] && c.better(residual[b], spacing[b], residual[k])
            });
            donors.sort_by(|&a, &b| {
                residual[a as usize]
                    .total_cmp(&residual[b as usize])
                    .then(a.cmp(&b))
            });
            let core = patches.core(k);
            // Small fits first: an exact one (a plane face sampled exactly) is better than any
            // donor, whose fit bends by thousandths of a degree where it nears an edge.
            let mut sf = SmallFit::default();
            let small: Vec<Option<PointGeometry>> = core
                .iter()
                .enumerate()
                .map(|(j, &i)| {
                    let own = &outs_ro[k].geos[j].normal;
                    sf.one_sided(points, tree, i as usize, c, spacing[k], Some(own))
                })
                .collect();
            let mut got = small;
            for &b in &donors {
                if got.iter().all(Option::is_some) {
                    break;
                }
                let b = b as usize;
                let (center, rho) = members_into(points, tree, patches, b, o, sc);
                let Some(frame) = Frame::pca(&sc.pts) else {
                    continue;
                };
                local_into(&frame, &center, rho, o, &sc.pts, &mut sc.local);
                let l = &sc.local;
                let square = square_set(o, patches.core(b).len(), sc.pts.len());
                let Some(fit) = fit_height(&l.xy, &l.z, &l.w, square.as_deref(), &o.fit) else {
                    continue;
                };
                let rot = frame.matrix();
                for (j, (slot, &i)) in got.iter_mut().zip(core).enumerate() {
                    if slot.is_some() {
                        continue;
                    }
                    let q = frame.to_local(&points[i as usize]);
                    let xy = [q[0], q[1]];
                    let uv = fit.map.apply(&xy);
                    let inside = |t: f64| (-1e-9..=1.0 + 1e-9).contains(&t);
                    if !(inside(uv[0]) && inside(uv[1])) {
                        continue;
                    }
                    let dz = q[2] - heights_at(o, &fit.surface, uv)[0];
                    if !c.on_surface(dz, fit.residual, spacing[k]) {
                        continue;
                    }
                    let g = geometry_of(o, &fit.surface, &fit.map, &rot, &xy);
                    // The face's normal lies within `turn` of the smoothed one (45° on a cube's
                    // edge); a patch wrapped round a tube a spacing thick reads as a prism whose
                    // strips pass this test nowhere near the point's own side.
                    let own = &outs_ro[k].geos[j].normal;
                    if g.mean.is_finite() && dot(&g.normal, own).abs() >= c.turn.cos() {
                        let own_side = dot(&g.normal, own) >= 0.0;
                        *slot = Some(if own_side { g } else { g.flipped() });
                    }
                }
            }
            got
        })
        .collect();
    for (&k, got) in straddle.iter().zip(found) {
        outs[k].quality.crease = true;
        take_one_sided(&mut outs[k], got);
    }
}

/// Buffers of [`SmallFit::one_sided`].
#[derive(Default)]
struct SmallFit {
    best: Vec<(f64, u32)>,
    near: Vec<u32>,
    pts: Vec<Vec3>,
}

impl SmallFit {
    /// The geometry at point `i` of the PCA plane of its nearest points (normal and zero
    /// curvature), the largest count of [`crease::Crease::small`] whose plane is exact
    /// ([`crease::Crease::exact`] of the mean core spacing `spacing`: a face sampled exactly)
    /// and passes through the point; with `own` (the straddling fit's normal there) its normal
    /// must lie within [`crease::Crease::turn`] of it, and is put on its side. A plane, not a
    /// curved fit: on a cube's rim a biquadratic through two rows of one face and one of the
    /// other interpolates them exactly, 18° off.
    fn one_sided(
        &mut self,
        points: &[Vec3],
        tree: &knn::KnnTree,
        i: usize,
        c: &crease::Crease,
        spacing: f64,
        own: Option<&Vec3>,
    ) -> Option<PointGeometry> {
        for &m in &c.small {
            if m > points.len() {
                continue;
            }
            tree.nearest_into(&points[i], m, &mut self.best, &mut self.near);
            self.pts.clear();
            self.pts
                .extend(self.near.iter().map(|&q| points[q as usize]));
            let Some(frame) = Frame::pca(&self.pts) else {
                continue;
            };
            let rms = (self
                .pts
                .iter()
                .map(|p| frame.to_local(p)[2].powi(2))
                .sum::<f64>()
                / self.pts.len() as f64)
                .sqrt();
            let dz = frame.to_local(&points[i])[2];
            // Exact planes only: a smooth surface's neighbourhood is flat to within a few
            // thousandths of the spacing where its points cluster (a random sampling of an
            // ellipsoid: 76 of 1500 points took planes, and zero curvature, when planes on one
            // face by `better` could stand in).
            if !(c.is_exact(rms, spacing) && c.on_surface(dz, rms, spacing)) {
                continue;
            }
            let [d1, d2, normal] = frame.axes;
            let g = PointGeometry {
                normal,
                mean: 0.0,
                gaussian: 0.0,
                k1: 0.0,
                k2: 0.0,
                d1,
                d2,
            };
            let g = match own {
                None => g,
                Some(n) if dot(&g.normal, n).abs() >= c.turn.cos() => {
                    if dot(&g.normal, n) >= 0.0 {
                        g
                    } else {
                        g.flipped()
                    }
                }
                Some(_) => continue,
            };
            return Some(g);
        }
        None
    }
}

/// Per-point geometry of the cloud `points` (see the module doc).
pub fn estimate(points: &[Vec3], o: &Options) -> LbResult<GeometryResult> {
    validate(points, o)?;
    // No panic may cross into Python: turn any unexpected one into a numerical error.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        estimate_unchecked(points, o)
    }))
    .unwrap_or_else(|_| {
        Err(LbError::Numerical(
            "internal error while estimating geometry".into(),
        ))
    })
}

/// One sign per patch, propagated over the symmetric patch graph (`orient::propagate`), and
/// each patch's connected component.
fn patch_signs(outs: &[PatchOut]) -> (Vec<bool>, Vec<u32>) {
    // Symmetric patch graph for the orientation, as compressed rows: every patch's own
    // neighbours followed by the patches that list it, then sorted and deduplicated per row.
    let m = outs.len();
    let mut start = vec![0usize; m + 1];
    for (k, p) in outs.iter().enumerate() {
        start[k + 1] += p.neighbours.len();
        for &j in &p.neighbours {
            start[j as usize + 1] += 1;
        }
    }
    for k in 0..m {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut flat = vec![0u32; start[m]];
    for (k, p) in outs.iter().enumerate() {
        for &j in &p.neighbours {
            flat[fill[k]] = j;
            fill[k] += 1;
            flat[fill[j as usize]] = k as u32;
            fill[j as usize] += 1;
        }
    }
    let mut rows: Vec<&mut [u32]> = Vec::with_capacity(m);
    let mut rest = &mut flat[..];
    for k in 0..m {
        let (row, tail) = rest.split_at_mut(start[k + 1] - start[k]);
        rows.push(row);
        rest = tail;
    }
    let lens: Vec<usize> = rows
        .par_iter_mut()
        .with_min_len(1024)
        .map(|row| {
            row.sort(); // two ascending runs (own neighbours, then listing patches): merged
            let mut n = 0;
            for i in 0..row.len() {
                if n == 0 || row[i] != row[n - 1] {
                    row[n] = row[i];
                    n += 1;
                }
            }
            n
        })
        .collect();
    let adjacency: Vec<&[u32]> = (0..m)
        .map(|k| &flat[start[k]..start[k] + lens[k]])
        .collect();
    let axes: Vec<Vec3> = outs.iter().map(|p| p.axis).collect();
    orient::propagate(&axes, &adjacency)
}

fn estimate_unchecked(points: &[Vec3], o: &Options) -> LbResult<GeometryResult> {
    let n = points.len();
    let tree = knn::KnnTree::new(points);
    let patches = patching::build_with_rings(points, &tree, o.core_size, o.overlap);
    let grev = refine::GrevilleRows::new(&o.fit.knots());
    let outs: Vec<PatchOut> = (0..patches.len())
        .into_par_iter()
        .with_min_len(16)
        .map_init(Scratch::default, |sc, k| {
            process_patch(points, &tree, &patches, k, o, &grev, sc)
        })
        .collect();
    let mut outs = outs;
    // Creases first: a patch across one is thick too, but no narrower window on both faces
    // fixes it, so the coarse refit leaves it to its one-sided neighbours.
    if let Some(c) = &o.crease {
        crease_pass(points, &tree, &patches, o, c, &mut outs);
    }
    if let Some(c) = &o.coarse {
        coarse_pass(points, &tree, &patches, o, c, &mut outs);
    }
    if outs.iter().all(|p| !p.quality.ok) {
        return Err(LbError::Numerical(
            "every patch was degenerate (are the points collinear or coincident?)".into(),
        ));
    }
    // The orientation's graph and propagation (mostly serial) run beside the gathers that do
    // not depend on the signs, which keep the other threads busy (0.04 s of a clean 10^6-point
    // estimate on 2 cores). The gathers are parallel: `slot[i]` is the position of point i in its
    // core.
    let ((flip, comp), (slot, quality, spacing, one_sided)) = rayon::join(
        || patch_signs(&outs),
        || {
            let mut slot = vec![0u32; n];
            for k in 0..outs.len() {
                for (j, &i) in patches.core(k).iter().enumerate() {
                    slot[i as usize] = j as u32;
                }
            }
            let quality: Vec<Quality> = (0..n)
                .into_par_iter()
                .with_min_len(4096)
                .map(|i| outs[patches.core_of[i] as usize].quality)
                .collect();
            let spacing: Vec<f64> = (0..n)
                .into_par_iter()
                .with_min_len(4096)
                .map(|i| outs[patches.core_of[i] as usize].spacing[slot[i] as usize])
                .collect();
            let one_sided: Vec<bool> = (0..n)
                .into_par_iter()
                .with_min_len(4096)
                .map(|i| outs[patches.core_of[i] as usize].one_sided[slot[i] as usize])
                .collect();
            (slot, quality, spacing, one_sided)
        },
    );
    let n_components = comp.iter().map(|&c| c as usize + 1).max().unwrap_or(0);
    // Outward/inward: the signed volume of each component, sum (x - c) . n dA = 3 V > 0 for
    // outward normals, summed per patch (in parallel) and then per component in patch order.
    let mut flip = flip;
    if let Orientation::Outward | Orientation::Inward = o.orientation {
        let sums: Vec<([f64; 3], usize)> = (0..outs.len())
            .into_par_iter()
            .map(|k| {
                let mut c = [0.0; 3];
                for &i in patches.core(k) {
                    for d in 0..3 {
                        c[d] += points[i as usize][d];
                    }
                }
                (c, patches.core(k).len())
            })
            .collect();
        let mut centroid = vec![[0.0; 3]; n_components];
        let mut count = vec![0usize; n_components];
        for (k, (c, m)) in sums.iter().enumerate() {
            let cc = comp[k] as usize;
            count[cc] += m;
            for d in 0..3 {
                centroid[cc][d] += c[d];
            }
        }
        for c in 0..n_components {
            for d in 0..3 {
                centroid[c][d] /= count[c].max(1) as f64;
            }
        }
        let patch_vol: Vec<f64> = (0..outs.len())
            .into_par_iter()
            .map(|k| {
                let c = &centroid[comp[k] as usize];
                let sign = if flip[k] { -1.0 } else { 1.0 };
                let mut v = 0.0;
                for (g, &i) in outs[k].geos.iter().zip(patches.core(k)) {
                    if g.normal[0].is_finite() {
                        let p = &points[i as usize];
                        let q = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
                        v += sign * dot(&q, &g.normal) * outs[k].area;
                    }
                }
                v
            })
            .collect();
        let mut vol = vec![0.0; n_components];
        for (k, v) in patch_vol.iter().enumerate() {
            vol[comp[k] as usize] += v;
        }
        let inward = matches!(o.orientation, Orientation::Inward);
        for (k, f) in flip.iter_mut().enumerate() {
            *f ^= (vol[comp[k] as usize] < 0.0) != inward;
        }
    }
    let mut geometry: Vec<PointGeometry> = (0..n)
        .into_par_iter()
        .with_min_len(4096)
        .map(|i| {
            let k = patches.core_of[i] as usize;
            let g = &outs[k].geos[slot[i] as usize];
            if flip[k] {
                g.flipped()
            } else {
                *g
            }
        })
        .collect();
    match &o.orientation {
        Orientation::Outward | Orientation::Inward => {}
        Orientation::Consistent => {}
        Orientation::Viewpoint(v) => {
            for (i, g) in geometry.iter_mut().enumerate() {
                let q = [
                    v[0] - points[i][0],
                    v[1] - points[i][1],
                    v[2] - points[i][2],
                ];
                if dot(&q, &g.normal) < 0.0 {
                    *g = g.flipped();
                }
            }
        }
        Orientation::Reference(r) => {
            for (i, g) in geometry.iter_mut().enumerate() {
                if dot(&r[i], &g.normal) < 0.0 {
                    *g = g.flipped();
                }
            }
        }
    }
    let smoothed: Vec<Vec3> = (0..n)
        .filter(|&i| one_sided[i])
        .map(|i| {
            let s = outs[patches.core_of[i] as usize].smoothed[slot[i] as usize];
            if dot(&s, &geometry[i].normal) >= 0.0 {
                s
            } else {
                [-s[0], -s[1], -s[2]]
            }
        })
        .collect();
    let component: Vec<u32> = (0..n)
        .into_par_iter()
        .with_min_len(4096)
        .map(|i| comp[patches.core_of[i] as usize])
        .collect();
    let clean = |below: f64| {
        !(0..n).any(|i| quality[i].residual / spacing[i] > below) // NaN ratios do not count
    };
    let sign_check = o
        .sign_check
        .filter(|&(_, below)| clean(below))
        .map(|(sample, _)| {
            let normals: Vec<Vec3> = geometry.par_iter().map(|g| g.normal).collect();
            let h: Vec<f64> = spacing
                .par_iter()
                .map(|&h| if h.is_nan() { 0.0 } else { h.min(f64::MAX) })
                .collect();
            let side = matches!(o.orientation, Orientation::Outward | Orientation::Inward);
            reorient::check_signs_in(&tree, points, &normals, &h, sample, side)
        });
    Ok(GeometryResult {
        geometry,
        quality,
        spacing,
        one_sided,
        smoothed,
        component,
        sign_check,
        n_patches: patches.len(),
        n_components,
    })
}

#[cfg(test)]
mod tests;
