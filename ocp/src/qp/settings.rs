//! Settings of the QP solves (Clarabel's style: a plain struct with public fields and `Default`).
use serde::{Deserialize, Serialize};

/// Settings of the inner QP solves (the structured interior point and Clarabel).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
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
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
#[serde(deny_unknown_fields)]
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
