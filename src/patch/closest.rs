//! The closest point of a patch's surface to a point in space, and its parameters (density
//! control moves and inserts points onto the patches with it, paper section 3.6).

use super::net::Patch;
use crate::geometry::{dot, Vec3};

/// The point of patch `p`'s surface nearest `x` and its parameters, by Gauss–Newton on `(u, v)`
/// from `uv` (clamped to the parameter domain). The result is `S(u, v)`, on the surface whatever
/// the iteration count; the iterations stop once the update is below 1e-10 of the parameter
/// domain, where the tangential distance to the true foot point is far below the fit accuracy
/// (figures: BENCHMARKS.md, "Rust core comments").
///
/// A step is taken only where it brings the surface point nearer `x`, else halved (up to
/// `MAX_HALVINGS` times; none nearer, within `FARTHER`: the current point stands). A full step from a place where the
/// patch bends away (its edge on a density seam) once jumped 0.37 of the domain and put a relaxed
/// point 0.57 from its target, 0.16 off a unit sphere (BENCHMARKS.md, "Density control: the
/// projection that jumped"). Where every full step brings it nearer (the usual case) the
/// iterates are those of the plain iteration, bit for bit.
pub fn closest_point_uv(p: &Patch, uv: [f64; 2], x: &Vec3) -> (Vec3, [f64; 2]) {
    let surface = &p.surface;
    let (u_domain, v_domain) = (surface.tu.domain(), surface.tv.domain());
    let inside = |q: [f64; 2]| {
        (u_domain.0..=u_domain.1).contains(&q[0]) && (v_domain.0..=v_domain.1).contains(&q[1])
    };
    let mut uv = uv;
    if surface.dim != 3 || !inside(uv) {
        return (*x, uv);
    }
    let gap = |s: &Vec3| {
        let r = [x[0] - s[0], x[1] - s[1], x[2] - s[2]];
        dot(&r, &r)
    };
    let [mut s, mut su, mut sv] = surface.point_and_tangents(uv[0], uv[1]);
    let mut d2 = gap(&s);
    for _ in 0..4 {
        let r = [x[0] - s[0], x[1] - s[1], x[2] - s[2]];
        let (a, b, c) = (dot(&su, &su), dot(&su, &sv), dot(&sv, &sv));
        let (ru, rv) = (dot(&su, &r), dot(&sv, &r));
        let det = a * c - b * b;
        if !(det > 0.0) {
            break;
        }
        let step = [(c * ru - b * rv) / det, (a * rv - b * ru) / det];
        let mut t = 1.0;
        let mut taken = None;
        for _ in 0..=MAX_HALVINGS {
            let next = [
                (t * step[0] + uv[0]).clamp(u_domain.0, u_domain.1),
                (t * step[1] + uv[1]).clamp(v_domain.0, v_domain.1),
            ];
            if (next[0] - uv[0]).abs().max((next[1] - uv[1]).abs()) < 1e-10 {
                return (s, uv);
            }
            let at = surface.point_and_tangents(next[0], next[1]);
            let d2_next = gap(&at[0]);
            if d2_next <= d2 * (1.0 + FARTHER) {
                taken = Some((next, at, d2_next));
                break;
            }
            t *= 0.5;
        }
        let Some((next, at, d2_next)) = taken else {
            break; // no step along the Gauss–Newton direction comes nearer: a local minimum
        };
        uv = next;
        [s, su, sv] = at;
        d2 = d2_next;
    }
    (s, uv)
}

/// Halvings of a Gauss–Newton step that moves away from the target before the iteration stops.
const MAX_HALVINGS: usize = 6;
/// A step counts as coming nearer unless it moves the squared distance up by more than this
/// fraction: near the foot point a converging step can read a rounding error farther.
const FARTHER: f64 = 1e-6;
