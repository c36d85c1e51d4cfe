//! Knot insertion (Boehm): the refined control net spans the same curve/surface (paper, Lemma
//! "knot insertion for tensor-product surfaces" and eq. refined_control_point).

use super::curve::Curve;
use super::knots::KnotVector;
use super::surface::TensorSurface;
use crate::error::{LbError, LbResult};

/// Which parametric direction(s) of a surface receive the new knot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SurfaceDirection {
    U(f64),
    V(f64),
    Both(f64, f64),
}

/// Insert `x` once into `t` for coefficients `c` stored `(n, width)`; returns the new knot vector
/// and `(n + 1, width)` coefficients: `Q_j = a_j P_j + (1 - a_j) P_{j-1}` with
/// `a_j = (x - t_j) / (t_{j+k} - t_j)` on the `k` affected indices.
fn insert_once(
    t: &KnotVector,
    c: &[f64],
    width: usize,
    x: f64,
    name: &str,
) -> LbResult<(KnotVector, Vec<f64>)> {
    let (a, b) = t.domain();
    if !x.is_finite() || x <= a || x >= b {
        return Err(LbError::invalid(
            name,
            format!("a new knot must lie strictly inside the base interval ({a}, {b}), got {x}"),
        ));
    }
    let k = t.degree();
    let limit = k.max(1);
    let mult = t.multiplicity(x);
    if mult + 1 > limit {
        return Err(LbError::invalid(
            name,
            format!(
                "inserting {x} would raise its multiplicity to {} > k = {limit} (the spline would \
                 lose continuity)",
                mult + 1
            ),
        ));
    }
    let knots = t.knots();
    let n = t.n_coef();
    let s = t.find_span(x);
    let mut out = vec![0.0; (n + 1) * width];
    for j in 0..=n {
        let row = &mut out[j * width..(j + 1) * width];
        if j + k <= s {
            row.copy_from_slice(&c[j * width..(j + 1) * width]);
        } else if j > s {
            row.copy_from_slice(&c[(j - 1) * width..j * width]);
        } else {
            let alpha = (x - knots[j]) / (knots[j + k] - knots[j]);
            for d in 0..width {
                row[d] = alpha * c[j * width + d] + (1.0 - alpha) * c[(j - 1) * width + d];
            }
        }
    }
    Ok((t.with_inserted(x), out))
}

/// Insert `x` into a curve `times` times.
pub fn insert_knot_curve(curve: &Curve, x: f64, times: usize) -> LbResult<Curve> {
    let mut t = curve.t.clone();
    let mut c = curve.c.clone();
    for _ in 0..times {
        let (t2, c2) = insert_once(&t, &c, curve.dim, x, "x")?;
        t = t2;
        c = c2;
    }
    Ok(Curve {
        t,
        c,
        dim: curve.dim,
    })
}

/// Insert a knot along u (each column of the net is a curve in u), along v (each row), or both.
pub fn insert_knot_surface(
    surface: &TensorSurface,
    direction: SurfaceDirection,
) -> LbResult<TensorSurface> {
    let (u, v) = match direction {
        SurfaceDirection::U(u) => (Some(u), None),
        SurfaceDirection::V(v) => (None, Some(v)),
        SurfaceDirection::Both(u, v) => (Some(u), Some(v)),
    };
    let mut s = surface.clone();
    if let Some(u) = u {
        // Row-major (n_u, n_v, dim): along u the "coefficients" are whole rows of width n_v * dim.
        let width = s.tv.n_coef() * s.dim;
        let (tu, c) = insert_once(&s.tu, &s.c, width, u, "u")?;
        s.tu = tu;
        s.c = c;
    }
    if let Some(v) = v {
        let (n_u, n_v, dim) = (s.tu.n_coef(), s.tv.n_coef(), s.dim);
        let mut c = Vec::with_capacity(n_u * (n_v + 1) * dim);
        let mut tv = s.tv.clone();
        for i in 0..n_u {
            let (t_new, row) =
                insert_once(&s.tv, &s.c[i * n_v * dim..(i + 1) * n_v * dim], dim, v, "v")?;
            tv = t_new;
            c.extend_from_slice(&row);
        }
        s.tv = tv;
        s.c = c;
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curve_insertion_preserves_shape() {
        let t = KnotVector::open_uniform(7, 3, 0.0, 1.0).unwrap();
        let c: Vec<f64> = (0..14)
            .map(|i| ((i * 37) % 11) as f64 * 0.3 - 1.0)
            .collect();
        let curve = Curve::new(t, c, 2).unwrap();
        let refined = insert_knot_curve(&curve, 0.37, 2).unwrap();
        assert_eq!(refined.t.n_coef(), 9);
        let x: Vec<f64> = (0..=100).map(|i| i as f64 / 100.0).collect();
        let a = curve.evaluate(&x, 0).unwrap();
        let b = refined.evaluate(&x, 0).unwrap();
        for (p, q) in a.iter().zip(b.iter()) {
            assert!((p - q).abs() < 1e-12);
        }
        assert!(insert_knot_curve(&refined, 0.37, 2).is_err());
        assert!(insert_knot_curve(&curve, 0.0, 1).is_err());
    }

    #[test]
    fn surface_insertion_preserves_shape() {
        let tu = KnotVector::open_uniform(5, 3, 0.0, 1.0).unwrap();
        let tv = KnotVector::open_uniform(6, 2, 0.0, 1.0).unwrap();
        let c: Vec<f64> = (0..90).map(|i| ((i * 53) % 17) as f64 * 0.1).collect();
        let s = TensorSurface::new(tu, tv, c, 3).unwrap();
        let r = insert_knot_surface(&s, SurfaceDirection::Both(0.61, 0.23)).unwrap();
        assert_eq!(r.shape(), (6, 7));
        let u: Vec<f64> = (0..50).map(|i| (i as f64 * 0.618).fract()).collect();
        let v: Vec<f64> = (0..50).map(|i| (i as f64 * 0.414).fract()).collect();
        let a = s.derivatives(&u, &v, 2).unwrap();
        let b = r.derivatives(&u, &v, 2).unwrap();
        for (p, q) in a.iter().zip(b.iter()) {
            assert!((p - q).abs() < 1e-11);
        }
    }
}
