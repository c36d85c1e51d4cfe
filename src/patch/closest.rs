//! The closest point of a patch's surface to a point in space, and its parameters (density
//! control moves and inserts points onto the patches with it, paper section 3.6).

use super::net::Patch;
use crate::geometry::{dot, Vec3};

/// The point of patch `p`'s surface nearest `x` and its parameters, by Gauss–Newton on `(u, v)`
/// from `uv` (clamped to the parameter domain). The result is `S(u, v)`, on the surface whatever
/// the iteration count; the iterations stop once the update is below 1e-10 of the parameter
/// domain, where the tangential distance to the true foot point is far below the fit accuracy
/// (figures: BENCHMARKS.md, "Rust core comments").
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
    for _ in 0..4 {
        let [s, su, sv] = surface.point_and_tangents(uv[0], uv[1]);
        let r = [x[0] - s[0], x[1] - s[1], x[2] - s[2]];
        let (a, b, c) = (dot(&su, &su), dot(&su, &sv), dot(&sv, &sv));
        let (ru, rv) = (dot(&su, &r), dot(&sv, &r));
        let det = a * c - b * b;
        if !(det > 0.0) {
            break;
        }
        let next = [
            ((c * ru - b * rv) / det + uv[0]).clamp(u_domain.0, u_domain.1),
            ((a * rv - b * ru) / det + uv[1]).clamp(v_domain.0, v_domain.1),
        ];
        if (next[0] - uv[0]).abs().max((next[1] - uv[1]).abs()) < 1e-10 {
            return (s, uv);
        }
        uv = next;
    }
    (surface.point_and_tangents(uv[0], uv[1])[0], uv)
}
