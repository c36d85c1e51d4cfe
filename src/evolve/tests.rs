use super::*;

use crate::geometry::Vec3;
use crate::patch::Options as PatchOptions;

pub use crate::geometry::fibonacci_sphere;

pub fn options(dt: f64, integrator: Integrator) -> EvolveOptions {
    EvolveOptions {
        dt,
        integrator,
        patch: {
            let mut o = PatchOptions {
                coarse: None,
                crease: None,
                ..PatchOptions::default()
            };
            let env = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f64>().ok());
            if let Some(c) = env("CORE") {
                o.core_size = c as usize;
            }
            if let Some(c) = env("OVERLAP") {
                o.overlap = c as usize;
            }
            if let Some(c) = env("SIGMA") {
                o.weights = crate::patch::Weighting::Gaussian { sigma: c };
            }
            if let Some(c) = env("DEG") {
                o.fit.degree = c as usize;
            }
            if let Some(c) = env("NCTRL") {
                o.fit.n_ctrl = c as usize;
            }
            o
        },
        interp_tol: 1e-6,
        deviation_tol: 0.05,
        gs_max_iter: 200,
        solver: if std::env::var("GS").is_ok() {
            Solver::GaussSeidel
        } else {
            Solver::Direct
        },
        density: Some((0.7, 2.0)),
        refit_always: std::env::var("REFIT").is_ok(),
        repatch_below: 1.2,
        stability: std::env::var("STAB")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0.0),
    }
}

pub fn radius_stats(p: &[Vec3]) -> (f64, f64) {
    let n = p.len() as f64;
    let mut c = [0.0; 3];
    for q in p {
        for d in 0..3 {
            c[d] += q[d] / n;
        }
    }
    let r: Vec<f64> = p.iter().map(|q| crate::geometry::distance(q, &c)).collect();
    let mean = r.iter().sum::<f64>() / n;
    let var = r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt() / mean)
}

#[test]
fn the_normals_alone_are_the_geometrys_normals() {
    let mut ev = Evolver::new(
        fibonacci_sphere(1200, 1.0),
        options(1e-3, Integrator::Euler),
    )
    .unwrap();
    let law = Law::MeanCurvature { scale: 1.0 };
    ev.step(&law, None).unwrap();
    let (n, g) = (ev.normals().unwrap(), ev.geometry().unwrap());
    assert_eq!(n.len(), g.len());
    for (a, b) in n.iter().zip(&g) {
        assert_eq!(a, &b.normal);
        assert!((crate::geometry::dot(a, a) - 1.0).abs() < 1e-12);
    }
}
