//! Point-by-point refit of the patches that span a large angle of the surface (coarse sampling,
//! issue 7). A height patch of `core_size + overlap` points over its PCA plane (paper 3.2) is
//! biased once it turns through a large angle: on a coarsely sampled thin torus a patch reaches
//! far round the tube on either side of its center, and the default quartic fit misses H badly.
//! Such patches are recognised by their PCA thickness and refitted with core size 1 (paper 3.1
//! with `m_c = 1`): every core point gets its own patch of its `overlap` nearest neighbours, its
//! own PCA frame and a narrower Gaussian centred on it, which cuts that torus' H error several
//! times (figures: BENCHMARKS.md, "Rust core comments"). Narrow fits amplify noise, so a cloud
//! whose fit residuals are larger than the bias of an exact sample explains keeps its wide fits.

use super::fit::{fit_height, FitMode, FitOptions};
use super::frame::Frame;
use super::{bezier, gaussian, knn, lsq, Weighting};
use crate::geometry::{dot, from_height, PointGeometry, Vec3};

/// When and how to refit a patch point by point (the defaults are `estimate_geometry`'s; their
/// calibration: BENCHMARKS.md, "Figures behind the defaults and docstrings", "estimate_geometry",
/// and "Rust core comments").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoarseRefit {
    /// Refit the patches whose [`thickness`] `t` exceeds this.
    pub above: f64,
    /// ... provided the median of their [`bias_ratio`]s is at most this; above it the residuals
    /// are noise rather than the bias of the fits, which narrow fits would amplify.
    pub residual: f64,
    /// Neighbours of each point in its own patch (the point itself is added).
    pub overlap: usize,
    /// Gaussian width relative to the radius of that patch.
    pub sigma: f64,
    /// ... and provided the median of their [`Thick::unexplained`] is at most this: where noise
    /// makes the thickness, the fit leaves about half of it unexplained, however the noise compares
    /// with the bias (0.50–0.52 on the noisy ellipsoids and tori of BENCHMARKS.md, "Real clouds",
    /// at 2·10⁴ and 2·10⁵ points), whereas exact samples from N = 948 up leave at most 0.03. The
    /// bias ratio alone let heavy noise through once the patches are small against it: noise of
    /// `s` lifts `t^6` like `(2 s^2 / rho^2)^3`, faster than the residual, and the point-by-point
    /// refit then took most of the time and the worst |H| errors of the noisy clouds
    /// (BENCHMARKS.md, "Real clouds (issue 18)", "Speed and the noise gate").
    pub unexplained: f64,
}

impl Default for CoarseRefit {
    fn default() -> Self {
        CoarseRefit {
            above: 0.09,
            residual: 75.0,
            overlap: 40,
            sigma: 0.2,
            unexplained: 0.25,
        }
    }
}

/// Dimensionless PCA thickness `sqrt(lambda_3 / (lambda_1 + lambda_2))` of a patch from its local
/// coordinates (origin at the mean, `z` along the least-variance axis). For a uniformly sampled
/// disk of radius `rho` on a surface of principal curvatures `k1, k2`, to leading order
/// `t^2 = rho^2 / 2 ((k1^2 + k2^2) / 16 - k1 k2 / 24)`: `rho k / 4.9` on a sphere, `rho k / 11.3`
/// on a cylinder. Noise of standard deviation `s` adds `2 s^2 / rho^2` to `t^2`.
pub fn thickness(xy: &[[f64; 2]], z: &[f64]) -> f64 {
    let (mut a, mut b) = (0.0, 0.0);
    for (p, h) in xy.iter().zip(z) {
        a += h * h;
        b += p[0] * p[0] + p[1] * p[1];
    }
    if b > 0.0 {
        (a / b).sqrt()
    } else {
        f64::INFINITY
    }
}

/// The noise gate's two measures of a thick patch (thickness `t` above [`CoarseRefit::above`], fit
/// residual `r`, radius `rho`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thick {
    /// `r / (rho t^6)`, see [`bias_ratio`].
    pub bias: f64,
    /// `r / (rho t)`: the part of the patch's height spread that the fit leaves unexplained
    /// (`rho t` is about `sqrt(2)` times the RMS height over the PCA plane).
    pub unexplained: f64,
}

/// The gate's measures ([`Thick`]) of a patch with local coordinates `xy, z`, fit residual
/// `residual` and radius `rho` when its thickness `t` exceeds `c.above` (else `None`). A quartic fit's residual
/// on an exact sample grows like `rho t^6`, so on exact samples the median of this ratio over the
/// thick patches stays moderate, while noise lifts it well above (except where the bias still
/// dominates the noise); the default `residual` is calibrated against these medians (figures:
/// BENCHMARKS.md, "Rust core comments").
pub fn bias_ratio(
    c: &CoarseRefit,
    xy: &[[f64; 2]],
    z: &[f64],
    residual: f64,
    rho: f64,
) -> Option<Thick> {
    let t = thickness(xy, z);
    (t > c.above).then(|| Thick {
        bias: residual / (rho * t.powi(6)),
        unexplained: residual / (rho * t),
    })
}

/// Reusable buffers of [`refit_point`].
#[derive(Default)]
pub struct Buffers {
    best: Vec<(f64, u32)>,
    idx: Vec<u32>,
    pts: Vec<Vec3>,
    xy: Vec<[f64; 2]>,
    z: Vec<f64>,
    w: Vec<f64>,
}

/// Geometry at `points[i]` from its own Gaussian-weighted least-squares patch of `c.overlap + 1`
/// nearest points (all of them in a smaller cloud), with the normal on the side of `side`; `None`
/// where that fit fails.
pub fn refit_point(
    points: &[Vec3],
    tree: &knn::KnnTree,
    i: usize,
    side: &Vec3,
    c: &CoarseRefit,
    fit: &FitOptions,
    b: &mut Buffers,
) -> Option<PointGeometry> {
    let p = points[i];
    tree.nearest_into(&p, c.overlap + 1, &mut b.best, &mut b.idx);
    b.pts.clear();
    b.pts.extend(b.idx.iter().map(|&j| points[j as usize]));
    let rho = b.best.last()?.0.sqrt();
    let frame = Frame::pca(&b.pts)?;
    b.xy.clear();
    b.z.clear();
    for q in &b.pts {
        let l = frame.to_local(q);
        b.xy.push([l[0], l[1]]);
        b.z.push(l[2]);
    }
    b.w.clear();
    b.w.resize(b.pts.len(), 1.0);
    gaussian(
        &mut b.w,
        &b.pts,
        &p,
        Weighting::Gaussian { sigma: c.sigma },
        rho,
    );
    let lsq_opts = FitOptions {
        mode: FitMode::LeastSquares,
        ..*fit
    };
    let f = fit_height(&b.xy, &b.z, &b.w, None, &lsq_opts)?;
    // A neighbourhood across both faces of a thin part (layers.rs) keeps its patch's geometry:
    // refitted from both faces, the point's normal turned by up to 34 degrees on a plate.
    let spacing = b.best.get(1)?.0.sqrt();
    let res: Vec<f64> =
        b.xy.iter()
            .zip(&b.z)
            .map(|(q, &z)| {
                let uv = f.map.apply(q);
                z - lsq::height_at(&f.surface, uv[0], uv[1])[0]
            })
            .collect();
    if super::layers::split(&res, spacing).is_some() {
        return None;
    }
    let l = frame.to_local(&p);
    let uv = f.map.apply(&[l[0], l[1]]);
    let d = if fit.n_ctrl == fit.degree + 1 && bezier::supported(fit.degree) {
        bezier::height_at_bezier(fit.degree, &f.surface.c, uv[0], uv[1])
    } else {
        lsq::height_at(&f.surface, uv[0], uv[1])
    };
    let h = f.map.height_derivatives(d[1], d[2], d[3], d[4], d[5]);
    let g = from_height(h[0], h[1], h[2], h[3], h[4])?.rotated(&frame.matrix());
    if !g.mean.is_finite() {
        return None;
    }
    Some(if dot(&g.normal, side) < 0.0 {
        g.flipped()
    } else {
        g
    })
}
