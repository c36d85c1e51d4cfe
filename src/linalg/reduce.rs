//! Thread-count-independent parallel reductions.

use rayon::prelude::*;

/// Chunk length of every reduction; fixed so that the summation order never depends on threads.
pub const CHUNK: usize = 4096;

/// `sum_i a_i b_i` summed chunk by chunk, chunk sums added in order.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    if a.len() <= CHUNK {
        return a.iter().zip(b).map(|(x, y)| x * y).sum();
    }
    let partial: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .collect();
    partial.iter().sum()
}

/// Euclidean norm, deterministic like [`dot`].
pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_is_thread_count_independent() {
        let a: Vec<f64> = (0..100_003)
            .map(|i| ((i * 7919) % 1000) as f64 * 1e-3 - 0.5)
            .collect();
        let b: Vec<f64> = (0..100_003)
            .map(|i| ((i * 104_729) % 997) as f64 * 1e-2)
            .collect();
        let many = dot(&a, &b);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let one = pool.install(|| dot(&a, &b));
        assert_eq!(many.to_bits(), one.to_bits());
        let naive: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((many - naive).abs() < 1e-9 * naive.abs());
    }
}
