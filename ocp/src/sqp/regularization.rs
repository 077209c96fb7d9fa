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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
                if d <= 0.0 {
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

impl Regularization {
    /// Regularizes one block in place; returns the largest eigenvalue shift applied (0 if none).
    pub fn apply(&self, block: &mut [f64], n: usize, scratch: &mut RegularizationScratch) -> f64 {
        let (min_eigenvalue, mirror) = match *self {
            Regularization::EigenProjection { min_eigenvalue }
            | Regularization::Convexify { min_eigenvalue } => (min_eigenvalue, false),
            Regularization::Mirror { min_eigenvalue } => (min_eigenvalue, true),
            Regularization::None => return 0.0,
        };
        if block.iter().all(|v| *v == 0.0) {
            return 0.0;
        }
        scratch.ensure(n);
        if is_psd(block, n, &mut scratch.chol) {
            return 0.0;
        }
        // Symmetrize, decompose, clip eigenvalues, rebuild. Only indefinite blocks get here.
        let RegularizationScratch { a, u, s, stack, .. } = scratch;
        let mut a = a.as_mut().submatrix_mut(0, 0, n, n);
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = 0.5 * (block[i * n + j] + block[j * n + i]);
            }
        }
        let mut u = u.as_mut().submatrix_mut(0, 0, n, n);
        let s = s.as_mut().col_mut(0).subrows_mut(0, n);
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
        let mut shift: f64 = 0.0;
        let (u, vals) = (scratch.u.as_ref(), scratch.s.as_ref());
        for k in 0..n {
            let l = vals[(k, 0)];
            let target = if mirror {
                l.abs().max(min_eigenvalue)
            } else {
                l.max(min_eigenvalue)
            };
            let d = target - l;
            if d == 0.0 {
                continue;
            }
            shift = shift.max(d);
            let uk = u.col(k);
            for i in 0..n {
                let di = d * uk[i];
                for j in 0..n {
                    block[i * n + j] += di * uk[j];
                }
            }
        }
        shift
    }
}
