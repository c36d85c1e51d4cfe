use super::*;

use crate::geometry::{fibonacci_sphere, relative_l2};

#[test]
fn laplacian_of_spherical_harmonics_and_area() {
    let pts = fibonacci_sphere(2000, 1.0);
    let ops = for_cloud(
        &pts,
        None,
        &PatchOptions::flow(),
        &OperatorOptions::default(),
    )
    .unwrap();
    // Re (x + i y)^2 = x^2 - y^2 has Delta = -6 f on the unit sphere; z has -2 z.
    let f: Vec<f64> = pts.iter().map(|p| p[0] * p[0] - p[1] * p[1]).collect();
    let lf = ops.laplacian.matvec(&f);
    let want: Vec<f64> = f.iter().map(|v| -6.0 * v).collect();
    let e2 = relative_l2(&lf, &want);
    let z: Vec<f64> = pts.iter().map(|p| p[2]).collect();
    let e1 = relative_l2(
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

/// The Laplacian built alone (the implicit MCF step's path: no gradient, no area weights, so in
/// `Evaluation::Patch` the rows build the patch fits themselves) is the full build's, bit for bit.
#[test]
fn laplacian_alone_equals_the_full_build() {
    let pts = fibonacci_sphere(600, 1.0);
    let normals = vec![[f64::NAN; 3]; pts.len()];
    let (patches, _) = build_patches(&pts, &normals, &PatchOptions::flow()).unwrap();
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
