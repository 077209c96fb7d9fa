//! Whole-body motion from the centroidal plan: the third stage of the thesis's pipeline (§4.6.1),
//! after the contact sequence and the centroidal OCP.
//!
//! The robot's joint motion follows the plan by a second-order inverse kinematics (§4.6.1 and the
//! gait generation of §2.5.1, after Saab et al. 2013). At each control step (200 Hz by default) the
//! joint accelerations `a` (free-flyer base included, `nv` of them) solve a strict hierarchy of tasks
//! ([`hqp`]), each task asking
//!
//! ```text
//! J a = a_ref + Kd (v_ref - v) + Kp (x_ref - x) - J̇ v
//! ```
//!
//! 1. the contacts (each stance foot 6-D, each grip 3-D) and the swinging end effectors on their
//!    trajectories ([`swing`]);
//! 2. the CoM on the plan ([`plan`]: position, velocity and acceleration of the OCP between its nodes
//!    by its own dynamics) and the base orientation (upright, yaw the mean of the feet's); optionally
//!    the plan's angular momentum through the centroidal momentum matrix `A_g` (weighted);
//! 3. a posture task towards the reference posture (`half_sitting`, low gain), so the null space
//!    does not drift.
//!
//! Joint position and velocity limits are bounds on `a` at every level: with the step `dt`,
//! `q + v dt + a dt²/2` within the position limits and `v + a dt` within the velocity limits (the box
//! is never empty when `q` and `v` are within theirs). The accelerations are integrated on the
//! configuration manifold, `q <- q ⊕ (v dt + a dt²/2)` (SE(3) exponential for the base,
//! [`crate::kinematics::integrate_exponential`]), `v <- v + a dt`. The motion starts at rest from a
//! configuration solved by the same hierarchy at position level (self-collisions, contacts of the
//! first phase, the plan's initial CoM, the posture).
//!
//! A plan the kinematics cannot follow is not hidden: the [`report::TrackingReport`] names every task
//! whose error passed its threshold, with the time it first did, its error and the residual of its
//! level in the hierarchical QP then; it also gives the CoM error against the plan (the CoM of the
//! kinematics at the stored configurations), the stance drift, the swing tracking error, the
//! angular-momentum difference with the plan, the closest approach to each joint limit and the
//! minimum self-collision distance along the motion ([`crate::collision`], SRDF pairs).
mod dense;
pub mod hqp;
pub mod ik;
pub mod plan;
pub mod report;
pub mod swing;

pub use hqp::{HierarchicalQp, HqpSettings, HqpStatus, LevelInfo};
pub use ik::{
    CollisionAvoidance, Gains, MomentumTask, TrackingThresholds, WholeBody, WholeBodySettings,
};
pub use plan::{CentroidalPlan, PlanInterval, PlanSample};
pub use report::{TrackingFailure, TrackingReport, WholeBodyMotion};
pub use swing::{EffectorReference, EffectorTrajectory, SwingSettings};
// The user's swing waypoints are scenario data (a scenario file's `"whole_body"` object).
pub use crate::locomotion::{SwingWaypoints, Waypoint, WholeBodyInput};

use crate::model::ModelError;

/// Errors of the whole-body layer (bad input; a plan that cannot be followed is reported in the
/// [`report::TrackingReport`], not raised).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WholeBodyError {
    /// The robot model rejected a computation (dimensions, frames).
    #[error("robot model: {0}")]
    Model(String),
    /// A contact's end effector names no frame of the robot.
    #[error(
        "end effector `{effector}` is not a frame of robot `{robot}` (a contact sequence names robot frames, or the standard names left_foot, right_foot, left_hand, right_hand)"
    )]
    UnknownEffector {
        /// The end effector.
        effector: String,
        /// The robot.
        robot: String,
    },
    /// The robot has no free-floating base.
    #[error("robot `{robot}` has no free-floating base: the whole-body motion needs one")]
    NoFreeFlyer {
        /// The robot.
        robot: String,
    },
    /// A contact changes place from one phase to the next without being broken.
    #[error(
        "end effector `{effector}` changes contact at phase {phase} without a phase in the air between"
    )]
    ContactMoved {
        /// The end effector.
        effector: String,
        /// The phase where the new contact starts.
        phase: usize,
    },
    /// A plan that does not match its problem or holds bad values.
    #[error("centroidal plan: `{field}`: {reason}")]
    InvalidPlan {
        /// The field.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A user waypoint that cannot be used.
    #[error("`{field}` = {value}: {reason}")]
    InvalidWaypoint {
        /// The field, e.g. `whole_body.swings[0].waypoints[1].at`.
        field: String,
        /// Its value.
        value: String,
        /// What is expected.
        reason: String,
    },
    /// A setting out of range.
    #[error("setting `{field}` = {value} is invalid: {reason}")]
    InvalidSetting {
        /// The field.
        field: String,
        /// Its value.
        value: String,
        /// What is expected.
        reason: String,
    },
    /// JSON that does not parse.
    #[error("invalid whole-body JSON: {0}")]
    Json(String),
}

impl From<ModelError> for WholeBodyError {
    fn from(e: ModelError) -> Self {
        Self::Model(e.to_string())
    }
}

impl WholeBodyInput {
    /// Reads the `"whole_body"` object of a scenario file's text (default when absent).
    ///
    /// # Errors
    /// [`WholeBodyError::Json`] for malformed JSON or a malformed `"whole_body"` object.
    pub fn from_scenario_json(text: &str) -> Result<Self, WholeBodyError> {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| WholeBodyError::Json(e.to_string()))?;
        match v.get("whole_body") {
            None => Ok(Self::default()),
            Some(w) => serde_json::from_value(w.clone())
                .map_err(|e| WholeBodyError::Json(format!("`whole_body`: {e}"))),
        }
    }
}

/// A whole-body motion with the (copied, aliased) model it was computed on.
pub struct FollowedPlan {
    /// The model the motion's configurations index (with the standard frame aliases).
    pub model: crate::model::RobotModel,
    /// The motion and its tracking report (the self-collision summary when checked).
    pub motion: WholeBodyMotion,
}

/// The whole-body stage after a converged centroidal solve (`stride solve --whole-body`, the
/// Python `Solution.whole_body`): the plan of `solution`, the motion of `model` following it
/// (`waypoints` for the swings that have them) and, when `collision_stride > 0`, the
/// self-collision distance at every `collision_stride`-th sample in the report.
///
/// # Errors
/// Those of [`CentroidalPlan::from_solution`], [`WholeBody::new`] and [`WholeBody::run`], and a
/// collision model that cannot be built. A plan that is not followed is a verdict of the report
/// (`failures`), not an error.
pub fn follow_plan(
    model: &crate::model::RobotModel,
    problem: &crate::locomotion::ResolvedProblem,
    solution: &crate::locomotion::LocomotionSolution,
    settings: &WholeBodySettings,
    waypoints: &[SwingWaypoints],
    collision_stride: usize,
) -> Result<FollowedPlan, WholeBodyError> {
    let plan = CentroidalPlan::from_solution(problem, solution)?;
    let mut wb = WholeBody::new(model, &plan, settings, waypoints)?;
    let mut motion = wb.run()?;
    if collision_stride > 0 {
        let cm = crate::collision::CollisionModel::new(
            wb.model(),
            &crate::collision::CollisionSettings::default(),
        )?;
        motion.report.self_collision = Some(report::self_collision(
            wb.model(),
            &cm,
            &motion,
            collision_stride,
        )?);
    }
    Ok(FollowedPlan {
        model: wb.model().clone(),
        motion,
    })
}
