//! The ray-parity outward test (issue 18, item 3; docs/architecture.md, Orientation). A line
//! through a point of a closed surface crosses the surface an odd number of times besides at the
//! point itself, and the side of the point whose ray crosses it an even number of times is the
//! outside (Mullen et al. 2010 sign unsigned distances the same way). The surface is the points'
//! tangent discs: disc `j` is centred at point `j`, lies in the plane of its (unoriented) normal
//! and has radius `radius[j]`. A ray pair `(d, -d)` whose crossings do not add up to an odd number
//! leaked through a hole or met an open boundary, and casts no vote, so open surfaces give none.

use crate::geometry::{cross, dot, norm, Vec3};

/// Tangent discs in a uniform grid of cells, each disc listed in every cell its bounding cube meets.
pub struct Discs<'a> {
    centres: &'a [Vec3],
    normals: &'a [Vec3],
    radius: Vec<f64>,
    origin: Vec3,
    cell: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl<'a> Discs<'a> {
    /// `radius` is capped at 4x its median, so that one stray disc does not fill the grid; the cell
    /// is twice the median radius, enlarged until there are at most 8 cells per disc.
    pub fn new(centres: &'a [Vec3], normals: &'a [Vec3], radius: &[f64]) -> Discs<'a> {
        let n = centres.len();
        let mut sorted: Vec<f64> = radius.iter().copied().filter(|r| r.is_finite()).collect();
        sorted.sort_by(f64::total_cmp);
        let median = sorted
            .get(sorted.len() / 2)
            .copied()
            .unwrap_or(1.0)
            .max(1e-300);
        let radius: Vec<f64> = radius
            .iter()
            .map(|&r| {
                if r.is_finite() {
                    r.min(4.0 * median)
                } else {
                    0.0
                }
            })
            .collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in centres {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let pad = 4.0 * median;
        let origin = [lo[0] - pad, lo[1] - pad, lo[2] - pad];
        let mut cell = 2.0 * median;
        let dims = loop {
            let dims =
                [0, 1, 2].map(|d| (((hi[d] + pad - origin[d]) / cell).ceil() as usize).max(1));
            if (dims[0] as f64) * (dims[1] as f64) * (dims[2] as f64) <= 8.0 * n.max(1) as f64 {
                break dims;
            }
            cell *= 1.5;
        };
        let index = |p: f64, d: usize| {
            (((p - origin[d]) / cell).floor().max(0.0) as usize).min(dims[d] - 1)
        };
        let cells_of = |j: usize| {
            let (p, r) = (&centres[j], radius[j]);
            let a = [0, 1, 2].map(|d| index(p[d] - r, d));
            let b = [0, 1, 2].map(|d| index(p[d] + r, d));
            (a, b)
        };
        let flat = |x: usize, y: usize, z: usize| (z * dims[1] + y) * dims[0] + x;
        let mut start = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
        for j in 0..n {
            let (a, b) = cells_of(j);
            for z in a[2]..=b[2] {
                for y in a[1]..=b[1] {
                    for x in a[0]..=b[0] {
                        start[flat(x, y, z) + 1] += 1;
                    }
                }
            }
        }
        for c in 0..start.len() - 1 {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; *start.last().unwrap() as usize];
        for j in 0..n {
            let (a, b) = cells_of(j);
            for z in a[2]..=b[2] {
                for y in a[1]..=b[1] {
                    for x in a[0]..=b[0] {
                        let c = flat(x, y, z);
                        items[fill[c] as usize] = j as u32;
                        fill[c] += 1;
                    }
                }
            }
        }
        Discs {
            centres,
            normals,
            radius,
            origin,
            cell,
            dims,
            start,
            items,
        }
    }

    /// The parameters `t > t_min` at which the ray `p + t d` (`d` a unit vector) meets a disc, with
    /// the disc's index, sorted, into `hits` (cleared). Cells are visited in the ray's order
    /// (Amanatides & Woo 1987) until it leaves the grid.
    pub fn hits(&self, p: &Vec3, d: &Vec3, t_min: f64, hits: &mut Vec<(f64, u32)>) {
        hits.clear();
        let mut c = [0usize; 3];
        let (mut t_next, mut t_step, mut step) =
            ([f64::INFINITY; 3], [f64::INFINITY; 3], [0i64; 3]);
        for k in 0..3 {
            let x = (p[k] - self.origin[k]) / self.cell;
            if !(x >= 0.0 && x < self.dims[k] as f64) {
                return; // (not reached: every point lies inside the padded grid)
            }
            c[k] = x.floor() as usize;
            if d[k] > 0.0 {
                step[k] = 1;
                t_step[k] = self.cell / d[k];
                t_next[k] = ((c[k] + 1) as f64 - x) * self.cell / d[k];
            } else if d[k] < 0.0 {
                step[k] = -1;
                t_step[k] = -self.cell / d[k];
                t_next[k] = (x - c[k] as f64) * self.cell / -d[k];
            }
        }
        loop {
            let flat = (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0];
            for &j in &self.items[self.start[flat] as usize..self.start[flat + 1] as usize] {
                let (q, m) = (&self.centres[j as usize], &self.normals[j as usize]);
                let den = dot(d, m);
                if den.abs() < 1e-9 {
                    continue;
                }
                let t = ((q[0] - p[0]) * m[0] + (q[1] - p[1]) * m[1] + (q[2] - p[2]) * m[2]) / den;
                if !(t > t_min) {
                    continue;
                }
                let x = [
                    p[0] + t * d[0] - q[0],
                    p[1] + t * d[1] - q[1],
                    p[2] + t * d[2] - q[2],
                ];
                let r = self.radius[j as usize];
                if dot(&x, &x) < r * r {
                    hits.push((t, j));
                }
            }
            let k = if t_next[0] <= t_next[1] && t_next[0] <= t_next[2] {
                0
            } else if t_next[1] <= t_next[2] {
                1
            } else {
                2
            };
            if !t_next[k].is_finite() {
                break;
            }
            let next = c[k] as i64 + step[k];
            if next < 0 || next >= self.dims[k] as i64 {
                break;
            }
            c[k] = next as usize;
            t_next[k] += t_step[k];
        }
        hits.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    }
}

/// The number of surface crossings among sorted `hits`: hits closer along the ray than the gap of
/// either disc (`gap[j]`) are one crossing (neighbouring discs of one sheet meet the ray at nearly
/// the same `t`, since their planes approximate the same surface).
pub fn crossings(hits: &[(f64, u32)], gap: &[f64]) -> usize {
    let mut count = 0;
    for (k, &(t, j)) in hits.iter().enumerate() {
        if k == 0 {
            count = 1;
            continue;
        }
        let (t0, j0) = hits[k - 1];
        if t - t0 > gap[j as usize].max(gap[j0 as usize]) {
            count += 1;
        }
    }
    count
}

/// Rays cast per point: along the normal and tilted by 25 degrees towards four directions around
/// it, so that one ray grazing another sheet or slipping through a hole does not decide alone.
pub const RAYS: usize = 5;
const TILT: f64 = 0.436_332_312_998_582_4; // 25 degrees

/// Votes of the ray pairs through point `i` with normal `n`: (outward, inward) counts for `n`.
pub fn votes(
    discs: &Discs<'_>,
    i: usize,
    n: &Vec3,
    t_min: f64,
    gap: &[f64],
    hits: &mut Vec<(f64, u32)>,
) -> (u32, u32) {
    votes_from(discs, &discs.centres[i], n, t_min, gap, hits)
}

/// [`votes`] of the ray pairs through any point `p` inside the discs' grid (a point of a tile
/// among the discs of the whole cloud: `RayDiscs` of `reorient.rs`).
pub fn votes_from(
    discs: &Discs<'_>,
    p: &Vec3,
    n: &Vec3,
    t_min: f64,
    gap: &[f64],
    hits: &mut Vec<(f64, u32)>,
) -> (u32, u32) {
    let p = *p;
    let helper = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let a = cross(n, &helper);
    let la = norm(&a);
    let a = [a[0] / la, a[1] / la, a[2] / la];
    let b = cross(n, &a);
    let (mut out, mut inward) = (0, 0);
    for r in 0..RAYS {
        let d = if r == 0 {
            *n
        } else {
            let phi = std::f64::consts::FRAC_PI_2 * (r - 1) as f64;
            let (s, c) = (TILT.sin(), TILT.cos());
            let (sp, cp) = phi.sin_cos();
            [0, 1, 2].map(|k| c * n[k] + s * (cp * a[k] + sp * b[k]))
        };
        discs.hits(&p, &d, t_min, hits);
        let plus = crossings(hits, gap);
        let minus_d = [-d[0], -d[1], -d[2]];
        discs.hits(&p, &minus_d, t_min, hits);
        let minus = crossings(hits, gap);
        if (plus + minus) % 2 == 1 {
            if plus % 2 == 0 {
                out += 1;
            } else {
                inward += 1;
            }
        }
    }
    (out, inward)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fibonacci_sphere;

    #[test]
    fn a_sphere_votes_outward_for_outward_normals_and_an_open_cap_casts_no_vote() {
        let pts = fibonacci_sphere(2000, 1.0);
        let spacing = (4.0 * std::f64::consts::PI / 2000.0).sqrt();
        let radius = vec![1.2 * spacing; pts.len()];
        let gap = vec![0.5 * spacing; pts.len()];
        let discs = Discs::new(&pts, &pts, &radius);
        let mut hits = Vec::new();
        for i in (0..pts.len()).step_by(97) {
            let (o, w) = votes(&discs, i, &pts[i], 0.5 * spacing, &gap, &mut hits);
            assert_eq!((o, w), (RAYS as u32, 0), "point {i}");
            let inward = [-pts[i][0], -pts[i][1], -pts[i][2]];
            let (o, w) = votes(&discs, i, &inward, 0.5 * spacing, &gap, &mut hits);
            assert_eq!((o, w), (0, RAYS as u32), "point {i}");
        }
        // The northern cap alone (an open surface): the rays of a point near its pole cross
        // nothing on either side, an even total, so no vote.
        let cap: Vec<Vec3> = pts.iter().copied().filter(|p| p[2] > 0.3).collect();
        let radius = vec![1.2 * spacing; cap.len()];
        let discs = Discs::new(&cap, &cap, &radius);
        let top = (0..cap.len())
            .max_by(|&a, &b| cap[a][2].total_cmp(&cap[b][2]))
            .unwrap();
        assert_eq!(
            votes(&discs, top, &cap[top], 0.5 * spacing, &gap, &mut hits),
            (0, 0)
        );
    }
}
