//! Differential geometry of a parametric surface at one point (paper section 2.3): first and second
//! fundamental forms → unit normal (eq. normalvector), mean curvature (eq. mean_curvature),
//! Gaussian and principal curvatures and principal directions.
//!
//! Sign convention (docs/architecture.md, Conventions): curvatures are positive where the surface bends away from the
//! normal, so a sphere with outward normals has `H = (k1 + k2) / 2 = 1/r > 0`. With `L, M, N`
//! taken against `n` as in the paper this is `H = -(EN - 2FM + GL) / (2(EG - F^2))`.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > tol)` is also true for NaN

pub type Vec3 = [f64; 3];

#[inline]
pub fn dot(a: &Vec3, b: &Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub fn cross(a: &Vec3, b: &Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
pub fn norm(a: &Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// Squared distance `|a - b|^2` (the one helper for it: nearest-neighbour searches and weights).
#[inline]
pub fn distance2(a: &Vec3, b: &Vec3) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

#[inline]
pub fn distance(a: &Vec3, b: &Vec3) -> f64 {
    norm(&[a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// Geometry at one surface point. `d1`, `d2` are unit principal directions of `k1 >= k2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointGeometry {
    pub normal: Vec3,
    pub mean: f64,
    pub gaussian: f64,
    pub k1: f64,
    pub k2: f64,
    pub d1: Vec3,
    pub d2: Vec3,
}

impl PointGeometry {
    pub const NAN: PointGeometry = PointGeometry {
        normal: [f64::NAN; 3],
        mean: f64::NAN,
        gaussian: f64::NAN,
        k1: f64::NAN,
        k2: f64::NAN,
        d1: [f64::NAN; 3],
        d2: [f64::NAN; 3],
    };

    /// The same geometry seen with the opposite normal: curvatures change sign, so `k1` and `k2`
    /// (and their directions) swap places to keep `k1 >= k2`.
    pub fn flipped(&self) -> PointGeometry {
        PointGeometry {
            normal: [-self.normal[0], -self.normal[1], -self.normal[2]],
            mean: -self.mean,
            gaussian: self.gaussian,
            k1: -self.k2,
            k2: -self.k1,
            d1: self.d2,
            d2: self.d1,
        }
    }

    /// Rotate the vectors by the 3x3 matrix `r` (columns = images of the local axes).
    pub fn rotated(&self, r: &[[f64; 3]; 3]) -> PointGeometry {
        let rot = |a: &Vec3| -> Vec3 {
            [
                r[0][0] * a[0] + r[0][1] * a[1] + r[0][2] * a[2],
                r[1][0] * a[0] + r[1][1] * a[1] + r[1][2] * a[2],
                r[2][0] * a[0] + r[2][1] * a[1] + r[2][2] * a[2],
            ]
        };
        PointGeometry {
            normal: rot(&self.normal),
            d1: rot(&self.d1),
            d2: rot(&self.d2),
            ..*self
        }
    }
}

/// Normal, fundamental forms and curvatures at one surface point (paper section 2.4).
struct Forms {
    n: Vec3,
    e: f64,
    f: f64,
    g: f64,
    l: f64,
    m: f64,
    nn: f64,
    mean: f64,
    gaussian: f64,
    k1: f64,
    k2: f64,
    disc: f64,
}

fn forms(su: &Vec3, sv: &Vec3, suu: &Vec3, suv: &Vec3, svv: &Vec3) -> Option<Forms> {
    let c = cross(su, sv);
    let len = norm(&c);
    let (e, f, g) = (dot(su, su), dot(su, sv), dot(sv, sv));
    if !(len > 1e-14 * (e + g)) || !len.is_finite() {
        return None;
    }
    let n = [c[0] / len, c[1] / len, c[2] / len];
    // Second fundamental form against n, with the sign flipped (see module doc).
    let (l, m, nn) = (-dot(suu, &n), -dot(suv, &n), -dot(svv, &n));
    let det = e * g - f * f;
    let mean = (e * nn - 2.0 * f * m + g * l) / (2.0 * det);
    let gaussian = (l * nn - m * m) / det;
    let disc = (mean * mean - gaussian).max(0.0).sqrt();
    Some(Forms {
        n,
        e,
        f,
        g,
        l,
        m,
        nn,
        mean,
        gaussian,
        k1: mean + disc,
        k2: mean - disc,
        disc,
    })
}

/// Like [`from_derivatives`] without the principal directions (`d1`, `d2` are NaN): what a
/// velocity law needs at the Greville points of a net, at a fraction of the cost.
pub fn curvatures_from_derivatives(
    su: &Vec3,
    sv: &Vec3,
    suu: &Vec3,
    suv: &Vec3,
    svv: &Vec3,
) -> Option<PointGeometry> {
    let fm = forms(su, sv, suu, suv, svv)?;
    Some(PointGeometry {
        normal: fm.n,
        mean: fm.mean,
        gaussian: fm.gaussian,
        k1: fm.k1,
        k2: fm.k2,
        d1: [f64::NAN; 3],
        d2: [f64::NAN; 3],
    })
}

/// Geometry from `S_u, S_v, S_uu, S_uv, S_vv`; `None` where the tangents are (nearly) parallel.
pub fn from_derivatives(
    su: &Vec3,
    sv: &Vec3,
    suu: &Vec3,
    suv: &Vec3,
    svv: &Vec3,
) -> Option<PointGeometry> {
    let Forms {
        n,
        e,
        f,
        g,
        l,
        m,
        nn,
        mean,
        gaussian,
        k1,
        k2,
        disc,
    } = forms(su, sv, suu, suv, svv)?;
    // Principal directions: (II - k I) (a, b)^T = 0, take the better-conditioned row.
    let dir = |k: f64| -> Vec3 {
        let (a11, a12, a22) = (l - k * e, m - k * f, nn - k * g);
        let (a, b) = if a11.abs() + a12.abs() >= a12.abs() + a22.abs() {
            (-a12, a11)
        } else {
            (-a22, a12)
        };
        let d = [
            a * su[0] + b * sv[0],
            a * su[1] + b * sv[1],
            a * su[2] + b * sv[2],
        ];
        let dl = norm(&d);
        if dl > 0.0 && dl.is_finite() {
            [d[0] / dl, d[1] / dl, d[2] / dl]
        } else {
            [f64::NAN; 3]
        }
    };
    let mut d1 = dir(k1);
    let d2;
    if !d1[0].is_finite() || disc <= 1e-12 * (k1.abs() + k2.abs() + 1e-300) {
        // Umbilic (or degenerate row): any tangent pair is principal; take S_u and n x S_u.
        let ul = norm(su);
        d1 = [su[0] / ul, su[1] / ul, su[2] / ul];
        d2 = cross(&n, &d1);
    } else {
        // Orthogonalise d2 against d1 inside the tangent plane (they are orthogonal exactly).
        d2 = cross(&n, &d1);
    }
    Some(PointGeometry {
        normal: n,
        mean,
        gaussian,
        k1,
        k2,
        d1,
        d2,
    })
}

/// Geometry of a Monge patch `(x, y, z(x, y))` from the height derivatives.
pub fn from_height(zx: f64, zy: f64, zxx: f64, zxy: f64, zyy: f64) -> Option<PointGeometry> {
    from_derivatives(
        &[1.0, 0.0, zx],
        &[0.0, 1.0, zy],
        &[0.0, 0.0, zxx],
        &[0.0, 0.0, zxy],
        &[0.0, 0.0, zyy],
    )
}

/// The tests' pseudo-random state step (Knuth's MMIX linear congruential generator).
#[cfg(test)]
pub fn lcg_next(state: u64) -> u64 {
    state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407)
}

/// Uniform numbers in `[0, 1)` from `state` (each call steps it first), for the Rust tests.
#[cfg(test)]
pub fn uniform_stream(mut state: u64) -> impl FnMut() -> f64 {
    move || {
        state = lcg_next(state);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Relative L2 distance `|a - b| / |b|` (the Rust tests' error measure).
#[cfg(test)]
pub fn relative_l2(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

/// Mean distance of the points to the origin (the radius of a centred sphere, for the tests).
#[cfg(test)]
pub fn mean_radius(points: &[Vec3]) -> f64 {
    points.iter().map(norm).sum::<f64>() / points.len() as f64
}

/// `n` points of the Fibonacci lattice on the sphere of radius `r` (the Rust tests' cloud).
#[cfg(test)]
pub fn fibonacci_sphere(n: usize, r: f64) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let s = (1.0 - z * z).sqrt();
            let a = std::f64::consts::PI * (1.0 + 5f64.sqrt()) * i as f64;
            [r * s * a.cos(), r * s * a.sin(), r * z]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_cap_has_positive_mean_curvature_with_outward_normal() {
        // Height of the sphere of radius 2 below its north pole, seen from outside: z = -s/(2r).
        let r = 2.0;
        let g = from_height(0.0, 0.0, -1.0 / r, 0.0, -1.0 / r).unwrap();
        assert!((g.mean - 0.5).abs() < 1e-14);
        assert!((g.gaussian - 0.25).abs() < 1e-14);
        assert_eq!(g.normal, [0.0, 0.0, 1.0]);
        let f = g.flipped();
        assert!((f.mean + 0.5).abs() < 1e-14);
    }

    #[test]
    fn saddle_directions_and_order() {
        // z = -(a x^2 - b y^2)/2 → k1 = a along x, k2 = -b along y.
        let (a, b) = (3.0, 1.0);
        let g = from_height(0.0, 0.0, -a, 0.0, b).unwrap();
        assert!((g.k1 - a).abs() < 1e-14 && (g.k2 + b).abs() < 1e-14);
        assert!((g.d1[0].abs() - 1.0).abs() < 1e-14);
        assert!((g.d2[1].abs() - 1.0).abs() < 1e-14);
        assert!((g.mean - (a - b) / 2.0).abs() < 1e-14);
    }

    #[test]
    fn degenerate_tangents_give_none() {
        assert!(from_derivatives(
            &[1.0, 0.0, 0.0],
            &[2.0, 0.0, 0.0],
            &[0.0; 3],
            &[0.0; 3],
            &[0.0; 3]
        )
        .is_none());
    }
}
