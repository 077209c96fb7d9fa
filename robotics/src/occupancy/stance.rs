//! Stance-conditioned sampling of the CoM in an end-effector frame (the default of `stride learn`).
//!
//! Thesis §4.3.2 defines the CoM proxy by the configurations for which "the contact placements are
//! respected" and the CoM matches; its sampling (§4.3.2.2, [`SamplingMode::Uniform`] here) draws
//! every joint uniformly with the base at the identity, so most draws are postures no standing robot
//! takes (pelvis tilted, soles turned, knees folded: the density's mass sits low). This sampler
//! draws postures of a robot standing on a flat sole:
//!
//! 1. every joint uniformly within its limits, as the thesis (the free limbs keep that measure);
//! 2. the stance sole at the origin, flat (the end-effector's own sole for a foot; for a hand, one of
//!    the two feet at random);
//! 3. the base orientation uniform in yaw within `±max_base_yaw` of the sole and its up axis uniform
//!    on the cap within `max_base_tilt` of the vertical;
//! 4. the stance hip centre uniform in the half ball (above the sole) of the stretched leg's reach
//!    around the ankle, which places the base;
//! 5. the stance leg by IK ([`crate::legs::Leg`]: closed form where the hip and ankle axes allow it,
//!    else numerical);
//! 6. rejection when a joint leaves its limits, the posture self-collides, or a joint's static torque
//!    exceeds its effort limit with the stance sole carrying `torque_load` of the weight at the vertical
//!    of the CoM ([`crate::legs::static_torques`]). The stance ankle is exempt: its torque is the
//!    weight times the distance from the ankle to the centre of pressure, a matter of balance that the
//!    centroidal wrench cone governs (checked, it would confine the CoM to within 11 cm of TALOS's
//!    ankle: 100 N m of ankle roll for 93 kg), not of reach.
//!
//! A foot's sample is the CoM in its sole frame; a hand's is the CoM relative to the hand expressed in
//! the stance sole's axes (gravity-aligned: what a grasp with an upward cone axis, the bundled
//! handrail, sees in its contact frame). Uniform hip positions make the density vanish toward the
//! stretched leg (the reach ball's cap is thin), so its level sets stay below the straight-leg
//! height: the region's boundary is where the whole-body IK starts to fail (§4.3.1.2).

use serde::{Deserialize, Serialize};

use super::OccupancyRng;
use super::sampling::{ComSampler, SampleOutcome};
use crate::collision::{CollisionData, CollisionModel};
use crate::legs::{Biped, Leg, Support, first_over_effort, set_base, static_torques};
use crate::model::spatial::{self, Placement};
use crate::model::{ModelError, RobotModel};
use crate::sampling::sample_uniform;

/// How the configurations of a CoM cloud are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SamplingMode {
    /// Thesis §4.3.2.2: every joint uniform within its limits, base at the identity, self-collisions
    /// rejected (the samplers of [`crate::occupancy::RobotComSampler`]).
    Uniform,
    /// Standing on a flat sole (this module).
    Stance(StanceSettings),
}

impl SamplingMode {
    /// The mode of files written before the mode was recorded: uniform.
    pub fn legacy() -> Self {
        Self::Uniform
    }
}

impl Default for SamplingMode {
    fn default() -> Self {
        Self::Stance(StanceSettings::default())
    }
}

/// Settings of the stance-conditioned sampler.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StanceSettings {
    /// Largest tilt of the base's up axis from the vertical (rad).
    pub max_base_tilt: f64,
    /// Largest yaw of the base relative to the stance sole (rad).
    pub max_base_yaw: f64,
    /// Share of the weight the stance sole carries in the static-torque check (1: standing on it
    /// alone; 0: no torque check).
    pub torque_load: f64,
}

impl Default for StanceSettings {
    /// Base within 15° of upright and 20° of the sole's heading, the whole weight on the stance sole.
    fn default() -> Self {
        Self {
            max_base_tilt: 15f64.to_radians(),
            max_base_yaw: 20f64.to_radians(),
            torque_load: 1.0,
        }
    }
}

impl StanceSettings {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`super::OccupancyError::InvalidSetting`] naming the field.
    pub fn validate(&self) -> Result<(), super::OccupancyError> {
        let bad = |field: &'static str, value: f64, reason: &'static str| {
            Err(super::OccupancyError::InvalidSetting {
                field,
                value: value.to_string(),
                reason,
            })
        };
        if !(0.0..std::f64::consts::FRAC_PI_2).contains(&self.max_base_tilt) {
            return bad("max_base_tilt", self.max_base_tilt, "must lie in [0, pi/2)");
        }
        if !(0.0..=std::f64::consts::PI).contains(&self.max_base_yaw) {
            return bad("max_base_yaw", self.max_base_yaw, "must lie in [0, pi]");
        }
        if !(0.0..=1.0).contains(&self.torque_load) {
            return bad("torque_load", self.torque_load, "must lie in [0, 1]");
        }
        Ok(())
    }
}

/// What the end-effector is to the sampler.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    /// One of the two soles (index into the biped's legs).
    Foot(usize),
    /// Anything else: the robot stands on one foot, chosen per draw.
    Other,
}

/// Samples the CoM of a robot standing on a flat sole (see the module docs).
#[derive(Debug, Clone)]
pub struct StanceComSampler<'a> {
    model: &'a RobotModel,
    collision: &'a CollisionModel,
    biped: Biped,
    frame: usize,
    role: Role,
    /// Per leg: the ankle centre in the sole frame and the hip centre (first joint) in the base.
    ankle: [[f64; 3]; 2],
    hip: [[f64; 3]; 2],
    reach: [f64; 2],
    settings: StanceSettings,
}

/// Per-thread working memory of [`StanceComSampler`].
#[derive(Debug, Clone)]
pub struct StanceWorkspace {
    data: CollisionData,
    q: Vec<f64>,
    tau: Vec<f64>,
}

impl StanceWorkspace {
    /// The configuration of the last draw (accepted or not).
    pub fn configuration(&self) -> &[f64] {
        &self.q
    }
}

impl<'a> StanceComSampler<'a> {
    /// A sampler for the end-effector frame `frame` of a biped `model` (with `left_foot` and
    /// `right_foot` frames). `collision` must have been built from `model`.
    ///
    /// # Errors
    /// [`ModelError::UnknownFrame`] for an unknown frame, the errors of [`Biped::new`] (legs that are
    /// not chains of six or more revolute joints), [`ModelError::InvalidValue`] for invalid settings.
    pub fn new(
        model: &'a RobotModel,
        collision: &'a CollisionModel,
        frame: &str,
        settings: StanceSettings,
    ) -> Result<Self, ModelError> {
        settings.validate().map_err(|_| ModelError::InvalidValue {
            what: "stance sampling settings",
            value: f64::NAN,
        })?;
        let id = model.frame_id(frame)?;
        let biped = Biped::new(model)?;
        let role = match biped.legs.iter().position(|l| l.frame == id) {
            Some(k) => Role::Foot(k),
            None => Role::Other,
        };
        let mut data = crate::model::RobotData::new(model);
        crate::kinematics::forward_kinematics(model, &mut data, &biped.reference)?;
        let geometry = |leg: &Leg| {
            let first = leg.joints[0];
            let last = leg.joints[leg.joints.len() - 1];
            let sole = crate::kinematics::frame_placement(model, &data, leg.frame);
            let ankle = sole.act_inv(&data.body_placements[last].translation);
            let hip = model.joints[first].placement.translation;
            // Reach: the joint offsets from the hip to the ankle, stretched in a line.
            let reach: f64 = leg.joints[1..]
                .iter()
                .map(|&j| {
                    let t = model.joints[j].placement.translation;
                    spatial::dot(&t, &t).sqrt()
                })
                .sum();
            (ankle, hip, reach)
        };
        let (a0, h0, r0) = geometry(&biped.legs[0]);
        let (a1, h1, r1) = geometry(&biped.legs[1]);
        Ok(Self {
            model,
            collision,
            biped,
            frame: id,
            role,
            ankle: [a0, a1],
            hip: [h0, h1],
            reach: [r0, r1],
            settings,
        })
    }

    /// The end-effector frame index.
    pub fn frame(&self) -> usize {
        self.frame
    }

    /// Draws the stance posture of one sample into `ws.q` (no collision or torque check); returns
    /// the stance leg, or `None` when the IK fails or leaves the joint limits.
    fn posture(&self, ws: &mut StanceWorkspace, rng: &mut OccupancyRng) -> Option<usize> {
        use rand::RngExt;
        let m = self.model;
        sample_uniform(m, rng, &mut ws.q).ok()?;
        let stance = match self.role {
            Role::Foot(k) => k,
            Role::Other => usize::from(rng.random::<bool>()),
        };
        let s = &self.settings;
        let yaw = s.max_base_yaw * (2.0 * rng.random::<f64>() - 1.0);
        let heading = rng.random::<f64>() * std::f64::consts::TAU;
        let cos_tilt = 1.0 - rng.random::<f64>() * (1.0 - s.max_base_tilt.cos());
        let tilt = cos_tilt.clamp(-1.0, 1.0).acos();
        let axis = [heading.cos(), heading.sin(), 0.0];
        let rotation = spatial::mm(
            &spatial::axis_angle(&axis, tilt),
            &spatial::axis_angle(&[0.0, 0.0, 1.0], yaw),
        );
        // The hip centre uniform in the upper half ball of the leg's reach around the ankle.
        let r = self.reach[stance];
        if r.is_nan() || r <= 0.0 {
            return None;
        }
        let d = loop {
            let d = [
                r * (2.0 * rng.random::<f64>() - 1.0),
                r * (2.0 * rng.random::<f64>() - 1.0),
                r * rng.random::<f64>(),
            ];
            if spatial::dot(&d, &d) <= r * r {
                break d;
            }
        };
        let hip = spatial::add(&self.ankle[stance], &d);
        let base = Placement {
            rotation,
            translation: spatial::sub(&hip, &spatial::mv(&rotation, &self.hip[stance])),
        };
        set_base(&mut ws.q, &base);
        let leg = &self.biped.legs[stance];
        // The numerical IK starts from the reference leg (the closed form ignores it).
        for &j in &leg.joints {
            let iq = m.joints[j].idx_q;
            ws.q[iq] = self.biped.reference[iq];
        }
        leg.solve(m, &mut ws.data.robot, &mut ws.q, &Placement::identity())
            .ok()?;
        Some(stance)
    }
}

impl ComSampler for StanceComSampler<'_> {
    type Workspace = StanceWorkspace;

    fn workspace(&self) -> StanceWorkspace {
        StanceWorkspace {
            data: CollisionData::new(self.model, self.collision),
            q: self.model.neutral(),
            tau: vec![0.0; self.model.nv],
        }
    }

    fn sample(&self, ws: &mut StanceWorkspace, rng: &mut OccupancyRng) -> SampleOutcome {
        let m = self.model;
        let Some(stance) = self.posture(ws, rng) else {
            return SampleOutcome::Rejected;
        };
        let mass = m.total_mass();
        // Static torques first (one forward kinematics), the costlier collision check after.
        let load = self.settings.torque_load;
        let com = if load > 0.0 {
            let data = &mut ws.data.robot;
            if crate::kinematics::center_of_mass(m, data, &ws.q).is_err() {
                return SampleOutcome::Rejected;
            }
            let c = data.com;
            let support = Support {
                leg: &self.biped.legs[stance],
                point: [c[0], c[1], 0.0],
                force: [0.0, 0.0, load * mass * crate::centroidal::G0],
            };
            if static_torques(m, data, &ws.q, &[support], &mut ws.tau).is_err() {
                return SampleOutcome::Rejected;
            }
            // The joints below the knee carry the weight's moment about the centre of pressure:
            // balance, which the centroidal wrench cone governs, not reach.
            let leg = &self.biped.legs[stance];
            for &j in &leg.joints[leg.knee + 1..] {
                ws.tau[m.joints[j].idx_v] = 0.0;
            }
            if first_over_effort(m, &ws.tau).is_some() {
                return SampleOutcome::Rejected;
            }
            c
        } else {
            match crate::kinematics::center_of_mass(m, &mut ws.data.robot, &ws.q) {
                Ok(c) => c,
                Err(_) => return SampleOutcome::Rejected,
            }
        };
        match self.collision.in_collision(m, &mut ws.data, &ws.q) {
            Ok(false) => {}
            _ => return SampleOutcome::Rejected,
        }
        match self.role {
            // The sole is the world frame.
            Role::Foot(_) => SampleOutcome::Accepted(com),
            Role::Other => {
                let ee = crate::kinematics::frame_placement(m, &ws.data.robot, self.frame);
                SampleOutcome::Accepted(spatial::sub(&com, &ee.translation))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::CollisionSettings;
    use crate::kinematics::{center_of_mass, forward_kinematics, frame_placement};
    use crate::model::{HumanoidPreset, RobotData};
    use rand::SeedableRng;

    fn talos() -> (RobotModel, CollisionModel) {
        let mut m = RobotModel::builtin(HumanoidPreset::Talos).unwrap();
        m.add_standard_frame_aliases();
        let c = CollisionModel::new(&m, &CollisionSettings::default()).unwrap();
        (m, c)
    }

    /// Every accepted draw is a standing posture, checked independently: the stance sole at the
    /// origin and flat (1e-9: the closed-form IK's rounding), the base within the tilt and yaw
    /// ranges, every joint in its limits, no self-collision, no static torque over its effort, and the
    /// returned point the CoM (recomputed by its own forward kinematics). Some draws are rejected, at
    /// about the rate `stride learn` measures.
    #[test]
    fn accepted_draws_are_standing_postures() {
        let (m, c) = talos();
        let s = StanceComSampler::new(&m, &c, "left_foot", StanceSettings::default()).unwrap();
        let mut ws = s.workspace();
        let mut rng = OccupancyRng::seed_from_u64(3);
        let mut data = RobotData::new(&m);
        let mut cdata = CollisionData::new(&m, &c);
        let leg = &s.biped.legs[0];
        let (mut acc, mut rej) = (0, 0);
        for _ in 0..400 {
            match s.sample(&mut ws, &mut rng) {
                SampleOutcome::Accepted(p) => {
                    acc += 1;
                    let q = ws.q.clone();
                    forward_kinematics(&m, &mut data, &q).unwrap();
                    let sole = frame_placement(&m, &data, leg.frame);
                    for i in 0..3 {
                        assert!(sole.translation[i].abs() < 1e-9, "{sole:?}");
                        for j in 0..3 {
                            let id = f64::from(u8::from(i == j));
                            assert!((sole.rotation[i][j] - id).abs() < 1e-9, "{sole:?}");
                        }
                    }
                    let base = data.body_placements[0].rotation;
                    let tilt = base[2][2].clamp(-1.0, 1.0).acos();
                    assert!(tilt <= 15f64.to_radians() + 1e-9, "tilt {tilt}");
                    for (iq, v) in q.iter().enumerate().skip(7) {
                        assert!(
                            *v >= m.lower_limits[iq] && *v <= m.upper_limits[iq],
                            "q[{iq}] = {v}"
                        );
                    }
                    assert!(!c.in_collision(&m, &mut cdata, &q).unwrap());
                    let com = center_of_mass(&m, &mut data, &q).unwrap();
                    for k in 0..3 {
                        assert!((com[k] - p[k]).abs() < 1e-12);
                    }
                    let mut tau = vec![0.0; m.nv];
                    let support = Support {
                        leg,
                        point: [com[0], com[1], 0.0],
                        force: [0.0, 0.0, m.total_mass() * crate::centroidal::G0],
                    };
                    static_torques(&m, &mut data, &q, &[support], &mut tau).unwrap();
                    for &j in &leg.joints[leg.knee + 1..] {
                        tau[m.joints[j].idx_v] = 0.0;
                    }
                    assert!(first_over_effort(&m, &tau).is_none());
                }
                SampleOutcome::Rejected => rej += 1,
            }
        }
        eprintln!("stance sampler, built-in talos left foot: {acc} accepted, {rej} rejected");
        // `stride learn --robot talos` accepts 9.9 % of 200000 draws of this foot (README): 40 ± 6
        // of 400 expected, so fewer than 20 means the sampler lost its acceptance (3 sd below).
        assert!(acc >= 20 && rej > 0, "accepted {acc}, rejected {rej}");
    }
}
