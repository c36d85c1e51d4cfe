//! Local frame of a patch (paper section 3.2): PCA of the patch points, rotation
//! `x' = R^T (x - E[x])`, projection onto the `(x', y')` plane and min–max normalisation to
//! `[0, 1]^2`; optionally after a rotation by `omega` in the plane (section 3.3, condition
//! "rotation–normalization conditioning").

use nalgebra::{Matrix3, SymmetricEigen};

use crate::geometry::Vec3;

/// Orthonormal right-handed frame: `axes[c]` is the column `e_{c+1}`; `e3` approximates the normal.
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    pub origin: Vec3,
    pub axes: [Vec3; 3],
}

impl Frame {
    /// PCA of `pts` (eigenvectors of the covariance by decreasing eigenvalue); `None` when the
    /// points do not span a plane (collinear or coincident).
    pub fn pca(pts: &[Vec3]) -> Option<Frame> {
        let inv_n = 1.0 / pts.len() as f64;
        let mut mu = [0.0; 3];
        for p in pts {
            for d in 0..3 {
                mu[d] += p[d];
            }
        }
        mu = mu.map(|m| m * inv_n);
        // Upper triangle of the covariance (one division for the whole sum).
        let mut s = [0.0; 6];
        for p in pts {
            let q = [p[0] - mu[0], p[1] - mu[1], p[2] - mu[2]];
            s[0] += q[0] * q[0];
            s[1] += q[0] * q[1];
            s[2] += q[0] * q[2];
            s[3] += q[1] * q[1];
            s[4] += q[1] * q[2];
            s[5] += q[2] * q[2];
        }
        let s = s.map(|x| x * inv_n);
        let c = Matrix3::new(s[0], s[1], s[2], s[1], s[3], s[4], s[2], s[4], s[5]);
        if !c.iter().all(|x| x.is_finite()) {
            return None;
        }
        let eig = SymmetricEigen::new(c);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let (l0, l1) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
        if !(l0 > 0.0) || !(l1 > 1e-12 * l0) {
            return None;
        }
        let col = |k: usize| -> Vec3 {
            let v = eig.eigenvectors.column(order[k]);
            [v[0], v[1], v[2]]
        };
        let e1 = col(0);
        let e2 = col(1);
        let e3 = crate::geometry::cross(&e1, &e2); // right-handed: R in SO(3)
        Some(Frame {
            origin: mu,
            axes: [e1, e2, e3],
        })
    }

    /// `R^T (x - origin)`.
    #[inline]
    pub fn to_local(&self, x: &Vec3) -> Vec3 {
        let q = [
            x[0] - self.origin[0],
            x[1] - self.origin[1],
            x[2] - self.origin[2],
        ];
        [
            crate::geometry::dot(&self.axes[0], &q),
            crate::geometry::dot(&self.axes[1], &q),
            crate::geometry::dot(&self.axes[2], &q),
        ]
    }

    /// The rotation `R` as rows (so `R * a` maps local vectors to global ones).
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let [a, b, c] = self.axes;
        [[a[0], b[0], c[0]], [a[1], b[1], c[1]], [a[2], b[2], c[2]]]
    }
}

/// The affine parameterisation `(u, v) = A (x', y') + b` given by a rotation by `omega` followed by
/// min–max scaling over a point set; the B-spline reproduces affine maps, so only the height
/// `z'(u, v)` needs fitting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamMap {
    pub a: [[f64; 2]; 2],
    pub b: [f64; 2],
    pub omega: f64,
}

impl ParamMap {
    /// Rotation by `omega`, then min–max over `xy`; `None` when an extent is (numerically) zero.
    pub fn fit(xy: &[[f64; 2]], omega: f64) -> Option<ParamMap> {
        let (s, c) = omega.sin_cos();
        let rot = [[c, -s], [s, c]];
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in xy {
            for d in 0..2 {
                let r = rot[d][0] * p[0] + rot[d][1] * p[1];
                lo[d] = lo[d].min(r);
                hi[d] = hi[d].max(r);
            }
        }
        let mut a = [[0.0; 2]; 2];
        let mut b = [0.0; 2];
        for d in 0..2 {
            let ext = hi[d] - lo[d];
            let scale = hi[d].abs().max(lo[d].abs());
            if !(ext > 1e-12 * scale) || !ext.is_finite() {
                return None;
            }
            a[d] = [rot[d][0] / ext, rot[d][1] / ext];
            b[d] = -lo[d] / ext;
        }
        Some(ParamMap { a, b, omega })
    }

    /// `(u, v)` of a local point, clamped into `[0, 1]` against rounding.
    #[inline]
    pub fn apply(&self, p: &[f64; 2]) -> [f64; 2] {
        let u = self.a[0][0] * p[0] + self.a[0][1] * p[1] + self.b[0];
        let v = self.a[1][0] * p[0] + self.a[1][1] * p[1] + self.b[1];
        [u.clamp(0.0, 1.0), v.clamp(0.0, 1.0)]
    }

    /// Height derivatives in `(x', y')` from those in `(u, v)`: gradient `A^T g`, Hessian `A^T H A`.
    pub fn height_derivatives(&self, zu: f64, zv: f64, zuu: f64, zuv: f64, zvv: f64) -> [f64; 5] {
        let a = &self.a;
        let zx = a[0][0] * zu + a[1][0] * zv;
        let zy = a[0][1] * zu + a[1][1] * zv;
        let h = [[zuu, zuv], [zuv, zvv]];
        let mut out = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                let mut s = 0.0;
                for k in 0..2 {
                    for l in 0..2 {
                        s += a[k][i] * h[k][l] * a[l][j];
                    }
                }
                out[i][j] = s;
            }
        }
        [zx, zy, out[0][0], out[0][1], out[1][1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pca_frame_of_a_tilted_plane() {
        let n = [1.0 / 3f64.sqrt(); 3];
        let t1 = [1.0 / 2f64.sqrt(), -1.0 / 2f64.sqrt(), 0.0];
        let t2 = crate::geometry::cross(&n, &t1);
        let mut pts = Vec::new();
        for i in 0..7 {
            for j in 0..5 {
                let (a, b) = (i as f64 * 0.3, j as f64 * 0.2);
                pts.push([
                    1.0 + a * t1[0] + b * t2[0],
                    2.0 + a * t1[1] + b * t2[1],
                    a * t1[2] + b * t2[2],
                ]);
            }
        }
        let f = Frame::pca(&pts).unwrap();
        assert!((crate::geometry::dot(&f.axes[2], &n).abs() - 1.0).abs() < 1e-12);
        for p in &pts {
            assert!(f.to_local(p)[2].abs() < 1e-12);
        }
        assert!(Frame::pca(&[[0.0; 3], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]).is_none());
    }

    #[test]
    fn param_map_normalises_and_transforms_derivatives() {
        let xy = [[0.0, 0.0], [2.0, 0.0], [0.0, 1.0], [2.0, 1.0], [1.0, 0.5]];
        for &omega in &[0.0, 0.3, 1.1] {
            let m = ParamMap::fit(&xy, omega).unwrap();
            let uv: Vec<_> = xy.iter().map(|p| m.apply(p)).collect();
            for d in 0..2 {
                let lo = uv.iter().map(|p| p[d]).fold(f64::INFINITY, f64::min);
                let hi = uv.iter().map(|p| p[d]).fold(f64::NEG_INFINITY, f64::max);
                assert!(lo.abs() < 1e-14 && (hi - 1.0).abs() < 1e-14);
            }
            // z = x'^2 + 3 y' written in (u, v) and back.
            let inv = {
                let a = m.a;
                let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
                [
                    [a[1][1] / det, -a[0][1] / det],
                    [-a[1][0] / det, a[0][0] / det],
                ]
            };
            // x' = inv (uv - b): z_u = 2 x' dx'/du + 3 dy'/du ...
            let (x, y) = (0.7, 0.2);
            let zu = 2.0 * x * inv[0][0] + 3.0 * inv[1][0];
            let zv = 2.0 * x * inv[0][1] + 3.0 * inv[1][1];
            let zuu = 2.0 * inv[0][0] * inv[0][0];
            let zuv = 2.0 * inv[0][0] * inv[0][1];
            let zvv = 2.0 * inv[0][1] * inv[0][1];
            let d = m.height_derivatives(zu, zv, zuu, zuv, zvv);
            let want = [2.0 * x, 3.0, 2.0, 0.0, 0.0];
            let _ = y;
            for k in 0..5 {
                assert!((d[k] - want[k]).abs() < 1e-12, "{d:?}");
            }
        }
    }
}
