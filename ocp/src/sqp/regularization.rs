//! Making the QP Hessian positive semidefinite, visibly (acados' "regularization" module).
//!
//! Each dense Hessian block (one per shooting interval, node or transition) is made PSD on its own, so
//! their sum is PSD. A block that passes a Cholesky test (with a tiny relative shift that tolerates
//! semidefinite Gauss-Newton blocks) is left untouched and costs no allocation; an indefinite block
//! has its eigenvalues projected up to `min_eigenvalue` (acados' "project") or mirrored. A Levenberg
//! shift `levenberg * I` may be added on the whole diagonal on top.
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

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
    pub fn apply(&self, block: &mut [f64], n: usize, scratch: &mut Vec<f64>) -> f64 {
        let (min_eigenvalue, mirror) = match *self {
            Regularization::EigenProjection { min_eigenvalue }
            | Regularization::Convexify { min_eigenvalue } => (min_eigenvalue, false),
            Regularization::Mirror { min_eigenvalue } => (min_eigenvalue, true),
            Regularization::None => return 0.0,
        };
        if block.iter().all(|v| *v == 0.0) {
            return 0.0;
        }
        if scratch.len() < n * n {
            scratch.resize(n * n, 0.0);
        }
        if is_psd(block, n, scratch) {
            return 0.0;
        }
        // Symmetrize, decompose, clip eigenvalues, rebuild. Only indefinite blocks get here.
        let m = DMatrix::from_fn(n, n, |i, j| 0.5 * (block[i * n + j] + block[j * n + i]));
        let eig = m.symmetric_eigen();
        let mut shift: f64 = 0.0;
        let vals = eig.eigenvalues.map(|l| {
            let target = if mirror {
                l.abs().max(min_eigenvalue)
            } else {
                l.max(min_eigenvalue)
            };
            shift = shift.max(target - l);
            target
        });
        let r = &eig.eigenvectors * DMatrix::from_diagonal(&vals) * eig.eigenvectors.transpose();
        for i in 0..n {
            for j in 0..n {
                block[i * n + j] = r[(i, j)];
            }
        }
        shift
    }
}
