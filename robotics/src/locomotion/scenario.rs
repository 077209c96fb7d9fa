//! Scenarios: a robot class, a contact sequence and the discretization (thesis §4.6), bundled or read
//! from a JSON file a user writes.
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::LocomotionError;
use crate::contact::{
    ContactSequence, Foot, FootSize, HandrailParams, HandrailSide, StairGait, StairsParams,
    SupportDurations, WalkParams,
};
use crate::kinematics::{center_of_mass, frame_placement};
use crate::model::{ModelError, PackageResolver, RobotData, RobotModel, RootJoint, Srdf};

/// A kinematic box: the CoM expressed in a stance foot's frame must lie in `[lower, upper]` (m).
///
/// This is the set-membership form of the feasibility constraint (4.9d) (§4.3.1.1), kept as a hard guard
/// next to the occupancy cost: the cost shapes the motion, the box makes kinematically impossible requests
/// (e.g. a 1.5 m stride) infeasible instead of returning a plausible-looking wrong trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct KinematicBox {
    /// Lower corner in the foot frame (m).
    pub lower: [f64; 3],
    /// Upper corner in the foot frame (m).
    pub upper: [f64; 3],
}

/// The robot class as the centroidal OCP sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Name (`hrp2`, `talos`, or any).
    pub name: String,
    /// Total mass (kg).
    pub mass: f64,
    /// Standing CoM height above the soles (m): the height of the initial and final CoM.
    pub com_height: f64,
    /// Sole size used by the generators.
    pub foot: FootSize,
    /// Kinematic box of the CoM in each stance foot's frame.
    pub kinematic_box: KinematicBox,
}

impl RobotSpec {
    /// HRP-2 class: the built-in `hrp2` model (58 kg; half-sitting CoM 0.743 m above the soles, as printed by
    /// `stride inspect --robot hrp2`), HRP-2 soles. Box: ±0.30 m along x, ±0.25 m along y, 0.50-0.85 m up
    /// (leg length ~0.7 m: the CoM cannot sit lower than a deep crouch nor higher than stretched legs).
    pub fn hrp2() -> Self {
        Self {
            name: "hrp2".into(),
            mass: 58.0,
            com_height: 0.743,
            foot: FootSize::HRP2,
            kinematic_box: KinematicBox {
                lower: [-0.30, -0.25, 0.50],
                upper: [0.30, 0.25, 0.85],
            },
        }
    }

    /// TALOS class: the built-in `talos` model (93 kg; half-sitting CoM 0.841 m above the soles), TALOS soles.
    /// Box: ±0.35 m along x, ±0.28 m along y, 0.58-0.96 m up.
    pub fn talos() -> Self {
        Self {
            name: "talos".into(),
            mass: 93.0,
            com_height: 0.841,
            foot: FootSize::TALOS,
            kinematic_box: KinematicBox {
                lower: [-0.35, -0.28, 0.58],
                upper: [0.35, 0.28, 0.96],
            },
        }
    }

    /// A built-in robot by name.
    ///
    /// # Errors
    /// [`LocomotionError::UnknownRobot`].
    pub fn builtin(name: &str) -> Result<Self, LocomotionError> {
        match name.to_ascii_lowercase().as_str() {
            "hrp2" | "hrp-2" => Ok(Self::hrp2()),
            "talos" => Ok(Self::talos()),
            _ => Err(LocomotionError::UnknownRobot { name: name.into() }),
        }
    }
}

impl RobotSpec {
    /// The robot class of a kinematic model: its total mass, and its CoM height above the soles at the
    /// reference posture (`half_sitting` when the model has it, from the SRDF or the built-in, else the
    /// neutral configuration): the mean over both feet of the CoM's height in the sole frame
    /// (`left_foot`/`right_foot`, or the sole links the standard aliases know: `left_sole_link`,
    /// `l_sole`, `LLEG_LINK5`, ...). The sole size comes from `class`, and its kinematic box scaled by
    /// the ratio of CoM heights (a taller robot reaches proportionally farther).
    ///
    /// # Errors
    /// [`LocomotionError::Model`] if a foot frame is missing or the kinematics fail;
    /// [`LocomotionError::InvalidSetting`] if the CoM is not above the soles.
    pub fn from_model(model: &RobotModel, class: &RobotSpec) -> Result<Self, LocomotionError> {
        let model_err = |message: String| LocomotionError::Model {
            path: model.name.clone(),
            message,
        };
        let mut model = model.clone();
        model.add_standard_frame_aliases();
        let q = match model.reference_configuration("half_sitting") {
            Ok(q) => q.to_vec(),
            Err(_) => model.neutral(),
        };
        let mut data = RobotData::new(&model);
        let com = center_of_mass(&model, &mut data, &q).map_err(|e| model_err(e.to_string()))?;
        let mut height = 0.0;
        for foot in ["left_foot", "right_foot"] {
            let id = model.frame_id(foot).map_err(|e| {
                model_err(format!(
                    "{e}: the robot needs a `{foot}` frame or a sole link the standard aliases know"
                ))
            })?;
            height += 0.5 * frame_placement(&model, &data, id).act_inv(&com)[2];
        }
        if !(height.is_finite() && height > 0.0) {
            return Err(LocomotionError::InvalidSetting {
                field: "robot.com_height".into(),
                value: height.to_string(),
                reason: "the CoM of the reference posture must be above the soles".into(),
            });
        }
        let r = height / class.com_height;
        let b = class.kinematic_box;
        Ok(Self {
            name: model.name.clone(),
            mass: model.total_mass(),
            com_height: height,
            foot: class.foot,
            kinematic_box: KinematicBox {
                lower: b.lower.map(|v| v * r),
                upper: b.upper.map(|v| v * r),
            },
        })
    }

    /// [`RobotSpec::from_model`] of a URDF file (free-floating base) with an optional SRDF for the
    /// reference posture. `package://` URIs of collision meshes resolve against `package_roots`, then
    /// against the URDF's ancestor folders; collision meshes are not needed (missing ones are
    /// warnings of the model, dropped here).
    ///
    /// # Errors
    /// [`LocomotionError::Model`] naming the file that is missing, unreadable or malformed, and the
    /// errors of [`RobotSpec::from_model`].
    pub fn from_urdf_file(
        urdf: &Path,
        srdf: Option<&Path>,
        package_roots: &[PathBuf],
        class: &RobotSpec,
    ) -> Result<Self, LocomotionError> {
        let err = |path: &Path, e: ModelError| LocomotionError::Model {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        // The URDF's ancestor folders are searched for its packages (`RobotModel::from_urdf_file`).
        let resolver = PackageResolver::new(package_roots.iter().cloned());
        let mut model = RobotModel::from_urdf_file(urdf, &resolver, RootJoint::FreeFlyer)
            .map_err(|e| err(urdf, e))?;
        if let Some(srdf) = srdf {
            let parsed = Srdf::from_file(srdf).map_err(|e| err(srdf, e))?;
            model.apply_srdf(&parsed).map_err(|e| err(srdf, e))?;
        }
        Self::from_model(&model, class).map_err(|e| match e {
            LocomotionError::Model { message, .. } => LocomotionError::Model {
                path: urdf.display().to_string(),
                message,
            },
            other => other,
        })
    }
}

/// A complete locomotion scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Robot class.
    pub robot: RobotSpec,
    /// The contact sequence (phases with durations and optional duration bounds).
    pub sequence: ContactSequence,
    /// Shooting intervals per second of motion (the thesis uses 10).
    #[serde(default = "default_ips")]
    pub intervals_per_second: f64,
    /// RK4 steps per shooting interval (4 in the experiments).
    #[serde(default = "default_substeps")]
    pub substeps: usize,
    /// Initial CoM (default: above the initial feet at the standing height).
    #[serde(default)]
    pub initial_com: Option<[f64; 3]>,
    /// Final CoM (default: above the final feet at the standing height).
    #[serde(default)]
    pub final_com: Option<[f64; 3]>,
}

fn default_ips() -> f64 {
    10.0
}
fn default_substeps() -> usize {
    4
}

/// Names of the bundled scenarios.
pub const BUILTIN_SCENARIOS: [&str; 4] =
    ["walk", "long-steps", "stairs-10cm", "stairs-handrail-15cm"];

impl Scenario {
    fn with(name: &str, robot: RobotSpec, sequence: ContactSequence) -> Self {
        Self {
            name: name.into(),
            robot,
            sequence,
            intervals_per_second: default_ips(),
            substeps: default_substeps(),
            initial_com: None,
            final_com: None,
        }
    }

    /// `walk`: the robot walks six 0.25 m steps on flat ground (generator stride 0.5 m of per-foot travel),
    /// single support 1.2 s, double support 0.4 s, 1 s at both ends.
    ///
    /// # Errors
    /// Propagates generator errors.
    pub fn walk(robot: RobotSpec) -> Result<Self, LocomotionError> {
        let seq = WalkParams {
            stride: 0.5,
            steps: 6,
            foot_spacing: 0.19,
            first_foot: Foot::Right,
            close_last_step: true,
            foot: robot.foot,
            mu: 0.7,
            durations: SupportDurations::default(),
        }
        .build()?;
        Ok(Self::with("walk", robot, seq))
    }

    /// `long-steps` (thesis Exp. 1): stride 0.9 m (right to 0.45, left to 0.90, right to 1.35, left closes at
    /// 1.35), double support 1.0 s, four single supports of 1.2 s separated by 0.4 s double supports, final
    /// double support 1.0 s: 8.0 s in all.
    ///
    /// # Errors
    /// Propagates generator errors (e.g. a non-finite stride).
    pub fn long_steps(robot: RobotSpec, stride: f64) -> Result<Self, LocomotionError> {
        let seq = WalkParams {
            stride,
            steps: 4,
            foot_spacing: 0.19,
            first_foot: Foot::Right,
            close_last_step: true,
            foot: robot.foot,
            mu: 0.7,
            durations: SupportDurations {
                single: 1.2,
                double: 0.4,
                triple: 0.4,
                initial: Some(1.0),
                final_: Some(1.0),
                bounds_fraction: None,
            },
        }
        .build()?;
        Ok(Self::with("long-steps", robot, seq))
    }

    /// `stairs-10cm` (thesis Exp. 2): six 10 cm stairs 30 cm long climbed step-to
    /// ([`StairGait::StepTo`]: the leading right foot goes up a stair, then the left foot joins it, 12
    /// swings), single support 1.4 s, double support 0.2 s, initial and final double supports 2.5 s:
    /// 2.5 + 12 x 1.4 + 11 x 0.2 + 2.5 = 24.0 s, the motion duration of thesis Table 4.1. The thesis gives
    /// the 1.4 s / 0.2 s supports and the 24 s total; one foot per stair (7 swings) would last 13.0 s with
    /// 1 s end supports and could not reach 24 s without 6.5 s end supports, so both feet land on every
    /// stair. Friction `mu`.
    ///
    /// # Errors
    /// Propagates generator errors.
    pub fn stairs_10cm(robot: RobotSpec, mu: f64) -> Result<Self, LocomotionError> {
        let seq = StairsParams {
            step_height: 0.10,
            step_length: 0.30,
            steps: 6,
            first_foot: Foot::Right,
            gait: StairGait::StepTo,
            foot: robot.foot,
            mu,
            durations: SupportDurations {
                single: 1.4,
                double: 0.2,
                triple: 0.4,
                initial: Some(2.5),
                final_: Some(2.5),
                bounds_fraction: None,
            },
            ..StairsParams::default()
        }
        .build()?;
        Ok(Self::with("stairs-10cm", robot, seq))
    }

    /// `stairs-handrail-15cm` (thesis Exp. 3): four 15 cm stairs 30 cm long climbed step-to
    /// ([`StairGait::StepTo`], 8 swings) with the right hand on a handrail, regrasped after every swing
    /// but the last. Double supports (one foot plus the hand, or the two feet while the hand moves) last
    /// 1.8 s, triple supports 0.4 s, the initial and final triple supports 1.7 s:
    /// 1.7 + 8 x 1.8 + 7 x 0.4 + 7 x (1.8 + 0.4) + 1.7 = 36.0 s, the motion duration of thesis Table 4.1
    /// (the thesis gives the 1.8 s / 0.4 s supports and the 36 s total; one foot per stair, 5 swings,
    /// would last 21.4 s with 1 s end supports). The hand grasps 0.1 m ahead of the feet's mid-point, so
    /// it advances half a stair per regrasp and, with one foot down, stays within 0.1 m of the stance
    /// foot along x (see [`HandrailParams`]). The rail is 0.9 m above the stair nosing line and 0.45 m
    /// to the right for the TALOS class; for another robot both scale with its CoM height (a rail
    /// built for the robot, as the thesis's two experiments used two different staircases).
    ///
    /// # Errors
    /// Propagates generator errors.
    pub fn stairs_handrail_15cm(robot: RobotSpec, mu: f64) -> Result<Self, LocomotionError> {
        let mut p = HandrailParams::default();
        p.stairs.step_height = 0.15;
        p.stairs.step_length = 0.30;
        p.stairs.steps = 4;
        p.stairs.first_foot = Foot::Right;
        p.stairs.gait = StairGait::StepTo;
        p.stairs.foot = robot.foot;
        p.stairs.mu = mu;
        p.stairs.durations = SupportDurations {
            single: 1.8,
            double: 1.8,
            triple: 0.4,
            initial: Some(1.7),
            final_: Some(1.7),
            bounds_fraction: None,
        };
        p.side = HandrailSide::Right;
        // The rail is placed for the robot: 0.9 m high and 0.45 m to the side for the TALOS class,
        // scaled by the CoM height otherwise (HRP-2 class: 0.795 m and 0.398 m). At 0.9 m the
        // smaller robot's hand leaves its learned 95 % region at 14 of 258 nodes.
        let scale = robot.com_height / RobotSpec::talos().com_height;
        p.height *= scale;
        p.offset *= scale;
        p.regrasp_every = 1;
        p.hand_move = None;
        let seq = p.build()?;
        Ok(Self::with("stairs-handrail-15cm", robot, seq))
    }

    /// A bundled scenario by name, on the given robot (`None`: the scenario's own robot class).
    ///
    /// # Errors
    /// [`LocomotionError::UnknownScenario`], or generator errors.
    pub fn builtin(name: &str, robot: Option<RobotSpec>) -> Result<Self, LocomotionError> {
        match name {
            "walk" => Self::walk(robot.unwrap_or_else(RobotSpec::talos)),
            "long-steps" => Self::long_steps(robot.unwrap_or_else(RobotSpec::hrp2), 0.9),
            "stairs-10cm" => Self::stairs_10cm(robot.unwrap_or_else(RobotSpec::hrp2), 0.7),
            "stairs-handrail-15cm" => {
                Self::stairs_handrail_15cm(robot.unwrap_or_else(RobotSpec::talos), 0.7)
            }
            _ => Err(LocomotionError::UnknownScenario { name: name.into() }),
        }
    }

    /// Reads a scenario from JSON and validates it.
    ///
    /// # Errors
    /// [`LocomotionError::Json`] or the validation errors of [`Scenario::validate`].
    pub fn from_json(text: &str) -> Result<Self, LocomotionError> {
        let s: Self = crate::json::from_str(text).map_err(LocomotionError::Json)?;
        s.validate()?;
        Ok(s)
    }

    /// Checks the sequence, the discretization and the robot figures.
    ///
    /// # Errors
    /// [`LocomotionError::InvalidSetting`] naming the field, or contact errors.
    pub fn validate(&self) -> Result<(), LocomotionError> {
        self.sequence.validate()?;
        let bad = |field: &str, value: f64, reason: &str| {
            Err(LocomotionError::InvalidSetting {
                field: field.into(),
                value: value.to_string(),
                reason: reason.into(),
            })
        };
        if !(self.intervals_per_second.is_finite() && self.intervals_per_second > 0.0) {
            return bad(
                "intervals_per_second",
                self.intervals_per_second,
                "must be finite and > 0",
            );
        }
        if self.substeps == 0 {
            return bad("substeps", 0.0, "at least one RK4 step per interval");
        }
        if !(self.robot.mass.is_finite() && self.robot.mass > 0.0) {
            return bad("robot.mass", self.robot.mass, "must be finite and > 0");
        }
        if !(self.robot.com_height.is_finite() && self.robot.com_height > 0.0) {
            return bad(
                "robot.com_height",
                self.robot.com_height,
                "must be finite and > 0",
            );
        }
        let b = &self.robot.kinematic_box;
        for i in 0..3 {
            if !(b.lower[i].is_finite() && b.upper[i].is_finite() && b.lower[i] < b.upper[i]) {
                return bad(
                    &format!("robot.kinematic_box[{i}]"),
                    b.lower[i],
                    "needs finite lower < upper",
                );
            }
        }
        for (what, c) in [
            ("initial_com", self.initial_com),
            ("final_com", self.final_com),
        ] {
            if let Some(c) = c
                && let Some(v) = c.iter().find(|v| !v.is_finite())
            {
                return bad(what, *v, "must be finite");
            }
        }
        Ok(())
    }
}
