//! The winding-number outward test (issue 18, item 3; docs/architecture.md, Orientation). The
//! generalized winding number of oriented points (Barill et al. 2018),
//! `w(x) = sum_i a_i n_i . (p_i - x) / (4 pi |p_i - x|^3)`, is about 1 inside a closed surface
//! with outward normals, -1 with inward ones, and 0 outside either way; it degrades smoothly
//! where the sampling has holes or folds, where the parity of ray crossings breaks. `a_i` is the
//! area of a point: the disc through its 6th nearest neighbour shared by those 7 points.

use rayon::prelude::*;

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

/// Points per block of [`outwardness_many`]: the block's six coordinate arrays (48 KiB) stay in
/// the L2 cache while every query of a group passes over them.
const BLOCK: usize = 1024;
/// Queries per pass over the blocks (their partial sums per block: `BLOCK / GROUP` times fewer
/// numbers than points).
const GROUP: usize = 64;

/// [`outwardness`] of every `(i, e)` in `samples` (the normal `normals[i]`, depth `e`), by
/// [`winding_many`] at the two test points of each sample: the same sums in the same order, so
/// it differs from [`outwardness`] only in the order of the additions. At 10^6 points the sign
/// check's 20 samples were 40 passes over 56 MB, about 4 % of a static estimate's time
/// (BENCHMARKS.md, "The clean speed row").
pub fn outwardness_many(
    points: &[Vec3],
    normals: &[Vec3],
    area: &[f64],
    samples: &[(usize, f64)],
) -> Vec<f64> {
    // The two test points of every sample and their squared skip radii (`outwardness`).
    let queries: Vec<(Vec3, f64)> = samples
        .iter()
        .flat_map(|&(i, e)| {
            let (p, n) = (points[i], normals[i]);
            let s2 = 0.25 * e * e;
            [
                ([p[0] - e * n[0], p[1] - e * n[1], p[2] - e * n[2]], s2),
                ([p[0] + e * n[0], p[1] + e * n[1], p[2] + e * n[2]], s2),
            ]
        })
        .collect();
    winding_many(points, normals, area, &queries)
        .chunks_exact(2)
        .map(|p| p[0] + p[1])
        .collect()
}

/// [`winding`] at every `(x, skip^2)` of `queries`, in one pass over the cloud per group of
/// queries instead of one per query: the cloud is cut into blocks of [`BLOCK`] points, each
/// block sums the terms of every query in four lanes (point `k` in lane `k % 4`), and the blocks'
/// sums are added in block order. The result therefore depends neither on the number of threads
/// nor on the vector build. The scale-out's outward test sums it tile by tile over the points of
/// one component (docs/architecture.md, Scale-out).
pub fn winding_many(
    points: &[Vec3],
    normals: &[Vec3],
    area: &[f64],
    queries: &[(Vec3, f64)],
) -> Vec<f64> {
    let blocks = points.len().div_ceil(BLOCK);
    let mut w = vec![0.0; queries.len()];
    for (g, group) in queries.chunks(GROUP).enumerate() {
        let partial: Vec<Vec<f64>> = (0..blocks)
            .into_par_iter()
            .map_init(Soa::default, |soa, b| {
                let r = b * BLOCK..((b + 1) * BLOCK).min(points.len());
                soa.load(&points[r.clone()], &normals[r.clone()], &area[r]);
                group
                    .iter()
                    .map(|(x, s2)| {
                        crate::simd::dispatch!(avx2: block_avx2(soa, x, *s2),
                            else block_sum(soa, x, *s2))
                    })
                    .collect()
            })
            .collect();
        for sums in &partial {
            for (q, s) in sums.iter().enumerate() {
                w[g * GROUP + q] += s;
            }
        }
    }
    let four_pi = 4.0 * std::f64::consts::PI;
    w.iter().map(|s| s / four_pi).collect()
}

/// One block of points as coordinate arrays, the normals scaled by the areas.
#[derive(Default)]
struct Soa {
    p: [Vec<f64>; 3],
    an: [Vec<f64>; 3],
}

impl Soa {
    fn load(&mut self, points: &[Vec3], normals: &[Vec3], area: &[f64]) {
        for d in 0..3 {
            self.p[d].clear();
            self.p[d].extend(points.iter().map(|p| p[d]));
            self.an[d].clear();
            self.an[d].extend(normals.iter().zip(area).map(|(n, a)| a * n[d]));
        }
    }
}

/// [`block_sum`] four points at a time in explicit AVX2: the same correctly rounded operations
/// (subtractions, products, sums in the same order, one square root and one division per term)
/// in the same lanes, so the same bits; the compiler left the portable loop's division and
/// square root scalar (about 5 ns a term at 10^6 points).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_avx2(soa: &Soa, x: &Vec3, s2: f64) -> f64 {
    use std::arch::x86_64::*;
    let [px, py, pz] = &soa.p;
    let [ax, ay, az] = &soa.an;
    let n = px.len();
    assert!(py.len() == n && pz.len() == n && ax.len() == n && ay.len() == n && az.len() == n);
    let full = n - n % 4;
    let (x0, x1, x2) = (
        _mm256_set1_pd(x[0]),
        _mm256_set1_pd(x[1]),
        _mm256_set1_pd(x[2]),
    );
    let skip = _mm256_set1_pd(s2);
    let mut acc = _mm256_setzero_pd();
    for k in (0..full).step_by(4) {
        // SAFETY: k + 4 <= full <= n, the length of every array (asserted above).
        let (q0, q1, q2, a0, a1, a2) = unsafe {
            (
                _mm256_sub_pd(_mm256_loadu_pd(px.as_ptr().add(k)), x0),
                _mm256_sub_pd(_mm256_loadu_pd(py.as_ptr().add(k)), x1),
                _mm256_sub_pd(_mm256_loadu_pd(pz.as_ptr().add(k)), x2),
                _mm256_loadu_pd(ax.as_ptr().add(k)),
                _mm256_loadu_pd(ay.as_ptr().add(k)),
                _mm256_loadu_pd(az.as_ptr().add(k)),
            )
        };
        let r2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(q0, q0), _mm256_mul_pd(q1, q1)),
            _mm256_mul_pd(q2, q2),
        );
        let dot = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(a0, q0), _mm256_mul_pd(a1, q1)),
            _mm256_mul_pd(a2, q2),
        );
        let t = _mm256_div_pd(dot, _mm256_mul_pd(r2, _mm256_sqrt_pd(r2)));
        let keep = _mm256_cmp_pd::<_CMP_GT_OQ>(r2, skip);
        acc = _mm256_add_pd(acc, _mm256_and_pd(t, keep));
    }
    let mut lanes = [0.0f64; 4];
    // SAFETY: `lanes` holds four f64.
    unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), acc) };
    for k in full..n {
        lanes[k % 4] += term([px[k], py[k], pz[k]], [ax[k], ay[k], az[k]], x, s2);
    }
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3])
}

/// One point's term of `w(x)` (times 4 pi), zero within the skip radius.
#[inline(always)]
fn term(p: [f64; 3], a: [f64; 3], x: &Vec3, s2: f64) -> f64 {
    let q = [p[0] - x[0], p[1] - x[1], p[2] - x[2]];
    let r2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
    let t = (a[0] * q[0] + a[1] * q[1] + a[2] * q[2]) / (r2 * r2.sqrt());
    if r2 > s2 {
        t
    } else {
        0.0
    }
}

/// The block's terms of `w(x)` (times 4 pi), summed in four lanes (the same operations in every
/// build: no fused multiply-adds, no reassociation).
#[inline(always)]
fn block_sum(soa: &Soa, x: &Vec3, s2: f64) -> f64 {
    let [px, py, pz] = &soa.p;
    let [ax, ay, az] = &soa.an;
    let n = px.len();
    let full = n - n % 4;
    let mut acc = [0.0f64; 4];
    // Four-element slices (the bounds checked once per step), so that the AVX2 build is 4-wide.
    let (px4, py4, pz4) = (&px[..full], &py[..full], &pz[..full]);
    let (ax4, ay4, az4) = (&ax[..full], &ay[..full], &az[..full]);
    for k in (0..full).step_by(4) {
        let (px4, py4, pz4) = (&px4[k..k + 4], &py4[k..k + 4], &pz4[k..k + 4]);
        let (ax4, ay4, az4) = (&ax4[k..k + 4], &ay4[k..k + 4], &az4[k..k + 4]);
        for l in 0..4 {
            acc[l] += term([px4[l], py4[l], pz4[l]], [ax4[l], ay4[l], az4[l]], x, s2);
        }
    }
    for k in full..n {
        acc[k % 4] += term([px[k], py[k], pz[k]], [ax[k], ay[k], az[k]], x, s2);
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fibonacci_sphere;

    #[test]
    fn the_batched_outwardness_is_the_outwardness_and_one_build_bit_for_bit() {
        let n = 5003; // not a multiple of the block or the lanes
        let pts = fibonacci_sphere(n, 1.0);
        let area = vec![4.0 * std::f64::consts::PI / n as f64; n];
        let h = (4.0 * std::f64::consts::PI / n as f64).sqrt();
        let samples: Vec<(usize, f64)> = (0..n).step_by(37).map(|i| (i, 2.0 * h)).collect();
        let many = outwardness_many(&pts, &pts, &area, &samples);
        for (&(i, e), m) in samples.iter().zip(&many) {
            let one = outwardness(&pts, &pts, &area, i, &pts[i], e);
            assert!((one - m).abs() < 1e-12, "point {i}: {one} vs {m}");
        }
        // The portable build gives the same bits as the AVX2 build.
        let mut soa = Soa::default();
        soa.load(&pts[..1001], &pts[..1001], &area[..1001]);
        let x = [0.1, -0.2, 0.3];
        let portable = block_sum(&soa, &x, 1e-4);
        #[cfg(target_arch = "x86_64")]
        if crate::simd::cpu_has_avx2_fma() {
            // SAFETY: the CPU has AVX2 (checked above).
            let fast = unsafe { block_avx2(&soa, &x, 1e-4) };
            assert_eq!(portable.to_bits(), fast.to_bits());
            // At a point of the block, whose term and its neighbours' the skip radius drops.
            let (at, s2) = (pts[5], 4.0 * h * h);
            // SAFETY: as above.
            let fast = unsafe { block_avx2(&soa, &at, s2) };
            assert_eq!(block_sum(&soa, &at, s2).to_bits(), fast.to_bits());
        }
        assert!(portable.is_finite());
        // At free query points too, with each query's own skip radius.
        let queries = [
            ([0.1, -0.2, 0.3], 0.0),
            ([1.0, 0.0, h], h * h),
            ([0.0, 3.0, 0.0], 0.0),
        ];
        let w = winding_many(&pts, &pts, &area, &queries);
        for ((x, s2), w) in queries.iter().zip(&w) {
            let one = winding(&pts, &pts, &area, x, s2.sqrt());
            assert!((one - w).abs() < 1e-12, "{x:?}: {one} vs {w}");
        }
        assert!((w[0] - 1.0).abs() < 1e-3 && w[2].abs() < 1e-3);
    }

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
