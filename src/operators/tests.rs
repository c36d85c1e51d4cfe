use super::*;

use crate::evolve::tests::fibonacci_sphere;

fn opts() -> PatchOptions {
    let mut p = PatchOptions {
        core_size: 4,
        overlap: 34,
        ..PatchOptions::default()
    };
    p.weights = Weighting::Gaussian { sigma: 0.3 };
    p
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

#[test]
fn laplacian_of_spherical_harmonics_and_area() {
    let pts = fibonacci_sphere(2000, 1.0);
    let ops = for_cloud(&pts, &opts(), &OperatorOptions::default()).unwrap();
    // Re (x + i y)^2 = x^2 - y^2 has Delta = -6 f on the unit sphere; z has -2 z.
    let f: Vec<f64> = pts.iter().map(|p| p[0] * p[0] - p[1] * p[1]).collect();
    let lf = ops.laplacian.matvec(&f);
    let want: Vec<f64> = f.iter().map(|v| -6.0 * v).collect();
    let e2 = rel(&lf, &want);
    let z: Vec<f64> = pts.iter().map(|p| p[2]).collect();
    let e1 = rel(
        &ops.laplacian.matvec(&z),
        &z.iter().map(|v| -2.0 * v).collect::<Vec<_>>(),
    );
    let area: f64 = ops.area.iter().sum();
    let ea = (area / (4.0 * std::f64::consts::PI) - 1.0).abs();
    eprintln!("l=1 {e1:.3e} l=2 {e2:.3e} area {ea:.3e}");
    assert!(e1 < 1e-2 && e2 < 1e-2, "{e1} {e2}");
    assert!(ea < 1e-4, "area error {ea}");
    // Constants are in the kernel.
    let ones = vec![1.0; pts.len()];
    let l1 = ops.laplacian.matvec(&ones);
    assert!(l1.iter().all(|v| v.abs() < 1e-8));
}

fn evolver(n: usize, dt: f64) -> Evolver {
    let o = crate::evolve::EvolveOptions {
        dt,
        integrator: crate::evolve::Integrator::Euler,
        patch: opts(),
        interp_tol: 1e-6,
        deviation_tol: 0.05,
        gs_max_iter: 200,
        solver: crate::evolve::Solver::Direct,
        density: None,
        refit_always: false,
        repatch_below: 1.2,
        stability: 0.0,
    };
    Evolver::new(fibonacci_sphere(n, 1.0), o).unwrap()
}

#[test]
fn evolver_state_operators_match_the_cloud_operators() {
    let ev = evolver(1200, 1e-3);
    let a = ev.surface_operators(&OperatorOptions::default()).unwrap();
    let b = for_cloud(&ev.points, &opts(), &OperatorOptions::default()).unwrap();
    let f: Vec<f64> = ev.points.iter().map(|p| p[0] * p[1]).collect();
    let (la, lb) = (a.laplacian.matvec(&f), b.laplacian.matvec(&f));
    // Same patches, same fits: identical up to rounding.
    assert!(rel(&la, &lb) < 1e-9, "{}", rel(&la, &lb));
}

#[test]
fn semi_implicit_step_follows_the_backward_euler_recursion() {
    let mut ev = evolver(1200, 1e-2);
    let mut r_be = 1.0f64;
    for _ in 0..10 {
        let rep = ev.step_semi_implicit(1.0, 1e-10, 1).unwrap();
        assert!(rep.max_relative_residual <= 1e-10);
        r_be /= 1.0 + 2.0 * 1e-2 / (r_be * r_be);
    }
    let r: f64 = ev
        .points
        .iter()
        .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
        .sum::<f64>()
        / ev.points.len() as f64;
    assert!((r / r_be - 1.0).abs() < 1e-4, "r {r} vs {r_be}");
    assert!((ev.time - 0.1).abs() < 1e-12 && ev.step_count == 10);
    assert!(ev.step_semi_implicit(-1.0, 1e-10, 1).is_err());
    assert!(ev.step_semi_implicit(1.0, 1e-10, 3).is_err());
    assert!(ev.step_count == 10);
}

#[test]
fn second_order_semi_implicit_step_follows_its_recursion() {
    use crate::evolve::implicit::sphere_recursion;
    let mut ev = evolver(1200, 1e-2);
    let mut r_rec = 1.0f64;
    for _ in 0..10 {
        let rep = ev.step_semi_implicit(1.0, 1e-10, 2).unwrap();
        assert!(rep.max_relative_residual <= 1e-10);
        r_rec = sphere_recursion(r_rec, 1e-2, 1.0, 2);
    }
    let r: f64 = ev
        .points
        .iter()
        .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
        .sum::<f64>()
        / ev.points.len() as f64;
    assert!((r / r_rec - 1.0).abs() < 1e-4, "r {r} vs {r_rec}");
    // Against the exact sqrt(1 - 4t): second order is far closer than backward Euler.
    let (exact, be) = ((0.6f64).sqrt(), {
        let mut r = 1.0f64;
        for _ in 0..10 {
            r = sphere_recursion(r, 1e-2, 1.0, 1);
        }
        r
    });
    assert!((r / exact - 1.0).abs() < 0.1 * (be / exact - 1.0).abs());
}

/// The Laplacian built alone (the implicit MCF step's path: no gradient, no area weights, so in
/// `Evaluation::Patch` the rows build the patch fits themselves) is the full build's, bit for bit.
#[test]
fn laplacian_alone_equals_the_full_build() {
    let pts = fibonacci_sphere(600, 1.0);
    let normals = vec![[f64::NAN; 3]; pts.len()];
    let (patches, _) = build_patches(&pts, &normals, &opts()).unwrap();
    for evaluation in [Evaluation::Point, Evaluation::Patch] {
        let o = OperatorOptions {
            evaluation,
            ..OperatorOptions::default()
        };
        let full = from_patches(&pts, &patches, &o).unwrap().laplacian;
        let alone = laplacian_from_patches(&pts, &patches, &o).unwrap();
        assert_eq!(alone, full, "{evaluation:?}");
    }
}
