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
use crate::legs::{Biped, LegIkError};
use crate::model::{
    HumanoidPreset, ModelError, PackageResolver, Placement, RobotData, RobotModel, RootJoint, Srdf,
};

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

/// How [`RobotSpec::from_model`] derives the kinematic guards (box and leg reach) from the model.
///
/// Both come from standing postures: the sole flat, the base upright, the rest of the body in its
/// reference posture, the stance leg solved by IK ([`crate::legs`]). The box's top is the CoM height
/// with the knees at `min_knee_flexion` (the straight-leg height minus a margin: a stretched knee is
/// singular, the whole-body IK cannot follow a CoM there), its bottom the height with the knees at
/// `max_knee_flexion`, and along x and y it reaches as far as one leg does at that lowest height. A
/// box cannot see that a leg reaching forward cannot also reach up; the leg-reach cone
/// ([`LegReach`]) can: the stance hip within the hip-to-ankle distance of a `min_knee_flexion` knee.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoxSettings {
    /// The straightest knee accepted (rad): the box's top and the reach cone's radius.
    pub min_knee_flexion: f64,
    /// The deepest knee flexion accepted (rad): the box's bottom.
    pub max_knee_flexion: f64,
}

impl Default for BoxSettings {
    /// Knees between 25° and 110° (see the README's "Plans a robot can follow": the box's top 1.4 cm
    /// below the TALOS class's straight-leg height and 1.2 cm below HRP-2's, its bottom low enough for
    /// the 15 cm stairs of the handrail scenario on the HRP-2 class).
    fn default() -> Self {
        Self {
            min_knee_flexion: 25f64.to_radians(),
            max_knee_flexion: 110f64.to_radians(),
        }
    }
}

/// The leg-reach cone of one foot: the CoM `c`, seen from the sole frame `(R, t)` and shifted by the
/// CoM's offset from the stance hip, lies within `radius` of the ankle: `|R^T (c - t) - offset| <=
/// radius`, one second-order cone per stance foot and node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LegReach {
    /// The foot (`left_foot`, `right_foot`).
    pub effector: String,
    /// The ankle in the sole frame plus the CoM's offset from the hip centre at the reference posture
    /// (base upright with the foot's heading), m.
    pub offset: [f64; 3],
    /// Largest hip-to-ankle distance (m): that of a knee at [`BoxSettings::min_knee_flexion`].
    pub radius: f64,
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
    /// CoM height above the soles with straight legs and flat feet, the rest of the body in its
    /// reference posture (m): no CoM the robot can reach on a flat foot is higher. Known for the
    /// robots derived from a model ([`RobotSpec::from_model`]); `None` in a scenario file that does
    /// not give it.
    #[serde(default)]
    pub straight_leg_height: Option<f64>,
    /// The leg-reach cones of the feet (derived from a model; empty in a scenario file that gives
    /// none).
    #[serde(default)]
    pub leg_reach: Vec<LegReach>,
}

impl RobotSpec {
    /// HRP-2 class: derived from the built-in `hrp2` model ([`crate::model::HumanoidPreset::Hrp2`]:
    /// 58 kg, half-sitting CoM 0.81 m above the soles) with HRP-2 soles and the default
    /// [`BoxSettings`].
    pub fn hrp2() -> Self {
        static SPEC: std::sync::OnceLock<RobotSpec> = std::sync::OnceLock::new();
        SPEC.get_or_init(|| Self::builtin_preset(HumanoidPreset::Hrp2, FootSize::HRP2))
            .clone()
    }

    /// TALOS class: derived from the built-in `talos` model ([`crate::model::HumanoidPreset::Talos`]:
    /// 93 kg, half-sitting CoM 0.8767 m above the soles, as the TALOS URDF) with TALOS soles and the
    /// default [`BoxSettings`].
    pub fn talos() -> Self {
        static SPEC: std::sync::OnceLock<RobotSpec> = std::sync::OnceLock::new();
        SPEC.get_or_init(|| Self::builtin_preset(HumanoidPreset::Talos, FootSize::TALOS))
            .clone()
    }

    fn builtin_preset(preset: HumanoidPreset, foot: FootSize) -> Self {
        let model = RobotModel::builtin(preset).unwrap_or_else(|_| unreachable!("valid preset"));
        let mut spec = Self::derive(&model, foot, &BoxSettings::default(), None)
            .unwrap_or_else(|e| unreachable!("the built-in models have legs: {e}"));
        spec.name = format!("{preset:?}").to_ascii_lowercase();
        spec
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

/// `true` at `lo`, `false` at `hi`: the boundary, to 1e-9 m (60 halvings of at most a few metres).
fn bisect(mut lo: f64, mut hi: f64, ok: impl Fn(f64) -> bool) -> f64 {
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// From `start` (where `ok` holds) along `step`, doubling, the first point where `ok` fails (within
/// `limit` steps' worth of distance), then the boundary by bisection.
fn boundary(ok: impl Fn(f64) -> bool, step: f64, limit: f64) -> Option<f64> {
    let mut lo = 0.0;
    let mut hi = step;
    while ok(hi) {
        lo = hi;
        hi *= 2.0;
        if hi.abs() > limit.abs() {
            return None;
        }
    }
    Some(bisect(lo, hi, ok))
}

fn yaw_of(r: &crate::model::M3<f64>) -> f64 {
    r[1][0].atan2(r[0][0])
}

fn yaw_placement(yaw: f64, translation: [f64; 3]) -> Placement {
    Placement {
        rotation: crate::model::spatial::axis_angle(&[0.0, 0.0, 1.0], yaw),
        translation,
    }
}

impl RobotSpec {
    /// The robot class of a kinematic model: its total mass, its CoM height above the soles at the
    /// reference posture (`half_sitting` when the model has it, from the SRDF or the built-in, else
    /// the neutral configuration: the mean over both feet of the CoM's height in the sole frames,
    /// `left_foot`/`right_foot` or the sole links the standard aliases know: `left_sole_link`,
    /// `l_sole`, `LLEG_LINK5`, ...), its straight-leg CoM height, and the kinematic box derived from
    /// its legs with the default [`BoxSettings`]. The sole size comes from `class`.
    ///
    /// # Errors
    /// [`LocomotionError::Model`] if a foot frame is missing or the kinematics fail; [`LocomotionError::InvalidSetting`] if the CoM is not
    /// above the soles.
    ///
    /// A model whose legs the derivation cannot place (fewer than six joints from the root to a
    /// sole) keeps the class's kinematic box, without straight-leg height or leg-reach cones.
    pub fn from_model(model: &RobotModel, class: &RobotSpec) -> Result<Self, LocomotionError> {
        Self::derive(
            model,
            class.foot,
            &BoxSettings::default(),
            Some(class.kinematic_box),
        )
    }

    /// [`RobotSpec::from_model`] with explicit box settings and sole size; `fallback_box` is the
    /// box of a model whose legs cannot be placed (`None`: that is an error).
    ///
    /// # Errors
    /// As [`RobotSpec::from_model`], and [`LocomotionError::Model`] for legs that are not chains of
    /// at least six revolute joints without a `fallback_box`; [`LocomotionError::InvalidSetting`]
    /// for flexions outside `[0, pi)` or not increasing.
    pub fn derive(
        model: &RobotModel,
        foot: FootSize,
        settings: &BoxSettings,
        fallback_box: Option<KinematicBox>,
    ) -> Result<Self, LocomotionError> {
        let model_err = |message: String| LocomotionError::Model {
            path: model.name.clone(),
            message,
        };
        if !(settings.min_knee_flexion >= 0.0
            && settings.min_knee_flexion < settings.max_knee_flexion
            && settings.max_knee_flexion < std::f64::consts::PI)
        {
            return Err(LocomotionError::InvalidSetting {
                field: "min_knee_flexion, max_knee_flexion".into(),
                value: format!(
                    "{}, {}",
                    settings.min_knee_flexion, settings.max_knee_flexion
                ),
                reason: "angles with 0 <= min < max < pi".into(),
            });
        }
        let mut model = model.clone();
        model.add_standard_frame_aliases();
        let q = match model.reference_configuration("half_sitting") {
            Ok(q) => q.to_vec(),
            Err(_) => model.neutral(),
        };
        let mut data = RobotData::new(&model);
        let com = center_of_mass(&model, &mut data, &q).map_err(|e| model_err(e.to_string()))?;
        let mut height = 0.0;
        let mut soles = [Placement::identity(); 2];
        for (k, foot) in ["left_foot", "right_foot"].into_iter().enumerate() {
            let id = model.frame_id(foot).map_err(|e| {
                model_err(format!(
                    "{e}: the robot needs a `{foot}` frame or a sole link the standard aliases know"
                ))
            })?;
            soles[k] = frame_placement(&model, &data, id);
            height += 0.5 * soles[k].act_inv(&com)[2];
        }
        if !(height.is_finite() && height > 0.0) {
            return Err(LocomotionError::InvalidSetting {
                field: "robot.com_height".into(),
                value: height.to_string(),
                reason: "the CoM of the reference posture must be above the soles".into(),
            });
        }
        let biped = match (Biped::new(&model), fallback_box) {
            (Ok(b), _) => b,
            (Err(_), Some(bx)) => {
                return Ok(Self {
                    name: model.name.clone(),
                    mass: model.total_mass(),
                    com_height: height,
                    foot,
                    kinematic_box: bx,
                    straight_leg_height: None,
                    leg_reach: Vec::new(),
                });
            }
            (Err(e), None) => {
                return Err(model_err(format!(
                    "{e}: the kinematic box is derived from the legs"
                )));
            }
        };
        let geometry = StandingGeometry::new(&model, &biped, &data, &soles);
        let (straight, bx) = geometry
            .kinematic_box(settings)
            .map_err(|e| model_err(format!("deriving the kinematic box: {e}")))?;
        let leg_reach = geometry
            .reach(&com, settings)
            .map_err(|e| model_err(format!("deriving the leg reach: {e}")))?;
        Ok(Self {
            name: model.name.clone(),
            mass: model.total_mass(),
            com_height: height,
            foot,
            kinematic_box: bx,
            straight_leg_height: Some(straight),
            leg_reach,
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

/// Standing postures of a biped about its reference: the soles flat where the reference puts them,
/// the base upright (the reference's yaw) and shifted, the legs by IK.
struct StandingGeometry<'a> {
    model: &'a RobotModel,
    biped: &'a Biped,
    soles: [Placement; 2],
    base: Placement,
    ground: f64,
}

impl<'a> StandingGeometry<'a> {
    fn new(
        model: &'a RobotModel,
        biped: &'a Biped,
        data: &RobotData,
        soles: &[Placement; 2],
    ) -> Self {
        let ground = 0.5 * (soles[0].translation[2] + soles[1].translation[2]);
        let flat = |p: &Placement| {
            yaw_placement(
                yaw_of(&p.rotation),
                [p.translation[0], p.translation[1], ground],
            )
        };
        let base = data.body_placements[0];
        Self {
            model,
            biped,
            soles: [flat(&soles[0]), flat(&soles[1])],
            base: yaw_placement(yaw_of(&base.rotation), base.translation),
            ground,
        }
    }

    /// The CoM (world) and the mean knee flexion of the stance legs, with the base shifted by
    /// `offset` and the legs in `stance` on their soles.
    fn stand(&self, offset: [f64; 3], stance: [bool; 2]) -> Result<([f64; 3], f64), LegIkError> {
        let mut data = RobotData::new(self.model);
        let mut q = self.biped.reference.clone();
        let mut base = self.base;
        for k in 0..3 {
            base.translation[k] += offset[k];
        }
        let soles = [0, 1].map(|k| stance[k].then_some(&self.soles[k]));
        self.biped
            .pose(self.model, &mut data, &base, soles, &mut q)?;
        let com = center_of_mass(self.model, &mut data, &q).map_err(|_| LegIkError::Dimension {
            expected: self.model.nq,
            got: q.len(),
        })?;
        let legs = (0..2).filter(|&k| stance[k]);
        let n = legs.clone().count().max(1) as f64;
        let knee = legs
            .map(|k| self.biped.legs[k].knee_flexion(self.model, &q))
            .sum::<f64>()
            / n;
        Ok((com, knee))
    }

    /// The straight-leg CoM height above the soles and the box of [`BoxSettings`].
    fn kinematic_box(&self, s: &BoxSettings) -> Result<(f64, KinematicBox), String> {
        let both = [true, true];
        let fails = |what: &str| format!("no {what} found within 3 m of the reference posture");
        let reach = 3.0;
        // Straight legs: the highest base both legs reach.
        let up = boundary(|dz| self.stand([0.0, 0.0, dz], both).is_ok(), 0.01, reach)
            .ok_or_else(|| fails("highest base"))?;
        let (top_com, _) = self
            .stand([0.0, 0.0, up], both)
            .map_err(|e| format!("the reference posture: {e}"))?;
        let straight = top_com[2] - self.ground;
        // The accepted flexions (widened to the reference's own when it lies outside them).
        let (_, knee_ref) = self
            .stand([0.0; 3], both)
            .map_err(|e| format!("the reference posture: {e}"))?;
        let height_at = |flexion: f64, dir: f64| -> Result<(f64, f64), String> {
            let ok = |dz: f64| {
                self.stand([0.0, 0.0, dz], both)
                    .is_ok_and(|(_, k)| dir * (k - flexion) <= 0.0)
            };
            let dz = boundary(ok, dir * -0.01, reach).ok_or_else(|| fails("knee flexion"))?;
            let (com, _) = self
                .stand([0.0, 0.0, dz], both)
                .map_err(|e| format!("the knee flexion {flexion}: {e}"))?;
            Ok((dz, com[2] - self.ground))
        };
        let (_, high) = height_at(s.min_knee_flexion.min(knee_ref), -1.0)?;
        let (down, low) = height_at(s.max_knee_flexion.max(knee_ref), 1.0)?;
        // Along x and y: as far as one leg reaches at the lowest height, in its sole's frame.
        let (mut lower, mut upper) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for leg in 0..2 {
            let sole = &self.soles[leg];
            let mut stance = [false; 2];
            stance[leg] = true;
            for axis in 0..2 {
                for sign in [-1.0, 1.0] {
                    let mut dir = [0.0; 3];
                    dir[axis] = sign;
                    let d = crate::model::spatial::mv(&sole.rotation, &dir);
                    let at = |t: f64| [d[0] * t, d[1] * t, down + d[2] * t];
                    let t = boundary(|t| self.stand(at(t), stance).is_ok(), 0.01, reach)
                        .ok_or_else(|| fails("horizontal reach"))?;
                    let (com, _) = self
                        .stand(at(t), stance)
                        .map_err(|e| format!("the horizontal reach: {e}"))?;
                    let local = sole.act_inv(&com);
                    lower[axis] = lower[axis].min(local[axis]);
                    upper[axis] = upper[axis].max(local[axis]);
                }
            }
        }
        Ok((
            straight,
            KinematicBox {
                lower: [lower[0], lower[1], low],
                upper: [upper[0], upper[1], high],
            },
        ))
    }

    /// The leg-reach cones: per foot, the offset of the hip from the CoM (`com`, at the reference
    /// posture) carried to the sole frame, and the hip-to-ankle distance with the knee at
    /// `min_knee_flexion`.
    fn reach(&self, com: &[f64; 3], s: &BoxSettings) -> Result<Vec<LegReach>, String> {
        let mut out = Vec::new();
        let mut data = RobotData::new(self.model);
        crate::kinematics::forward_kinematics(self.model, &mut data, &self.biped.reference)
            .map_err(|e| e.to_string())?;
        for (k, leg) in self.biped.legs.iter().enumerate() {
            let first = leg.joints[0];
            let last = leg.joints[leg.joints.len() - 1];
            let hip = data.body_placements[first].translation;
            let sole = crate::kinematics::frame_placement(self.model, &data, leg.frame);
            let ankle = sole.act_inv(&data.body_placements[last].translation);
            // The CoM's offset from the hip, in the (upright) base's axes, then the sole's.
            let base = &self.base;
            let rel = base.act_inv(com);
            let hip_b = base.act_inv(&hip);
            let com_from_hip = crate::model::spatial::sub(&rel, &hip_b);
            let radius = match leg.segment_lengths() {
                Some((a, b)) => (a * a + b * b + 2.0 * a * b * s.min_knee_flexion.cos()).sqrt(),
                None => {
                    // Without the closed form: the chain stretched, shortened as two equal
                    // segments would be by that knee.
                    let l: f64 = leg.joints[1..]
                        .iter()
                        .map(|&j| {
                            let t = self.model.joints[j].placement.translation;
                            crate::model::spatial::dot(&t, &t).sqrt()
                        })
                        .sum();
                    l * (0.5 * s.min_knee_flexion).cos()
                }
            };
            // The offset in the sole frame: the ankle, plus the CoM-from-hip vector turned from
            // the base's heading to the sole's.
            let turn = crate::model::spatial::mm(
                &crate::model::spatial::transpose(&self.soles[k].rotation),
                &base.rotation,
            );
            let v = crate::model::spatial::mv(&turn, &com_from_hip);
            out.push(LegReach {
                effector: leg.foot.clone(),
                offset: [ankle[0] + v[0], ankle[1] + v[1], ankle[2] + v[2]],
                radius,
            });
        }
        Ok(out)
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
    /// What the whole-body stage needs beyond the plan (user swing waypoints); absent by default.
    #[serde(default, skip_serializing_if = "WholeBodyInput::is_empty")]
    pub whole_body: WholeBodyInput,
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
    pub(super) fn with(name: &str, robot: RobotSpec, sequence: ContactSequence) -> Self {
        Self {
            name: name.into(),
            robot,
            sequence,
            intervals_per_second: default_ips(),
            substeps: default_substeps(),
            initial_com: None,
            final_com: None,
            whole_body: WholeBodyInput::default(),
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

    /// A bundled scenario by name on `robot` (`None`: the scenario's own class) with the floor's
    /// friction `mu` where the scenario takes one (the stairs; `None`: 0.7).
    ///
    /// # Errors
    /// As [`Scenario::builtin`].
    pub fn builtin_with_friction(
        name: &str,
        robot: Option<RobotSpec>,
        mu: Option<f64>,
    ) -> Result<Self, LocomotionError> {
        let mu = mu.unwrap_or(0.7);
        match name {
            "stairs-10cm" => Self::stairs_10cm(robot.unwrap_or_else(RobotSpec::hrp2), mu),
            "stairs-handrail-15cm" => {
                Self::stairs_handrail_15cm(robot.unwrap_or_else(RobotSpec::talos), mu)
            }
            _ => Self::builtin(name, robot),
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
        if let Some(h) = self.robot.straight_leg_height
            && !(h.is_finite() && h > 0.0)
        {
            return bad("robot.straight_leg_height", h, "must be finite and > 0");
        }
        for r in &self.robot.leg_reach {
            if !(r.radius.is_finite() && r.radius > 0.0) {
                return bad("robot.leg_reach.radius", r.radius, "must be finite and > 0");
            }
            if let Some(v) = r.offset.iter().find(|v| !v.is_finite()) {
                return bad("robot.leg_reach.offset", *v, "must be finite");
            }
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

/// One waypoint of a user swing: a position at a fraction of the swing's duration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Fraction of the swing, strictly between 0 (take-off) and 1 (landing).
    pub at: f64,
    /// World position of the end-effector frame (m).
    pub position: [f64; 3],
}

/// User waypoints for one swing, read from a scenario file's `"whole_body"` object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SwingWaypoints {
    /// End effector.
    pub effector: String,
    /// Which of its swings (0-based, in time order).
    pub swing: usize,
    /// Waypoints, in increasing `at`.
    pub waypoints: Vec<Waypoint>,
}

/// The optional `"whole_body"` object of a scenario file, read by the whole-body stage (`stride solve
/// --whole-body`) and ignored by the centroidal OCP:
///
/// ```json
/// "whole_body": { "swings": [ { "effector": "right_foot", "swing": 0,
///                               "waypoints": [ { "at": 0.5, "position": [0.12, -0.095, 0.08] } ] } ] }
/// ```
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WholeBodyInput {
    /// User waypoints of some swings; the default generator makes the others.
    #[serde(default)]
    pub swings: Vec<SwingWaypoints>,
}

impl WholeBodyInput {
    /// No user input: every swing from the default generator.
    pub fn is_empty(&self) -> bool {
        self.swings.is_empty()
    }
}
