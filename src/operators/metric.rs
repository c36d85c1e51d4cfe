//! Coefficients of the surface operators on the derivatives of a field in patch parameters.
//!
//! With `S(u, v)` the patch surface, `g_ij = S_i . S_j` (first fundamental form) and the
//! Christoffel symbols `Gamma^k_ij = g^{kl} S_l . S_ij`, a field `f(u, v)` on the patch has
//! - surface gradient `grad f = g^{ij} f_j S_i` (a 3-vector tangent to the patch), and
//! - Laplace–Beltrami `Delta f = (1/sqrt g) d_i (sqrt g g^{ij} d_j f) = g^{ij} (f_ij - Gamma^k_ij f_k)`.
//!
//! Both are linear in `(f_u, f_v, f_uu, f_uv, f_vv)`; this module returns those five coefficients.

use crate::geometry::{cross, dot, norm, Vec3};

/// First and second parameter derivatives of `S` at one point: `[S_u, S_v, S_uu, S_uv, S_vv]`.
pub type Jet = [Vec3; 5];

/// Metric data at one point of a patch.
#[derive(Debug, Clone, Copy)]
pub struct Metric {
    /// Inverse first fundamental form `g^{ij}` as `[g^uu, g^uv, g^vv]`.
    pub inv: [f64; 3],
    /// Area element `sqrt(det g) = |S_u x S_v|`.
    pub sqrt_g: f64,
    jet: Jet,
}

impl Metric {
    /// `None` where the parameterisation is singular (`det g` not positive).
    pub fn new(jet: &Jet) -> Option<Metric> {
        let (su, sv) = (&jet[0], &jet[1]);
        let (e, f, g) = (dot(su, su), dot(su, sv), dot(sv, sv));
        let det = e * g - f * f;
        let sqrt_g = norm(&cross(su, sv));
        if det.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
            || !det.is_finite()
            || sqrt_g.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
        {
            return None;
        }
        Some(Metric {
            inv: [g / det, -f / det, e / det],
            sqrt_g,
            jet: *jet,
        })
    }

    /// Coefficients of `Delta f` on `(f_u, f_v, f_uu, f_uv, f_vv)`.
    pub fn laplacian(&self) -> [f64; 5] {
        let [guu, guv, gvv] = self.inv;
        let s = &self.jet;
        // g^{ij} S_ij, contracted with S_l, raised with g^{kl}: the first-order coefficients are
        // -g^{ij} Gamma^k_ij = -g^{kl} S_l . (g^{ij} S_ij).
        let mut trace = [0.0; 3];
        for d in 0..3 {
            trace[d] = guu * s[2][d] + 2.0 * guv * s[3][d] + gvv * s[4][d];
        }
        let (tu, tv) = (dot(&s[0], &trace), dot(&s[1], &trace));
        [
            -(guu * tu + guv * tv),
            -(guv * tu + gvv * tv),
            guu,
            2.0 * guv,
            gvv,
        ]
    }

    /// World components of `grad f` on `(f_u, f_v)`: `grad f = a f_u + b f_v`, returns `(a, b)`.
    pub fn gradient(&self) -> (Vec3, Vec3) {
        let [guu, guv, gvv] = self.inv;
        let (su, sv) = (&self.jet[0], &self.jet[1]);
        let mut a = [0.0; 3];
        let mut b = [0.0; 3];
        for d in 0..3 {
            a[d] = guu * su[d] + guv * sv[d];
            b[d] = guv * su[d] + gvv * sv[d];
        }
        (a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit sphere in spherical angles `S = (sin u cos v, sin u sin v, cos u)`:
    /// `Delta f = f_uu + cot u f_u + f_vv / sin^2 u`.
    #[test]
    fn sphere_in_angles() {
        let (u, v) = (0.7f64, 1.3f64);
        let (su, cu, sv, cv) = (u.sin(), u.cos(), v.sin(), v.cos());
        let jet: Jet = [
            [cu * cv, cu * sv, -su],
            [-su * sv, su * cv, 0.0],
            [-su * cv, -su * sv, -cu],
            [-cu * sv, cu * cv, 0.0],
            [-su * cv, -su * sv, 0.0],
        ];
        let m = Metric::new(&jet).unwrap();
        let c = m.laplacian();
        let want = [cu / su, 0.0, 1.0, 0.0, 1.0 / (su * su)];
        for k in 0..5 {
            assert!((c[k] - want[k]).abs() < 1e-12, "{c:?}");
        }
        assert!((m.sqrt_g - su).abs() < 1e-12);
        // grad of f = u is the unit polar tangent S_u.
        let (a, _) = m.gradient();
        for d in 0..3 {
            assert!((a[d] - jet[0][d]).abs() < 1e-12);
        }
    }
}
