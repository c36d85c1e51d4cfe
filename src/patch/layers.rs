//! Two sheets in one patch (docs/architecture.md, One-sheet patches). Where a thin part is
//! thinner than a patch's reach (a plate 1.5 spacings thick, the dino's spines), the patch's
//! nearest points lie on both faces; the height fit runs between them, and its residuals are the
//! half thickness, which the adaptive scale then reads as noise and the orientation as a noise
//! depth that hides the other face. Those residuals fall into two layers, which noise does not
//! do: a 1-D two-means split (Otsu) of a Gaussian sample separates its halves by 2.7 pooled
//! standard deviations, of a uniform one by 3.5, while two faces separate by their distance over
//! the noise. A patch whose split exceeds `SEPARATION` (and a quarter of the spacing) is refitted
//! once per layer, each from the nearest points of its own face, found by a quadratic through
//! the layer's members, and each core point takes the fit of its own layer. Sign-free: it needs
//! no normals, so it serves the static estimate before any orientation exists.

use nalgebra::{Matrix6, Vector6};

use super::frame::Frame;
use super::knn::KnnTree;
use crate::geometry::Vec3;

/// Separation of the two layers (their means' distance over the pooled standard deviation)
/// above which a patch's residuals are two sheets.
pub const SEPARATION: f64 = 6.0;
/// Smallest distance of the layers' means, in point spacings.
pub const GAP: f64 = 0.25;
/// Smallest share of the members in either layer.
pub const MIN_SHARE: f64 = 0.2;
/// Candidates for a layer's members: this many times the patch's size of nearest points.
pub const REACH: usize = 3;

/// A split of residuals into two layers at `threshold`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Split {
    pub threshold: f64,
    /// Distance of the layers' means.
    pub gap: f64,
}

/// The two-means split of `res` if it shows two layers (see the module notes).
pub fn split(res: &[f64], spacing: f64) -> Option<Split> {
    let n = res.len();
    let min = ((MIN_SHARE * n as f64).ceil() as usize).max(2);
    if n < 2 * min || !(spacing > 0.0) {
        return None;
    }
    let mut s: Vec<f64> = res.to_vec();
    s.sort_by(f64::total_cmp);
    let (mut sum, mut sq) = (vec![0.0; n + 1], vec![0.0; n + 1]);
    for (i, &r) in s.iter().enumerate() {
        sum[i + 1] = sum[i] + r;
        sq[i + 1] = sq[i] + r * r;
    }
    let within = |a: usize, b: usize| {
        let m = (b - a) as f64;
        (sq[b] - sq[a]) - (sum[b] - sum[a]).powi(2) / m
    };
    let (best, ss) = (min..=n - min)
        .map(|k| (k, within(0, k) + within(k, n)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let lo = sum[best] / best as f64;
    let hi = (sum[n] - sum[best]) / (n - best) as f64;
    let gap = hi - lo;
    let pooled = (ss.max(0.0) / n as f64).sqrt();
    (gap > GAP * spacing && gap > SEPARATION * pooled).then_some(Split {
        threshold: 0.5 * (s[best - 1] + s[best]),
        gap,
    })
}

/// A quadratic height `z = c0 + c1 x + c2 y + c3 x^2 + c4 x y + c5 y^2` in a frame.
#[derive(Debug, Clone, Copy)]
pub struct Quadric([f64; 6]);

impl Quadric {
    /// Least squares through the points `xy`, `z` (`None` when they do not determine it).
    pub fn fit(xy: &[[f64; 2]], z: &[f64]) -> Option<Quadric> {
        let scale = xy
            .iter()
            .map(|p| p[0].abs().max(p[1].abs()))
            .fold(0.0, f64::max);
        if xy.len() < 6 || !(scale > 0.0) {
            return None;
        }
        let mut a = Matrix6::<f64>::zeros();
        let mut b = Vector6::<f64>::zeros();
        for (p, &h) in xy.iter().zip(z) {
            let r = Self::row([p[0] / scale, p[1] / scale]);
            a += r * r.transpose();
            b += r * h;
        }
        let c = a.cholesky()?.solve(&b);
        let s2 = scale * scale;
        Some(Quadric([
            c[0],
            c[1] / scale,
            c[2] / scale,
            c[3] / s2,
            c[4] / s2,
            c[5] / s2,
        ]))
    }

    fn row(p: [f64; 2]) -> Vector6<f64> {
        Vector6::new(1.0, p[0], p[1], p[0] * p[0], p[0] * p[1], p[1] * p[1])
    }

    pub fn at(&self, p: [f64; 2]) -> f64 {
        let c = &self.0;
        c[0] + c[1] * p[0]
            + c[2] * p[1]
            + c[3] * p[0] * p[0]
            + c[4] * p[0] * p[1]
            + c[5] * p[1] * p[1]
    }
}

/// The members of each layer of a two-sheet patch: for the members `idx` (local coordinates
/// `xy`, `z` in `frame`, first-fit residuals `res`) split at `sp`, each layer's `size` nearest
/// points to `center` among `REACH * size` candidates, a candidate belonging to the layer whose
/// quadratic it lies nearer (within half the gap). `[below, above]` the threshold; `None` where a
/// layer cannot be fitted.
#[allow(clippy::too_many_arguments)]
pub fn members(
    points: &[Vec3],
    tree: &KnnTree,
    frame: &Frame,
    center: &Vec3,
    xy: &[[f64; 2]],
    z: &[f64],
    res: &[f64],
    sp: Split,
    size: usize,
) -> Option<[Vec<u32>; 2]> {
    let side = |above: bool| -> Option<Quadric> {
        let (sxy, sz): (Vec<[f64; 2]>, Vec<f64>) = xy
            .iter()
            .zip(z)
            .zip(res)
            .filter(|(_, &r)| (r > sp.threshold) == above)
            .map(|((p, &h), _)| (*p, h))
            .unzip();
        Quadric::fit(&sxy, &sz)
    };
    let (below, above) = (side(false)?, side(true)?);
    let cand = tree.nearest(center, (REACH * size).min(points.len()));
    let mut out = [Vec::with_capacity(size), Vec::with_capacity(size)];
    for &i in &cand {
        let l = frame.to_local(&points[i as usize]);
        let (p, h) = ([l[0], l[1]], l[2]);
        let (db, da) = ((h - below.at(p)).abs(), (h - above.at(p)).abs());
        let (layer, d) = if db <= da { (0, db) } else { (1, da) };
        if d < 0.5 * sp.gap && out[layer].len() < size {
            out[layer].push(i);
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gaussian(n: usize, seed: u64) -> Vec<f64> {
        // Box–Muller on a splitmix64 stream: no dependency for a test sample.
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let (u, v) = (next().max(1e-300), next());
                (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
            })
            .collect()
    }

    #[test]
    fn noise_is_one_layer_and_two_faces_are_two() {
        for seed in 0..20 {
            let noise: Vec<f64> = gaussian(40, seed).iter().map(|g| 0.3 * g).collect();
            assert_eq!(split(&noise, 1.0), None, "seed {seed}");
            let uniform: Vec<f64> = (0..40).map(|i| i as f64 / 40.0).collect();
            assert_eq!(split(&uniform, 1.0), None);
        }
        // Two faces 1.5 spacings apart with noise of 2 % of the spacing.
        let faces: Vec<f64> = gaussian(40, 3)
            .iter()
            .enumerate()
            .map(|(i, g)| if i % 2 == 0 { 0.75 } else { -0.75 } + 0.02 * g)
            .collect();
        let s = split(&faces, 1.0).expect("two layers");
        assert!(
            s.threshold.abs() < 0.5 && (s.gap - 1.5).abs() < 0.05,
            "{s:?}"
        );
        // The same faces a tenth of a spacing apart are below the smallest gap.
        let close: Vec<f64> = faces.iter().map(|r| r / 15.0).collect();
        assert_eq!(split(&close, 1.0), None);
    }

    #[test]
    fn the_quadric_reproduces_a_quadratic() {
        let xy: Vec<[f64; 2]> = (0..30)
            .map(|i| [(i % 6) as f64 * 0.1 - 0.2, (i / 6) as f64 * 0.1 - 0.2])
            .collect();
        let f = |p: [f64; 2]| {
            0.5 - p[0] + 2.0 * p[1] + 0.3 * p[0] * p[0] - p[0] * p[1] + 4.0 * p[1] * p[1]
        };
        let z: Vec<f64> = xy.iter().map(|&p| f(p)).collect();
        let q = Quadric::fit(&xy, &z).unwrap();
        for p in [[0.05, -0.3], [0.7, 0.2]] {
            assert!((q.at(p) - f(p)).abs() < 1e-10);
        }
    }
}
