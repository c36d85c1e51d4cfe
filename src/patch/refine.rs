//! Greville-based deviation and knot insertion (paper section 3.4): the control point `P_ij` is
//! compared with `S(u_i^G, v_j^G)` (Definition "Greville-based deviation approximation"); while the
//! largest deviation exceeds the tolerance a knot is inserted at its Greville abscissae in both
//! directions (eq. refined_control_point, Boehm), and a data point `S(u^G, v^G)` is added at the
//! new Greville abscissae (the paper's remark), for the evolution step that reuses the net.
//!
//! For the height surface of a patch only the `z'` components can deviate: `x'(u, v)` and
//! `y'(u, v)` are affine, which Greville control points reproduce exactly. Knot insertion leaves
//! the surface unchanged (Lemma "knot insertion"), so static geometry is unaffected by it.

use crate::bspline::{
    greville_abscissae, insert_knot_surface, KnotVector, SurfaceDirection, TensorSurface,
};

#[derive(Debug, Clone)]
pub struct Refinement {
    pub surface: TensorSurface,
    pub insertions: usize,
    /// Greville deviation after refinement (length units of the height).
    pub deviation: f64,
    /// Data points `(u, v, z)` added at the Greville abscissae of the new control points.
    pub new_points: Vec<[f64; 3]>,
}

const W: usize = crate::bspline::MAX_DEGREE + 1;

/// Span and non-zero basis values at every Greville abscissa of a knot vector.
pub struct GrevilleRows {
    knots: Vec<f64>,
    rows: Vec<(usize, [f64; W])>,
}

impl GrevilleRows {
    pub fn new(kv: &KnotVector) -> GrevilleRows {
        let rows = greville_abscissae(kv)
            .into_iter()
            .map(|g| {
                let span = kv.find_span(g);
                let mut b = [0.0; W];
                crate::bspline::basis_values_at(kv, span, g, &mut b);
                (span, b)
            })
            .collect();
        GrevilleRows {
            knots: kv.knots().to_vec(),
            rows,
        }
    }

    fn of(&self, kv: &KnotVector) -> bool {
        self.knots == kv.knots()
    }
}

/// `max_ij |z(u_i^G, v_j^G) - c_ij|` and its argmax `(i, j)` (basis rows at the abscissae are
/// computed once per direction).
pub fn greville_deviation(s: &TensorSurface) -> (f64, usize, usize) {
    let (ru, rv) = (GrevilleRows::new(&s.tu), GrevilleRows::new(&s.tv));
    deviation_with(s, &ru.rows, &rv.rows)
}

fn deviation_with(
    s: &TensorSurface,
    ru: &[(usize, [f64; W])],
    rv: &[(usize, [f64; W])],
) -> (f64, usize, usize) {
    let (p, q) = (s.tu.degree(), s.tv.degree());
    let nv = s.tv.n_coef();
    let mut best = (0.0, 0, 0);
    for (i, (su, bu)) in ru.iter().enumerate() {
        for (j, (sv, bv)) in rv.iter().enumerate() {
            let mut z = 0.0;
            for a in 0..=p {
                for b in 0..=q {
                    z += bu[a] * bv[b] * s.c[(su - p + a) * nv + (sv - q + b)];
                }
            }
            let d = (z - s.c[i * nv + j]).abs();
            if d > best.0 {
                best = (d, i, j);
            }
        }
    }
    best
}

/// [`deviation_with`] for one Bézier element of `P = p + 1` coefficients per direction, the same
/// rows in u and v (every span is `p`).
fn deviation_bezier<const P: usize>(c: &[f64], rows: &[(usize, [f64; W])]) -> (f64, usize, usize) {
    let c = &c[..P * P];
    let mut best = (0.0, 0, 0);
    for (i, (_, bu)) in rows[..P].iter().enumerate() {
        for (j, (_, bv)) in rows[..P].iter().enumerate() {
            let mut z = 0.0;
            for a in 0..P {
                for b in 0..P {
                    z += bu[a] * bv[b] * c[a * P + b];
                }
            }
            let d = (z - c[i * P + j]).abs();
            if d > best.0 {
                best = (d, i, j);
            }
        }
    }
    best
}

/// Greville abscissae `(u_i^G, v_j^G)` of control point `(i, j)`.
pub fn greville_pair(s: &TensorSurface, i: usize, j: usize) -> (f64, f64) {
    (greville_abscissae(&s.tu)[i], greville_abscissae(&s.tv)[j])
}

/// The insertion that refines around control point `(i, j)`: a knot at its Greville abscissae in
/// each direction where that is interior and below full multiplicity; `None` when neither is.
pub fn insertion_at_greville(s: &TensorSurface, i: usize, j: usize) -> Option<SurfaceDirection> {
    let (u, v) = greville_pair(s, i, j);
    let inside = |x: f64| x > 1e-9 && x < 1.0 - 1e-9;
    let ok_u = inside(u) && s.tu.multiplicity(u) < s.tu.degree();
    let ok_v = inside(v) && s.tv.multiplicity(v) < s.tv.degree();
    match (ok_u, ok_v) {
        (true, true) => Some(SurfaceDirection::Both(u, v)),
        (true, false) => Some(SurfaceDirection::U(u)),
        (false, true) => Some(SurfaceDirection::V(v)),
        (false, false) => None,
    }
}

/// The number of insertions [`refine`] makes, without its work that does not change the count:
/// no copy of the surface before the first insertion, no data points, and no deviation after the
/// last insertion allowed (the loop ends there whatever it is). The first deviation takes the
/// one-element fast path where it applies (the usual case); `rows` are the Greville rows of the
/// patches' shared knot vector (same u and v). On a noisy cloud, where most fine patches take
/// both insertions, `refine` itself cost a seventh of the fine pass.
pub fn insertions(
    surface: &TensorSurface,
    tol: f64,
    max_insertions: usize,
    rows: &GrevilleRows,
) -> usize {
    if max_insertions == 0 {
        return 0;
    }
    let first = if rows.of(&surface.tu) && rows.of(&surface.tv) {
        let (p, n) = (surface.tu.degree(), surface.tu.n_coef());
        match (n == p + 1).then_some(p) {
            // One Bézier element: fixed sizes, the same operations.
            Some(1) => deviation_bezier::<2>(&surface.c, &rows.rows),
            Some(2) => deviation_bezier::<3>(&surface.c, &rows.rows),
            Some(3) => deviation_bezier::<4>(&surface.c, &rows.rows),
            Some(4) => deviation_bezier::<5>(&surface.c, &rows.rows),
            Some(5) => deviation_bezier::<6>(&surface.c, &rows.rows),
            _ => deviation_with(surface, &rows.rows, &rows.rows),
        }
    } else {
        greville_deviation(surface)
    };
    let (mut dev, mut i, mut j) = first;
    let mut refined: Option<TensorSurface> = None;
    let mut count = 0;
    while dev > tol && count < max_insertions {
        let Some(next) = insert_at(refined.as_ref().unwrap_or(surface), i, j) else {
            break;
        };
        count += 1;
        if count == max_insertions {
            break;
        }
        (dev, i, j) = greville_deviation(&next);
        refined = Some(next);
    }
    count
}

/// `s` refined around control point `(i, j)` ([`insertion_at_greville`]); `None` where no knot
/// can go there or the insertion fails.
fn insert_at(s: &TensorSurface, i: usize, j: usize) -> Option<TensorSurface> {
    insert_knot_surface(s, insertion_at_greville(s, i, j)?).ok()
}

/// Insert knots while the Greville deviation exceeds `tol` (at most `max_insertions` times).
pub fn refine(surface: &TensorSurface, tol: f64, max_insertions: usize) -> Refinement {
    let mut s = surface.clone();
    let mut new_points = Vec::new();
    let mut insertions = 0;
    let (mut dev, mut i, mut j) = greville_deviation(&s);
    while dev > tol && insertions < max_insertions {
        let (u, v) = greville_pair(&s, i, j);
        s = match insert_at(&s, i, j) {
            Some(r) => r,
            None => break,
        };
        insertions += 1;
        // New data point at the Greville abscissae of the control point created at (u, v).
        let (gu, gv) = (greville_abscissae(&s.tu), greville_abscissae(&s.tv));
        let near = |g: &[f64], x: f64| {
            g.iter()
                .copied()
                .min_by(|a, b| (a - x).abs().total_cmp(&(b - x).abs()))
                .unwrap_or(x)
        };
        let (nu_, nv_) = (near(&gu, u), near(&gv, v));
        if let Ok(z) = s.evaluate(&[nu_], &[nv_], 0, 0) {
            new_points.push([nu_, nv_, z[0]]);
        }
        (dev, i, j) = greville_deviation(&s);
    }
    Refinement {
        surface: s,
        insertions,
        deviation: dev,
        new_points,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bezier_deviation_is_the_general_one() {
        for p in 1..=5usize {
            let kv = KnotVector::open_uniform(p + 1, p, 0.0, 1.0).unwrap();
            let c: Vec<f64> = (0..(p + 1) * (p + 1))
                .map(|i| ((i * 7) % 5) as f64 * 0.2 - 0.3)
                .collect();
            let s = TensorSurface::new(kv.clone(), kv.clone(), c, 1).unwrap();
            let rows = GrevilleRows::new(&kv);
            let (d, _, _) = greville_deviation(&s);
            if p >= 2 {
                // (Bilinear: the Greville points are the corners, no deviation.) At the deviation
                // no insertion is needed, just below it one.
                assert!(d > 0.0);
                assert_eq!(insertions(&s, d, 1, &rows), 0);
                assert_eq!(refine(&s, d, 1).insertions, 0);
                assert_eq!(insertions(&s, d * (1.0 - 1e-12), 1, &rows), 1, "p={p}");
            }
            let fast = match p {
                1 => deviation_bezier::<2>(&s.c, &rows.rows),
                2 => deviation_bezier::<3>(&s.c, &rows.rows),
                3 => deviation_bezier::<4>(&s.c, &rows.rows),
                4 => deviation_bezier::<5>(&s.c, &rows.rows),
                _ => deviation_bezier::<6>(&s.c, &rows.rows),
            };
            let general = greville_deviation(&s);
            assert_eq!(
                (fast.0.to_bits(), fast.1, fast.2),
                (general.0.to_bits(), general.1, general.2)
            );
        }
    }

    #[test]
    fn refinement_reduces_deviation_and_keeps_the_surface() {
        let kv = KnotVector::open_uniform(5, 4, 0.0, 1.0).unwrap();
        // Control net of z = 4 (u - 1/2)^2 (v + 1): strongly curved Bezier net.
        let g = greville_abscissae(&kv);
        let mut c = Vec::new();
        for &a in &g {
            for &b in &g {
                c.push(if (a - 0.5).abs() < 0.3 && (b - 0.5).abs() < 0.3 {
                    1.0
                } else {
                    0.0
                });
            }
        }
        let s = TensorSurface::new(kv.clone(), kv, c, 1).unwrap();
        let (d0, _, _) = greville_deviation(&s);
        let r = refine(&s, 0.5 * d0, 4);
        assert!(r.insertions >= 1);
        assert!(r.deviation < d0);
        assert_eq!(r.new_points.len(), r.insertions);
        let u: Vec<f64> = (0..30).map(|k| (k as f64 * 0.618).fract()).collect();
        let v: Vec<f64> = (0..30).map(|k| (k as f64 * 0.377).fract()).collect();
        let a = s.derivatives(&u, &v, 2).unwrap();
        let b = r.surface.derivatives(&u, &v, 2).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-10);
        }
    }

    #[test]
    fn the_count_is_refines_for_any_surface_tolerance_and_limit() {
        let mut rnd = crate::geometry::uniform_stream(7);
        for p in 1..=5usize {
            let kv = KnotVector::open_uniform(p + 1, p, 0.0, 1.0).unwrap();
            let rows = GrevilleRows::new(&kv);
            // Also a net of more than one element, whose knots the shared rows do not match.
            let kv2 = KnotVector::open_uniform(p + 3, p, 0.0, 1.0).unwrap();
            for trial in 0..40 {
                let (tu, nc) = if trial % 4 == 3 {
                    (kv2.clone(), p + 3)
                } else {
                    (kv.clone(), p + 1)
                };
                let c: Vec<f64> = (0..nc * nc).map(|_| rnd() - 0.5).collect();
                let s = TensorSurface::new(tu.clone(), tu, c, 1).unwrap();
                let (d0, _, _) = greville_deviation(&s);
                for scale in [0.0, 0.05, 0.3, 0.7, 0.99, 1.0, 2.0] {
                    for max in 0..4 {
                        let tol = d0 * scale;
                        assert_eq!(
                            insertions(&s, tol, max, &rows),
                            refine(&s, tol, max).insertions,
                            "p={p} trial={trial} scale={scale} max={max}"
                        );
                    }
                }
            }
        }
    }
}
