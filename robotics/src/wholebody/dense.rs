//! The two dense kernels of the hierarchical QP, on faer with workspaces sized once: an orthonormal
//! basis of the orthogonal complement of a column span (Householder QR, with column pivoting when
//! the span may be rank deficient), and damped least squares by Cholesky of the smaller Gram matrix.
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt;
use faer::linalg::householder;
use faer::linalg::qr::{col_pivoting, no_pivoting};
use faer::reborrow::ReborrowMut;
use faer::{Accum, Conj, Mat, MatMut, MatRef, Par};

/// Working memory of [`Dense`]: every matrix is allocated for `rows x cols` problems at most.
pub(crate) struct Dense {
    cap_rows: usize,
    cap_cols: usize,
    qr: Mat<f64>,
    coeff: Mat<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
    gram: Mat<f64>,
    stack: MemBuffer,
}

impl std::fmt::Debug for Dense {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dense")
            .field("cap_rows", &self.cap_rows)
            .field("cap_cols", &self.cap_cols)
            .finish()
    }
}

impl Clone for Dense {
    fn clone(&self) -> Self {
        Self::new(self.cap_rows, self.cap_cols)
    }
}

impl Dense {
    /// Workspace for complements of spans of up to `cap_cols` vectors of length up to `cap_rows`, and
    /// least squares with up to `cap_rows` rows and columns (`cap_rows >= cap_cols` is not required).
    pub(crate) fn new(cap_rows: usize, cap_cols: usize) -> Self {
        let (r, c) = (cap_rows.max(1), cap_cols.max(1));
        let g = r.max(c);
        let req = StackReq::any_of(&[
            col_pivoting::factor::qr_in_place_scratch::<usize, f64>(
                r,
                c,
                1,
                Par::Seq,
                Default::default(),
            ),
            no_pivoting::factor::qr_in_place_scratch::<f64>(r, c, 1, Par::Seq, Default::default()),
            householder::apply_block_householder_sequence_on_the_left_in_place_scratch::<f64>(
                r, 1, r,
            ),
            llt::factor::cholesky_in_place_scratch::<f64>(g, Par::Seq, Default::default()),
            llt::solve::solve_in_place_scratch::<f64>(g, 1, Par::Seq),
        ]);
        Self {
            cap_rows: r,
            cap_cols: c,
            qr: Mat::zeros(r, c),
            coeff: Mat::zeros(1, r.min(c)),
            perm: vec![0; c],
            perm_inv: vec![0; c],
            gram: Mat::zeros(g, g),
            stack: MemBuffer::new(req),
        }
    }

    /// Writes into `out` (`r x (r - rank)`, its leading columns) an orthonormal basis of the
    /// orthogonal complement of the span of the columns of `a` (`r x m`) and returns the rank. With
    /// `pivoting`, columns whose pivot falls below `tol` times the largest are taken as dependent (a
    /// rank-revealing QR); without, `a` must have independent columns (the rank is `m`).
    pub(crate) fn complement(
        &mut self,
        a: MatRef<'_, f64>,
        pivoting: bool,
        tol: f64,
        mut out: MatMut<'_, f64>,
    ) -> usize {
        let (r, m) = (a.nrows(), a.ncols());
        debug_assert!(r <= self.cap_rows && m <= self.cap_cols);
        if m == 0 {
            out.rb_mut().submatrix_mut(0, 0, r, r).fill(0.0);
            for i in 0..r {
                out[(i, i)] = 1.0;
            }
            return 0;
        }
        let k = r.min(m);
        let mut qr = self.qr.as_mut().submatrix_mut(0, 0, r, m);
        qr.copy_from(a);
        let mut coeff = self.coeff.as_mut().submatrix_mut(0, 0, 1, k);
        let stack = MemStack::new(&mut self.stack);
        let rank = if pivoting {
            col_pivoting::factor::qr_in_place(
                qr.rb_mut(),
                coeff.rb_mut(),
                &mut self.perm[..m],
                &mut self.perm_inv[..m],
                Par::Seq,
                stack,
                Default::default(),
            );
            let top = qr[(0, 0)].abs();
            if top == 0.0 {
                0
            } else {
                (0..k).take_while(|&j| qr[(j, j)].abs() > tol * top).count()
            }
        } else {
            no_pivoting::factor::qr_in_place(
                qr.rb_mut(),
                coeff.rb_mut(),
                Par::Seq,
                stack,
                Default::default(),
            );
            k
        };
        let free = r - rank;
        let mut e = out.submatrix_mut(0, 0, r, free);
        e.fill(0.0);
        for j in 0..free {
            e[(rank + j, j)] = 1.0;
        }
        householder::apply_block_householder_sequence_on_the_left_in_place_with_conj(
            self.qr.as_ref().submatrix(0, 0, r, k),
            self.coeff.as_ref().submatrix(0, 0, 1, k),
            Conj::No,
            e,
            Par::Seq,
            MemStack::new(&mut self.stack),
        );
        rank
    }

    /// The minimiser `w` of `||B w - e||² + mu2 ||w||²` (`B` is `m x p`, `mu2 > 0` unless `B` has full
    /// rank), through the `m x m` system `(B Bᵀ + mu2 I) z = e`, `w = Bᵀ z` when `m <= p`, else the
    /// `p x p` normal equations. Returns `false` when the Cholesky factorization fails (a singular
    /// system: only with `mu2 = 0`).
    pub(crate) fn damped_lstsq(
        &mut self,
        b: MatRef<'_, f64>,
        e: &[f64],
        mu2: f64,
        w: &mut [f64],
        scratch: &mut [f64],
    ) -> bool {
        let (m, p) = (b.nrows(), b.ncols());
        if p == 0 {
            return true;
        }
        if m == 0 {
            w[..p].fill(0.0);
            return true;
        }
        let dual = m <= p;
        let g_dim = if dual { m } else { p };
        let mut g = self.gram.as_mut().submatrix_mut(0, 0, g_dim, g_dim);
        if dual {
            faer::linalg::matmul::matmul(
                g.rb_mut(),
                Accum::Replace,
                b,
                b.transpose(),
                1.0,
                Par::Seq,
            );
        } else {
            faer::linalg::matmul::matmul(
                g.rb_mut(),
                Accum::Replace,
                b.transpose(),
                b,
                1.0,
                Par::Seq,
            );
        }
        for i in 0..g_dim {
            g[(i, i)] += mu2;
        }
        if llt::factor::cholesky_in_place(
            g.rb_mut(),
            Default::default(),
            Par::Seq,
            MemStack::new(&mut self.stack),
            Default::default(),
        )
        .is_err()
        {
            return false;
        }
        let rhs = &mut scratch[..g_dim];
        if dual {
            rhs.copy_from_slice(&e[..m]);
        } else {
            // rhs = Bᵀ e.
            for (j, r) in rhs.iter_mut().enumerate() {
                *r = (0..m).map(|i| b[(i, j)] * e[i]).sum();
            }
        }
        llt::solve::solve_in_place(
            self.gram.as_ref().submatrix(0, 0, g_dim, g_dim),
            MatMut::from_column_major_slice_mut(rhs, g_dim, 1),
            Par::Seq,
            MemStack::new(&mut self.stack),
        );
        if dual {
            for (j, wj) in w[..p].iter_mut().enumerate() {
                *wj = (0..m).map(|i| b[(i, j)] * rhs[i]).sum();
            }
        } else {
            w[..p].copy_from_slice(rhs);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::Solve;

    fn random(r: usize, c: usize, seed: u64) -> Mat<f64> {
        // A small LCG: deterministic entries in [-1, 1].
        let mut s = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        Mat::from_fn(r, c, |_, _| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        })
    }

    #[test]
    fn complement_is_orthonormal_and_orthogonal() {
        // Rank-deficient span: 5 columns in R^9 of rank 3 (two are combinations); the complement has
        // 6 orthonormal columns orthogonal to all of them (to rounding, 1e-12).
        let mut d = Dense::new(9, 9);
        let base = random(9, 3, 1);
        let mut a = Mat::zeros(9, 5);
        for i in 0..9 {
            a[(i, 0)] = base[(i, 0)];
            a[(i, 1)] = base[(i, 1)];
            a[(i, 2)] = base[(i, 0)] - 2.0 * base[(i, 1)];
            a[(i, 3)] = base[(i, 2)];
            a[(i, 4)] = 0.5 * base[(i, 2)] + base[(i, 1)];
        }
        let mut out = Mat::zeros(9, 9);
        let rank = d.complement(a.as_ref(), true, 1e-10, out.as_mut());
        assert_eq!(rank, 3);
        let n = out.as_ref().submatrix(0, 0, 9, 6);
        let ntn = n.transpose() * n;
        let nta = n.transpose() * a.as_ref();
        for i in 0..6 {
            for j in 0..6 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((ntn[(i, j)] - want).abs() < 1e-12);
            }
            for j in 0..5 {
                assert!(nta[(i, j)].abs() < 1e-12);
            }
        }
        // Without pivoting on independent columns.
        let rank = d.complement(base.as_ref(), false, 0.0, out.as_mut());
        assert_eq!(rank, 3);
        let n = out.as_ref().submatrix(0, 0, 9, 6);
        let ntb = n.transpose() * base.as_ref();
        assert!((0..6).all(|i| (0..3).all(|j| ntb[(i, j)].abs() < 1e-12)));
    }

    #[test]
    fn damped_lstsq_matches_the_normal_equations() {
        // Both forms (wide: dual, tall: primal) against the dense normal equations solved by faer's
        // LU: 1e-10 relative (condition of B'B + mu I below 1e4 here).
        let mut d = Dense::new(12, 12);
        for (m, p) in [(4, 9), (11, 5)] {
            let b = random(m, p, 7 + m as u64);
            let e: Vec<f64> = (0..m).map(|i| (i as f64 * 0.7).sin()).collect();
            let mu2 = 1e-2;
            let mut w = vec![0.0; p];
            let mut scratch = vec![0.0; 12];
            assert!(d.damped_lstsq(b.as_ref(), &e, mu2, &mut w, &mut scratch));
            let mut h = b.transpose() * b.as_ref();
            for i in 0..p {
                h[(i, i)] += mu2;
            }
            let em = Mat::from_fn(m, 1, |i, _| e[i]);
            let rhs = b.transpose() * em.as_ref();
            let sol = h.partial_piv_lu().solve(&rhs);
            for j in 0..p {
                assert!((w[j] - sol[(j, 0)]).abs() < 1e-10 * (1.0 + sol[(j, 0)].abs()));
            }
        }
    }
}
