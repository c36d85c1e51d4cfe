//! Conditioning-aware fit of a patch (paper section 3.3). With the paper's parameterisation
//! `(u, v)` is affine in the frame's `(x', y')` and the B-spline reproduces affine maps exactly, so
//! fitting `S = (x'(u,v), y'(u,v), z'(u,v))` is equivalent to fitting the height `z'(u, v)` alone
//! (three times cheaper). Modes:
//! - least squares (default): weighted `min sum_r w_r (z(u_r,v_r) - z_r)^2`, normal equations by
//!   Cholesky, SVD when they are singular;
//! - square: interpolation `M(omega) P = X` (eq. interp_system) on `n_ctrl^2` points, `omega`
//!   chosen by a sweep minimising `kappa_2(M(omega))` (Proposition "best rotation"), falling back to
//!   least squares on the whole patch when `sigma_min(M(omega*))` is below a tolerance;
//! - auto: square where its best `kappa_2` is at most `kappa_max`, least squares elsewhere.
//!
//! The sweep runs only where `kappa` at `omega = 0` exceeds `sweep_above`. With `p = q` and the
//! same symmetric open uniform knots in u and v, a quarter turn maps `(u, v)` to `(1 - v, u)` after
//! the min–max normalisation, i.e. permutes the columns of `M`, so `kappa(omega + pi/2) =
//! kappa(omega)` and `omega in [0, pi/2)` suffices (checked in the tests).

use nalgebra::{DMatrix, DVector};

use super::bezier;
use super::frame::ParamMap;
use super::lsq::{weighted_lsq, Rows};
use crate::bspline::{KnotVector, SurfaceDesign, TensorSurface};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitMode {
    LeastSquares,
    Square,
    Auto,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    pub degree: usize,
    /// Control points per direction.
    pub n_ctrl: usize,
    pub mode: FitMode,
    /// Sweep rotations only where `kappa_2` at `omega = 0` exceeds this.
    pub sweep_above: f64,
    /// Number of rotations tried in `[0, pi/2)`.
    pub sweep_steps: usize,
    /// Square systems with `sigma_min` below this fall back to least squares.
    pub sigma_min_tol: f64,
    /// Auto mode: largest `kappa_2` accepted for a square system.
    pub kappa_max: f64,
}

impl FitOptions {
    /// The default of `sweep_above` for a fit mode: least squares never sweeps (a rotation changes
    /// little there), square and auto systems sweep above `kappa_2 = 1e3` (BENCHMARKS.md, "Figures
    /// behind the defaults and docstrings", "estimate_geometry").
    pub fn default_sweep_above(mode: FitMode) -> f64 {
        match mode {
            FitMode::LeastSquares => f64::INFINITY,
            FitMode::Square | FitMode::Auto => 1e3,
        }
    }

    pub fn unknowns(&self) -> usize {
        self.n_ctrl * self.n_ctrl
    }

    pub fn knots(&self) -> KnotVector {
        KnotVector::open_uniform(self.n_ctrl, self.degree, 0.0, 1.0)
            .expect("validated n_ctrl > degree")
    }
}

/// A fitted height patch `z'(u, v)` with its parameter map and quality figures.
#[derive(Debug, Clone)]
pub struct HeightFit {
    pub map: ParamMap,
    /// Scalar (`dim = 1`) tensor surface on `[0, 1]^2`.
    pub surface: TensorSurface,
    /// `kappa_2` of the (weighted) collocation matrix (an estimate for least squares).
    pub kappa: f64,
    /// RMS of the height residual over the patch points (length units).
    pub residual: f64,
    pub least_squares: bool,
    /// A rotation sweep was run.
    pub swept: bool,
}

fn uv_of(map: &ParamMap, xy: &[[f64; 2]]) -> (Vec<f64>, Vec<f64>) {
    xy.iter()
        .map(|p| {
            let q = map.apply(p);
            (q[0], q[1])
        })
        .unzip()
}

/// Minimum-norm least squares by SVD of `W^1/2 B` (rank-deficient patches).
fn svd_least_squares(d: &SurfaceDesign, z: &[f64], w: &[f64]) -> Option<(Vec<f64>, f64)> {
    let nc = d.n_u * d.n_v;
    let dense = d.dense();
    let m = DMatrix::<f64>::from_fn(d.rows(), nc, |r, c| dense[r * nc + c] * w[r].sqrt());
    let b = DVector::<f64>::from_fn(d.rows(), |r, _| z[r] * w[r].sqrt());
    let svd = m.svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    let c = svd.solve(&b, 1e-12 * smax).ok()?;
    Some((
        c.as_slice().to_vec(),
        if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        },
    ))
}

/// Square interpolation: `(coefficients, kappa_2, sigma_min)`, or `None` when singular.
fn square(d: &SurfaceDesign, z: &[f64]) -> (Option<Vec<f64>>, f64, f64) {
    let nc = d.n_u * d.n_v;
    let dense = d.dense();
    let m = DMatrix::<f64>::from_row_slice(d.rows(), nc, &dense);
    let svd = m.svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    let kappa = if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    };
    let c = svd
        .solve(&DVector::from_column_slice(z), 0.0)
        .ok()
        .map(|c| c.as_slice().to_vec())
        .filter(|c| c.iter().all(|v| v.is_finite()));
    (c, kappa, smin)
}

/// `kappa_2` of the square collocation matrix at rotation `omega` (used by the sweep and tests).
pub fn square_kappa(kv: &KnotVector, xy: &[[f64; 2]], omega: f64) -> Option<(ParamMap, f64, f64)> {
    let map = ParamMap::fit(xy, omega)?;
    let (u, v) = uv_of(&map, xy);
    let d = SurfaceDesign::new(kv, kv, &u, &v, 0, 0).ok()?;
    let nc = d.n_u * d.n_v;
    let dense = d.dense();
    let m = DMatrix::<f64>::from_row_slice(d.rows(), nc, &dense);
    let s = m.singular_values();
    let (smax, smin) = (s.max(), s.min());
    Some((
        map,
        if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        },
        smin,
    ))
}

/// RMS height residual over the points whose parameters fall inside `[0, 1]^2` (all of them for
/// least squares; the square system's box may leave overlap points outside).
fn residual(surface: &TensorSurface, map: &ParamMap, xy: &[[f64; 2]], z: &[f64]) -> f64 {
    let (mut u, mut v, mut zz) = (Vec::new(), Vec::new(), Vec::new());
    for (p, &h) in xy.iter().zip(z) {
        let a = map.a;
        let uu = a[0][0] * p[0] + a[0][1] * p[1] + map.b[0];
        let vv = a[1][0] * p[0] + a[1][1] * p[1] + map.b[1];
        if (-1e-12..=1.0 + 1e-12).contains(&uu) && (-1e-12..=1.0 + 1e-12).contains(&vv) {
            u.push(uu.clamp(0.0, 1.0));
            v.push(vv.clamp(0.0, 1.0));
            zz.push(h);
        }
    }
    match surface.evaluate(&u, &v, 0, 0) {
        Ok(s) if !zz.is_empty() => (s
            .iter()
            .zip(&zz)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            / zz.len() as f64)
            .sqrt(),
        _ => f64::NAN,
    }
}

/// Sweep `omega` over `[0, pi/2)` (only if `kappa(0) > sweep_above`), keeping the least `kappa`.
fn sweep<F: Fn(f64) -> Option<(ParamMap, f64)>>(
    eval: F,
    opts: &FitOptions,
) -> Option<(ParamMap, f64, bool)> {
    let (mut best_map, mut best_k) = eval(0.0)?;
    if !(best_k > opts.sweep_above) || opts.sweep_steps < 2 {
        return Some((best_map, best_k, false));
    }
    for s in 1..opts.sweep_steps {
        let omega = std::f64::consts::FRAC_PI_2 * s as f64 / opts.sweep_steps as f64;
        if let Some((m, k)) = eval(omega) {
            if k < best_k {
                best_map = m;
                best_k = k;
            }
        }
    }
    Some((best_map, best_k, true))
}

/// Fit the height `z` over local points `xy` with weights `w`. `square_set` indexes the
/// `n_ctrl^2` points of the square system (modes square/auto).
pub fn fit_height(
    xy: &[[f64; 2]],
    z: &[f64],
    w: &[f64],
    square_set: Option<&[usize]>,
    opts: &FitOptions,
) -> Option<HeightFit> {
    let kv = opts.knots();
    if opts.mode != FitMode::LeastSquares {
        if let Some(set) = square_set.filter(|s| s.len() == opts.unknowns()) {
            let sxy: Vec<[f64; 2]> = set.iter().map(|&i| xy[i]).collect();
            let sz: Vec<f64> = set.iter().map(|&i| z[i]).collect();
            let best = sweep(
                |omega| square_kappa(&kv, &sxy, omega).map(|(m, k, _)| (m, k)),
                opts,
            );
            if let Some((map, _, swept)) = best {
                let (u, v) = uv_of(&map, &sxy);
                if let Ok(d) = SurfaceDesign::new(&kv, &kv, &u, &v, 0, 0) {
                    let (c, kappa, smin) = square(&d, &sz);
                    let accept = smin >= opts.sigma_min_tol
                        && (opts.mode == FitMode::Square || kappa <= opts.kappa_max);
                    if let (true, Some(c)) = (accept, c) {
                        let surface = TensorSurface::new(kv.clone(), kv.clone(), c, 1).ok()?;
                        let res = residual(&surface, &map, xy, z);
                        return Some(HeightFit {
                            map,
                            surface,
                            kappa,
                            residual: res,
                            least_squares: false,
                            swept,
                        });
                    }
                }
            }
        }
    }
    // Least squares on the whole patch.
    let lsq_at = |omega: f64| -> Option<(ParamMap, (Vec<f64>, f64, f64))> {
        let map = ParamMap::fit(xy, omega)?;
        let bezier = opts.n_ctrl == opts.degree + 1 && bezier::supported(opts.degree);
        if bezier {
            // One Bézier element: the allocation-free kernel (bit-identical to weighted_lsq).
            if let Some(r) = bezier::weighted_lsq_bezier(opts.degree, &map, xy, z, w) {
                return Some((map, r));
            }
        }
        let rows = Rows::new(&kv, xy.iter().map(|p| map.apply(p)));
        if !bezier {
            if let Some(r) = weighted_lsq(&rows, z, w) {
                return Some((map, r));
            }
        }
        // Rank-deficient normal equations: minimum-norm solution by SVD.
        let (u, v) = uv_of(&map, xy);
        let d = SurfaceDesign::new(&kv, &kv, &u, &v, 0, 0).ok()?;
        let (c, k) = svd_least_squares(&d, z, w)?;
        let res = (0..rows.len())
            .map(|r| (rows.apply(r, &c) - z[r]).powi(2))
            .sum::<f64>()
            / rows.len() as f64;
        Some((map, (c, k, res.sqrt())))
    };
    let (map0, (c0, k0, r0)) = lsq_at(0.0)?;
    let (mut map, mut c, mut kappa, mut res, mut swept) = (map0, c0, k0, r0, false);
    if kappa > opts.sweep_above && opts.sweep_steps >= 2 {
        swept = true;
        for s in 1..opts.sweep_steps {
            let omega = std::f64::consts::FRAC_PI_2 * s as f64 / opts.sweep_steps as f64;
            if let Some((m, (cc, k, rr))) = lsq_at(omega) {
                if k < kappa {
                    map = m;
                    c = cc;
                    kappa = k;
                    res = rr;
                }
            }
        }
    }
    let surface = TensorSurface::new(kv.clone(), kv, c, 1).ok()?;
    Some(HeightFit {
        map,
        surface,
        kappa,
        residual: res,
        least_squares: true,
        swept,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(mode: FitMode) -> FitOptions {
        FitOptions {
            degree: 3,
            n_ctrl: 4,
            mode,
            sweep_above: 0.0,
            sweep_steps: 12,
            sigma_min_tol: 1e-10,
            kappa_max: 1e6,
        }
    }

    fn scattered(n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let a = i as f64 * 2.399963;
                let r = ((i as f64 + 0.5) / n as f64).sqrt();
                [r * a.cos(), 0.7 * r * a.sin()]
            })
            .collect()
    }

    #[test]
    fn quarter_turn_leaves_kappa_unchanged() {
        let o = opts(FitMode::Square);
        let kv = o.knots();
        let xy = scattered(16);
        for &w in &[0.1, 0.5, 1.2] {
            let (_, a, _) = square_kappa(&kv, &xy, w).unwrap();
            let (_, b, _) = square_kappa(&kv, &xy, w + std::f64::consts::FRAC_PI_2).unwrap();
            assert!(((a - b) / a).abs() < 1e-8, "{a} vs {b}");
        }
    }

    #[test]
    fn reproduces_polynomials_in_every_mode() {
        // Bicubic reproduces z = x^3 - 2 x y + y^2 exactly, whatever the rotation.
        let xy = scattered(40);
        let z: Vec<f64> = xy
            .iter()
            .map(|p| p[0].powi(3) - 2.0 * p[0] * p[1] + p[1] * p[1])
            .collect();
        let w = vec![1.0; 40];
        let set: Vec<usize> = (0..16).collect();
        for mode in [FitMode::LeastSquares, FitMode::Square, FitMode::Auto] {
            let f = fit_height(&xy, &z, &w, Some(&set), &opts(mode)).unwrap();
            assert!(f.residual < 1e-9, "{mode:?} residual {}", f.residual);
            assert_eq!(f.least_squares, mode == FitMode::LeastSquares);
        }
    }

    #[test]
    fn singular_square_system_falls_back_to_least_squares() {
        // 16 points on 2 lines: the square system is singular.
        let mut xy: Vec<[f64; 2]> = (0..8).map(|i| [i as f64, 0.0]).collect();
        xy.extend((0..8).map(|i| [i as f64, 1.0]));
        xy.extend(
            scattered(30)
                .iter()
                .map(|p| [3.5 + 3.5 * p[0], 0.5 + 0.7 * p[1]]),
        );
        let z: Vec<f64> = xy.iter().map(|p| p[0] * p[1]).collect();
        let w = vec![1.0; xy.len()];
        let set: Vec<usize> = (0..16).collect();
        let f = fit_height(&xy, &z, &w, Some(&set), &opts(FitMode::Square)).unwrap();
        assert!(f.least_squares);
        assert!(f.residual < 1e-9);
    }
}
