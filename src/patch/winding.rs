//! The winding-number outward test (issue 18, item 3; docs/architecture.md, Orientation). The
//! generalized winding number of oriented points (Barill et al. 2018),
//! `w(x) = sum_i a_i n_i . (p_i - x) / (4 pi |p_i - x|^3)`, is about 1 inside a closed surface
//! with outward normals, -1 with inward ones, and 0 outside either way; it degrades smoothly
//! where the sampling has holes or folds, where the parity of ray crossings breaks. `a_i` is the
//! area of a point: the disc through its 6th nearest neighbour shared by those 7 points.

use crate::geometry::Vec3;

/// `w(x)` over all points (`normals` oriented, `area` per point), skipping points closer than
/// `skip` (whose terms are singular; `x` is never closer than that to the surface it tests).
pub fn winding(points: &[Vec3], normals: &[Vec3], area: &[f64], x: &Vec3, skip: f64) -> f64 {
    let s2 = skip * skip;
    let mut w = 0.0;
    for ((p, n), a) in points.iter().zip(normals).zip(area) {
        let q = [p[0] - x[0], p[1] - x[1], p[2] - x[2]];
        let r2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
        if r2 > s2 {
            w += a * (n[0] * q[0] + n[1] * q[1] + n[2] * q[2]) / (r2 * r2.sqrt());
        }
    }
    w / (4.0 * std::f64::consts::PI)
}

/// The outwardness of the oriented normals seen at point `i` (normal `n`, depth `e`):
/// `w(p - e n) + w(p + e n)`. One of the two points is inside, where `w` is 1 for outward normals
/// and -1 for inward ones, and the other outside, where `w` is 0 either way: the sum is about 1
/// for outward normals and -1 for inward ones. (The difference would be 1 for both: it measures
/// consistency, not the side.)
pub fn outwardness(
    points: &[Vec3],
    normals: &[Vec3],
    area: &[f64],
    i: usize,
    n: &Vec3,
    e: f64,
) -> f64 {
    let p = points[i];
    let below = [p[0] - e * n[0], p[1] - e * n[1], p[2] - e * n[2]];
    let above = [p[0] + e * n[0], p[1] + e * n[1], p[2] + e * n[2]];
    winding(points, normals, area, &below, 0.5 * e)
        + winding(points, normals, area, &above, 0.5 * e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fibonacci_sphere;

    #[test]
    fn a_sphere_is_inside_one_and_outside_zero_and_the_outwardness_tells_the_side() {
        let n = 3000;
        let pts = fibonacci_sphere(n, 1.0);
        let area = vec![4.0 * std::f64::consts::PI / n as f64; n];
        let h = (4.0 * std::f64::consts::PI / n as f64).sqrt();
        assert!((winding(&pts, &pts, &area, &[0.1, 0.2, -0.1], 0.0) - 1.0).abs() < 1e-3);
        assert!(winding(&pts, &pts, &area, &[2.0, 0.0, 0.5], 0.0).abs() < 1e-3);
        let inward: Vec<Vec3> = pts.iter().map(|p| [-p[0], -p[1], -p[2]]).collect();
        for i in (0..n).step_by(211) {
            let out = outwardness(&pts, &pts, &area, i, &pts[i], 2.0 * h);
            assert!(out > 0.8, "point {i}: {out}");
            let inw = outwardness(&pts, &inward, &area, i, &inward[i], 2.0 * h);
            assert!(inw < -0.8, "point {i}: {inw}");
        }
    }
}
