// Timing of the Rust core without Python: cargo run --release --example bench_core -- N
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use lbspline_rs::patch::{estimate, patching, Options};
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
    let tree: patching::Tree = ImmutableKdTree::new_from_slice(&pts);
    let t_tree = t.elapsed().as_secs_f64();
    let p = patching::build(&pts, &tree, Options::default().core_size);
    let t_patch = t.elapsed().as_secs_f64() - t_tree;
    // Warm-up run (page faults, thread pool); the timed run follows.
    estimate(&pts, &Options::default()).unwrap();
    let cpu = process_cpu_seconds;
    let c0 = cpu();
    let t = std::time::Instant::now();
    let r = estimate(&pts, &Options::default()).unwrap();
    println!(
        "second run: wall {:.3}s, cpu {:.2}s",
        t.elapsed().as_secs_f64(),
        cpu() - c0
    );
    println!(
        "n={n} patches={} total {:.3}s (tree {:.3}s, patching {:.3}s)",
        r.n_patches.max(p.len()),
        t.elapsed().as_secs_f64(),
        t_tree,
        t_patch
    );
}

/// User + system CPU time of the process (Linux `/proc/self/stat`, 10 ms ticks; 0 elsewhere).
fn process_cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let tick = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}
