//! The centroidal wrench cone (CWC) of a contact phase and its Lorentz approximations (thesis §4.4).
//!
//! Wrenches are `y = (f_c, tau_c)` in world frame, `tau_c = sum_k p_k x f_k` about the world origin (eq. 4.5),
//! and the CWC is the Minkowski sum of the contact points' friction cones mapped to wrenches (eq. 4.7).
//!
//! - [`WrenchRays`]: the generator rays `(r, p x r)` of the linearized CWC, `r` the rays of each point's
//!   inscribed friction pyramid (they lie on the Lorentz cones' surfaces, so linearized ⊂ exact).
//! - [`LorentzApproximation`]: the outer Lorentz cone by the four steps of §4.4.2 (Fig. 4.6) and the inner
//!   cone of §4.4.3, as plain data for one `SecondOrderConeT(6)` constraint `(alpha d'y, L (I - d d') y)`.
//! - [`ExactCwc`], [`LinearCwc`]: membership in the exact CWC (an SOCP feasibility problem) and in the
//!   linearized CWC (an LP on ray weights), each keeping its Clarabel solver between queries.
//! - [`validation`]: the sampling protocol of §4.4.4 and the built-in contact configurations.

pub mod approx;
pub mod ellipsoid;
pub mod membership;
pub mod rays;
pub mod validation;

pub use approx::{ApproxSettings, LorentzApproximation, WrenchCone, initial_direction};
pub use ellipsoid::{Ellipsoid, MveeSettings, MveeSolver, mvee_conic};
pub use membership::{ExactCwc, LinearCwc};
pub use rays::WrenchRays;

use crate::contact::ContactError;

/// Errors of the CWC computations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CwcError {
    /// A phase without contact points.
    #[error("the contact phase has no contact")]
    NoContacts,
    /// Invalid contact data (mu <= 0, NaN placement, coincident points...).
    #[error(transparent)]
    Contact(#[from] ContactError),
    /// Fewer than 3 rays per friction cone, or an alpha outside (0, 1].
    #[error("parameter `{field}` = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Name.
        field: &'static str,
        /// Value.
        value: f64,
        /// Expectation.
        reason: &'static str,
    },
    /// The rays do not span R^6 (e.g. one or two point contacts): no Lorentz cone can approximate the CWC.
    #[error(
        "the wrench rays do not span the space (smallest/largest eigenvalue ratio {rank_ratio:.3e})"
    )]
    NotFullDimensional {
        /// Smallest over largest eigenvalue of the ray scatter matrix.
        rank_ratio: f64,
    },
    /// No hyperplane cuts every ray (the CWC is not pointed, e.g. opposing contacts).
    #[error("no direction d with d.lambda_i > 0 for every ray: the CWC is not pointed ({detail})")]
    NotPointed {
        /// What failed.
        detail: String,
    },
    /// Sizes that do not match.
    #[error("{what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Actual size.
        got: usize,
    },
    /// NaN or infinite input.
    #[error("{what} contains a non-finite value")]
    NonFinite {
        /// What.
        what: &'static str,
    },
    /// The MVEE iteration cap was hit.
    #[error("minimum-volume ellipsoid did not converge in {iterations} iterations (gap {gap:.3e})")]
    EllipsoidNotConverged {
        /// Iterations done.
        iterations: usize,
        /// Remaining optimality gap.
        gap: f64,
    },
    /// Clarabel did not solve a conic program.
    #[error("{what}: Clarabel ended with {status}")]
    ConicSolve {
        /// Which program.
        what: &'static str,
        /// Solver status or error.
        status: String,
    },
}
