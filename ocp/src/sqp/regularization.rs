//! Making the QP Hessian positive semidefinite, visibly (acados' "regularization" module).
//!
//! Each dense Hessian block (one per shooting interval, node or transition) is made PSD on its own, so
//! their sum is PSD. A block that passes a Cholesky test (with a tiny relative shift that tolerates
//! semidefinite Gauss-Newton blocks) is left untouched; an indefinite block has its eigenvalues
//! projected up to `min_eigenvalue` (acados' "project") or mirrored, by faer's self-adjoint
//! eigendecomposition in a [`RegularizationScratch`] sized for the largest block, so neither path
//! allocates once the scratch has grown. A Levenberg shift `levenberg * I` may be added on the whole
//! diagonal on top.
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{ComputeEigenvectors, self_adjoint_evd, self_adjoint_evd_scratch};
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Mat, Par};
use serde::{Deserialize, Serialize};

/// Work space of [`Regularization::apply`]: the Cholesky test's factor and the eigendecomposition's
/// matrices and stack, grown to the largest block seen (then reused without allocating).
pub struct RegularizationScratch {
    cap: usize,
    chol: Vec<f64>,
    /// Rows of the block that hold a nonzero (the eigendecomposition's indices).
    active: Vec<usize>,
    a: Mat<f64>,
    u: Mat<f64>,
    s: Mat<f64>,
    stack: Option<MemBuffer>,
}

impl Default for RegularizationScratch {
    fn default() -> Self {
        Self {
            cap: 0,
            chol: Vec::new(),
            active: Vec::new(),
            a: Mat::zeros(0, 0),
            u: Mat::zeros(0, 0),
            s: Mat::zeros(0, 1),
            stack: None,
        }
    }
}

impl std::fmt::Debug for RegularizationScratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RegularizationScratch")
            .field("capacity", &self.cap)
            .finish()
    }
}

impl RegularizationScratch {
    fn ensure(&mut self, n: usize) {
        if n <= self.cap && self.stack.is_some() {
            return;
        }
        self.cap = n.max(self.cap);
        let n = self.cap;
        self.chol = vec![0.0; n * n];
        self.active = Vec::with_capacity(n);
        self.a = Mat::zeros(n, n);
        self.u = Mat::zeros(n, n);
        self.s = Mat::zeros(n, 1);
        self.stack = Some(MemBuffer::new(self_adjoint_evd_scratch::<f64>(
            n,
            ComputeEigenvectors::Yes,
            Par::Seq,
            Default::default(),
        )));
    }
}

/// How the Hessian is made positive semidefinite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub enum Regularization {
    /// Project each indefinite block's eigenvalues to at least `min_eigenvalue`.
    EigenProjection {
        /// Floor for the projected eigenvalues.
        min_eigenvalue: f64,
    },
    /// Replace each indefinite block's eigenvalues by their absolute values, floored at
    /// `min_eigenvalue` (keeps the magnitude of the curvature; acados' "mirror").
    Mirror {
        /// Floor for the mirrored eigenvalues.
        min_eigenvalue: f64,
    },
    /// Sparsity-preserving convexification (Verschueren et al. 2017, acados' `CONVEXIFY`): a Riccati
    /// recursion moves curvature between consecutive stages so that every stage block is PSD while the
    /// QP is unchanged on the linearized dynamics. Keeps Newton's superlinear convergence where the
    /// reduced Hessian is positive definite (the log's regularization column then shows nothing).
    /// For single-phase problems with a fixed initial state, piecewise-constant controls and no free
    /// duration or parameters; other problems, and iterates where the reduced Hessian is not
    /// positive definite, fall back to [`Regularization::EigenProjection`] with this floor.
    Convexify {
        /// Floor of the fallback eigenvalue projection.
        min_eigenvalue: f64,
    },
    /// [`Regularization::Convexify`] where it applies, and otherwise (free durations, global
    /// parameters, several phases, iterates where its Riccati test fails) the exact Hessian
    /// wherever the QP's KKT matrix on its equality rows and the rows active at the last QP's
    /// solution has the right inertia, else the smallest shift `γ I` of IPOPT's inertia-correction
    /// search that gives it (the inertia read off the structured interior point's own LDLᵀ). Newton
    /// steps where the reduced Hessian is positive definite, hence superlinear convergence on
    /// free-time problems; a step shorter than 0.5 pauses it in favour of the per-block projection
    /// with this floor, until three full steps (see `sqp::inertia`). Needs the structured
    /// interior point (with Clarabel as the backend it is the projection).
    InertiaCorrection {
        /// Floor of the fallback eigenvalue projection.
        min_eigenvalue: f64,
    },
    /// Leave the blocks as they are (only valid when they are known to be PSD, e.g. pure Gauss-Newton).
    None,
}

impl Default for Regularization {
    fn default() -> Self {
        Regularization::Convexify {
            min_eigenvalue: 1e-8,
        }
    }
}

/// In-place Cholesky test of `a + shift I` (row-major, `n x n`) using `scratch` (`n * n`).
fn is_psd(a: &[f64], n: usize, scratch: &mut [f64]) -> bool {
    let scale = (0..n)
        .fold(0.0f64, |m, i| m.max(a[i * n + i].abs()))
        .max(1e-300);
    let shift = 1e-12 * scale;
    let l = &mut scratch[..n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                let d = s + shift;
                // A NaN pivot fails the test too.
                if d.is_nan() || d <= 0.0 {
                    return false;
                }
                l[i * n + i] = d.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    true
}

/// Whether a dense `n x n` Hessian block (row-major) is positive semidefinite, by the Cholesky test
/// of [`Regularization::apply`] (which leaves such a block untouched). Does not change the block.
pub(crate) fn block_is_psd(block: &[f64], n: usize, scratch: &mut RegularizationScratch) -> bool {
    if block.iter().all(|v| *v == 0.0) {
        return true;
    }
    scratch.ensure(n);
    is_psd(block, n, &mut scratch.chol)
}

impl Regularization {
    /// Regularizes one block in place; returns the largest eigenvalue shift applied (0 if none).
    pub fn apply(&self, block: &mut [f64], n: usize, scratch: &mut RegularizationScratch) -> f64 {
        let (min_eigenvalue, mirror) = match *self {
            Regularization::EigenProjection { min_eigenvalue }
            | Regularization::Convexify { min_eigenvalue }
            | Regularization::InertiaCorrection { min_eigenvalue } => (min_eigenvalue, false),
            Regularization::Mirror { min_eigenvalue } => (min_eigenvalue, true),
            Regularization::None => return 0.0,
        };
        if block.iter().all(|v| *v == 0.0) {
            return 0.0;
        }
        // A shift large enough for any eigenvalue of a non-finite block would be meaningless (and
        // the eigendecomposition does not reliably fail on NaN): leave the block, report an infinite
        // shift.
        if !block.iter().all(|v| v.is_finite()) {
            return f64::INFINITY;
        }
        scratch.ensure(n);
        if is_psd(block, n, &mut scratch.chol) {
            return 0.0;
        }
        // Symmetrize, decompose, clip eigenvalues, rebuild. Only indefinite blocks get here.
        // Rows and columns that are all zero span eigenvectors of eigenvalue 0 by themselves: only the
        // others go through the eigendecomposition (a cost on a few states and the controls leaves
        // most of an interval's block empty), and each empty row gets its clipped eigenvalue on the
        // diagonal, exactly as the full decomposition would give it.
        let RegularizationScratch {
            a,
            u,
            s,
            stack,
            active,
            ..
        } = scratch;
        active.clear();
        active.extend(
            (0..n).filter(|&i| (0..n).any(|j| block[i * n + j] != 0.0 || block[j * n + i] != 0.0)),
        );
        let k = active.len();
        let mut a = a.as_mut().submatrix_mut(0, 0, k, k);
        for (ai, &i) in active.iter().enumerate() {
            for (aj, &j) in active.iter().enumerate() {
                a[(ai, aj)] = 0.5 * (block[i * n + j] + block[j * n + i]);
            }
        }
        let mut u = u.as_mut().submatrix_mut(0, 0, k, k);
        let s = s.as_mut().col_mut(0).subrows_mut(0, k);
        let stack = MemStack::new(stack.as_mut().expect("scratch grown above"));
        if self_adjoint_evd(
            a.rb(),
            s.as_diagonal_mut(),
            Some(u.rb_mut()),
            Par::Seq,
            stack,
            Default::default(),
        )
        .is_err()
        {
            // No convergence (non-finite entries): a shift large enough for any eigenvalue of a finite
            // block would be meaningless, so leave the block and report an infinite shift.
            return f64::INFINITY;
        }
        // Only the clipped eigenvalues change: A_sym + Σ (target - λ) u uᵀ over them, a low-rank
        // update (an indefinite Gauss-Newton block has a few negative directions, from the general
        // cost terms), instead of rebuilding U diag Uᵀ.
        for i in 0..n {
            for j in 0..i {
                let m = 0.5 * (block[i * n + j] + block[j * n + i]);
                block[i * n + j] = m;
                block[j * n + i] = m;
            }
        }
        let clip = |l: f64| {
            if mirror {
                l.abs().max(min_eigenvalue)
            } else {
                l.max(min_eigenvalue)
            }
        };
        let mut shift: f64 = 0.0;
        let empty = clip(0.0);
        if k < n && empty != 0.0 {
            let mut next = active.iter().peekable();
            for i in 0..n {
                if next.peek() == Some(&&i) {
                    next.next();
                } else {
                    block[i * n + i] += empty;
                    shift = shift.max(empty);
                }
            }
        }
        let (u, vals) = (scratch.u.as_ref(), scratch.s.as_ref());
        let active = &scratch.active;
        for e in 0..k {
            let l = vals[(e, 0)];
            let d = clip(l) - l;
            if d == 0.0 {
                continue;
            }
            shift = shift.max(d);
            let ue = u.col(e);
            for (ai, &i) in active.iter().enumerate() {
                let di = d * ue[ai];
                for (aj, &j) in active.iter().enumerate() {
                    block[i * n + j] += di * ue[aj];
                }
            }
        }
        shift
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 5 x 5 block whose rows 1 and 3 are empty and whose other rows hold
    /// `[[1, 2, 0], [2, 1, 0], [0, 0, 3]]` (eigenvalues 3, 3 and -1, the last along (1, -1, 0)/√2).
    fn block_with_empty_rows() -> Vec<f64> {
        let active = [0usize, 2, 4];
        let sub = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 3.0]];
        let mut b = vec![0.0; 25];
        for (a, &i) in active.iter().enumerate() {
            for (c, &j) in active.iter().enumerate() {
                b[i * 5 + j] = sub[a][c];
            }
        }
        b
    }

    #[test]
    fn a_non_finite_block_is_left_alone_with_an_infinite_shift() {
        // NaN in a row the decomposition would skip as well as in one it would use: the block is not
        // touched and the log shows an infinite shift, for both kinds of clipping.
        let mut scratch = RegularizationScratch::default();
        for bad in [f64::NAN, f64::INFINITY] {
            for at in [0usize, 5 + 1] {
                let mut b = block_with_empty_rows();
                b[at] = bad;
                let before = b.clone();
                for reg in [
                    Regularization::EigenProjection {
                        min_eigenvalue: 1e-8,
                    },
                    Regularization::Mirror {
                        min_eigenvalue: 1e-8,
                    },
                ] {
                    assert_eq!(reg.apply(&mut b, 5, &mut scratch), f64::INFINITY);
                    let same = b
                        .iter()
                        .zip(&before)
                        .all(|(x, y)| x.to_bits() == y.to_bits());
                    assert!(same, "{reg:?}: the block must stay as it was");
                }
            }
        }
    }

    #[test]
    fn empty_rows_are_clipped_like_the_full_decomposition() {
        // Closed forms: projecting -1 to δ adds (1 + δ) u uᵀ with u = (1, -1)/√2 on rows 0 and 2;
        // mirroring adds 2 u uᵀ; the empty rows' eigenvalue 0 becomes δ on their diagonal in both.
        // Tolerance 1e-12: a 3 x 3 eigendecomposition is accurate to a few ulps of its norm (3).
        let delta = 1e-8;
        let mut scratch = RegularizationScratch::default();
        for (reg, add) in [
            (
                Regularization::EigenProjection {
                    min_eigenvalue: delta,
                },
                1.0 + delta,
            ),
            (
                Regularization::Mirror {
                    min_eigenvalue: delta,
                },
                2.0,
            ),
        ] {
            let mut b = block_with_empty_rows();
            let mut expected = b.clone();
            for (i, j, sign) in [(0, 0, 1.0), (2, 2, 1.0), (0, 2, -1.0), (2, 0, -1.0)] {
                expected[i * 5 + j] += sign * 0.5 * add;
            }
            expected[5 + 1] = delta;
            expected[3 * 5 + 3] = delta;
            let shift = reg.apply(&mut b, 5, &mut scratch);
            assert!((shift - add).abs() < 1e-12, "{reg:?}: shift {shift}");
            for (k, (x, y)) in b.iter().zip(&expected).enumerate() {
                assert!((x - y).abs() < 1e-12, "{reg:?}: entry {k}: {x} vs {y}");
            }
        }
    }
}
