//! Upper bounds on the sizes of a problem, checked before anything of that size is allocated.
//!
//! Every size of a transcription (variables, rows, Jacobian and Hessian storage, RK4 stages) follows
//! from numbers a user writes (intervals, substeps, dimensions): a typo such as `"substeps":
//! 18446744073709551615` must become an error that names the quantity, not a failed allocation of
//! terabytes. [`ProblemBuilder::build`](super::ProblemBuilder::build) checks the problem's own sizes
//! and [`Transcription::try_new`](crate::Transcription::try_new) those of the transcription, each
//! against the problem's [`ProblemLimits`] (raise a field to admit a larger problem).
use serde::{Deserialize, Serialize};

use crate::error::{OcpError, Result};

/// Size limits of a problem and its transcription (Clarabel-style plain settings with `Default`).
///
/// The defaults admit problems far larger than the locomotion OCPs of the thesis (a few thousand
/// intervals, 4 RK4 steps each) while keeping one evaluation workspace under a few GB.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct ProblemLimits {
    /// Shooting intervals over all phases.
    pub max_intervals: usize,
    /// RK4 steps per shooting interval.
    pub max_substeps: usize,
    /// RK4 steps over all intervals (`Σ intervals × substeps`): the work of one evaluation.
    pub max_rk4_steps: usize,
    /// Decision variables of the NLP.
    pub max_variables: usize,
    /// Constraint rows of the NLP.
    pub max_rows: usize,
    /// Stored Jacobian and Hessian entries of the transcription (dense blocks included), in f64.
    pub max_entries: usize,
}

impl Default for ProblemLimits {
    fn default() -> Self {
        Self {
            max_intervals: 1_000_000,
            max_substeps: 1_000,
            max_rk4_steps: 20_000_000,
            max_variables: 20_000_000,
            max_rows: 40_000_000,
            max_entries: 400_000_000,
        }
    }
}

impl ProblemLimits {
    /// Errors with [`OcpError::TooLarge`] when `value` exceeds `limit`.
    ///
    /// `what` names the quantity (and where it comes from), `limit_name` the field of
    /// [`ProblemLimits`] that bounds it.
    ///
    /// # Errors
    /// [`OcpError::TooLarge`].
    pub fn check(what: &str, value: u128, limit: usize, limit_name: &'static str) -> Result<()> {
        if value > limit as u128 {
            return Err(OcpError::TooLarge {
                what: what.to_string(),
                value,
                limit,
                limit_name,
            });
        }
        Ok(())
    }
}

/// `a * b` without overflow (sizes are compared in `u128`, so a product of two `usize` is exact).
pub(crate) fn mul(a: usize, b: usize) -> u128 {
    a as u128 * b as u128
}
