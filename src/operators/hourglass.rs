//! Hourglass stabilisation of the Laplace–Beltrami rows (issue 19): a penalty on the part of a
//! field that the point's own fit cannot follow.
//!
//! The row limiter ([`super::limiter`]) removes growing modes that live on single bad rows. Some
//! remain that spread over tens to hundreds of ordinary rows (negative-weight ratio ~0.6): the
//! paper's 2964-point ellipsoid had two (+1.49 and +0.23), the bear's vertices four (up to +223),
//! in regions of regular, lattice-like sampling. They are oscillations that the fitted derivative
//! functionals barely see — the hourglass modes of under-integrated finite elements. The cure is
//! the one used there: add `-c_i (f_i - (Pi f)_i)` to row `i`, with `Pi f` the value of the
//! point's weighted fit at the point. For a smooth field `f_i - (Pi f)_i` is the fit's residual,
//! `O(h^{p+1})`, so the high order is kept (the sphere's Y_l errors at 4890 points move by under
//! 10 %, downwards); for an oscillation it is of the oscillation's size, and the penalty moves its
//! eigenvalue to the left by about `c_i`. Constants stay in the kernel (the fit reproduces them).
//! `c_i = HOURGLASS * max(s_i, min(1 / n_i^2, CLOSE_CAP s_i))` with `s_i = max(|L_ii|, 1 / m_i^2)`,
//! `n_i` and `m_i` the nearest and the mean distance to the members: the penalty scales with the
//! row, and is stronger where a neighbour is close (a jittered sphere's near pairs, whose fitted
//! rows are the worst), but at most `CLOSE_CAP` times. Uncapped, the close floor raised the
//! spectral radius of a Gaussian-jittered sphere (2000 points, 25 %) from 1487 to 12430; without
//! it, Delta Y_2 there was 1.14e-3 instead of 4.4e-4; capped at 8 the radius is 736.
//! Figures: BENCHMARKS.md, "Stable operators (issue 19)".

/// Weight of the penalty relative to the row's diagonal. 0.01 already cleaned the ellipsoid, 0.03
/// left the bear one mode (+18), 0.1 and 0.3 cleaned every sampling tried; 0.3 is also the more
/// accurate on jittered spheres (Delta Y_2 at 25 % jitter 4.1e-4 against 5.6e-4 at 0.1), for a
/// spectral radius 2.6 % larger on the ellipsoid.
pub const HOURGLASS: f64 = 0.3;

/// Cap of the close-neighbour floor `1 / nearest^2`, relative to the row's own scale.
pub const CLOSE_CAP: f64 = 8.0;

/// Add the penalty to `row` (global indices, point `me`): `value` is the row of the fit's value at
/// the point over the same members (in `row`'s order); `nearest` and `mean` are the distances
/// from the point to its nearest member and, on average, to all of them.
pub fn stabilize(row: &mut [(usize, f64)], me: usize, value: &[f64], nearest: f64, mean: f64) {
    let diag = row.iter().find(|e| e.0 == me).map_or(0.0, |e| e.1);
    let scale = diag.abs().max(1.0 / (mean * mean));
    let c = HOURGLASS * scale.max((1.0 / (nearest * nearest)).min(CLOSE_CAP * scale));
    for (e, w) in row.iter_mut().zip(value) {
        e.1 += c * w;
        if e.0 == me {
            e.1 -= c;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exact_fit_adds_nothing_and_an_oscillation_is_damped() {
        // Members 0 (the point), 1, 2; a fit that interpolates at the point adds nothing.
        let mut row = vec![(7, -2.0), (8, 1.0), (9, 1.0)];
        stabilize(&mut row, 7, &[1.0, 0.0, 0.0], 0.5, 1.0);
        assert_eq!(row, vec![(7, -2.0), (8, 1.0), (9, 1.0)]);
        // A fit that averages the three: the row gains c (-1, 1/3 + .., ..) with c = 0.3 * 4.
        stabilize(&mut row, 7, &[1.0 / 3.0; 3], 0.5, 1.0);
        let c = HOURGLASS * 4.0;
        assert!((row[0].1 - (-2.0 - c * 2.0 / 3.0)).abs() < 1e-15);
        assert!((row[1].1 - (1.0 + c / 3.0)).abs() < 1e-15);
        let s: f64 = row.iter().map(|e| e.1).sum();
        assert!(s.abs() < 1e-14);
    }
}
