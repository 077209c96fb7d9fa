//! The error type of the `ocp` crate: bad input is an error; a solver outcome is a status, not an error.
use thiserror::Error;

/// Everything that can be wrong with a problem, a guess or an evaluation request.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum OcpError {
    /// A vector or function has the wrong size.
    #[error("{what}: expected dimension {expected}, got {got}")]
    DimensionMismatch {
        /// The item (phase, term, field) that is wrong.
        what: String,
        /// The dimension the problem requires.
        expected: usize,
        /// The dimension that was given.
        got: usize,
    },
    /// A number that must be finite is NaN or infinite (bounds may be infinite, never NaN).
    #[error("{what}: non-finite value {value} at index {index}")]
    NotFinite {
        /// The item holding the value.
        what: String,
        /// Position in the vector.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A lower bound exceeds its upper bound.
    #[error("{what}: lower bound {lower} > upper bound {upper} at index {index}")]
    InvertedBounds {
        /// The bounded item.
        what: String,
        /// Position in the vector.
        index: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A value that is invalid for a reason other than the above (zero intervals, negative duration...).
    #[error("{what}: invalid value {value}: {reason}")]
    InvalidValue {
        /// The item holding the value.
        what: String,
        /// The value, printed.
        value: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A problem without phases, or a structural inconsistency between phases.
    #[error("invalid problem structure: {0}")]
    Structure(String),
    /// A size derived from the input exceeds its limit ([`crate::ProblemLimits`]); nothing of that size
    /// was allocated.
    #[error(
        "{what} = {value} exceeds the limit {limit} (`ProblemLimits::{limit_name}`; `stride ... --limit {limit_name}=N` raises it)"
    )]
    TooLarge {
        /// The quantity and where it comes from.
        what: String,
        /// Its value.
        value: u128,
        /// The limit.
        limit: usize,
        /// The field of [`crate::ProblemLimits`] holding the limit.
        limit_name: &'static str,
    },
    /// A user function produced NaN or infinity during evaluation.
    #[error("non-finite value in {term} at phase {phase} ('{phase_name}'), {location}")]
    NonFiniteEvaluation {
        /// Phase index.
        phase: usize,
        /// Phase name.
        phase_name: String,
        /// Interval or node where it happened.
        location: String,
        /// The function (dynamics, cost or constraint name).
        term: String,
    },
}

/// Short alias used throughout the crate.
pub type Result<T> = std::result::Result<T, OcpError>;

/// Checks that `v` has `n` entries, all finite.
pub(crate) fn check_vector(what: &str, v: &[f64], n: usize) -> Result<()> {
    if v.len() != n {
        return Err(OcpError::DimensionMismatch {
            what: what.to_string(),
            expected: n,
            got: v.len(),
        });
    }
    if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(OcpError::NotFinite {
            what: what.to_string(),
            index,
            value,
        });
    }
    Ok(())
}

/// Checks a pair of bound vectors: right sizes, no NaN (infinities allowed), lower <= upper.
pub(crate) fn check_bounds(what: &str, lower: &[f64], upper: &[f64], n: usize) -> Result<()> {
    for (name, v) in [("lower", lower), ("upper", upper)] {
        if v.len() != n {
            return Err(OcpError::DimensionMismatch {
                what: format!("{what} ({name})"),
                expected: n,
                got: v.len(),
            });
        }
        if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| x.is_nan()) {
            return Err(OcpError::NotFinite {
                what: format!("{what} ({name})"),
                index,
                value,
            });
        }
    }
    for (index, (&l, &u)) in lower.iter().zip(upper).enumerate() {
        if l > u {
            return Err(OcpError::InvertedBounds {
                what: what.to_string(),
                index,
                lower: l,
                upper: u,
            });
        }
    }
    Ok(())
}
