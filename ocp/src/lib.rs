//! # ocp: domain-agnostic optimal control by direct multiple shooting
//!
//! A user states a multi-phase optimal control problem (thesis eq. 4.9)
//!
//! ```text
//! min  Σ_s ∫_{t_s}^{t_s+T_s} l_s(x, u, p) dt + Σ_s m_s(x(t_s + T_s), u, p)
//! s.t. x' = f_s(x, u, p)                      on each phase s (its own dynamics)
//!      g(x, u, p) ∈ K                          path, initial and terminal constraints, K a cone
//!      x(0) = x_0,  bounds on x, u, T_s, p,   transitions between phases (continuity by default)
//! ```
//!
//! in Rust with no derivatives: [`Dynamics`] and [`Function`] are written once, generic over
//! [`Scalar`], and num-dual differentiates them. The [`transcription`] turns the problem into a sparse
//! NLP by multiple shooting with RK4 (running costs integrated by the same RK4, see [`integrators`]),
//! with fixed sparsity patterns and in-place evaluation. Cones are data ([`Cone`]): zero,
//! nonnegative and second-order, so friction cones and similar constraints stay exact.
//!
//! ```
//! use ocp::{Cone, Dynamics, Function, Phase, Problem, Scalar};
//!
//! struct DoubleIntegrator;
//! impl Dynamics for DoubleIntegrator {
//!     fn nx(&self) -> usize { 2 }
//!     fn nu(&self) -> usize { 1 }
//!     fn eval<D: Scalar>(&self, x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
//!         dx[0] = x[1];
//!         dx[1] = u[0];
//!     }
//! }
//! /// Residual `u`: the running cost is ∫ u² dt.
//! struct Effort;
//! impl Function for Effort {
//!     fn dim(&self) -> usize { 1 }
//!     fn eval<D: Scalar>(&self, _x: &[D], u: &[D], _p: &[D], r: &mut [D]) { r[0] = u[0]; }
//! }
//! /// Terminal constraint: at rest at position 1.
//! struct AtRest;
//! impl Function for AtRest {
//!     fn dim(&self) -> usize { 2 }
//!     fn eval<D: Scalar>(&self, x: &[D], _u: &[D], _p: &[D], g: &mut [D]) {
//!         g[0] = x[0] - 1.0;
//!         g[1] = x[1];
//!     }
//! }
//! let problem = Problem::builder()
//!     .phase(
//!         Phase::new("move", DoubleIntegrator, 20)
//!             .duration(2.0)
//!             .running_least_squares("effort", Effort, &[1.0])
//!             .terminal_constraint("rest", AtRest, Cone::Zero(2)),
//!     )
//!     .initial_state(&[0.0, 0.0])
//!     .build()
//!     .unwrap();
//! assert_eq!(problem.phases()[0].intervals(), 20);
//! ```
#![warn(missing_docs)]
// Index loops over several parallel arrays read better than zipped iterators in numerical kernels.
#![allow(clippy::needless_range_loop)]

pub mod autodiff;
pub mod benchmarks;
mod error;
#[cfg(feature = "fault-injection")]
pub mod fault;
mod helper_thread;
pub mod integrators;
pub mod problem;
pub mod qp;
pub mod serde_inf;
pub mod sqp;
pub mod suite;
pub mod transcription;

pub use autodiff::Scalar;
pub use error::{OcpError, Result};
pub use problem::{
    Affine, Cone, ControlParametrization, Duration, Dynamics, Function, Guess, Phase, PhaseGuess,
    Problem, ProblemBuilder, ProblemLimits, TerminalFunction,
};
pub use qp::{QpBackend, QpSettings};
pub use sqp::{
    Regularization, RegularizationScratch, Sqp, SqpInfo, SqpSettings, SqpSolution, SqpStatus,
    SqpTiming,
};
pub use transcription::{EvalRequest, HessianMode, Layout, RowBlock, Transcription, Workspace};
