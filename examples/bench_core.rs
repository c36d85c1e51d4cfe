// cargo run --release --example bench_core -- N
use lbspline_rs::patch::{estimate, Options};
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let pts: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let s = (1.0 - z * z).sqrt();
            let a = std::f64::consts::PI * (1.0 + 5f64.sqrt()) * i as f64;
            [s * a.cos(), s * a.sin(), z]
        })
        .collect();
    let t = std::time::Instant::now();
    let r = estimate(&pts, &Options::default()).unwrap();
    println!(
        "n={n} patches={} {:.3}s",
        r.n_patches,
        t.elapsed().as_secs_f64()
    );
}
