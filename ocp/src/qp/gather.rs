//! Sparse products by gathering: `y = M x` with `M` stored by rows, or `y = Mᵀ x` with `M` stored
//! by columns, one dot product per output entry, with the indices checked once.

/// The structure of a sparse matrix for gathered products: `y = M x` with `M` stored by rows, or
/// `y = Mᵀ x` with `M` stored by columns (one dot product per output entry). The indices are checked
/// once, here, so that the products can skip the per-entry bounds checks: these products are the
/// largest single cost of an interior-point iteration.
#[derive(Debug, Clone)]
pub(crate) struct Gather {
    pub(crate) ptr: Vec<usize>,
    pub(crate) idx: Vec<usize>,
    /// The length `x` must have: every index is below it.
    pub(crate) width: usize,
}

impl Gather {
    /// `None` unless `ptr` starts at 0, never decreases and ends within `idx`, and every index used is
    /// below `width`.
    pub(crate) fn new(ptr: Vec<usize>, idx: Vec<usize>, width: usize) -> Option<Self> {
        let (&first, &last) = (ptr.first()?, ptr.last()?);
        let ok = first == 0
            && ptr.windows(2).all(|w| w[0] <= w[1])
            && last <= idx.len()
            && idx[..last].iter().all(|&j| j < width);
        ok.then_some(Self { ptr, idx, width })
    }

    /// For a column-wise matrix `A` (this structure's rows are `A`'s columns): `aty = Aᵀ z` (the
    /// gathered product of [`Self::mul`], over all columns) and `ax = A x` in the same pass over `A`,
    /// which then is read once for both.
    ///
    /// Each `ax[r]` is summed over its entries in column order, starting from zero: the same sum, in
    /// the same order, as a row-wise gather over `A` sorted by column (so the result is bit for bit
    /// that of [`Self::mul`] on the transposed structure).
    pub(crate) fn mul_both(
        &self,
        val: &[f64],
        z: &[f64],
        aty: &mut [f64],
        x: &[f64],
        ax: &mut [f64],
    ) {
        let cols = self.ptr.len() - 1;
        let nnz = self.ptr[cols];
        assert!(
            aty.len() == cols
                && val.len() >= nnz
                && z.len() >= self.width
                && ax.len() >= self.width
                && x.len() >= cols,
            "fused product: Aᵀz of length {} for {cols} columns, {} values for {nnz} entries, z of \
             length {}, Ax of length {} for width {}, x of length {}",
            aty.len(),
            val.len(),
            z.len(),
            ax.len(),
            self.width,
            x.len()
        );
        ax[..self.width].fill(0.0);
        let (ptr, idx) = (&self.ptr, &self.idx);
        for j in 0..cols {
            let xj = x[j];
            let mut acc = 0.0;
            for k in ptr[j]..ptr[j + 1] {
                // SAFETY: k < ptr[cols] <= idx.len() (checked in `new`) and <= val.len() (asserted
                // above); idx[k] < width <= z.len(), ax.len() (asserted above).
                unsafe {
                    let r = *idx.get_unchecked(k);
                    let v = *val.get_unchecked(k);
                    acc += v * z.get_unchecked(r);
                    *ax.get_unchecked_mut(r) += v * xj;
                }
            }
            aty[j] = acc;
        }
    }

    /// `y[r] = Σ val[k] x[idx[k]]` over the entries `k` of row `r`, for the first `y.len()` rows.
    ///
    /// Each row is summed in order, so the result does not depend on how rows are grouped; two rows
    /// run side by side because one row's sum is a chain of dependent additions, bound by their
    /// latency.
    pub(crate) fn mul(&self, val: &[f64], x: &[f64], y: &mut [f64]) {
        let rows = y.len().min(self.ptr.len() - 1);
        let nnz = self.ptr[rows];
        assert!(
            val.len() >= nnz && x.len() >= self.width,
            "gathered product: {} values for {nnz} entries, x of length {} for width {}",
            val.len(),
            x.len(),
            self.width
        );
        let (ptr, idx) = (&self.ptr, &self.idx);
        // SAFETY: for k < ptr[rows] <= idx.len() (checked in `new`) <= val.len() (asserted above),
        // idx[k] < width <= x.len().
        let term =
            |k: usize| unsafe { val.get_unchecked(k) * x.get_unchecked(*idx.get_unchecked(k)) };
        let mut r = 0;
        while r + 1 < rows {
            let (a0, a1, b1) = (ptr[r], ptr[r + 1], ptr[r + 2]);
            let k = (a1 - a0).min(b1 - a1);
            let (mut a, mut b) = (0.0, 0.0);
            for t in 0..k {
                a += term(a0 + t);
                b += term(a1 + t);
            }
            for t in a0 + k..a1 {
                a += term(t);
            }
            for t in a1 + k..b1 {
                b += term(t);
            }
            y[r] = a;
            y[r + 1] = b;
            r += 2;
        }
        if r < rows {
            y[r] = (ptr[r]..ptr[r + 1]).fold(0.0, |acc, t| acc + term(t));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fused_products_equal_the_gathered_ones_bit_for_bit() {
        // A 4 x 3 matrix by columns (rows 0..4), with an empty column and an empty row (row 2).
        let colptr = vec![0, 3, 3, 6];
        let rowval = vec![0, 1, 3, 0, 1, 3];
        let val = [0.3, -1.7, 2.9, 1e-3, 4.1, -0.6];
        let cols = Gather::new(colptr.clone(), rowval.clone(), 4).expect("valid structure");
        // The same matrix by rows, entries in column order, for the row-wise gather.
        let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); 4];
        for j in 0..3 {
            for k in colptr[j]..colptr[j + 1] {
                rows[rowval[k]].push((j, val[k]));
            }
        }
        let mut ptr = vec![0];
        let (mut idx, mut rval) = (Vec::new(), Vec::new());
        for r in &rows {
            idx.extend(r.iter().map(|e| e.0));
            rval.extend(r.iter().map(|e| e.1));
            ptr.push(idx.len());
        }
        let by_rows = Gather::new(ptr, idx, 3).expect("valid structure");
        let z = [0.7, -0.2, 5.0, 1.0 / 3.0];
        let x = [1.0 / 7.0, 9.0, -2.5];
        let (mut aty, mut ax) = ([0.0; 3], [f64::NAN; 4]);
        cols.mul_both(&val, &z, &mut aty, &x, &mut ax);
        let (mut aty_ref, mut ax_ref) = ([0.0; 3], [0.0; 4]);
        cols.mul(&val, &z, &mut aty_ref);
        by_rows.mul(&rval, &x, &mut ax_ref);
        assert_eq!(aty.map(f64::to_bits), aty_ref.map(f64::to_bits));
        assert_eq!(ax.map(f64::to_bits), ax_ref.map(f64::to_bits));
        assert_eq!(ax[2], 0.0, "an empty row is cleared");
    }
}
