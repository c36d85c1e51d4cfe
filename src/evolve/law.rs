//! Velocity laws. Normal speeds are written `V . n` with `n` outward (docs/architecture.md, Conventions): positive moves
//! outward. Data points take their velocity from their core patch; control points from the same
//! patch at their Greville abscissae (eq. moving_controlpoints), except for spatial fields given in
//! closed form (rigid motions), which are evaluated at the control points themselves: for affine
//! fields that moves the surface exactly as its points.

use crate::error::LbResult;
use crate::geometry::{cross, dot, PointGeometry, Vec3};

/// Geometry of one stage, handed to external (Python) laws: first the data points (in global
/// order), then the Greville points `S(u_i^G, v_j^G)` of every patch (patch by patch, row-major).
#[derive(Debug, Clone, Default)]
pub struct StageGeometry {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub mean: Vec<f64>,
    pub gaussian: Vec<f64>,
    /// Number of data points at the front of the arrays.
    pub n_points: usize,
}

/// Velocities for the entries of a [`StageGeometry`] (same order and length).
#[derive(Debug, Clone)]
pub enum Velocities {
    NormalSpeed(Vec<f64>),
    Vector(Vec<Vec3>),
}

pub type ExternalLaw<'a> = dyn FnMut(f64, &StageGeometry) -> LbResult<Velocities> + Send + 'a;

#[derive(Debug, Clone, PartialEq)]
pub enum Law {
    /// Mean curvature flow `V = -scale (k1 + k2) n`; `scale = 1` gives the sphere's exact
    /// `r(t) = sqrt(r0^2 - 4t)`.
    MeanCurvature { scale: f64 },
    /// Rigid translation with constant velocity.
    Translation(Vec3),
    /// Rigid rotation `V = omega x (x - center)`.
    Rotation { omega: Vec3, center: Vec3 },
    /// Velocities computed by a callback from the stage geometry.
    External,
}

impl Law {
    /// Velocity at a surface point with geometry `g` (for geometric and closed-form laws).
    pub fn velocity(&self, x: &Vec3, g: &PointGeometry) -> Vec3 {
        match self {
            Law::MeanCurvature { scale } => {
                let s = -scale * (g.k1 + g.k2);
                [s * g.normal[0], s * g.normal[1], s * g.normal[2]]
            }
            Law::Translation(v) => *v,
            Law::Rotation { omega, center } => cross(
                omega,
                &[x[0] - center[0], x[1] - center[1], x[2] - center[2]],
            ),
            Law::External => [0.0; 3],
        }
    }

    /// Mean curvature flow straight from `S_u, S_v, S_uu, S_uv, S_vv` (one row of 18 values from
    /// position on): with `c = S_u x S_v`, `|c|^2 = EG - F^2` and
    /// `-(k1 + k2) n = (E S_vv.c - 2F S_uv.c + G S_uu.c) c / |c|^4` (section 2.4 without the
    /// square root, independent of the orientation). `None` for the other laws.
    #[inline]
    pub fn mean_curvature_velocity(&self, row: &[f64]) -> Option<Vec3> {
        let Law::MeanCurvature { scale } = self else {
            return None;
        };
        let t = |k: usize| -> Vec3 { [row[3 * k], row[3 * k + 1], row[3 * k + 2]] };
        let (su, sv, suu, suv, svv) = (t(1), t(2), t(3), t(4), t(5));
        let c = cross(&su, &sv);
        let (e, f, g) = (dot(&su, &su), dot(&su, &sv), dot(&sv, &sv));
        let c2 = dot(&c, &c);
        let s =
            scale * (e * dot(&svv, &c) - 2.0 * f * dot(&suv, &c) + g * dot(&suu, &c)) / (c2 * c2);
        Some([s * c[0], s * c[1], s * c[2]])
    }

    /// [`Law::mean_curvature_velocity`] of every row of `rows` (18 values each) into `out`, four
    /// rows at a time with AVX2 where the CPU has it (the same operations, so the same bits);
    /// `false` (and nothing written) for the other laws.
    pub fn mean_curvature_velocities(&self, rows: &[f64], out: &mut [Vec3]) -> bool {
        let Law::MeanCurvature { scale } = *self else {
            return false;
        };
        assert_eq!(rows.len(), 18 * out.len());
        // Chunks of 4 rows and 4 outputs in the AVX2 build; the rest one row at a time.
        let four = |rows: &[f64], out: &mut [Vec3]| {
            for (r, o) in rows.chunks_exact(72).zip(out.chunks_exact_mut(4)) {
                // SAFETY: called only where the CPU has AVX2 (the dispatch below).
                #[cfg(target_arch = "x86_64")]
                unsafe {
                    mean_curvature4(scale, r, o)
                };
                #[cfg(not(target_arch = "x86_64"))]
                let _ = (r, o);
            }
            out.len() / 4 * 4
        };
        let done = crate::simd::dispatch!(avx2: four(rows, out), else 0);
        for (r, o) in rows[18 * done..].chunks_exact(18).zip(&mut out[done..]) {
            *o = self.mean_curvature_velocity(r).unwrap();
        }
        true
    }

    /// Closed-form spatial fields move control points by the field at the control point.
    pub fn is_spatial(&self) -> bool {
        matches!(self, Law::Translation(_) | Law::Rotation { .. })
    }
}

/// [`Law::mean_curvature_velocity`] of four rows, one per lane, with the scalar formula's
/// operations in its order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn mean_curvature4(scale: f64, rows: &[f64], out: &mut [Vec3]) {
    use std::arch::x86_64::*;
    assert!(rows.len() == 72 && out.len() == 4);
    let at = |k: usize| _mm256_set_pd(rows[54 + k], rows[36 + k], rows[18 + k], rows[k]);
    let v3 = |t: usize| [at(3 * t), at(3 * t + 1), at(3 * t + 2)];
    let (su, sv, suu, suv, svv) = (v3(1), v3(2), v3(3), v3(4), v3(5));
    let (mul, add, sub) = (
        |a, b| _mm256_mul_pd(a, b),
        |a, b| _mm256_add_pd(a, b),
        |a, b| _mm256_sub_pd(a, b),
    );
    let dot = |a: &[__m256d; 3], b: &[__m256d; 3]| {
        add(add(mul(a[0], b[0]), mul(a[1], b[1])), mul(a[2], b[2]))
    };
    let c = [
        sub(mul(su[1], sv[2]), mul(su[2], sv[1])),
        sub(mul(su[2], sv[0]), mul(su[0], sv[2])),
        sub(mul(su[0], sv[1]), mul(su[1], sv[0])),
    ];
    let (e, f, g) = (dot(&su, &su), dot(&su, &sv), dot(&sv, &sv));
    let c2 = dot(&c, &c);
    let numerator = add(
        sub(
            mul(e, dot(&svv, &c)),
            mul(mul(_mm256_set1_pd(2.0), f), dot(&suv, &c)),
        ),
        mul(g, dot(&suu, &c)),
    );
    let s = _mm256_div_pd(mul(_mm256_set1_pd(scale), numerator), mul(c2, c2));
    let mut lanes = [[0.0f64; 4]; 3];
    for (l, &cd) in lanes.iter_mut().zip(&c) {
        _mm256_storeu_pd(l.as_mut_ptr(), mul(s, cd));
    }
    for (k, o) in out.iter_mut().enumerate() {
        *o = [lanes[0][k], lanes[1][k], lanes[2][k]];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::from_derivatives;

    /// The square-root-free mean curvature velocity equals `-(k1 + k2) n` from the full
    /// geometry, whichever way the parameterization is oriented.
    #[test]
    fn mean_curvature_velocity_matches_the_geometry() {
        let law = Law::MeanCurvature { scale: 0.7 };
        for k in 0..50 {
            let f = |i: usize| (((k * 31 + i * 17) * 7919) % 1009) as f64 / 500.0 - 1.0;
            let mut row: Vec<f64> = (0..18).map(f).collect();
            // Tangents well apart: S_u near e_x, S_v near e_y.
            row[3] += 2.0;
            row[7] += 2.0;
            let t = |k: usize| -> Vec3 { [row[3 * k], row[3 * k + 1], row[3 * k + 2]] };
            let g = from_derivatives(&t(1), &t(2), &t(3), &t(4), &t(5)).unwrap();
            for g in [g, g.flipped()] {
                let want = law.velocity(&t(0), &g);
                let got = law.mean_curvature_velocity(&row).unwrap();
                let scale = want.iter().map(|x| x.abs()).fold(1e-300, f64::max);
                for d in 0..3 {
                    assert!(
                        (got[d] - want[d]).abs() <= 1e-12 * scale,
                        "{got:?} vs {want:?}"
                    );
                }
            }
        }
        assert!(Law::Translation([1.0, 0.0, 0.0])
            .mean_curvature_velocity(&[0.0; 18])
            .is_none());
    }

    /// The batched (four rows per vector) velocities are the row-by-row ones, bit for bit.
    #[test]
    fn batched_mean_curvature_velocities_equal_the_rows() {
        let law = Law::MeanCurvature { scale: 0.7 };
        let n = 11;
        let rows: Vec<f64> = (0..18 * n)
            .map(|i| {
                (((i * 7919) % 1009) as f64 / 500.0 - 1.0)
                    + [0.0, 2.0][(i % 18 == 3 || i % 18 == 7) as usize]
            })
            .collect();
        let mut out = vec![[0.0; 3]; n];
        assert!(law.mean_curvature_velocities(&rows, &mut out));
        for (r, o) in rows.chunks_exact(18).zip(&out) {
            assert_eq!(*o, law.mean_curvature_velocity(r).unwrap());
        }
        assert!(!Law::Translation([1.0, 0.0, 0.0]).mean_curvature_velocities(&rows, &mut out));
    }
}
