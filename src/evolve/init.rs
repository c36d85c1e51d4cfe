//! Building the evolving patches from a cloud (the t = 0 half, paper sections 3.1–3.3): kNN
//! cores and overlaps, local frame, Gaussian-weighted height fit, then the height patch turned into
//! a 3-D control net `P_ij = origin + x'(g_i, g_j) e1 + y'(g_i, g_j) e2 + c_ij e3` — exact, since
//! the affine `x'(u, v)`, `y'(u, v)` are reproduced by control points at the Greville abscissae.

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use rayon::prelude::*;

use super::state::EvolvingPatch;
use crate::bspline::{greville_abscissae, SurfaceDesign, TensorSurface};
use crate::error::{LbError, LbResult};
use crate::geometry::{cross, dot, Vec3};
use crate::linalg::NormalEquations;
use crate::patch::fit::{fit_height, FitMode, FitOptions};
use crate::patch::frame::{Frame, ParamMap};
use crate::patch::{patching, Options as PatchOptions, Weighting};

/// Gaussian weights of `pts` around `center` with width `sigma * rho` (uniform when unweighted).
pub fn weights_around(pts: &[Vec3], center: &Vec3, weighting: Weighting, rho: f64) -> Vec<f64> {
    let mut w = vec![1.0; pts.len()];
    crate::patch::gaussian(&mut w, pts, center, weighting, rho);
    w
}

/// Weights of a patch's members for the nets' fit: the largest Gaussian over the core points (the
/// points where the fit is evaluated), EXPERIMENT (LB_CORE_WEIGHTS=max|sum), else around `center`.
pub fn patch_weights(
    pts: &[Vec3],
    n_core: usize,
    center: &Vec3,
    weighting: Weighting,
    rho: f64,
) -> Vec<f64> {
    let mode = std::env::var("LB_CORE_WEIGHTS").unwrap_or_default();
    if mode.is_empty() || matches!(weighting, Weighting::Uniform) {
        return weights_around(pts, center, weighting, rho);
    }
    let mut w = vec![0.0; pts.len()];
    let mut one = vec![0.0; pts.len()];
    for c in &pts[..n_core.max(1)] {
        crate::patch::gaussian(&mut one, pts, c, weighting, rho);
        for (a, &b) in w.iter_mut().zip(&one) {
            if mode == "sum" {
                *a += b;
            } else {
                *a = f64::max(*a, b);
            }
        }
    }
    w
}

/// Inverse of the affine parameter map: local `(x', y')` of `(u, v)`.
fn unmap(map: &ParamMap, uv: [f64; 2]) -> [f64; 2] {
    let a = &map.a;
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let (du, dv) = (uv[0] - map.b[0], uv[1] - map.b[1]);
    [
        (a[1][1] * du - a[0][1] * dv) / det,
        (-a[1][0] * du + a[0][0] * dv) / det,
    ]
}

/// Build one patch from its member indices (core first) and center point.
pub fn build_patch(
    points: &[Vec3],
    members: Vec<u32>,
    n_core: usize,
    center: u32,
    opts: &PatchOptions,
) -> LbResult<EvolvingPatch> {
    let pts: Vec<Vec3> = members.iter().map(|&i| points[i as usize]).collect();
    let c = points[center as usize];
    let radius = pts
        .iter()
        .map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt())
        .fold(0.0, f64::max);
    let degenerate = || {
        LbError::Numerical(format!(
            "degenerate patch around point {center}: its points do not span a surface"
        ))
    };
    let frame = Frame::pca(&pts).ok_or_else(degenerate)?;
    let local: Vec<Vec3> = pts.iter().map(|p| frame.to_local(p)).collect();
    let xy: Vec<[f64; 2]> = local.iter().map(|p| [p[0], p[1]]).collect();
    let z: Vec<f64> = local.iter().map(|p| p[2]).collect();
    let weights = patch_weights(&pts, n_core, &c, opts.weights, radius);
    let fit_opts = FitOptions {
        mode: FitMode::LeastSquares,
        ..opts.fit
    };
    let fit = fit_height(&xy, &z, &weights, None, &fit_opts).ok_or_else(degenerate)?;
    let kv = fit.surface.tu.clone();
    let g = greville_abscissae(&kv);
    let n = g.len();
    let mut net = Vec::with_capacity(n * n * 3);
    for (i, &gu) in g.iter().enumerate() {
        for (j, &gv) in g.iter().enumerate() {
            let [x, y] = unmap(&fit.map, [gu, gv]);
            let h = fit.surface.c[i * n + j];
            let [e1, e2, e3] = frame.axes;
            for d in 0..3 {
                net.push(frame.origin[d] + x * e1[d] + y * e2[d] + h * e3[d]);
            }
        }
    }
    let surface = TensorSurface::new(kv.clone(), kv.clone(), net, 3)?;
    let uv: Vec<[f64; 2]> = xy.iter().map(|p| fit.map.apply(p)).collect();
    let (u, v): (Vec<f64>, Vec<f64>) = uv.iter().map(|p| (p[0], p[1])).unzip();
    let design = SurfaceDesign::new(&kv, &kv, &u, &v, 0, 0)?;
    let targets: Vec<f64> = pts.iter().flat_map(|p| p.iter().copied()).collect();
    let normal = NormalEquations::from_design(&design, &weights, &targets, 3)?;
    let mut patch = EvolvingPatch {
        members,
        n_core,
        uv,
        weights,
        surface,
        design,
        normal,
        sign: 1.0,
        frame,
        map: fit.map,
        radius,
        factor: None,
        fit_error: 0.0,
        stage_basis: Default::default(),
        greville_basis: Default::default(),
        projector: None,
    };
    super::refine::prepare(&mut patch)?;
    patch.fit_error = super::refine::interpolation_error(&patch, &targets);
    Ok(patch)
}

/// Patches of the whole cloud, oriented so that `sign * S_u x S_v` agrees with `normals`
/// (outward normals of the static estimate). Returns the patches and the core of every point.
pub fn build_patches(
    points: &[Vec3],
    normals: &[Vec3],
    opts: &PatchOptions,
) -> LbResult<(Vec<EvolvingPatch>, Vec<u32>)> {
    let tree: patching::Tree = ImmutableKdTree::new_from_slice(points);
    let cores = patching::build(points, &tree, opts.core_size);
    let patches: Vec<LbResult<EvolvingPatch>> = (0..cores.len())
        .into_par_iter()
        .with_min_len(8)
        .map(|k| {
            let members = patching::patch_points(points, &tree, &cores, k, opts.overlap);
            let mut p = build_patch(points, members, cores.core(k).len(), cores.center[k], opts)?;
            p.sign = orientation_sign(&p, normals);
            Ok(p)
        })
        .collect();
    let patches = patches.into_iter().collect::<LbResult<Vec<_>>>()?;
    Ok((patches, cores.core_of.clone()))
}

/// `+1` when the patch normal agrees with the reference normals of its core points on average.
pub fn orientation_sign(p: &EvolvingPatch, normals: &[Vec3]) -> f64 {
    let core: Vec<Vec3> = p.members[..p.n_core]
        .iter()
        .map(|&m| normals[m as usize])
        .collect();
    sign_against(p, &core)
}

/// Like [`orientation_sign`] with the reference normals of the core points in core order.
pub fn sign_against(p: &EvolvingPatch, core_normals: &[Vec3]) -> f64 {
    let (u, v): (Vec<f64>, Vec<f64>) = p.uv[..p.n_core].iter().map(|q| (q[0], q[1])).unzip();
    let d = match p.surface.derivatives(&u, &v, 1) {
        Ok(d) => d,
        Err(_) => return 1.0,
    };
    let mut agree = 0.0;
    for (r, reference) in core_normals.iter().enumerate().take(p.n_core) {
        let row = &d[r * 9..(r + 1) * 9];
        let n = cross(&[row[3], row[4], row[5]], &[row[6], row[7], row[8]]);
        if reference[0].is_finite() {
            agree += dot(&n, reference).signum();
        }
    }
    if agree < 0.0 {
        -1.0
    } else {
        1.0
    }
}

impl super::state::Evolver {
    /// Build the patches of `points` and prepare an evolution with `options`.
    pub fn new(points: Vec<Vec3>, options: super::state::EvolveOptions) -> LbResult<Self> {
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
        let statics = crate::patch::estimate(&points, &o.patch)?;
        let normals: Vec<Vec3> = statics.geometry.iter().map(|g| g.normal).collect();
        let (patches, core_of) = build_patches(&points, &normals, &o.patch)?;
        let spacing = super::density::mean_spacing(&points);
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
            stats: Default::default(),
            fields: Vec::new(),
            defer_density: false,
        };
        ev.reindex();
        Ok(ev)
    }
}
