//! What a solve returns: a status (never an error for a solver outcome), the primal-dual point,
//! residuals, per-iteration statistics and the time split of thesis Table 4.1.
use serde::{Deserialize, Serialize};

use crate::Guess;

/// How a solve ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub enum SqpStatus {
    /// The scaled KKT residuals are below the tolerances.
    Converged,
    /// `max_iter` iterations were done without convergence.
    MaxIterations,
    /// `time_limit` was reached.
    TimeLimit,
    /// The constraints cannot be satisfied locally: the infeasibility cannot be reduced further.
    LocallyInfeasible,
    /// Clarabel could not solve a subproblem; its status is kept.
    QpFailure {
        /// Clarabel's status, as text.
        qp_status: String,
    },
    /// NaN or infinity in user functions, or a line search that found no acceptable step.
    NumericalError,
}

impl SqpStatus {
    /// Whether the solve converged.
    pub fn is_converged(&self) -> bool {
        matches!(self, SqpStatus::Converged)
    }
}

/// Scaled KKT residuals at a point.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct KktResiduals {
    /// `||∇f - Jᵀλ||_∞ / (s_d max(1, ||∇f||_∞))`: IPOPT's multiplier scaling
    /// `s_d = max(100, ||λ||_1 / m) / 100`, made relative to the gradient's size.
    pub stationarity: f64,
    /// Largest violation of any constraint row or cone.
    pub primal: f64,
    /// Largest `|<λ_K, g_K>|` over inequality rows and Lorentz cones, scaled by `s_d`.
    pub complementarity: f64,
}

/// One row of the iteration table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SqpInfo {
    /// Iteration number (0 is the starting point).
    pub iter: usize,
    /// Objective value.
    pub objective: f64,
    /// KKT residuals at the iterate.
    pub residuals: KktResiduals,
    /// Largest eigenvalue shift added by the regularization (0 if none).
    pub regularization: f64,
    /// Step length taken after this row (0 before any step).
    pub step: f64,
    /// Interior-point iterations of the QP solved at this iterate.
    pub qp_iterations: u32,
    /// Whether the elastic (relaxed) QP was used.
    pub elastic: bool,
    /// Seconds since the start of the solve.
    pub time: f64,
}

/// Where the time went (seconds), the columns of thesis Table 4.1.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SqpTiming {
    /// Whole solve.
    pub total: f64,
    /// QP solves (setup included).
    pub qp: f64,
    /// Sensitivities: derivative evaluations of the transcription.
    pub derivatives: f64,
    /// Function values in the line search.
    pub line_search: f64,
}

impl SqpTiming {
    /// Time outside QP solves and derivative evaluations.
    pub fn other(&self) -> f64 {
        (self.total - self.qp - self.derivatives).max(0.0)
    }
}

/// The result of a solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SqpSolution {
    /// How the solve ended.
    pub status: SqpStatus,
    /// A sentence saying why (names the constraint group, phase or interval concerned).
    pub message: String,
    /// Objective value at the returned point.
    pub objective: f64,
    /// Node states, controls, durations and parameters at the returned point.
    pub trajectory: Guess,
    /// The decision vector (see [`crate::Layout`]).
    pub z: Vec<f64>,
    /// Constraint multipliers, one per row (Clarabel's convention `∇f - Jᵀλ = 0`).
    pub multipliers: Vec<f64>,
    /// Final KKT residuals.
    pub residuals: KktResiduals,
    /// Number of SQP iterations (QP solves).
    pub iterations: usize,
    /// Time split.
    pub timing: SqpTiming,
    /// The iteration table.
    pub info: Vec<SqpInfo>,
    /// QPs of this run that the structured interior point handed to Clarabel ([`crate::QpBackend`]).
    #[serde(default)]
    pub qp_handoffs: usize,
    /// Clarabel solves of this run that broke down and were solved again with the safe settings
    /// ([`crate::QpSettings::retry_on_failure`]).
    #[serde(default)]
    pub qp_retries: usize,
    /// Steps of this run from the phase-1 problem, after an elastic QP came back unbounded
    /// ([`crate::qp::ConicQp::load_phase_one`]).
    #[serde(default)]
    pub phase_one_steps: usize,
}
