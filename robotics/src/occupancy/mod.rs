//! Learned CoM occupancy measures (thesis §4.3, eqs. 4.10-4.13).
//!
//! Instead of hard kinematic limits on the centre of mass, the OCP penalizes the negative
//! log-density of the CoM expressed in the frame of each end-effector in contact (eq. 4.11, 4.13):
//!
//! ```text
//! l~_s(x, u) = l_s(x, u) - sum_{i in contacts} log p_i(c),    p(c | M_i, i = 1..K_c) ∝ prod_i p_i(c)  (4.12)
//! ```
//!
//! where `p_i` is the density of the CoM in the frame `M_i = (R_i, p_i)` of end-effector `i`: the image
//! of the uniform distribution over the joint ranges through the kinematics (the centroidal occupation
//! measure, eq. 4.10 and §4.3.1.2). It is learned offline per end-effector:
//!
//! 1. [`sampling`]: draw configurations uniformly within the joint limits, reject self-collisions,
//!    record the CoM in the end-effector frame (§4.3.2.2), in parallel and deterministically;
//! 2. [`kde`]: the kernel density estimate of the cloud (isotropic Gaussian kernels, Scott's rule),
//!    the ground truth;
//! 3. [`em`]: Gaussian mixtures fitted by expectation-maximization (§4.3.2.3);
//! 4. [`kl`] and [`selection`]: the Monte-Carlo divergence KL(KDE || GMM) of Hershey & Olsen (2007)
//!    against the number of components, and the choice of that number;
//! 5. [`cost`]: the `-log p(c)` term for the OCP, generic over dual numbers, with a fast analytic
//!    f64 path and a PSD Hessian approximation for the SQP;
//! 6. [`persist`]: the learned mixtures as JSON keyed by robot and end-effector;
//! 7. [`robot`]: the [`ComSampler`] of a real robot model ([`RobotComSampler`]) and the whole
//!    pipeline over a robot's end-effectors ([`learn_robot`], the code path of `stride learn`).
//!
//! # Shipped models and measured figures
//!
//! [`OccupancyModel::builtin`] loads `robotics/data/occupancy/{hrp2,talos}.json`, made by
//! `stride learn --robot NAME --seed 2026 --out robotics/data/occupancy/NAME.json` in release
//! (20000 accepted samples per end-effector, 20000 KL samples, scan K = 1..=16, 3 EM restarts;
//! about 30 s per robot on the 2-core development machine). The reduced twins `NAME_reduced.json`
//! (`--samples 1000 --kl-samples 1000`) are regenerated bit for bit by a unit test of [`robot`].
//!
//! Seed 2026, 20000 samples, the selection rule of [`selection`] (smallest K within
//! `max(0.01 nats, 2 se)` of the best KL):
//!
//! | robot | end-effector | accepted | chosen K | KL(K=1) | KL(chosen) | best KL (K) |
//! |---|---|---|---|---|---|---|
//! | built-in hrp2 | left/right foot | 60.1 / 59.6 % | 5 / 5 | 0.372 / 0.370 | 0.067 / 0.065 | 0.064 (12) / 0.062 (10) |
//! | built-in hrp2 | left/right hand | 59.9 / 59.6 % | 7 / 6 | 0.212 / 0.211 | 0.049 / 0.047 | 0.041 (14) / 0.038 (11) |
//! | built-in talos | left/right foot | 63.6 / 63.3 % | 5 / 5 | 0.399 / 0.405 | 0.070 / 0.074 | 0.069 (8) / 0.071 (9) |
//! | built-in talos | left/right hand | 63.6 / 63.2 % | 8 / 9 | 0.214 / 0.211 | 0.044 / 0.045 | 0.035 (15) / 0.040 (15) |
//! | TALOS (`../shared`, URDF + SRDF) | left/right foot | 34.8 / 34.9 % | 4 / 5 | 0.445 / 0.454 | 0.087 / 0.079 | 0.077 (5) / 0.077 (7) |
//! | TALOS (`../shared`, URDF + SRDF) | left/right hand | 35.2 / 34.9 % | 7 / 8 | 0.189 / 0.187 | 0.042 / 0.045 | 0.033 (11) / 0.036 (15) |
//!
//! The curves flatten at K = 4-5 for the feet and 6-9 for the hands (Fig. 4.3 style plots:
//! `stride learn ... --svg-dir DIR`). The thesis found about 7 for HRP-2's feet and 14 for its
//! grippers. Why ours differ:
//! - the ground truth is the KDE with Scott's bandwidth (h ≈ 0.065 m here), smoother than the
//!   cloud: past K ≈ 8 the feet's KL even rises slowly (the mixture resolves detail the KDE has
//!   smoothed away), so the curve cannot keep decreasing the way a sharper ground truth would let it;
//! - our rule stops at the first K within 0.01 nats (or 2 se) of the best; the hand curves keep
//!   decreasing by about 0.01 nats from K = 8 to 15, so a stricter tolerance would land near the
//!   thesis's 14;
//! - the built-ins are parametric humanoids (boxes and cylinders, their own joint ranges), not
//!   HRP-2's exact kinematics, limits and meshes; the real TALOS rejects more (convex hulls of the
//!   meshes are conservative, see [`crate::collision`]) but its curves flatten at the same sizes.

#[cfg(test)]
mod alloc_tests;
pub mod cost;
pub mod em;
pub mod gmm;
pub mod kde;
pub mod kl;
mod linalg;
pub mod persist;
pub mod robot;
pub mod sampling;
pub mod selection;
pub mod stance;

pub use cost::{GmmCost, GmmCostEval, RigidTransform, eval_contacts};
pub use em::{EmFit, EmSettings, fit_gmm};
pub use gmm::{GaussianMixture, GaussianMixtureData};
pub use kde::{BandwidthRule, Kde};
pub use kl::{
    Density, KlEstimate, SampleDensity, kl_gaussians, kl_monte_carlo, kl_monte_carlo_from_samples,
};
pub use persist::{
    BUILTIN_OCCUPANCY_ROBOTS, LearnReport, LearnedMixture, OccupancyModel, ShippedMixtures,
    learn_end_effector, summary_table,
};
pub use robot::{
    LearnLimits, LearnProgress, LearnSettings, RobotComSampler, RobotComWorkspace,
    STANDARD_END_EFFECTORS, learn_robot,
};
pub use sampling::{
    ComSampler, Progress, SampleCloud, SampleOutcome, SamplingSettings, SyntheticLeg,
    sample_com_cloud,
};
pub use selection::{
    ComponentSearch, FitProgress, KlPoint, Selection, SelectionSettings, select_components,
};
pub use stance::{SamplingMode, StanceComSampler, StanceSettings, StanceWorkspace};

/// The random generator of this module: xoshiro256++ (fast, small state, a fixed algorithm so a
/// seed reproduces the same stream across platforms). Streams are derived from `(seed, tag, index)`.
pub type OccupancyRng = rand::rngs::Xoshiro256PlusPlus;

/// Errors of the occupancy layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum OccupancyError {
    /// A length or dimension is inconsistent.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was measured.
        what: &'static str,
        /// The expected size.
        expected: usize,
        /// The size found.
        got: usize,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("{what} must be finite, got {value}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A size read from the input exceeds its limit ([`LearnLimits`]); nothing was allocated.
    #[error(
        "{field} = {value} exceeds the limit {limit} (`{limit_name}`; `stride learn --limit {limit_name}=N` raises it)"
    )]
    TooLarge {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: u128,
        /// The limit.
        limit: usize,
        /// The field of [`LearnLimits`] holding the limit.
        limit_name: &'static str,
    },
    /// A setting is out of its range.
    #[error("invalid setting {field} = {value}: {reason}")]
    InvalidSetting {
        /// Setting name.
        field: &'static str,
        /// Its value, printed.
        value: String,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// Not enough samples for the requested operation.
    #[error("too few samples: need at least {needed}, got {got}")]
    TooFewSamples {
        /// Minimum number.
        needed: usize,
        /// Number given.
        got: usize,
    },
    /// Mixture weights negative or not summing to one.
    #[error("mixture weights must be nonnegative and sum to 1 (sum = {sum})")]
    InvalidWeights {
        /// Sum of the weights.
        sum: f64,
    },
    /// A covariance matrix is not symmetric.
    #[error("covariance of component {component} is not symmetric at ({row}, {col})")]
    NotSymmetric {
        /// Component index.
        component: usize,
        /// Row of the asymmetric entry.
        row: usize,
        /// Column of the asymmetric entry.
        col: usize,
    },
    /// A covariance matrix is not positive definite (Cholesky failed).
    #[error("covariance of component {component} is not positive definite")]
    NotPositiveDefinite {
        /// Component index.
        component: usize,
    },
    /// The sampler rejected too many draws.
    #[error(
        "sampling for {end_effector}: {accepted} accepted of {drawn} draws, max_draws reached before {target}"
    )]
    SamplingExhausted {
        /// End-effector name.
        end_effector: String,
        /// Accepted samples so far.
        accepted: usize,
        /// Draws made.
        drawn: u64,
        /// Samples requested.
        target: usize,
    },
    /// A rotation matrix is not orthonormal with determinant +1.
    #[error("rotation is not orthonormal (|R^T R - I| = {deviation})")]
    NotARotation {
        /// Frobenius norm of `R^T R - I`.
        deviation: f64,
    },
    /// A stored model is invalid.
    #[error("invalid occupancy model, end-effector {end_effector}: {source}")]
    InvalidModel {
        /// End-effector whose entry is invalid.
        end_effector: String,
        /// The underlying problem.
        source: Box<OccupancyError>,
    },
    /// A stored model has an unsupported format version.
    #[error("unsupported occupancy model format version {found} (supported: {supported})")]
    UnsupportedVersion {
        /// Version in the file.
        found: u32,
        /// Version this code reads.
        supported: u32,
    },
    /// The end-effector is not in the model.
    #[error("end-effector {name} is not in the occupancy model")]
    UnknownEndEffector {
        /// The requested name.
        name: String,
    },
    /// The robot model cannot be sampled for this end-effector.
    #[error("end-effector {end_effector}: {message}")]
    RobotModel {
        /// End-effector name.
        end_effector: String,
        /// The model layer's message.
        message: String,
    },
    /// No occupancy model is shipped for this robot.
    #[error("no built-in occupancy model for robot {name} (known: {known:?})")]
    UnknownRobot {
        /// The requested robot.
        name: String,
        /// The robots with shipped models.
        known: Vec<String>,
    },
    /// JSON (de)serialization failed.
    #[error("JSON: {message}")]
    Json {
        /// The serde_json message (line and column included).
        message: String,
    },
    /// Writing or reading failed.
    #[error("I/O: {message}")]
    Io {
        /// The I/O error, printed.
        message: String,
    },
}
