//! Compressed sparse row matrices (the layout of scipy.sparse.csr_matrix).

use rayon::prelude::*;

use crate::error::{LbError, LbResult};

#[derive(Debug, Clone, PartialEq)]
pub struct CsrMatrix {
    pub n_rows: usize,
    pub n_cols: usize,
    /// `indptr[r]..indptr[r+1]` are row r's entries.
    pub indptr: Vec<usize>,
    pub indices: Vec<usize>,
    pub data: Vec<f64>,
}

impl CsrMatrix {
    /// Build from per-row `(column, value)` lists; duplicate columns in a row are summed and each
    /// row is sorted by column.
    pub fn from_rows(n_cols: usize, rows: Vec<Vec<(usize, f64)>>) -> LbResult<Self> {
        let mut indptr = Vec::with_capacity(rows.len() + 1);
        let mut indices = Vec::new();
        let mut data = Vec::new();
        indptr.push(0);
        for (r, mut row) in rows.into_iter().enumerate() {
            row.sort_by_key(|&(c, _)| c);
            let mut last: Option<usize> = None;
            for (c, v) in row {
                if c >= n_cols {
                    return Err(LbError::invalid(
                        "column",
                        format!("row {r} has column {c} >= n_cols = {n_cols}"),
                    ));
                }
                if last == Some(c) {
                    *data.last_mut().unwrap() += v;
                } else {
                    indices.push(c);
                    data.push(v);
                    last = Some(c);
                }
            }
            indptr.push(indices.len());
        }
        Ok(CsrMatrix {
            n_rows: indptr.len() - 1,
            n_cols,
            indptr,
            indices,
            data,
        })
    }

    /// The identity of size `n`.
    pub fn identity(n: usize) -> Self {
        CsrMatrix {
            n_rows: n,
            n_cols: n,
            indptr: (0..=n).collect(),
            indices: (0..n).collect(),
            data: vec![1.0; n],
        }
    }

    pub fn nnz(&self) -> usize {
        self.data.len()
    }

    /// `y = A x`, rows in parallel (each row summed in order: deterministic).
    pub fn matvec_into(&self, x: &[f64], y: &mut [f64]) {
        debug_assert_eq!(x.len(), self.n_cols);
        debug_assert_eq!(y.len(), self.n_rows);
        y.par_iter_mut()
            .enumerate()
            .with_min_len(1024)
            .for_each(|(r, yr)| {
                let (a, b) = (self.indptr[r], self.indptr[r + 1]);
                *yr = self.indices[a..b]
                    .iter()
                    .zip(&self.data[a..b])
                    .map(|(&c, &v)| v * x[c])
                    .sum();
            });
    }

    pub fn matvec(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.n_rows];
        self.matvec_into(x, &mut y);
        y
    }

    /// `alpha * I + beta * A` for a square matrix (e.g. the implicit step `I - dt L`).
    pub fn shifted(&self, alpha: f64, beta: f64) -> LbResult<Self> {
        if self.n_rows != self.n_cols {
            return Err(LbError::invalid(
                "matrix",
                "shifted() needs a square matrix",
            ));
        }
        let rows = (0..self.n_rows)
            .map(|r| {
                let (a, b) = (self.indptr[r], self.indptr[r + 1]);
                let mut row: Vec<(usize, f64)> = self.indices[a..b]
                    .iter()
                    .zip(&self.data[a..b])
                    .map(|(&c, &v)| (c, beta * v))
                    .collect();
                row.push((r, alpha));
                row
            })
            .collect();
        CsrMatrix::from_rows(self.n_cols, rows)
    }

    /// Diagonal entries (zero where absent).
    pub fn diagonal(&self) -> Vec<f64> {
        (0..self.n_rows.min(self.n_cols))
            .map(|r| {
                let (a, b) = (self.indptr[r], self.indptr[r + 1]);
                self.indices[a..b]
                    .iter()
                    .position(|&c| c == r)
                    .map_or(0.0, |p| self.data[a + p])
            })
            .collect()
    }
}
