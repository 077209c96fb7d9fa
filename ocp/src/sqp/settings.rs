//! SQP settings (Clarabel's style: a plain struct with public fields and `Default`); the QP's own
//! settings live beside the QP solvers (`crate::qp::QpSettings`).
use serde::{Deserialize, Serialize};

use super::Regularization;
use crate::HessianMode;
use crate::qp::QpSettings;

/// Settings of the SQP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SqpSettings {
    /// Maximum number of SQP iterations (QP solves).
    pub max_iter: usize,
    /// Wall-clock limit in seconds (`+inf`, written `null` in JSON: no limit). Checked before each
    /// iteration: a solve stops with [`crate::SqpStatus::TimeLimit`] at the first iteration that
    /// starts past it.
    #[serde(with = "crate::serde_inf")]
    #[schemars(with = "Option<f64>")]
    pub time_limit: f64,
    /// Tolerance on the scaled stationarity residual `||∇f - Jᵀλ||_∞ / s_d`.
    pub tol_stationarity: f64,
    /// Tolerance on the primal infeasibility (largest violation of any cone, gaps included).
    pub tol_feasibility: f64,
    /// Tolerance on the scaled complementarity `max |<λ_K, g_K>|` over inequality and SOC blocks.
    pub tol_complementarity: f64,
    /// Once the residuals meet their tolerances, convergence is confirmed by one more QP: its step
    /// must change the objective by at most `tol_objective_change * (1 + |f|)` (else it is taken and
    /// the solve goes on; with the structured interior point that QP is solved by it alone, and
    /// where it fails the residuals decide). The residuals alone, scaled by the gradient's largest
    /// entry, passed on a minimum-time problem with N = 100 controls 1e-6 above its optimum. `+inf`
    /// skips the check.
    #[serde(default = "default_tol_objective_change", with = "crate::serde_inf")]
    #[schemars(with = "Option<f64>")]
    pub tol_objective_change: f64,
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
    /// After 3 consecutive steps shorter than 0.1, take the next full step the line search rejects
    /// and return to the point before it unless the merit function has decreased enough within 3
    /// iterations (a watchdog, Chamberlain et al. 1982). Off by default: on the suite's problems at
    /// N = 100 it shortened no solve (their runs of short steps come from a heavily modified Hessian,
    /// along which the full step is no better) and cost the cart-pole swing-up 4 iterations.
    #[serde(default)]
    pub watchdog: bool,
    /// Initial l1 penalty parameter of the merit function (raised from the QP multipliers, lowered
    /// back to twice them, never below this value, once the iterate is nearly feasible).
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
            tol_objective_change: default_tol_objective_change(),
            hessian: HessianMode::Exact,
            regularization: Regularization::default(),
            levenberg: 0.0,
            armijo: 1e-4,
            backtrack: 0.5,
            min_step: 1e-10,
            second_order_correction: true,
            watchdog: false,
            penalty_init: 1.0,
            qp: QpSettings::default(),
            parallel_evaluation: true,
        }
    }
}

fn default_tol_objective_change() -> f64 {
    1e-8
}

fn default_true() -> bool {
    true
}
