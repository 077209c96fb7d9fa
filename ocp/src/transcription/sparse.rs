//! Compressed-sparse-column patterns built once from triplets (faer's symbolic/numeric split in spirit):
//! the pattern and the triplet-to-value map are fixed per problem; evaluations only refill values.
use serde::{Deserialize, Serialize};

/// A CSC sparsity pattern.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CscPattern {
    /// Number of rows.
    pub nrows: usize,
    /// Number of columns.
    pub ncols: usize,
    /// Column pointers (length `ncols + 1`).
    pub colptr: Vec<usize>,
    /// Row index of every stored entry.
    pub rowval: Vec<usize>,
}

impl CscPattern {
    /// Builds the pattern of the given `(row, col)` entries; duplicates are merged. Returns the pattern
    /// and, for every input entry, the index of its value slot (so duplicates add up).
    pub fn from_entries(
        nrows: usize,
        ncols: usize,
        entries: &[(usize, usize)],
    ) -> (Self, Vec<usize>) {
        let mut order: Vec<usize> = (0..entries.len()).collect();
        order.sort_unstable_by_key(|&t| (entries[t].1, entries[t].0));
        let mut colptr = vec![0; ncols + 1];
        let mut rowval = Vec::with_capacity(entries.len());
        let mut map = vec![0; entries.len()];
        let mut last: Option<(usize, usize)> = None;
        for &t in &order {
            let (r, c) = entries[t];
            if last != Some((r, c)) {
                rowval.push(r);
                colptr[c + 1] += 1;
                last = Some((r, c));
            }
            map[t] = rowval.len() - 1;
        }
        for c in 0..ncols {
            colptr[c + 1] += colptr[c];
        }
        (
            Self {
                nrows,
                ncols,
                colptr,
                rowval,
            },
            map,
        )
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.rowval.len()
    }

    /// Dense copy of a matrix with this pattern (for tests and small problems).
    pub fn to_dense(&self, values: &[f64]) -> Vec<Vec<f64>> {
        let mut d = vec![vec![0.0; self.ncols]; self.nrows];
        for c in 0..self.ncols {
            for k in self.colptr[c]..self.colptr[c + 1] {
                d[self.rowval[k]][c] += values[k];
            }
        }
        d
    }
}
