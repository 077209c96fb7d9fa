//! Built-in anthropomorphic humanoids, so examples run on a fresh machine with no download.
//!
//! [`AnthropometricParams::from_height_mass`] derives segment lengths, masses, centre-of-mass
//! positions and radii of gyration from the adjusted Zatsiorsky-Seluyanov parameters of De Leva
//! (1996, J. Biomech. 29(9), Table 4, male column, table [`SEGMENT_TABLE`]); lengths scale with
//! stature (the table's reference stature is 1.741 m). Widths and the ankle height, which De Leva does
//! not give, are fractions of stature after Winter's body-segment proportions (hip joint centres
//! 0.10 H apart, ankle height 0.039 H, foot width 0.055 H). Presets then override the figures known
//! for a robot class ([`HumanoidPreset`]): leg lengths, feet, half-sitting posture, joint efforts.
//! A robot's legs are not a human's share of its stature, so a preset scales its trunk and head to
//! reach the robot's stature with straight legs, and its segments are not a human's masses either
//! (batteries and computers ride in the chest), so the chest carries a payload, a fraction of the
//! total mass solved in closed form for the robot's published half-sitting CoM height
//! ([`AnthropometricParams::calibrate_com_height`]): +6.5 % of the mass on the HRP-2 class, -0.5 %
//! on the TALOS class (measured by the test `builtin_presets_are_calibrated`).
//!
//! Kinematics (all joint frames parallel to the world at `q = 0`; x forward, y left, z up):
//! - free-floating `base_link` (pelvis, lower trunk), then `torso_1_joint` (yaw, z) and
//!   `torso_2_joint` (pitch, y) at the waist; the head is fixed to `torso_2_link`;
//! - each leg: `leg_{s}_1` hip yaw (z), `_2` hip roll (x), `_3` hip pitch (y), `_4` knee (y), `_5` ankle
//!   pitch (y), `_6` ankle roll (x); the sole frame `{s}_foot` (centre of the rectangular sole, z up,
//!   x forward) is fixed under the ankle;
//! - each arm: `arm_{s}_1` shoulder pitch (y), `_2` shoulder roll (x), `_3` upper-arm yaw (z), `_4`
//!   elbow (y), `_5` forearm yaw (z), `_6` wrist pitch (y), `_7` wrist roll (x); the hand frame
//!   `{s}_hand` sits at the palm centre.
//!
//! Joint limits used for sampling (radians; right side mirrored for roll and yaw):
//!
//! | joint | lower | upper |
//! |---|---|---|
//! | torso_1 (yaw) | -1.3 | 1.3 |
//! | torso_2 (pitch) | -0.26 | 0.78 |
//! | hip yaw (left) | -0.35 | 1.57 |
//! | hip roll (left) | -0.52 | 0.52 |
//! | hip pitch | -2.1 | 0.7 |
//! | knee | 0 | 2.6 |
//! | ankle pitch | -1.27 | 0.68 |
//! | ankle roll | -0.52 | 0.52 |
//! | shoulder pitch | -2.5 | 1.0 |
//! | shoulder roll (left) | -0.5 | 2.5 |
//! | upper-arm yaw | -1.5 | 1.5 |
//! | elbow | -2.4 | 0 |
//! | forearm yaw | -1.5 | 1.5 |
//! | wrist pitch | -1.2 | 1.2 |
//! | wrist roll | -0.8 | 0.8 |
//!
//! Collision geometry: boxes for pelvis, abdomen, chest, feet and hands, cylinders for the limbs, a
//! sphere for the head. Pairs that touch by construction at a joint (pelvis/thigh, chest/upper arm,
//! upper arm/forearm, forearm/hand, shank/foot, pelvis/chest) are disabled as an SRDF would, see
//! [`AnthropometricParams::disabled_pairs`]; adjacent bodies are skipped anyway.
//!
//! Measured collision-free rate of uniform sampling within the limits above (base fixed, 2000
//! draws, seed 1, measured during development): about 55 % on `hrp2`, 62 % on `talos` (the real
//! TALOS from `../shared`, meshes as convex hulls: 34 %; reference on the meshes: about 36 %). The
//! tests `builtin_collision_rates_in_band` and `talos_collision_free_rate` recompute them over 500
//! draws and print them.
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::description::{
    CollisionDesc, DescJointType, GeometryShape, InertialDesc, JointDesc, LinkDesc,
    RobotDescription,
};
use super::{ModelError, RobotModel, RootJoint};

/// One row of the anthropometric table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentRow {
    /// Segment name.
    pub segment: &'static str,
    /// Length at the reference stature 1.741 m, in m.
    pub length: f64,
    /// Mass, fraction of body mass.
    pub mass_fraction: f64,
    /// CoM position from the proximal end, fraction of length.
    pub com_fraction: f64,
    /// Radii of gyration (sagittal, transverse, longitudinal), fractions of length.
    pub gyration: [f64; 3],
}

const fn row(
    segment: &'static str,
    length_mm: f64,
    mass_pct: f64,
    com_pct: f64,
    g: [f64; 3],
) -> SegmentRow {
    SegmentRow {
        segment,
        length: length_mm / 1000.0,
        mass_fraction: mass_pct / 100.0,
        com_fraction: com_pct / 100.0,
        gyration: [g[0] / 100.0, g[1] / 100.0, g[2] / 100.0],
    }
}

/// De Leva (1996), Table 4, male: length (mm, reference stature 1741 mm), mass %, CoM % from the
/// proximal end, radii of gyration % (sagittal, transverse, longitudinal). The head is vertex to
/// cervicale (CoM measured from the vertex); the trunk parts go from the top down.
pub const SEGMENT_TABLE: [SegmentRow; 9] = [
    row("head", 242.9, 6.94, 50.02, [30.3, 31.5, 26.1]),
    row("upper_trunk", 170.7, 15.96, 29.99, [71.6, 45.4, 65.9]),
    row("middle_trunk", 215.5, 16.33, 45.02, [48.2, 38.3, 46.8]),
    row("lower_trunk", 145.7, 11.17, 61.15, [61.5, 55.1, 58.7]),
    row("upper_arm", 281.7, 2.71, 57.72, [28.5, 26.9, 15.8]),
    row("forearm", 268.9, 1.62, 45.74, [27.6, 26.5, 12.1]),
    row("hand", 86.2, 0.61, 79.00, [62.8, 51.3, 40.1]),
    row("thigh", 422.2, 14.16, 40.95, [32.9, 32.9, 14.9]),
    row("shank", 434.0, 4.33, 43.95, [25.1, 24.6, 10.2]),
];

/// Foot of the table (separate because its long axis is x): length 258.1 mm, 1.37 %, CoM 44.15 %,
/// radii (25.7, 24.5, 12.4) %.
const FOOT: SegmentRow = row("foot", 258.1, 1.37, 44.15, [25.7, 24.5, 12.4]);
const REF_STATURE: f64 = 1.741;

fn table(name: &str) -> SegmentRow {
    SEGMENT_TABLE
        .iter()
        .copied()
        .find(|r| r.segment == name)
        .unwrap_or(FOOT)
}

/// A named preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum HumanoidPreset {
    /// HRP-2-class humanoid: stature 1.539 m and 58 kg (Kaneko et al., ICRA 2004), thigh and shank
    /// 0.30 m, ankle height 0.105 m, foot 0.24 x 0.14 m; HRP-2's half-sitting posture (legs
    /// -26°/50°/-24°, shoulders 15° pitch and 10° out, elbows -30°, which puts the hips 0.6487 m above
    /// the soles as on the robot) and its half-sitting CoM height, 0.81 m above the soles (its walking
    /// pattern generators use 0.808-0.814 m), by the chest payload (see [`AnthropometricParams::payload`]).
    Hrp2,
    /// TALOS-class humanoid: 1.75 m, 93 kg, thigh 0.38 m, shank 0.325 m, ankle-to-sole 0.107 m, foot
    /// 0.21 x 0.13 m, TALOS's joint efforts and half-sitting posture (the SRDF's), and the half-sitting
    /// CoM height of the TALOS URDF, 0.8767 m above the soles (by the chest payload).
    Talos,
}

impl FromStr for HumanoidPreset {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self, ModelError> {
        match s.to_ascii_lowercase().as_str() {
            "hrp2" | "hrp-2" => Ok(Self::Hrp2),
            "talos" => Ok(Self::Talos),
            _ => Err(ModelError::UnknownConfiguration {
                name: s.to_string(),
                known: vec!["hrp2".into(), "talos".into()],
            }),
        }
    }
}

/// The joint values of the half-sitting posture (rad; the right side mirrors the rolls).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HalfSitting {
    /// Hip pitch (negative: thigh forward).
    pub hip_pitch: f64,
    /// Knee flexion.
    pub knee: f64,
    /// Ankle pitch.
    pub ankle_pitch: f64,
    /// Shoulder pitch.
    pub shoulder_pitch: f64,
    /// Shoulder roll of the left arm (outwards positive).
    pub shoulder_roll: f64,
    /// Elbow (negative: flexed).
    pub elbow: f64,
}

impl HalfSitting {
    /// TALOS's `half_sitting` (its SRDF): knees 0.859395 rad, hip and ankle pitch summing with the knee
    /// to zero so the soles stay parallel to the pelvis, arms 0.17 rad out with the elbows at -0.5 rad.
    pub const TALOS: Self = Self {
        hip_pitch: -0.411354,
        knee: 0.859395,
        ankle_pitch: -0.448041,
        shoulder_pitch: 0.0,
        shoulder_roll: 0.17,
        elbow: -0.5,
    };
    /// HRP-2's half-sitting: legs (-26°, 50°, -24°), shoulders 15° pitch and 10° out, elbows -30°.
    pub const HRP2: Self = Self {
        hip_pitch: -0.453_785_605_518_526,
        knee: 0.872_664_625_997_164_8,
        ankle_pitch: -0.418_879_020_478_639,
        shoulder_pitch: 0.261_799_387_799_149_4,
        shoulder_roll: 0.174_532_925_199_432_9,
        elbow: -0.523_598_775_598_298_8,
    };
}

/// Joint effort limits (N m) written into the model (and its URDF).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointEfforts {
    /// Hip yaw, roll, pitch, knee, ankle pitch, roll.
    pub leg: [f64; 6],
    /// Waist yaw and pitch.
    pub torso: [f64; 2],
    /// Shoulder pitch, roll, upper-arm yaw, elbow, forearm yaw, wrist pitch and roll.
    pub arm: [f64; 7],
}

impl JointEfforts {
    /// The same limit everywhere.
    pub const fn uniform(effort: f64) -> Self {
        Self {
            leg: [effort; 6],
            torso: [effort; 2],
            arm: [effort; 7],
        }
    }
    /// TALOS's (its URDF, joint by joint in this model's order).
    pub const TALOS: Self = Self {
        leg: [100.0, 160.0, 160.0, 300.0, 160.0, 100.0],
        torso: [78.0, 78.0],
        arm: [44.64, 22.32, 17.86, 17.86, 3.0, 6.6, 6.6],
    };
}

/// Every figure of the parametric humanoid (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnthropometricParams {
    /// Robot name.
    pub name: String,
    /// Stature.
    pub height: f64,
    /// Total mass.
    pub mass: f64,
    /// Hip joint centre to knee.
    pub thigh: f64,
    /// Knee to ankle.
    pub shank: f64,
    /// Ankle to sole.
    pub ankle_height: f64,
    /// Sole length (x).
    pub foot_length: f64,
    /// Sole width (y).
    pub foot_width: f64,
    /// Forward offset of the sole centre from the ankle.
    pub sole_forward: f64,
    /// Half distance between the hip joint centres.
    pub hip_half_width: f64,
    /// Height of the base origin above the hip joint centres.
    pub base_above_hips: f64,
    /// Lower trunk length (hips to waist joint is `lower_trunk - base_above_hips` above the base).
    pub lower_trunk: f64,
    /// Middle trunk length.
    pub middle_trunk: f64,
    /// Upper trunk length.
    pub upper_trunk: f64,
    /// Half distance between the shoulder joint centres.
    pub shoulder_half_width: f64,
    /// Shoulder joint centre below the top of the trunk.
    pub shoulder_drop: f64,
    /// Head length (neck to vertex).
    pub head: f64,
    /// Shoulder to elbow.
    pub upper_arm: f64,
    /// Elbow to wrist.
    pub forearm: f64,
    /// Wrist to the end of the hand.
    pub hand: f64,
    /// Fraction of the total mass carried at the chest on top of the segments (batteries,
    /// computers): every segment keeps `1 - payload` of its De Leva mass, the chest's CoM gets
    /// `payload` of the total mass (negative: a chest lighter than a human's). Zero for the
    /// anthropometric humanoid; the presets solve it for their half-sitting CoM height.
    pub payload: f64,
    /// Joint values of the `half_sitting` posture.
    pub half_sitting: HalfSitting,
    /// Joint effort limits.
    pub efforts: JointEfforts,
}

struct Seg {
    mass: f64,
    com: [f64; 3],
    inertia: [f64; 3],
}

impl AnthropometricParams {
    /// Figures from stature and mass (De Leva 1996 lengths scaled by `height / 1.741`).
    ///
    /// # Errors
    /// [`ModelError::InvalidValue`] for a non-positive or non-finite height or mass.
    pub fn from_height_mass(height: f64, mass: f64) -> Result<Self, ModelError> {
        if !(height > 0.0 && height.is_finite()) {
            return Err(ModelError::InvalidValue {
                what: "height",
                value: height,
            });
        }
        if !(mass > 0.0 && mass.is_finite()) {
            return Err(ModelError::InvalidValue {
                what: "mass",
                value: mass,
            });
        }
        let s = height / REF_STATURE;
        Ok(Self {
            name: "anthropomorphic".into(),
            height,
            mass,
            thigh: table("thigh").length * s,
            shank: table("shank").length * s,
            ankle_height: 0.039 * height,
            foot_length: FOOT.length * s,
            foot_width: 0.055 * height,
            sole_forward: 0.2 * FOOT.length * s,
            hip_half_width: 0.05 * height,
            base_above_hips: 0.5 * table("lower_trunk").length * s,
            lower_trunk: table("lower_trunk").length * s,
            middle_trunk: table("middle_trunk").length * s,
            upper_trunk: table("upper_trunk").length * s,
            shoulder_half_width: 0.105 * height,
            shoulder_drop: 0.03 * s,
            head: table("head").length * s,
            upper_arm: table("upper_arm").length * s,
            forearm: table("forearm").length * s,
            hand: table("hand").length * s,
            payload: 0.0,
            half_sitting: HalfSitting::TALOS,
            efforts: JointEfforts::uniform(200.0),
        })
    }

    /// Scales the trunk and head lengths so that the straight-legged stature (ankle, shank, thigh,
    /// the three trunk segments and the head stacked) equals `height`: a robot's legs are not a
    /// human's share of its stature.
    fn fit_trunk_to_stature(&mut self) {
        let legs = self.ankle_height + self.shank + self.thigh;
        let upper = self.lower_trunk + self.middle_trunk + self.upper_trunk + self.head;
        let k = (self.height - legs) / upper;
        self.base_above_hips *= k;
        self.lower_trunk *= k;
        self.middle_trunk *= k;
        self.upper_trunk *= k;
        self.head *= k;
    }

    /// The CoM height above the soles at half-sitting, and the height of the chest's CoM (where the
    /// payload sits) there.
    fn half_sitting_heights(&self) -> Result<(f64, f64), ModelError> {
        let m = self.model()?;
        let q = m.reference_configuration("half_sitting")?;
        let mut data = super::RobotData::new(&m);
        let c = crate::kinematics::center_of_mass(&m, &mut data, q)?;
        let chest = m
            .joint_id("torso_2_joint")
            .ok_or_else(|| ModelError::BadTree {
                file: self.name.clone(),
                problem: "no torso_2_joint".into(),
            })?;
        let chest_com = data.body_placements[chest].act(&self.chest_com());
        Ok((c[2], chest_com[2]))
    }

    /// Solves [`AnthropometricParams::payload`] for a half-sitting CoM height `target` above the
    /// soles. The CoM height is affine in the payload (`(1 - p) c_0 + p z_chest`), so one evaluation
    /// at `p = 0` gives it exactly.
    ///
    /// # Errors
    /// [`ModelError::InvalidValue`] when no payload between -50 % and 50 % of the mass reaches the
    /// target (the chest would weigh less than nothing or more than half the robot), and the errors
    /// of [`AnthropometricParams::model`].
    pub fn calibrate_com_height(&mut self, target: f64) -> Result<(), ModelError> {
        self.payload = 0.0;
        let (c0, chest) = self.half_sitting_heights()?;
        let p = (target - c0) / (chest - c0);
        let chest_share = table("upper_trunk").mass_fraction;
        if !(p.is_finite() && (-0.5..=0.5).contains(&p) && (1.0 - p) * chest_share + p > 0.0) {
            return Err(ModelError::InvalidValue {
                what: "payload for the half-sitting CoM height",
                value: p,
            });
        }
        self.payload = p;
        Ok(())
    }

    /// A preset.
    pub fn preset(p: HumanoidPreset) -> Self {
        match p {
            HumanoidPreset::Hrp2 => {
                let mut a = Self::from_height_mass(1.539, 58.0)
                    .unwrap_or_else(|_| unreachable!("valid constants"));
                a.name = "hrp2".into();
                a.thigh = 0.30;
                a.shank = 0.30;
                a.ankle_height = 0.105;
                a.foot_length = 0.24;
                a.foot_width = 0.14;
                a.sole_forward = 0.02;
                // Feet 0.14 m wide need hips at least that far apart to stand without overlap.
                a.hip_half_width = 0.08;
                a.half_sitting = HalfSitting::HRP2;
                a.fit_trunk_to_stature();
                a.calibrate_com_height(0.81)
                    .unwrap_or_else(|_| unreachable!("valid constants"));
                a
            }
            HumanoidPreset::Talos => {
                let mut a = Self::from_height_mass(1.75, 93.0)
                    .unwrap_or_else(|_| unreachable!("valid constants"));
                a.name = "talos".into();
                a.thigh = 0.38;
                a.shank = 0.325;
                a.ankle_height = 0.107;
                a.foot_length = 0.21;
                a.foot_width = 0.13;
                a.sole_forward = 0.0;
                a.hip_half_width = 0.085;
                a.half_sitting = HalfSitting::TALOS;
                a.efforts = JointEfforts::TALOS;
                a.fit_trunk_to_stature();
                a.calibrate_com_height(0.8767)
                    .unwrap_or_else(|_| unreachable!("valid constants"));
                a
            }
        }
    }

    fn scale(&self) -> f64 {
        self.height / REF_STATURE
    }

    /// Segment mass, CoM along `-z` (or given), principal inertias from the radii of gyration.
    fn seg(&self, name: &str, length: f64, com: [f64; 3]) -> Seg {
        let r = table(name);
        let m = r.mass_fraction * self.mass * (1.0 - self.payload);
        let g = r.gyration.map(|k| m * (k * length).powi(2));
        Seg {
            mass: m,
            com,
            inertia: g,
        }
    }

    /// The chest segment's CoM in its body frame (`torso_2_link`): where the payload sits.
    fn chest_com(&self) -> [f64; 3] {
        let top = self.middle_trunk + self.upper_trunk;
        [
            0.0,
            0.0,
            top - self.upper_trunk * table("upper_trunk").com_fraction,
        ]
    }

    /// The link-and-joint description (what [`AnthropometricParams::urdf`] writes).
    pub fn description(&self) -> RobotDescription {
        let s = self.scale();
        let mut links: Vec<LinkDesc> = Vec::new();
        let mut joints: Vec<JointDesc> = Vec::new();
        let inert = |g: &Seg| {
            Some(InertialDesc {
                xyz: g.com,
                rpy: [0.0; 3],
                mass: g.mass,
                inertia: [g.inertia[0], 0.0, 0.0, g.inertia[1], 0.0, g.inertia[2]],
            })
        };
        // Intermediate links of multi-axis joints carry no mass but an inertial element, as URDF
        // requires for the child of a moving joint.
        let massless = || {
            Some(InertialDesc {
                xyz: [0.0; 3],
                rpy: [0.0; 3],
                mass: 0.0,
                inertia: [0.0; 6],
            })
        };
        let coll = |xyz: [f64; 3], shape: GeometryShape| CollisionDesc {
            xyz,
            rpy: [0.0; 3],
            shape,
        };
        let cyl = |radius: f64, length: f64| GeometryShape::Cylinder { radius, length };
        let bx = |x: f64, y: f64, z: f64| GeometryShape::Box { size: [x, y, z] };
        let mut link =
            |name: &str, inertial: Option<InertialDesc>, collisions: Vec<CollisionDesc>| {
                links.push(LinkDesc {
                    name: name.into(),
                    inertial,
                    collisions,
                });
            };
        let mut joint = |name: &str,
                         t: DescJointType,
                         parent: &str,
                         child: &str,
                         xyz: [f64; 3],
                         axis: [f64; 3],
                         lim: (f64, f64)| {
            joints.push(JointDesc {
                name: name.into(),
                joint_type: t,
                parent: parent.into(),
                child: child.into(),
                xyz,
                rpy: [0.0; 3],
                axis,
                lower: lim.0,
                upper: lim.1,
                effort: 200.0,
                velocity: 5.0,
            });
        };
        use DescJointType::{Fixed, Revolute};
        let (ex, ey, ez) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);

        // Trunk.
        let waist = self.lower_trunk - self.base_above_hips;
        let lt = self.seg(
            "lower_trunk",
            self.lower_trunk,
            [
                0.0,
                0.0,
                waist - self.lower_trunk * table("lower_trunk").com_fraction,
            ],
        );
        link(
            "base_link",
            inert(&lt),
            vec![coll(
                [0.0, 0.0, waist - self.lower_trunk / 2.0],
                bx(
                    0.2 * s,
                    2.0 * self.hip_half_width + 0.06 * s,
                    self.lower_trunk,
                ),
            )],
        );
        let mt = self.seg(
            "middle_trunk",
            self.middle_trunk,
            [
                0.0,
                0.0,
                self.middle_trunk * (1.0 - table("middle_trunk").com_fraction),
            ],
        );
        link(
            "torso_1_link",
            inert(&mt),
            vec![coll(
                [0.0, 0.0, self.middle_trunk / 2.0],
                bx(0.2 * s, 0.26 * s, 0.9 * self.middle_trunk),
            )],
        );
        let top = self.middle_trunk + self.upper_trunk;
        let mut ut = self.seg("upper_trunk", self.upper_trunk, self.chest_com());
        // The payload is a point mass at the chest's CoM: mass only, no inertia of its own.
        ut.mass += self.payload * self.mass;
        let chest_half = self.shoulder_half_width - 0.07 * s;
        link(
            "torso_2_link",
            inert(&ut),
            vec![coll(
                [0.0, 0.0, self.middle_trunk + self.upper_trunk / 2.0],
                bx(0.22 * s, 2.0 * chest_half, self.upper_trunk),
            )],
        );
        let hd = self.seg(
            "head",
            self.head,
            [0.0, 0.0, self.head * (1.0 - table("head").com_fraction)],
        );
        link(
            "head_link",
            inert(&hd),
            vec![coll(
                [0.0, 0.0, 0.55 * self.head],
                GeometryShape::Sphere {
                    radius: 0.45 * self.head,
                },
            )],
        );
        joint(
            "torso_1_joint",
            Revolute,
            "base_link",
            "torso_1_link",
            [0.0, 0.0, waist],
            ez,
            (-1.3, 1.3),
        );
        joint(
            "torso_2_joint",
            Revolute,
            "torso_1_link",
            "torso_2_link",
            [0.0, 0.0, 0.0],
            ey,
            (-0.26, 0.78),
        );
        joint(
            "head_joint",
            Fixed,
            "torso_2_link",
            "head_link",
            [0.0, 0.0, top],
            ez,
            (0.0, 0.0),
        );

        for (side, sg) in [("left", 1.0), ("right", -1.0)] {
            // Mirror roll and yaw limits for the right side.
            let mirror = |lo: f64, hi: f64| if sg > 0.0 { (lo, hi) } else { (-hi, -lo) };
            // Leg.
            let l = |k: u32| format!("leg_{side}_{k}_link");
            let jn = |k: u32| format!("leg_{side}_{k}_joint");
            let th = self.seg(
                "thigh",
                self.thigh,
                [0.0, 0.0, -self.thigh * table("thigh").com_fraction],
            );
            let sh = self.seg(
                "shank",
                self.shank,
                [0.0, 0.0, -self.shank * table("shank").com_fraction],
            );
            let foot_m = FOOT.mass_fraction * self.mass * (1.0 - self.payload);
            let ft = Seg {
                mass: foot_m,
                com: [self.sole_forward, 0.0, -0.6 * self.ankle_height],
                inertia: [
                    foot_m * (FOOT.gyration[2] * self.foot_length).powi(2),
                    foot_m * (FOOT.gyration[1] * self.foot_length).powi(2),
                    foot_m * (FOOT.gyration[0] * self.foot_length).powi(2),
                ],
            };
            link(&l(1), massless(), vec![]);
            link(&l(2), massless(), vec![]);
            link(
                &l(3),
                inert(&th),
                vec![coll(
                    [0.0, 0.0, -self.thigh / 2.0],
                    cyl(0.06 * s, self.thigh - 0.1 * s),
                )],
            );
            link(
                &l(4),
                inert(&sh),
                vec![coll(
                    [0.0, 0.0, -self.shank / 2.0],
                    cyl(0.05 * s, self.shank - 0.08 * s),
                )],
            );
            link(&l(5), massless(), vec![]);
            link(
                &l(6),
                inert(&ft),
                vec![coll(
                    [self.sole_forward, 0.0, -0.6 * self.ankle_height],
                    bx(self.foot_length, self.foot_width, 0.8 * self.ankle_height),
                )],
            );
            link(&format!("{side}_foot"), None, vec![]);
            joint(
                &jn(1),
                Revolute,
                "base_link",
                &l(1),
                [0.0, sg * self.hip_half_width, -self.base_above_hips],
                ez,
                mirror(-0.35, 1.57),
            );
            joint(
                &jn(2),
                Revolute,
                &l(1),
                &l(2),
                [0.0; 3],
                ex,
                mirror(-0.52, 0.52),
            );
            joint(&jn(3), Revolute, &l(2), &l(3), [0.0; 3], ey, (-2.1, 0.7));
            joint(
                &jn(4),
                Revolute,
                &l(3),
                &l(4),
                [0.0, 0.0, -self.thigh],
                ey,
                (0.0, 2.6),
            );
            joint(
                &jn(5),
                Revolute,
                &l(4),
                &l(5),
                [0.0, 0.0, -self.shank],
                ey,
                (-1.27, 0.68),
            );
            joint(
                &jn(6),
                Revolute,
                &l(5),
                &l(6),
                [0.0; 3],
                ex,
                mirror(-0.52, 0.52),
            );
            joint(
                &format!("leg_{side}_sole_joint"),
                Fixed,
                &l(6),
                &format!("{side}_foot"),
                [self.sole_forward, 0.0, -self.ankle_height],
                ez,
                (0.0, 0.0),
            );
            // Arm.
            let a = |k: u32| format!("arm_{side}_{k}_link");
            let an = |k: u32| format!("arm_{side}_{k}_joint");
            let ua = self.seg(
                "upper_arm",
                self.upper_arm,
                [0.0, 0.0, -self.upper_arm * table("upper_arm").com_fraction],
            );
            let fa = self.seg(
                "forearm",
                self.forearm,
                [0.0, 0.0, -self.forearm * table("forearm").com_fraction],
            );
            let hn = self.seg(
                "hand",
                self.hand,
                [0.0, 0.0, -self.hand * table("hand").com_fraction],
            );
            link(&a(1), massless(), vec![]);
            link(&a(2), massless(), vec![]);
            link(
                &a(3),
                inert(&ua),
                vec![coll(
                    [0.0, 0.0, -self.upper_arm / 2.0],
                    cyl(0.045 * s, self.upper_arm - 0.1 * s),
                )],
            );
            link(&a(4), massless(), vec![]);
            link(
                &a(5),
                inert(&fa),
                vec![coll(
                    [0.0, 0.0, -self.forearm / 2.0],
                    cyl(0.035 * s, self.forearm - 0.06 * s),
                )],
            );
            link(&a(6), massless(), vec![]);
            link(
                &a(7),
                inert(&hn),
                vec![coll(
                    [0.0, 0.0, -self.hand / 2.0],
                    bx(0.035 * s, 0.08 * s, self.hand),
                )],
            );
            link(&format!("{side}_hand"), None, vec![]);
            let shoulder = [0.0, sg * self.shoulder_half_width, top - self.shoulder_drop];
            joint(
                &an(1),
                Revolute,
                "torso_2_link",
                &a(1),
                shoulder,
                ey,
                (-2.5, 1.0),
            );
            joint(
                &an(2),
                Revolute,
                &a(1),
                &a(2),
                [0.0; 3],
                ex,
                mirror(-0.5, 2.5),
            );
            joint(&an(3), Revolute, &a(2), &a(3), [0.0; 3], ez, (-1.5, 1.5));
            joint(
                &an(4),
                Revolute,
                &a(3),
                &a(4),
                [0.0, 0.0, -self.upper_arm],
                ey,
                (-2.4, 0.0),
            );
            joint(&an(5), Revolute, &a(4), &a(5), [0.0; 3], ez, (-1.5, 1.5));
            joint(
                &an(6),
                Revolute,
                &a(5),
                &a(6),
                [0.0, 0.0, -self.forearm],
                ey,
                (-1.2, 1.2),
            );
            joint(&an(7), Revolute, &a(6), &a(7), [0.0; 3], ex, (-0.8, 0.8));
            joint(
                &format!("arm_{side}_hand_joint"),
                Fixed,
                &a(7),
                &format!("{side}_hand"),
                [0.0, 0.0, -self.hand / 2.0],
                ez,
                (0.0, 0.0),
            );
        }
        // Effort limits by joint (the fixed joints keep theirs: they carry none).
        for j in joints
            .iter_mut()
            .filter(|j| j.joint_type == DescJointType::Revolute)
        {
            let k = |prefix: &str| {
                j.name
                    .strip_prefix(prefix)
                    .and_then(|r| r.split('_').next())
                    .and_then(|n| n.parse::<usize>().ok())
            };
            let e = &self.efforts;
            j.effort = if let Some(i) = k("leg_left_").or_else(|| k("leg_right_")) {
                e.leg[i - 1]
            } else if let Some(i) = k("arm_left_").or_else(|| k("arm_right_")) {
                e.arm[i - 1]
            } else if let Some(i) = k("torso_") {
                e.torso[i - 1]
            } else {
                j.effort
            };
        }
        RobotDescription {
            name: self.name.clone(),
            links,
            joints,
        }
    }

    /// Link pairs never checked for collision (they touch by construction at a joint).
    pub fn disabled_pairs(&self) -> Vec<(String, String)> {
        let mut v = vec![("base_link".to_string(), "torso_2_link".to_string())];
        for side in ["left", "right"] {
            v.push(("base_link".into(), format!("leg_{side}_3_link")));
            v.push((format!("leg_{side}_4_link"), format!("leg_{side}_6_link")));
            v.push((format!("arm_{side}_3_link"), format!("arm_{side}_5_link")));
            v.push((format!("arm_{side}_5_link"), format!("arm_{side}_7_link")));
            v.push(("torso_2_link".into(), format!("arm_{side}_3_link")));
        }
        v
    }

    /// Joint values of the half-sitting posture (without the base), from
    /// [`AnthropometricParams::half_sitting`]: torso upright, the legs' pitches, the arms' shoulder
    /// pitch and roll (mirrored on the right) and elbows.
    pub fn half_sitting_joints(&self) -> Vec<(String, f64)> {
        let mut v = vec![
            ("torso_1_joint".to_string(), 0.0),
            ("torso_2_joint".to_string(), 0.0),
        ];
        let h = &self.half_sitting;
        for (side, sg) in [("left", 1.0), ("right", -1.0)] {
            v.push((format!("leg_{side}_3_joint"), h.hip_pitch));
            v.push((format!("leg_{side}_4_joint"), h.knee));
            v.push((format!("leg_{side}_5_joint"), h.ankle_pitch));
            v.push((format!("arm_{side}_1_joint"), h.shoulder_pitch));
            v.push((format!("arm_{side}_2_joint"), sg * h.shoulder_roll));
            v.push((format!("arm_{side}_4_joint"), h.elbow));
        }
        v
    }

    /// URDF text of the model (written by this project).
    pub fn urdf(&self) -> String {
        self.description().to_urdf()
    }

    /// SRDF text: the `half_sitting` group state (base included) and the disabled pairs.
    ///
    /// # Errors
    /// As [`AnthropometricParams::model`] (the base height comes from kinematics).
    pub fn srdf(&self) -> Result<String, ModelError> {
        let m = self.model()?;
        let q = m.reference_configuration("half_sitting")?;
        let mut s = format!("<?xml version=\"1.0\"?>\n<robot name=\"{}\">\n", self.name);
        s.push_str("  <group_state name=\"half_sitting\" group=\"all\">\n");
        s.push_str(&format!(
            "    <joint name=\"root_joint\" value=\"{} {} {} {} {} {} {}\"/>\n",
            q[0], q[1], q[2], q[3], q[4], q[5], q[6]
        ));
        for j in m.joints.iter().skip(1) {
            s.push_str(&format!(
                "    <joint name=\"{}\" value=\"{}\"/>\n",
                j.name, q[j.idx_q]
            ));
        }
        s.push_str("  </group_state>\n");
        for (a, b) in self.disabled_pairs() {
            s.push_str(&format!(
                "  <disable_collisions link1=\"{a}\" link2=\"{b}\" reason=\"Adjacent\"/>\n"
            ));
        }
        s.push_str("</robot>\n");
        Ok(s)
    }

    /// The in-memory model: free-floating base, disabled pairs, and the `half_sitting` reference
    /// configuration with the base at the height that puts both soles at `z = 0`.
    ///
    /// # Errors
    /// [`ModelError::InvalidValue`] when a length is not positive.
    pub fn model(&self) -> Result<RobotModel, ModelError> {
        for (what, x) in [
            ("thigh", self.thigh),
            ("shank", self.shank),
            ("ankle_height", self.ankle_height),
            ("foot_length", self.foot_length),
            ("foot_width", self.foot_width),
            ("upper_arm", self.upper_arm),
            ("forearm", self.forearm),
            ("hand", self.hand),
        ] {
            if !(x > 0.0 && x.is_finite()) {
                return Err(ModelError::InvalidValue { what, value: x });
            }
        }
        let mut m =
            RobotModel::from_description(&self.description(), RootJoint::FreeFlyer, &self.name)?;
        m.disabled_collisions = self.disabled_pairs();
        let mut q = m.neutral();
        for (name, val) in self.half_sitting_joints() {
            if let Some(j) = m.joint_id(&name) {
                q[m.joints[j].idx_q] = val;
            }
        }
        let foot = m.frame_id("left_foot")?;
        let mut data = super::RobotData::new(&m);
        crate::kinematics::forward_kinematics(&m, &mut data, &q)?;
        q[2] = -crate::kinematics::frame_placement(&m, &data, foot).translation[2];
        m.reference_configurations.insert("half_sitting".into(), q);
        Ok(m)
    }
}

impl RobotModel {
    /// A built-in humanoid preset.
    ///
    /// # Errors
    /// None in practice (the presets are valid); typed for uniformity.
    pub fn builtin(preset: HumanoidPreset) -> Result<Self, ModelError> {
        AnthropometricParams::preset(preset).model()
    }

    /// Adds frames under the standard end-effector names (`left_foot`, `right_foot`, `left_hand`,
    /// `right_hand`) aliasing this model's own frames, for those absent and whose target exists:
    /// on TALOS `left_sole_link`, `right_sole_link`, `gripper_left_base_link`,
    /// `gripper_right_base_link` (falling back to `arm_*_7_link`). Returns the aliases added.
    pub fn add_standard_frame_aliases(&mut self) -> Vec<(String, String)> {
        let table: [(&str, &[&str]); 4] = [
            ("left_foot", &["left_sole_link", "l_sole", "LLEG_LINK5"]),
            ("right_foot", &["right_sole_link", "r_sole", "RLEG_LINK5"]),
            (
                "left_hand",
                &[
                    "gripper_left_base_link",
                    "arm_left_7_link",
                    "l_gripper",
                    "LARM_LINK6",
                ],
            ),
            (
                "right_hand",
                &[
                    "gripper_right_base_link",
                    "arm_right_7_link",
                    "r_gripper",
                    "RARM_LINK6",
                ],
            ),
        ];
        let mut added = Vec::new();
        for (alias, targets) in table {
            if self.frame_id(alias).is_ok() {
                continue;
            }
            if let Some(t) = targets.iter().find(|t| self.frame_id(t).is_ok())
                && self
                    .add_frame(alias, t, super::Placement::identity())
                    .is_ok()
            {
                added.push((alias.to_string(), t.to_string()));
            }
        }
        added
    }
}
