//! The patch that the surface operators and the evolution share (docs/architecture.md, "The
//! patch type"): a patch's members (core first), their fixed parameters `(u, v)` and fit weights,
//! the world-coordinate surface `S(u, v)` with its 3-D control net, the design and weighted normal
//! matrices of the fit, and the frame and parameter map of construction.
//!
//! Built from a cloud at t = 0 (paper sections 3.1–3.3): kNN cores and overlaps, local frame,
//! Gaussian-weighted height fit, then the height patch turned into a 3-D control net
//! `P_ij = origin + x'(g_i, g_j) e1 + y'(g_i, g_j) e2 + c_ij e3` — exact, since the affine
//! `x'(u, v)`, `y'(u, v)` are reproduced by control points at the Greville abscissae.

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use rayon::prelude::*;

use super::fit::{fit_height, FitMode, FitOptions};
use super::frame::{Frame, ParamMap};
use super::{patching, sheet, Options, Weighting};
use crate::bspline::{greville_abscissae, max_residual_3d, SurfaceDesign, TensorSurface};
use crate::error::{LbError, LbResult};
use crate::geometry::{cross, distance, dot, Vec3};
use crate::linalg::cholesky::ridge_factor;
use crate::linalg::NormalEquations;

/// One patch with its 3-D control net over fixed (Lagrangian) parameters.
#[derive(Debug, Clone)]
pub struct Patch {
    /// Global indices of the patch's points, its core first.
    pub members: Vec<u32>,
    pub n_core: usize,
    /// Fixed (Lagrangian) parameters of the members.
    pub uv: Vec<[f64; 2]>,
    /// Fit weights of the members (Gaussian of the distance to the center at construction).
    pub weights: Vec<f64>,
    /// World-coordinate surface `S(u, v)` (dim 3).
    pub surface: TensorSurface,
    /// Design matrix at `uv` and the (constant) weighted normal matrix `M^T W M`.
    pub design: SurfaceDesign,
    pub normal: NormalEquations,
    /// Cholesky factor of `M^T W M + eps I` (row-major, `L` in the lower triangle; direct
    /// solver), and `eps`.
    pub factor: Option<(Vec<f64>, f64)>,
    /// Interpolation error right after the last solve: the fit's own residual, below which no
    /// refinement can go (least squares does not interpolate).
    pub fit_error: f64,
    /// `+1` when `S_u x S_v` points outward, `-1` otherwise.
    pub sign: f64,
    /// Frame and parameter map of construction: `(u, v)` of any point near the patch.
    pub frame: Frame,
    pub map: ParamMap,
    /// Patch radius at construction (length scale of its tolerances).
    pub radius: f64,
}

/// Ridge of the direct solver, relative to the largest diagonal entry: it keeps control points
/// without data in their support where they are instead of making the system singular.
const RIDGE: f64 = 1e-10;

/// Gaussian weights of `pts` around `center` with width `sigma * rho` (uniform when unweighted).
pub fn weights_around(pts: &[Vec3], center: &Vec3, weighting: Weighting, rho: f64) -> Vec<f64> {
    let mut w = vec![1.0; pts.len()];
    super::gaussian(&mut w, pts, center, weighting, rho);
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

impl Patch {
    /// Build one patch from its member indices (core first) and center point.
    pub fn build(
        points: &[Vec3],
        members: Vec<u32>,
        n_core: usize,
        center: u32,
        opts: &Options,
    ) -> LbResult<Patch> {
        let pts: Vec<Vec3> = members.iter().map(|&i| points[i as usize]).collect();
        let c = points[center as usize];
        let radius = pts.iter().map(|p| distance(p, &c)).fold(0.0, f64::max);
        let degenerate = || {
            LbError::Numerical(format!(
                "degenerate patch around point {center}: its points do not span a surface"
            ))
        };
        let frame = Frame::pca(&pts).ok_or_else(degenerate)?;
        let local: Vec<Vec3> = pts.iter().map(|p| frame.to_local(p)).collect();
        let xy: Vec<[f64; 2]> = local.iter().map(|p| [p[0], p[1]]).collect();
        let z: Vec<f64> = local.iter().map(|p| p[2]).collect();
        let weights = weights_around(&pts, &c, opts.weights, radius);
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
        let mut patch = Patch {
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
        };
        patch.factorize();
        patch.fit_error = patch.interpolation_error(&targets);
        Ok(patch)
    }

    /// `max_m |x_m - S(u_m, v_m)|` over the patch's points (eq. interpolation_error), with the
    /// members' coordinates `targets` row-major.
    pub fn interpolation_error(&self, targets: &[f64]) -> f64 {
        max_residual_3d(&self.design, &self.surface.c, targets)
    }

    /// Factor `M^T W M + eps I` (the matrix is constant while parameters are fixed), with the
    /// same in-place Cholesky as the static fit. Call after any change of members or knots.
    pub fn factorize(&mut self) {
        self.factor = ridge_factor(self.normal.a.clone(), self.normal.n, RIDGE, None);
    }

    /// Recompute the weights (around the core point nearest the core centroid, as in section
    /// 3.1), design and normal matrices and factor for the current members, keeping the net and
    /// the Lagrangian parameters.
    pub fn refresh(&mut self, points: &[Vec3], opts: &Options) -> LbResult<()> {
        let pts: Vec<Vec3> = self.members.iter().map(|&m| points[m as usize]).collect();
        let core = &pts[..self.n_core.max(1)];
        let mut mean = [0.0; 3];
        for q in core {
            for d in 0..3 {
                mean[d] += q[d] / core.len() as f64;
            }
        }
        let dist = |q: &Vec3| crate::geometry::distance2(q, &mean);
        let center = *core
            .iter()
            .min_by(|a, b| dist(a).total_cmp(&dist(b)))
            .unwrap_or(&pts[0]);
        self.weights = weights_around(&pts, &center, opts.weights, self.radius);
        let (u, v): (Vec<f64>, Vec<f64>) = self.uv.iter().map(|q| (q[0], q[1])).unzip();
        self.design = SurfaceDesign::new(&self.surface.tu, &self.surface.tv, &u, &v, 0, 0)?;
        let targets: Vec<f64> = pts.iter().flat_map(|x| x.iter().copied()).collect();
        self.normal = NormalEquations::from_design(&self.design, &self.weights, &targets, 3)?;
        self.factorize();
        self.fit_error = self.interpolation_error(&targets);
        Ok(())
    }

    /// `+1` when the patch normal agrees with the reference normals of its core points on
    /// average.
    pub fn orientation_sign(&self, normals: &[Vec3]) -> f64 {
        let core: Vec<Vec3> = self.members[..self.n_core]
            .iter()
            .map(|&m| normals[m as usize])
            .collect();
        self.sign_against(&core)
    }

    /// Like [`Patch::orientation_sign`] with the reference normals of the core points in core
    /// order (NaN normals do not vote).
    pub fn sign_against(&self, core_normals: &[Vec3]) -> f64 {
        let (u, v): (Vec<f64>, Vec<f64>) =
            self.uv[..self.n_core].iter().map(|q| (q[0], q[1])).unzip();
        let d = match self.surface.derivatives(&u, &v, 1) {
            Ok(d) => d,
            Err(_) => return 1.0,
        };
        let mut agree = 0.0;
        for (r, reference) in core_normals.iter().enumerate().take(self.n_core) {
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
}

impl AsRef<Patch> for Patch {
    fn as_ref(&self) -> &Patch {
        self
    }
}

/// Patches of the whole cloud, oriented so that `sign * S_u x S_v` agrees with `normals`
/// (outward normals of the static estimate; NaN: no orientation). Returns the patches and the
/// core of every point.
pub fn build_patches(
    points: &[Vec3],
    normals: &[Vec3],
    opts: &Options,
) -> LbResult<(Vec<Patch>, Vec<u32>)> {
    let tree: patching::Tree = ImmutableKdTree::new_from_slice(points);
    let mut cores = patching::build(points, &tree, opts.core_size);
    // Oriented normals keep cores and overlaps on one sheet (thin parts); NaN normals (an
    // unoriented cloud's operators) leave the ball patches.
    let one_sheet = sheet::usable(normals);
    if one_sheet {
        sheet::split_cores(points, &tree, normals, &mut cores);
    }
    let patches: Vec<LbResult<Patch>> = (0..cores.len())
        .into_par_iter()
        .with_min_len(8)
        .map(|k| {
            let members = if one_sheet {
                sheet::patch_points(points, &tree, normals, &cores, k, opts.overlap)
            } else {
                patching::patch_points(points, &tree, &cores, k, opts.overlap)
            };
            let mut p = Patch::build(points, members, cores.core(k).len(), cores.center[k], opts)?;
            p.sign = p.orientation_sign(normals);
            Ok(p)
        })
        .collect();
    let patches = patches.into_iter().collect::<LbResult<Vec<_>>>()?;
    Ok((patches, cores.core_of.clone()))
}
