//! Validated knot vectors: open uniform (clamped), uniform periodic and user-given.

use crate::error::{LbError, LbResult};

/// Largest supported degree (fixed-size scratch arrays in the basis evaluation use it).
pub const MAX_DEGREE: usize = 10;

// The dense kernels below this layer size their stack arrays for this degree.
const _: () = assert!(MAX_DEGREE < crate::linalg::small_dense::MAX_WIDTH);

/// A non-decreasing knot vector `t` of degree `k` with `n = t.len() - k - 1 >= k + 1` basis functions.
#[derive(Debug, Clone, PartialEq)]
pub struct KnotVector {
    t: Vec<f64>,
    k: usize,
}

impl KnotVector {
    /// Validate a user-given knot vector: finite, non-decreasing, every multiplicity `<= k + 1`,
    /// at least `k + 1` basis functions and a base interval `[t[k], t[n]]` of positive length.
    pub fn new(t: Vec<f64>, k: usize) -> LbResult<Self> {
        if k > MAX_DEGREE {
            return Err(LbError::invalid(
                "k",
                format!("degree must be in 0..={MAX_DEGREE}, got {k}"),
            ));
        }
        if t.len() < 2 * k + 2 {
            return Err(LbError::invalid(
                "t",
                format!(
                    "a knot vector of degree k={k} needs at least 2*(k+1)={} knots (degree must be \
                     below the number of coefficients), got {}",
                    2 * k + 2,
                    t.len()
                ),
            ));
        }
        if let Some(i) = t.iter().position(|x| !x.is_finite()) {
            return Err(LbError::invalid(
                "t",
                format!("knots must be finite, t[{i}] = {}", t[i]),
            ));
        }
        if let Some(i) = (1..t.len()).find(|&i| t[i] < t[i - 1]) {
            return Err(LbError::invalid(
                "t",
                format!(
                    "knots must be non-decreasing, but t[{i}] = {} < t[{}] = {}",
                    t[i],
                    i - 1,
                    t[i - 1]
                ),
            ));
        }
        let mut run = 1;
        for i in 1..t.len() {
            run = if t[i] == t[i - 1] { run + 1 } else { 1 };
            if run > k + 1 {
                return Err(LbError::invalid(
                    "t",
                    format!("knot {} has multiplicity {run} > k + 1 = {}", t[i], k + 1),
                ));
            }
        }
        let n = t.len() - k - 1;
        if t[k] >= t[n] {
            return Err(LbError::invalid(
                "t",
                format!(
                    "the base interval [t[k], t[n]] = [{}, {}] is empty",
                    t[k], t[n]
                ),
            ));
        }
        Ok(KnotVector { t, k })
    }

    /// Open uniform (clamped) knots on `[a, b]` for `n_coef` coefficients: `k + 1` copies of each
    /// end and `n_coef - k - 1` equally spaced interior knots, so the curve interpolates its end
    /// control points.
    pub fn open_uniform(n_coef: usize, k: usize, a: f64, b: f64) -> LbResult<Self> {
        check_interval(a, b)?;
        check_count(n_coef, k)?;
        let interior = n_coef - k - 1;
        let mut t = Vec::with_capacity(n_coef + k + 1);
        t.extend(std::iter::repeat_n(a, k + 1));
        for i in 1..=interior {
            t.push(a + (b - a) * i as f64 / (interior + 1) as f64);
        }
        t.extend(std::iter::repeat_n(b, k + 1));
        KnotVector::new(t, k)
    }

    /// Uniform periodic knots whose base interval is `[a, b]`: equally spaced knots extended by `k`
    /// on each side, satisfying the paper's `psi_{m+j} = psi_{m+j-1} + (psi_j - psi_{j-1})`.
    pub fn periodic_uniform(n_coef: usize, k: usize, a: f64, b: f64) -> LbResult<Self> {
        check_interval(a, b)?;
        check_count(n_coef, k)?;
        let h = (b - a) / (n_coef - k) as f64;
        let t = (0..n_coef + k + 1)
            .map(|i| a + (i as f64 - k as f64) * h)
            .collect();
        KnotVector::new(t, k)
    }

    pub fn knots(&self) -> &[f64] {
        &self.t
    }

    pub fn degree(&self) -> usize {
        self.k
    }

    /// Number of basis functions (coefficients), `n = len(t) - k - 1`.
    pub fn n_coef(&self) -> usize {
        self.t.len() - self.k - 1
    }

    /// The base interval `[t[k], t[n]]` on which the basis is a partition of unity.
    pub fn domain(&self) -> (f64, f64) {
        (self.t[self.k], self.t[self.n_coef()])
    }

    /// Check that `x` is finite and inside the base interval; `name` is the argument's name.
    pub fn check_parameter(&self, x: f64, name: &str, index: usize) -> LbResult<()> {
        let (a, b) = self.domain();
        if !x.is_finite() {
            return Err(LbError::invalid(
                name,
                format!("parameters must be finite, {name}[{index}] = {x}"),
            ));
        }
        if x < a || x > b {
            return Err(LbError::invalid(
                name,
                format!("{name}[{index}] = {x} lies outside the base interval [{a}, {b}]"),
            ));
        }
        Ok(())
    }

    /// Knot span `i` with `t[i] <= x < t[i+1]`, `k <= i < n`; `x = t[n]` maps to the last
    /// non-empty span. `x` must lie in the base interval (callers check it first).
    #[inline]
    pub fn find_span(&self, x: f64) -> usize {
        let k = self.k;
        let n = self.n_coef();
        // Largest i in [k, n-1] with t[i] <= x.
        let count = self.t[k..n].partition_point(|&ti| ti <= x);
        let mut i = (k + count).saturating_sub(1).max(k);
        while i > k && self.t[i] == self.t[i + 1] {
            i -= 1;
        }
        i
    }

    /// Number of knots equal to `x`.
    pub fn multiplicity(&self, x: f64) -> usize {
        self.t.iter().filter(|&&ti| ti == x).count()
    }

    /// A copy with `x` inserted (keeps the vector sorted).
    pub(crate) fn with_inserted(&self, x: f64) -> KnotVector {
        let pos = self.t.partition_point(|&ti| ti <= x);
        let mut t = self.t.clone();
        t.insert(pos, x);
        KnotVector { t, k: self.k }
    }
}

fn check_interval(a: f64, b: f64) -> LbResult<()> {
    if !(a.is_finite() && b.is_finite() && a < b) {
        return Err(LbError::invalid(
            "interval",
            format!("needs finite a < b, got [{a}, {b}]"),
        ));
    }
    Ok(())
}

fn check_count(n_coef: usize, k: usize) -> LbResult<()> {
    if k > MAX_DEGREE {
        return Err(LbError::invalid(
            "k",
            format!("degree must be in 0..={MAX_DEGREE}, got {k}"),
        ));
    }
    if n_coef < k + 1 {
        return Err(LbError::invalid(
            "n",
            format!("need at least k + 1 = {} coefficients, got {n_coef}", k + 1),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_uniform_layout() {
        let kv = KnotVector::open_uniform(6, 3, 0.0, 1.0).unwrap();
        assert_eq!(
            kv.knots(),
            &[0.0, 0.0, 0.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0, 1.0, 1.0, 1.0]
        );
        assert_eq!(kv.n_coef(), 6);
        assert_eq!(kv.domain(), (0.0, 1.0));
    }

    #[test]
    fn periodic_relation_holds() {
        let kv = KnotVector::periodic_uniform(7, 3, 0.0, 1.0).unwrap();
        let t = kv.knots();
        let m = kv.n_coef();
        for j in 1..=3 {
            assert!((t[m + j] - (t[m + j - 1] + (t[j] - t[j - 1]))).abs() < 1e-15);
        }
        assert_eq!(kv.domain(), (0.0, 1.0));
    }

    #[test]
    fn rejects_bad_vectors() {
        assert!(KnotVector::new(vec![0.0, 1.0, 0.5, 1.0], 1).is_err());
        assert!(KnotVector::new(vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0], 3).is_err());
        assert!(KnotVector::new(vec![0.0, f64::NAN, 1.0, 1.0], 1).is_err());
        assert!(KnotVector::new(vec![0.0, 0.0, 0.0, 0.5, 1.0, 1.0], 1).is_err());
        assert!(KnotVector::new(vec![0.0, 0.0, 0.0, 0.0], 1).is_err());
    }

    #[test]
    fn span_search_handles_ends_and_repeats() {
        let kv = KnotVector::new(vec![0.0, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.0], 2).unwrap();
        assert_eq!(kv.find_span(0.0), 2);
        assert_eq!(kv.find_span(0.25), 2);
        assert_eq!(kv.find_span(0.5), 4);
        assert_eq!(kv.find_span(1.0), 4);
    }
}
