//! Solver settings (Clarabel's style: a plain struct with public fields and `Default`).
use serde::{Deserialize, Serialize};

use super::Regularization;
use crate::HessianMode;

/// Settings of the inner QP solves (the structured interior point and Clarabel).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QpSettings {
    /// Absolute duality-gap tolerance.
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance.
    pub tol_gap_rel: f64,
    /// Primal/dual feasibility tolerance.
    pub tol_feas: f64,
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Clarabel's iterative refinement of the KKT solves.
    pub iterative_refinement: bool,
    /// Clarabel's Ruiz equilibration.
    pub equilibrate: bool,
    /// Match the QP tolerance to the outer iteration: `clamp(0.01 * max(primal, stationarity), tol_gap_abs,
    /// loose_tol)`, so early SQP iterations do not pay for digits the line search throws away.
    pub adaptive_tolerance: bool,
    /// Loosest QP tolerance used by the adaptive rule.
    pub loose_tol: f64,
    /// Iterative refinement is enabled only for tolerances tighter than this.
    pub refine_below: f64,
    /// Clarabel's sparse LDL backend: `"qdldl"` or `"auto"` (the `faer` backend measured no faster here).
    pub linear_solver: String,
    /// Accept Clarabel's reduced-accuracy "almost solved" status as a step.
    pub accept_almost_solved: bool,
    /// Static regularization of the KKT diagonal: Clarabel's (its default, 1e-8); the structured interior
    /// point uses at least 1e-6 (see `ocp::qp`).
    #[serde(default = "default_static_regularization")]
    pub static_regularization: f64,
    /// The defined fallback for a QP that Clarabel ends in `NumericalError` or `InsufficientProgress`:
    /// the same QP is re-solved once with iterative refinement on and the static regularization raised
    /// to `retry_static_regularization`; the SQP log and the solution message say so. Near the optimum
    /// of the forces formulation several friction cones sit at their apex (zero contact force), the
    /// interior-point scaling of those cones degenerates and the LDL factorization of the KKT system
    /// loses its pivots at `1e-8`.
    #[serde(default = "default_true")]
    pub retry_on_failure: bool,
    /// Static regularization of the fallback solve.
    #[serde(default = "default_retry_static_regularization")]
    pub retry_static_regularization: f64,
    /// Which interior point solves the QPs.
    #[serde(default)]
    pub backend: QpBackend,
    /// Start each structured interior-point solve from the previous QP's solution, pulled a little
    /// into the cones' interiors, instead of from the cold start (one extra KKT solve). Successive SQP
    /// subproblems differ little, so this roughly halves the interior-point iterations of the bundled
    /// locomotion solves. A warm-started solve that fails is retried cold before Clarabel gets it.
    #[serde(default = "default_true")]
    pub warm_start: bool,
    /// Run the structured interior point's leaf eliminations (the point forces of the locomotion OCP)
    /// and its cone work on two threads, where the machine has two cores and the QP has enough of
    /// them. The results are bit for bit those of one thread.
    #[serde(default = "default_true")]
    pub parallel: bool,
}

/// The QP solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpBackend {
    /// stride's own interior point (Mehrotra, Nesterov-Todd scaling) on an envelope LDLᵀ of the KKT
    /// system in reverse Cuthill-McKee order: several times faster than a general sparse LDLᵀ on the
    /// banded multiple-shooting structure. A QP it does not solve (no convergence within its iteration
    /// cap, a breakdown, or an infeasible QP, which it cannot certify) goes to Clarabel.
    #[default]
    Structured,
    /// Clarabel only.
    Clarabel,
}

fn default_static_regularization() -> f64 {
    1e-8
}
fn default_retry_static_regularization() -> f64 {
    1e-7
}
fn default_true() -> bool {
    true
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            tol_gap_abs: 1e-10,
            tol_gap_rel: 1e-10,
            tol_feas: 1e-10,
            max_iter: 200,
            iterative_refinement: true,
            equilibrate: true,
            linear_solver: "qdldl".to_string(),
            adaptive_tolerance: true,
            loose_tol: 1e-7,
            refine_below: 1e-8,
            accept_almost_solved: true,
            static_regularization: default_static_regularization(),
            retry_on_failure: true,
            retry_static_regularization: default_retry_static_regularization(),
            backend: QpBackend::default(),
            warm_start: true,
            parallel: true,
        }
    }
}

/// Settings of the SQP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SqpSettings {
    /// Maximum number of SQP iterations (QP solves).
    pub max_iter: usize,
    /// Wall-clock limit in seconds.
    pub time_limit: f64,
    /// Tolerance on the scaled stationarity residual `||∇f - Jᵀλ||_∞ / s_d`.
    pub tol_stationarity: f64,
    /// Tolerance on the primal infeasibility (largest violation of any cone, gaps included).
    pub tol_feasibility: f64,
    /// Tolerance on the scaled complementarity `max |<λ_K, g_K>|` over inequality and SOC blocks.
    pub tol_complementarity: f64,
    /// How the Hessian is formed.
    pub hessian: HessianMode,
    /// How it is made PSD.
    pub regularization: Regularization,
    /// Constant Levenberg shift added to the diagonal (0 keeps Newton steps exact on LQ problems).
    pub levenberg: f64,
    /// Armijo sufficient-decrease constant of the line search.
    pub armijo: f64,
    /// Backtracking factor.
    pub backtrack: f64,
    /// Smallest step length tried before the line search gives up.
    pub min_step: f64,
    /// Try a second-order correction before shortening a rejected full step (Maratos effect).
    pub second_order_correction: bool,
    /// Initial l1 penalty parameter of the merit function (raised from the QP multipliers).
    pub penalty_init: f64,
    /// Inner QP settings.
    pub qp: QpSettings,
    /// Evaluate the transcription's intervals on two threads (see
    /// [`crate::Workspace::set_parallel`]); read when the solver is built. Results agree with one
    /// thread's to rounding.
    #[serde(default = "default_true")]
    pub parallel_evaluation: bool,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            max_iter: 100,
            time_limit: f64::INFINITY,
            tol_stationarity: 1e-6,
            tol_feasibility: 1e-8,
            tol_complementarity: 1e-6,
            hessian: HessianMode::Exact,
            regularization: Regularization::default(),
            levenberg: 0.0,
            armijo: 1e-4,
            backtrack: 0.5,
            min_step: 1e-10,
            second_order_correction: true,
            penalty_init: 1.0,
            qp: QpSettings::default(),
            parallel_evaluation: true,
        }
    }
}
