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
    /// row is sorted by column (stably, so duplicates add in their given order). The rows are
    /// sorted in parallel, each on its own: the same bits for any thread count.
    pub fn from_rows(n_cols: usize, mut rows: Vec<Vec<(usize, f64)>>) -> LbResult<Self> {
        rows.par_iter_mut()
            .with_min_len(256)
            .for_each(|row| row.sort_by_key(|&(c, _)| c));
        let mut indptr = Vec::with_capacity(rows.len() + 1);
        let total: usize = rows.iter().map(Vec::len).sum();
        let mut indices = Vec::with_capacity(total);
        let mut data = Vec::with_capacity(total);
        indptr.push(0);
        for (r, row) in rows.into_iter().enumerate() {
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
        let canonical = (0..self.n_rows).all(|r| {
            self.indices[self.indptr[r]..self.indptr[r + 1]]
                .windows(2)
                .all(|w| w[0] < w[1])
        });
        if !canonical {
            // Unsorted or repeated columns (a matrix handed in from outside): the general path.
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
            return CsrMatrix::from_rows(self.n_cols, rows);
        }
        // Sorted rows: scale them and add `alpha` at the diagonal, inserting it where absent (the
        // same sums as the general path: `beta a_rr` first, then `alpha`).
        let mut indptr = Vec::with_capacity(self.n_rows + 1);
        let mut indices = Vec::with_capacity(self.nnz() + self.n_rows);
        let mut data = Vec::with_capacity(self.nnz() + self.n_rows);
        indptr.push(0);
        for r in 0..self.n_rows {
            let (a, b) = (self.indptr[r], self.indptr[r + 1]);
            let mut placed = false;
            for (&c, &v) in self.indices[a..b].iter().zip(&self.data[a..b]) {
                if !placed && c > r {
                    indices.push(r);
                    data.push(alpha);
                    placed = true;
                }
                indices.push(c);
                if c == r {
                    data.push(beta * v + alpha);
                    placed = true;
                } else {
                    data.push(beta * v);
                }
            }
            if !placed {
                indices.push(r);
                data.push(alpha);
            }
            indptr.push(indices.len());
        }
        Ok(CsrMatrix {
            n_rows: self.n_rows,
            n_cols: self.n_cols,
            indptr,
            indices,
            data,
        })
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `alpha I + beta A` by its definition: every entry scaled, the diagonal added as one more
    /// entry of each row, summed by `from_rows`.
    fn by_definition(m: &CsrMatrix, alpha: f64, beta: f64) -> CsrMatrix {
        let rows = (0..m.n_rows)
            .map(|r| {
                let (a, b) = (m.indptr[r], m.indptr[r + 1]);
                let mut row: Vec<(usize, f64)> =
                    (a..b).map(|k| (m.indices[k], beta * m.data[k])).collect();
                row.push((r, alpha));
                row
            })
            .collect();
        CsrMatrix::from_rows(m.n_cols, rows).unwrap()
    }

    #[test]
    fn shifted_equals_its_definition_bit_for_bit() {
        // Rows with the diagonal, without it (before, between and after the others) and empty.
        let rows = vec![
            vec![(0, 0.3), (2, -1.7)],
            vec![(0, 2.1), (3, 0.1)],
            vec![],
            vec![(1, 1.0 / 3.0)],
            vec![(4, 7.0), (0, -0.2), (4, 1e-17)],
        ];
        let m = CsrMatrix::from_rows(5, rows).unwrap();
        assert_eq!(m.indices[m.indptr[4]..m.indptr[5]], [0, 4]);
        let (alpha, beta) = (1.0, -0.0123);
        assert_eq!(
            m.shifted(alpha, beta).unwrap(),
            by_definition(&m, alpha, beta)
        );
        // A matrix from outside with unsorted and repeated columns takes the general path.
        let raw = CsrMatrix {
            n_rows: 2,
            n_cols: 2,
            indptr: vec![0, 3, 4],
            indices: vec![1, 0, 1, 0],
            data: vec![0.5, 2.0, 0.25, 4.0],
        };
        let s = raw.shifted(alpha, beta).unwrap();
        assert_eq!(s.indices, vec![0, 1, 0, 1]);
        assert_eq!(
            s.data,
            vec![
                beta * 2.0 + alpha,
                beta * 0.5 + beta * 0.25,
                beta * 4.0,
                alpha
            ]
        );
    }
}
