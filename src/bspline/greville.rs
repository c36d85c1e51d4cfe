//! Greville abscissae `g_i = (t_{i+1} + ... + t_{i+k}) / k` (paper, Definition "Greville-based
//! deviation"): the parameter each control point is associated with.

use super::knots::KnotVector;

/// One abscissa per coefficient; for `k = 0` the span midpoints.
pub fn greville_abscissae(kv: &KnotVector) -> Vec<f64> {
    let t = kv.knots();
    let k = kv.degree();
    (0..kv.n_coef())
        .map(|i| {
            if k == 0 {
                0.5 * (t[i] + t[i + 1])
            } else {
                t[i + 1..=i + k].iter().sum::<f64>() / k as f64
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bspline::basis::basis_values_at;

    #[test]
    fn reproduces_linear_functions() {
        let kv =
            KnotVector::new(vec![0.0, 0.0, 0.0, 0.1, 0.4, 0.4, 0.9, 1.0, 1.0, 1.0], 2).unwrap();
        let g = greville_abscissae(&kv);
        let mut out = [0.0; 3];
        for s in 0..=50 {
            let x = s as f64 / 50.0;
            let span = kv.find_span(x);
            basis_values_at(&kv, span, x, &mut out);
            let y: f64 = (0..3).map(|j| g[span - 2 + j] * out[j]).sum();
            assert!((y - x).abs() < 1e-14);
        }
    }
}
