//! The per-point flags of a finished estimate that a user filters on (docs/architecture.md,
//! Quality): curvature outliers and a confidence in `[0, 1]`. Computed once the Python layer has
//! settled every point's geometry (`geometry._flagged`), in one parallel pass: numpy's version
//! built a dozen temporaries of `N` values, ~50 ms on 10^6 points with their pages fresh.

use rayon::prelude::*;

/// A principal curvature beyond this many inverse spacings is an outlier: no smooth sheet
/// sampled at that spacing bends so fast (a coarse mesh's kinks, a cube's corner).
pub const OUTLIER_KH: f64 = 0.5;
/// The confidence falls as `exp(-NOISE_FALLOFF (noise / spacing)^2)` ...
pub const NOISE_FALLOFF: f64 = 2.0;
/// ... and is divided by `1 + log10(kappa) - CONDITION_DIGITS` where the fit's condition number
/// `kappa` has more digits than this.
pub const CONDITION_DIGITS: f64 = 6.0;
/// `10^CONDITION_DIGITS`.
const CONDITION_LIMIT: f64 = 1e6;

/// The inputs of [`flags`], per point.
pub struct Inputs<'a> {
    /// Principal curvatures, two per point.
    pub k12: &'a [f64],
    pub spacing: &'a [f64],
    pub noise: &'a [f64],
    pub condition: &'a [f64],
    pub ok: &'a [bool],
    pub crease: &'a [bool],
    pub one_sided: &'a [bool],
    /// Points whose normal is their PCA plane's (always outliers), if any.
    pub wild: Option<&'a [bool]>,
}

/// `(outlier, confidence)` per point. A point is an outlier where a principal curvature is not
/// finite or exceeds [`OUTLIER_KH`] inverse spacings, where it is `wild`, or where its fit
/// straddles a crease without a one-sided stand-in. Its confidence is
/// `exp(-2 r^2) / (1 + max(0, log10 max(kappa, 1) - 6))` with `r` the noise in spacings, and 0
/// where the fit failed, the point is an outlier or the value is not finite (a NaN anywhere).
pub fn flags(x: &Inputs<'_>) -> (Vec<bool>, Vec<f64>) {
    let n = x.spacing.len();
    (0..n)
        .into_par_iter()
        .with_min_len(4096)
        .map(|i| {
            let (a, b) = (x.k12[2 * i].abs(), x.k12[2 * i + 1].abs());
            // (NaN in either makes the point an outlier, as numpy's maximum propagates it.)
            let kmax = if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.max(b)
            };
            let h = x.spacing[i];
            let outlier = !kmax.is_finite()
                || kmax * h > OUTLIER_KH
                || x.wild.is_some_and(|w| w[i])
                || (x.crease[i] && !x.one_sided[i]);
            let rel = x.noise[i] / h;
            let c = x.condition[i];
            // (log10 is monotone and log10(10^6) = 6 exactly: no penalty up to 10^6, and the
            // logarithm, which cost as much as the rest of the pass, only above.)
            let penalty = if c.is_nan() {
                f64::NAN
            } else if c <= CONDITION_LIMIT {
                0.0
            } else {
                (c.log10() - CONDITION_DIGITS).max(0.0)
            };
            let conf = (-NOISE_FALLOFF * rel * rel).exp() / (1.0 + penalty);
            let conf = if x.ok[i] && !outlier && conf.is_finite() {
                conf.clamp(0.0, 1.0)
            } else {
                0.0
            };
            (outlier, conf)
        })
        .unzip()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_follow_their_definition() {
        let nan = f64::NAN;
        let k12 = [0.1, -0.2, 3.0, 0.0, nan, 0.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1];
        let spacing = [0.1, 0.2, 0.1, 0.1, 0.0, 0.1];
        let noise = [0.01, 0.0, 0.0, nan, 0.01, 0.02];
        let condition = [1.0, 10.0, 1.0, 1.0, 1.0, 1e8];
        let ok = [true; 6];
        let crease = [false, false, false, false, false, false];
        let one_sided = [false; 6];
        let (out, conf) = flags(&Inputs {
            k12: &k12,
            spacing: &spacing,
            noise: &noise,
            condition: &condition,
            ok: &ok,
            crease: &crease,
            one_sided: &one_sided,
            wild: None,
        });
        assert_eq!(out, [false, true, true, false, false, false]);
        let r0 = 0.01f64 / 0.1;
        assert_eq!(conf[0], (-2.0 * r0 * r0).exp());
        assert_eq!(&conf[1..4], &[0.0, 0.0, 0.0]); // outliers, and a NaN noise
        assert_eq!(conf[4], 0.0); // noise over a zero spacing: exp(-inf)
        let r5 = 0.02f64 / 0.1;
        assert_eq!(conf[5], (-2.0 * r5 * r5).exp() / 3.0); // 8 digits: 1 + 2
        let wild = [true, false, false, false, false, false];
        let crease = [false, false, false, false, false, true];
        let (out, conf) = flags(&Inputs {
            k12: &k12,
            spacing: &spacing,
            noise: &noise,
            condition: &[nan; 6],
            ok: &ok,
            crease: &crease,
            one_sided: &one_sided,
            wild: Some(&wild),
        });
        assert_eq!(out, [true, true, true, false, false, true]);
        assert!(conf.iter().all(|&c| c == 0.0)); // a NaN condition number leaves no confidence
    }

    #[test]
    fn the_condition_limit_is_where_the_penalty_starts() {
        assert_eq!(CONDITION_LIMIT.log10(), CONDITION_DIGITS);
        let above = f64::from_bits(CONDITION_LIMIT.to_bits() + 1);
        assert!(above.log10() >= CONDITION_DIGITS);
    }
}
