use super::*;

use crate::geometry::Vec3;
use crate::patch::Options as PatchOptions;

pub use crate::geometry::fibonacci_sphere;

pub fn options(dt: f64, integrator: Integrator) -> EvolveOptions {
    EvolveOptions {
        dt,
        integrator,
        patch: {
            let mut o = PatchOptions::default();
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
    let r: Vec<f64> = p
        .iter()
        .map(|q| ((q[0] - c[0]).powi(2) + (q[1] - c[1]).powi(2) + (q[2] - c[2]).powi(2)).sqrt())
        .collect();
    let mean = r.iter().sum::<f64>() / n;
    let var = r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt() / mean)
}

#[test]
#[ignore]
fn explore_sphere_mcf() {
    let n: usize = std::env::var("N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4890);
    let dt: f64 = std::env::var("DT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1e-3);
    let until: f64 = std::env::var("UNTIL")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.05);
    let integ = if std::env::var("RK3").is_ok() {
        Integrator::Ssprk3
    } else {
        Integrator::Euler
    };
    let t0 = std::time::Instant::now();
    let mut ev = Evolver::new(fibonacci_sphere(n, 1.0), options(dt, integ)).unwrap();
    eprintln!(
        "init {:.3}s, {} patches",
        t0.elapsed().as_secs_f64(),
        ev.patches.len()
    );
    let law = Law::MeanCurvature { scale: 1.0 };
    let t1 = std::time::Instant::now();
    let steps = (until / dt).round() as usize;
    for s in 0..steps {
        if let Err(e) = ev.step(&law, None) {
            eprintln!("{e}");
            break;
        }
        if (s + 1) % (steps / 10).max(1) == 0 {
            let (r, spread) = radius_stats(&ev.points);
            let exact = (1.0 - 4.0 * ev.time).sqrt();
            eprintln!(
                "t={:.3} N={} r={:.6} exact={:.6} rel={:+.2e} spread={:.2e} stats={:?}",
                ev.time,
                ev.points.len(),
                r,
                exact,
                r / exact - 1.0,
                spread,
                ev.stats
            );
        }
    }
    eprintln!("{:.4}s per step", t1.elapsed().as_secs_f64() / steps as f64);
}

#[test]
#[ignore]
fn explore_static_refit_flow() {
    // The plainest scheme: x += dt * (-(k1+k2) n) with the static estimator re-run every step.
    let n: usize = std::env::var("N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4890);
    let dt: f64 = std::env::var("DT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1e-3);
    let until: f64 = std::env::var("UNTIL")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.05);
    let mut o = options(dt, Integrator::Euler).patch;
    if std::env::var("POINT").is_ok() {
        o.evaluation = crate::patch::Evaluation::Point;
    }
    let mut x = fibonacci_sphere(n, 1.0);
    let steps = (until / dt).round() as usize;
    for s in 0..steps {
        let g = crate::patch::estimate(&x, &o).unwrap();
        for (p, gi) in x.iter_mut().zip(&g.geometry) {
            let sp = -(gi.k1 + gi.k2);
            for d in 0..3 {
                p[d] += dt * sp * gi.normal[d];
            }
        }
        if (s + 1) % (steps / 10).max(1) == 0 {
            let (r, spread) = radius_stats(&x);
            let t = (s + 1) as f64 * dt;
            eprintln!(
                "t={t:.3} r={r:.6} rel={:+.2e} spread={spread:.2e}",
                r / (1.0 - 4.0 * t).sqrt() - 1.0
            );
        }
    }
}

#[test]
#[ignore]
fn profile_step_parts() {
    let n: usize = std::env::var("N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    // The Python defaults (python/lbspline_rs/evolver.py); CORE, OVERLAP, ... override them.
    let mut o = options(1e-3, Integrator::Euler);
    let env = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<usize>().ok());
    o.patch.core_size = env("CORE").unwrap_or(4);
    o.patch.overlap = env("OVERLAP").unwrap_or(34);
    o.patch.fit.degree = env("DEG").unwrap_or(4);
    o.patch.fit.n_ctrl = env("NCTRL").unwrap_or(5);
    o.patch.weights = crate::patch::Weighting::Gaussian { sigma: 0.3 };
    let mut ev = Evolver::new(fibonacci_sphere(n, 1.0), o).unwrap();
    let law = Law::MeanCurvature { scale: 1.0 };
    ev.step(&law, None).unwrap();
    // CPU time (all threads) of each part, repeated: robust to other load on the machine.
    let reps = 20;
    let cpu = || crate::patch::process_cpu_seconds() * 1e3; // ms
    let c = cpu();
    for _ in 0..reps {
        let _stages = super::stage::evaluate(&ev).unwrap();
    }
    eprintln!("evaluate: {:.2} CPU-ms", (cpu() - c) / reps as f64);
    let c = cpu();
    for _ in 0..reps {
        let mut patches = ev.patches.clone();
        super::refine::restore(
            &ev.points,
            &mut patches,
            0.0,
            ev.options.solver,
            200,
            true,
            None,
        );
    }
    let c2 = cpu();
    for _ in 0..reps {
        let _patches = ev.patches.clone();
    }
    eprintln!(
        "restore (all patches): {:.2} CPU-ms",
        (2.0 * c2 - c - cpu()) / reps as f64
    );
    let c = cpu();
    for _ in 0..reps {
        ev.step(&law, None).unwrap();
    }
    eprintln!("whole step: {:.2} CPU-ms", (cpu() - c) / reps as f64);
    let mut o = ev.options.clone();
    o.refit_always = true;
    let mut refit = Evolver::new(ev.points.clone(), o).unwrap();
    let c = cpu();
    for _ in 0..reps {
        refit.step(&law, None).unwrap();
    }
    eprintln!(
        "whole step, refit always: {:.2} CPU-ms",
        (cpu() - c) / reps as f64
    );
    let t = std::time::Instant::now();
    let velocity = super::stage::move_nets(&mut ev, &law, None, (0.0, 1.0, 1e-3), true).unwrap();
    for (x, v) in ev.points.iter_mut().zip(&velocity) {
        for d in 0..3 {
            x[d] += 1e-3 * v[d];
        }
    }
    eprintln!(
        "move nets and points {:.1} ms",
        t.elapsed().as_secs_f64() * 1e3
    );
    let t = std::time::Instant::now();
    let tol = ev.interp_tolerance();
    let rep = super::refine::restore(
        &ev.points,
        &mut ev.patches,
        tol,
        ev.options.solver,
        200,
        true,
        None,
    );
    eprintln!(
        "restore {:.1} ms ({} patches refined)",
        t.elapsed().as_secs_f64() * 1e3,
        rep.patches_refined
    );
    let t = std::time::Instant::now();
    super::density::control(&mut ev).unwrap();
    eprintln!("density {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    let t = std::time::Instant::now();
    let _m: Vec<Vec<f64>> = ev.patches.iter().map(|p| p.surface.c.clone()).collect();
    let _p = ev.points.clone();
    eprintln!("save moving {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
}

/// In-place steps only, for `perf record` (N, STEPS from the environment).
#[test]
#[ignore]
fn profile_in_place_steps() {
    let env = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<usize>().ok());
    let mut o = options(1e-4, Integrator::Euler);
    o.patch.core_size = 4;
    o.patch.overlap = 34;
    o.patch.weights = crate::patch::Weighting::Gaussian { sigma: 0.3 };
    let mut ev = Evolver::new(fibonacci_sphere(env("N").unwrap_or(4890), 1.0), o).unwrap();
    let law = Law::MeanCurvature { scale: 1.0 };
    for _ in 0..env("STEPS").unwrap_or(200) {
        ev.step(&law, None).unwrap();
    }
}
