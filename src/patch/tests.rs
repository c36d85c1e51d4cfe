//! End-to-end checks of the pipeline against exact geometry.

use super::*;

fn sphere(n: usize, r: f64, c: Vec3) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let s = (1.0 - z * z).sqrt();
            let a = std::f64::consts::PI * (1.0 + 5f64.sqrt()) * i as f64;
            [c[0] + r * s * a.cos(), c[1] + r * s * a.sin(), c[2] + r * z]
        })
        .collect()
}

fn errors(pts: &[Vec3], res: &GeometryResult, r: f64, c: Vec3) -> (f64, f64, f64, f64) {
    let (mut na, mut nmax, mut ha, mut hmax) = (0.0, 0.0f64, 0.0, 0.0f64);
    for (p, g) in pts.iter().zip(&res.geometry) {
        let e = [(p[0] - c[0]) / r, (p[1] - c[1]) / r, (p[2] - c[2]) / r];
        let ang = dot(&e, &g.normal).clamp(-1.0, 1.0).acos();
        let rel = (g.mean * r - 1.0).abs();
        na += ang * ang;
        ha += rel * rel;
        nmax = nmax.max(ang);
        hmax = hmax.max(rel);
    }
    let n = pts.len() as f64;
    ((na / n).sqrt(), nmax, (ha / n).sqrt(), hmax)
}

#[test]
fn sphere_accuracy_and_orientation() {
    let (r, c) = (1.5, [0.3, -2.0, 1.0]);
    let pts = sphere(4890, r, c);
    let res = estimate(&pts, &Options::default()).unwrap();
    let (n_rms, n_max, h_rms, h_max) = errors(&pts, &res, r, c);
    eprintln!("sphere 4890: normals rms {n_rms:.3e} max {n_max:.3e}, H rms {h_rms:.3e} max {h_max:.3e}, patches {}", res.n_patches);
    assert!(n_rms < 1e-5 && h_rms < 1.5e-3);
    assert!(n_max < 10.0 * n_rms.max(1e-9) && h_max < 10.0 * h_rms.max(1e-9));
    assert_eq!(res.n_components, 1);
}

/// Explicit pools of 1 and 3 threads (not the global pool, which has one thread on a one-core
/// machine and would make the comparison vacuous).
#[test]
fn thread_count_does_not_change_results() {
    let pts = sphere(1500, 1.0, [0.0; 3]);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            assert_eq!(rayon::current_num_threads(), threads);
            estimate(&pts, &Options::default()).unwrap()
        })
    };
    let (a, b) = (run(1), run(3));
    assert_eq!(a.geometry, b.geometry);
    assert_eq!(a.quality, b.quality);
}

#[test]
fn every_mode_runs_and_inward_flips() {
    let pts = sphere(1200, 1.0, [0.0; 3]);
    for mode in [FitMode::LeastSquares, FitMode::Square, FitMode::Auto] {
        for weights in [Weighting::Uniform, Weighting::Gaussian { sigma: 0.5 }] {
            for evaluation in [Evaluation::Patch, Evaluation::Point] {
                let mut o = Options::default();
                o.fit.mode = mode;
                if mode != FitMode::LeastSquares {
                    o.fit.sweep_above = 1e3; // the Python default for square systems
                }
                o.weights = weights;
                o.evaluation = evaluation;
                let res = estimate(&pts, &o).unwrap();
                let (n_rms, _, h_rms, _) = errors(&pts, &res, 1.0, [0.0; 3]);
                eprintln!("{mode:?} {weights:?} {evaluation:?}: normals {n_rms:.2e} H {h_rms:.2e}");
                assert!(
                    n_rms < 1e-2 && h_rms < 5e-2,
                    "{mode:?} {weights:?} {evaluation:?}"
                );
            }
        }
    }
    let o = Options {
        orientation: Orientation::Inward,
        ..Options::default()
    };
    let res = estimate(&pts, &o).unwrap();
    assert!(res.geometry.iter().all(|g| g.mean < 0.0));
}

#[test]
fn invalid_input_is_refused() {
    let pts = sphere(20, 1.0, [0.0; 3]);
    assert!(
        matches!(estimate(&pts, &Options::default()), Err(LbError::InvalidArgument { ref name, .. }) if name == "points")
    );
    let mut pts = sphere(200, 1.0, [0.0; 3]);
    pts[3][1] = f64::NAN;
    assert!(estimate(&pts, &Options::default()).is_err());
    let o = Options {
        overlap: 3,
        ..Options::default()
    };
    assert!(
        matches!(estimate(&sphere(200, 1.0, [0.0; 3]), &o), Err(LbError::InvalidArgument { ref name, .. }) if name == "overlap")
    );
    // Degenerate clouds give an error, not a panic.
    let line: Vec<Vec3> = (0..100).map(|i| [i as f64, 0.0, 0.0]).collect();
    assert!(estimate(&line, &Options::default()).is_err());
    let same = vec![[1.0, 2.0, 3.0]; 100];
    assert!(estimate(&same, &Options::default()).is_err());
}

#[test]
fn thickness_of_a_spherical_cap_matches_its_leading_order() {
    // Uniform (sunflower) disk of radius rho projected onto the unit sphere: t ~ rho k / 4.9.
    let rho = 0.05;
    let n = 2000;
    let (mut xy, mut z) = (Vec::new(), Vec::new());
    for i in 0..n {
        let s = rho * ((i as f64 + 0.5) / n as f64).sqrt();
        let a = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
        xy.push([s * a.cos(), s * a.sin()]);
        z.push(1.0 - (1.0 - s * s).sqrt());
    }
    let mean = z.iter().sum::<f64>() / n as f64;
    let z: Vec<f64> = z.iter().map(|h| h - mean).collect();
    let t = coarse::thickness(&xy, &z);
    let expect = rho * (2.0f64 / 48.0).sqrt(); // rho^2/2 (2/16 - 1/24) = rho^2 / 24
    assert!((t / expect - 1.0).abs() < 0.01, "{t} vs {expect}");
}

#[test]
fn coarse_refit_improves_a_coarse_sphere_and_leaves_a_fine_one_alone() {
    let refit = coarse::CoarseRefit {
        above: 0.1,
        residual: 75.0,
        overlap: 40,
        sigma: 0.2,
        ..coarse::CoarseRefit::default()
    };
    let on = Options {
        coarse: Some(refit),
        ..Options::default()
    };
    let off = Options {
        coarse: None,
        ..Options::default()
    };
    // 300 points: patches of radius ~0.7 (t ~ 0.14) are refitted.
    let pts = sphere(300, 1.0, [0.0; 3]);
    let (a, b) = (estimate(&pts, &off).unwrap(), estimate(&pts, &on).unwrap());
    let (_, _, h_off, _) = errors(&pts, &a, 1.0, [0.0; 3]);
    let (n_on, _, h_on, _) = errors(&pts, &b, 1.0, [0.0; 3]);
    eprintln!("sphere 300: H rms {h_off:.2e} -> {h_on:.2e}");
    assert!(b.quality.iter().all(|q| q.pointwise));
    assert!(h_on < 0.5 * h_off && n_on < 1e-3);
    // 4890 points: t ~ 0.05, nothing changes.
    let pts = sphere(4890, 1.0, [0.0; 3]);
    let (a, b) = (estimate(&pts, &off).unwrap(), estimate(&pts, &on).unwrap());
    assert!(b.quality.iter().all(|q| !q.pointwise));
    assert_eq!(a.geometry, b.geometry);
}

#[test]
fn core_spacing_scan_equals_the_double_loop() {
    // Wide patches take the scan along x; it must give the direct minimum's bits, ties and
    // duplicate points included.
    let mut pts: Vec<Vec3> = (0..700)
        .map(|i| {
            let a = i as f64 * 2.399963;
            let r = (i as f64 / 700.0).sqrt();
            [r * a.cos(), r * a.sin(), 0.1 * (3.0 * a).sin()]
        })
        .collect();
    pts[5] = pts[300]; // a duplicate of a core point
    pts[40] = [pts[41][0], pts[41][1] + 1e-3, pts[41][2]]; // an equal x
    for n_core in [1usize, 8, 64] {
        let mut order = Vec::new();
        let got = core_spacing(&pts, n_core, &mut order);
        for (a, g) in got.iter().enumerate() {
            let want = pts
                .iter()
                .enumerate()
                .filter(|&(b, _)| b != a)
                .map(|(_, q)| crate::geometry::distance2(&pts[a], q))
                .fold(f64::INFINITY, f64::min)
                .sqrt();
            assert_eq!(g.to_bits(), want.to_bits(), "core point {a} of {n_core}");
        }
    }
}
