//! The second-order inverse kinematics: task assembly, the initial configuration, one control step,
//! and the motion (see the module docs of [`crate::wholebody`] for the formulation).
use std::collections::BTreeMap;

use faer::reborrow::ReborrowMut;
use serde::{Deserialize, Serialize};

use super::WholeBodyError;
use super::hqp::{HierarchicalQp, HqpSettings, HqpStatus};
use super::plan::CentroidalPlan;
use super::report::{
    EffectorStats, FailureTracker, InitialPosture, SampleErrors, TrackingReport, WholeBodyMotion,
};
use super::swing::{self, EffectorReference, EffectorTrajectory, SwingSettings, log3};
use crate::collision::{CollisionData, CollisionModel, CollisionSettings, Proximity};
use crate::kinematics::{
    ReferenceFrame, centroidal_momentum_motion, com_motion, forward_kinematics, frame_motion,
    frame_placement, integrate_exponential, update_centroidal_momentum_matrix, update_com_jacobian,
    update_frame_jacobian, update_velocities,
};
use crate::locomotion::SwingWaypoints;
use crate::model::spatial::{self, M3, Placement, V3};
use crate::model::{JointKind, RobotData, RobotModel};

/// Levels of the hierarchy: self-collision constraints (with slacks, see
/// [`CollisionAvoidance`]), contacts and swings, CoM and base (and momentum), posture.
const LEVEL_COLLISIONS: usize = 0;
const LEVEL_CONTACTS: usize = 1;
const LEVEL_COM: usize = 2;
const LEVEL_POSTURE: usize = 3;

/// Contact error below which the initial configuration's solve ranks iterates by their CoM error
/// alone (m or rad); [`WholeBodySettings::initial_tolerance`] is the looser bar for "reached".
const INITIAL_AIM: f64 = 1e-9;

/// Largest change of any coordinate in one Gauss-Newton step of the initial configuration (rad or
/// m): the damping is sized for accelerations, so near a singularity an unreachable task would
/// otherwise throw the configuration across the joint range in one step.
const INITIAL_MAX_STEP: f64 = 0.1;

/// Self-collision avoidance: each pair of geometries closer than `activation` gets the velocity
/// damper `ḋ(t + dt) >= -approach_speed (d - safety) / (activation - safety)` (Faverjon and
/// Tournassoud 1987, Kanehiro et al. 2008): at the activation distance the pair may approach at
/// `approach_speed`, and no faster than it shrinks towards `safety`, which is never crossed to first
/// order (`approach_speed dt < activation - safety`). The rows are the hierarchy's top level as
/// inequalities `C a - s = b, s >= 0` with slack variables (so an infeasible row costs its residual,
/// not the solve), kept as constraints by every level below.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CollisionAvoidance {
    /// Distance below which a pair is constrained (m).
    pub activation: f64,
    /// Distance kept (m).
    pub safety: f64,
    /// Approach speed allowed at the activation distance (m/s).
    pub approach_speed: f64,
    /// At most this many pairs (the closest) per step.
    pub max_pairs: usize,
}

impl Default for CollisionAvoidance {
    fn default() -> Self {
        Self {
            activation: 0.02,
            safety: 0.005,
            approach_speed: 0.3,
            max_pairs: 16,
        }
    }
}

/// Proportional and derivative gains of a task (`Kp` in 1/s², `Kd` in 1/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// `Kp`.
    pub stiffness: f64,
    /// `Kd`.
    pub damping: f64,
}

impl Gains {
    /// Critically damped gains of stiffness `kp`: `Kd = 2 sqrt(Kp)`.
    pub fn critical(kp: f64) -> Self {
        Self {
            stiffness: kp,
            damping: 2.0 * kp.sqrt(),
        }
    }
}

/// The optional angular-momentum task of level 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MomentumTask {
    /// Weight of its rows against the CoM's (rows in m²/s² per unit mass, against m/s²).
    pub weight: f64,
    /// Gain on the momentum error (1/s).
    pub damping: f64,
}

/// Errors above which a task counts as not followed (reported as a [`super::TrackingFailure`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackingThresholds {
    /// CoM against the plan (m).
    pub com: f64,
    /// Stance end effector's position drift (m).
    pub contact_position: f64,
    /// Stance end effector's orientation drift (rad).
    pub contact_orientation: f64,
    /// Swinging end effector's position error (m).
    pub swing_position: f64,
    /// Swinging end effector's orientation error (rad).
    pub swing_orientation: f64,
    /// Base orientation error (rad).
    pub base_orientation: f64,
}

impl Default for TrackingThresholds {
    fn default() -> Self {
        Self {
            com: 5e-3,
            contact_position: 5e-4,
            contact_orientation: 5e-4,
            swing_position: 1e-2,
            swing_orientation: 0.05,
            base_orientation: 0.1,
        }
    }
}

/// Settings of the whole-body motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WholeBodySettings {
    /// Control rate (Hz).
    pub rate: f64,
    /// Stance end effectors.
    pub contact: Gains,
    /// Swinging end effectors.
    pub swing: Gains,
    /// CoM.
    pub com: Gains,
    /// Base orientation.
    pub base: Gains,
    /// Posture (low gain: it only keeps the null space from drifting).
    pub posture: Gains,
    /// The angular momentum of the plan in level 2 (`None`: not tracked, only reported).
    pub angular_momentum: Option<MomentumTask>,
    /// Self-collision avoidance (`None`: none; the report still measures the distance).
    pub collision_avoidance: Option<CollisionAvoidance>,
    /// The reference configuration of the posture task (falls back to the neutral configuration
    /// when the model has none of this name).
    pub posture_configuration: String,
    /// End-effector swings.
    pub swings: SwingSettings,
    /// The hierarchical QP.
    pub hqp: HqpSettings,
    /// When a task counts as failed.
    pub thresholds: TrackingThresholds,
    /// Iterations of the initial-configuration solve.
    pub initial_iterations: usize,
    /// Largest task error of the solved initial configuration (m or rad) for it to count as reached
    /// (default 1e-6: a micrometre, far below the stance-drift bar of the tracking report, 0.5 mm;
    /// with self-collision rows at the top a grip can end a fraction of a micrometre short).
    pub initial_tolerance: f64,
}

impl Default for WholeBodySettings {
    fn default() -> Self {
        Self {
            rate: 200.0,
            contact: Gains::critical(1000.0),
            swing: Gains::critical(1000.0),
            com: Gains::critical(1000.0),
            base: Gains::critical(400.0),
            posture: Gains::critical(10.0),
            angular_momentum: None,
            collision_avoidance: Some(CollisionAvoidance::default()),
            posture_configuration: "half_sitting".into(),
            swings: SwingSettings::default(),
            hqp: HqpSettings::default(),
            thresholds: TrackingThresholds::default(),
            initial_iterations: 200,
            initial_tolerance: 1e-6,
        }
    }
}

impl WholeBodySettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`WholeBodyError::InvalidSetting`] naming the field.
    pub fn validate(&self) -> Result<(), WholeBodyError> {
        let bad = |field: &str, value: f64, reason: &str| {
            Err(WholeBodyError::InvalidSetting {
                field: field.to_string(),
                value: value.to_string(),
                reason: reason.to_string(),
            })
        };
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return bad("rate", self.rate, "must be finite and > 0");
        }
        for (name, g) in [
            ("contact", self.contact),
            ("swing", self.swing),
            ("com", self.com),
            ("base", self.base),
            ("posture", self.posture),
        ] {
            for (f, v) in [("stiffness", g.stiffness), ("damping", g.damping)] {
                if !(v.is_finite() && v >= 0.0) {
                    return bad(&format!("{name}.{f}"), v, "must be finite and >= 0");
                }
            }
        }
        if let Some(m) = self.angular_momentum {
            for (f, v) in [("weight", m.weight), ("damping", m.damping)] {
                if !(v.is_finite() && v >= 0.0) {
                    return bad(
                        &format!("angular_momentum.{f}"),
                        v,
                        "must be finite and >= 0",
                    );
                }
            }
        }
        if let Some(c) = self.collision_avoidance {
            if !(c.safety >= 0.0 && c.activation > c.safety && c.activation.is_finite()) {
                return bad(
                    "collision_avoidance.activation",
                    c.activation,
                    "must be finite and above the safety distance (>= 0)",
                );
            }
            if !(c.approach_speed > 0.0 && c.approach_speed / self.rate < c.activation - c.safety) {
                return bad(
                    "collision_avoidance.approach_speed",
                    c.approach_speed,
                    "must be > 0 and below (activation - safety) * rate",
                );
            }
            if c.max_pairs == 0 {
                return bad("collision_avoidance.max_pairs", 0.0, "at least one pair");
            }
        }
        let h = &self.hqp;
        if !(h.damping.is_finite() && h.damping >= 0.0) {
            return bad("hqp.damping", h.damping, "must be finite and >= 0");
        }
        if !(h.rank_tolerance > 0.0 && h.rank_tolerance < 1.0) {
            return bad("hqp.rank_tolerance", h.rank_tolerance, "must lie in (0, 1)");
        }
        if !(h.tolerance > 0.0 && h.tolerance < 1.0) {
            return bad("hqp.tolerance", h.tolerance, "must lie in (0, 1)");
        }
        if h.max_iter == 0 {
            return bad("hqp.max_iter", 0.0, "at least one iteration");
        }
        let t = &self.thresholds;
        for (f, v) in [
            ("com", t.com),
            ("contact_position", t.contact_position),
            ("contact_orientation", t.contact_orientation),
            ("swing_position", t.swing_position),
            ("swing_orientation", t.swing_orientation),
            ("base_orientation", t.base_orientation),
        ] {
            if v.is_nan() || v <= 0.0 {
                return bad(&format!("thresholds.{f}"), v, "must be > 0");
            }
        }
        if self.initial_tolerance.is_nan() || self.initial_tolerance <= 0.0 {
            return bad("initial_tolerance", self.initial_tolerance, "must be > 0");
        }
        swing::validate_settings(&self.swings)
    }
}

/// The best iterate of the initial configuration's solve: its key (overlap of the closest pair,
/// contact error, CoM and base error), configuration, and largest task error with its task.
type BestIterate = ([f64; 3], Vec<f64>, (f64, String));

/// The gains of one step, copied out of the settings.
#[derive(Clone, Copy)]
struct Gainset {
    contact: Gains,
    swing: Gains,
    com: Gains,
    base: Gains,
    posture: Gains,
    angular_momentum: Option<MomentumTask>,
}

/// One end effector of the motion: its frame and its trajectory.
#[derive(Debug, Clone)]
struct Effector {
    frame: usize,
    trajectory: EffectorTrajectory,
}

/// Errors of one evaluation, per task group, and the effector that had the largest.
#[derive(Debug, Clone, Copy, Default)]
struct Errors {
    sample: SampleErrors,
    worst_stance: Option<usize>,
    worst_swing: Option<usize>,
}

/// The whole-body solver of one plan on one robot: built once ([`WholeBody::new`], which also solves
/// the initial configuration), then [`WholeBody::run`] for the motion or [`WholeBody::step`] for one
/// control step.
#[derive(Debug, Clone)]
pub struct WholeBody {
    model: RobotModel,
    data: RobotData,
    plan: CentroidalPlan,
    settings: WholeBodySettings,
    effectors: Vec<Effector>,
    feet: Vec<usize>,
    hqp: HierarchicalQp,
    posture: Vec<f64>,
    /// Base orientation of the posture with the feet's mean yaw there.
    base_rest: (M3<f64>, f64),
    dt: f64,
    q0: Vec<f64>,
    initial: InitialPosture,
    refs: Vec<Option<EffectorReference>>,
    collision: Option<(CollisionModel, CollisionData)>,
    /// The pairs constrained at the last step (capacity: every pair, so listing never allocates).
    near: Vec<Proximity>,
    /// One distance row.
    row: Vec<f64>,
}

fn yaw_of(r: &M3<f64>) -> f64 {
    r[1][0].atan2(r[0][0])
}

fn rot_z(psi: f64) -> M3<f64> {
    let (s, c) = psi.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// Wraps `a` to within pi of `reference`.
fn unwrap_near(a: f64, reference: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    a - two_pi * ((a - reference) / two_pi).round()
}

impl WholeBody {
    /// Sets up the motion of `model` along `plan`: checks the end effectors' frames (the standard
    /// aliases `left_foot`, ... are added to a copy of the model), solves the initial configuration
    /// (at rest, self-collisions, contacts of the first phase, the plan's initial CoM, upright base,
    /// posture) and builds the end-effector trajectories (`waypoints` for the swings that have them).
    ///
    /// # Errors
    /// [`WholeBodyError::NoFreeFlyer`], [`WholeBodyError::UnknownEffector`], invalid settings or
    /// waypoints, [`WholeBodyError::ContactMoved`].
    pub fn new(
        model: &RobotModel,
        plan: &CentroidalPlan,
        settings: &WholeBodySettings,
        waypoints: &[SwingWaypoints],
    ) -> Result<Self, WholeBodyError> {
        settings.validate()?;
        let mut model = model.clone();
        if !model.has_free_flyer() {
            return Err(WholeBodyError::NoFreeFlyer {
                robot: model.name.clone(),
            });
        }
        model.add_standard_frame_aliases();
        let names = swing::effectors(&plan.contacts);
        let mut frames = Vec::with_capacity(names.len());
        for n in &names {
            frames.push(
                model
                    .frame_id(n)
                    .map_err(|_| WholeBodyError::UnknownEffector {
                        effector: n.clone(),
                        robot: model.name.clone(),
                    })?,
            );
        }
        let mut posture = match model.reference_configuration(&settings.posture_configuration) {
            Ok(q) => q.to_vec(),
            Err(_) => model.neutral(),
        };
        for ((p, lo), hi) in posture
            .iter_mut()
            .zip(&model.lower_limits)
            .zip(&model.upper_limits)
            .skip(7)
        {
            *p = p.clamp(*lo, *hi);
        }
        let mut data = RobotData::new(&model);
        // Feet: names with "foot", else the surface-contact end effectors.
        let by_name: Vec<usize> = (0..names.len())
            .filter(|&i| names[i].contains("foot"))
            .collect();
        let feet_frames: Vec<usize> = if by_name.is_empty() {
            (0..names.len())
                .filter(|&i| {
                    plan.contacts.phases.iter().any(|p| {
                        p.contact(&names[i]).is_some_and(|c| {
                            matches!(c.surface, crate::contact::ContactSurface::Rectangle { .. })
                        })
                    })
                })
                .collect()
        } else {
            by_name
        };
        forward_kinematics(&model, &mut data, &posture)?;
        let rest_rotation = data.body_placements[0].rotation;
        let rest_yaw = mean_angle(
            feet_frames
                .iter()
                .map(|&i| yaw_of(&frame_placement(&model, &data, frames[i]).rotation)),
        )
        .unwrap_or_else(|| yaw_of(&rest_rotation));
        let level1: usize = 6 * names.len();
        let level2 = 6 + if settings.angular_momentum.is_some() {
            3
        } else {
            0
        };
        let max_pairs = settings.collision_avoidance.map_or(0, |c| c.max_pairs);
        let hqp = HierarchicalQp::new(
            model.nv + max_pairs,
            &[max_pairs, level1, level2, model.nv - 6],
            settings.hqp,
        );
        let collision = match settings.collision_avoidance {
            Some(_) => {
                let cm = CollisionModel::new(&model, &CollisionSettings::default())?;
                let cd = CollisionData::new(&model, &cm);
                Some((cm, cd))
            }
            None => None,
        };
        let dt = 1.0 / settings.rate;
        let nv_total = model.nv;
        // Provisional trajectories (holds and swings between contacts) for the initial solve.
        let provisional = swing::build_trajectories(
            &plan.contacts,
            &plan.phase_times,
            &settings.swings,
            waypoints,
            &BTreeMap::new(),
        )?;
        let mut wb = Self {
            q0: posture.clone(),
            model,
            data,
            plan: plan.clone(),
            settings: settings.clone(),
            effectors: frames
                .iter()
                .zip(provisional)
                .map(|(&frame, trajectory)| Effector { frame, trajectory })
                .collect(),
            feet: feet_frames,
            hqp,
            posture,
            base_rest: (rest_rotation, rest_yaw),
            dt,
            initial: InitialPosture::default(),
            refs: vec![None; names.len()],
            near: Vec::with_capacity(collision.as_ref().map_or(0, |(cm, _)| cm.pairs.len())),
            row: vec![0.0; nv_total],
            collision,
        };
        wb.solve_initial()?;
        // End effectors first in contact after t = 0 are approached from their initial pose.
        let q0 = wb.q0.clone();
        forward_kinematics(&wb.model, &mut wb.data, &q0)?;
        let mut initial = BTreeMap::new();
        for (name, e) in names.iter().zip(&wb.effectors) {
            if plan.contacts.phases[0].contact(name).is_none() {
                initial.insert(name.clone(), frame_placement(&wb.model, &wb.data, e.frame));
            }
        }
        let trajectories = swing::build_trajectories(
            &plan.contacts,
            &plan.phase_times,
            &settings.swings,
            waypoints,
            &initial,
        )?;
        for (e, t) in wb.effectors.iter_mut().zip(trajectories) {
            e.trajectory = t;
        }
        Ok(wb)
    }

    /// The model (with the standard frame aliases).
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The initial configuration (at rest).
    pub fn initial_configuration(&self) -> &[f64] {
        &self.q0
    }

    /// The end-effector trajectories, with their frames.
    pub fn trajectories(&self) -> impl Iterator<Item = (usize, &EffectorTrajectory)> {
        self.effectors.iter().map(|e| (e.frame, &e.trajectory))
    }

    /// The control period (s).
    pub fn period(&self) -> f64 {
        self.dt
    }

    /// The base orientation reference at `t`: the posture's base orientation turned by the feet's
    /// mean yaw, with its angular velocity and acceleration about world z.
    fn base_reference(&self, t: f64) -> (M3<f64>, f64, f64) {
        let (r0, yaw0) = self.base_rest;
        let mut first = None;
        let (mut sum, mut rate, mut acc, mut n) = (0.0, 0.0, 0.0, 0.0);
        for &i in &self.feet {
            if let Some(r) = self.effectors[i].trajectory.reference(t) {
                let y = yaw_of(&r.placement.rotation);
                let y = unwrap_near(y, *first.get_or_insert(y));
                sum += y;
                rate += r.velocity[5];
                acc += r.acceleration[5];
                n += 1.0;
            }
        }
        if n == 0.0 {
            return (r0, 0.0, 0.0);
        }
        let yaw = sum / n - yaw0;
        (spatial::mm(&rot_z(yaw), &r0), rate / n, acc / n)
    }

    /// The position-level hierarchy at the plan's start, iterated to convergence (Gauss-Newton steps
    /// `q <- q ⊕ dq` with the joint limits as bounds on `dq`): self-collisions (the pairs within the
    /// activation distance kept at the safety distance to first order), contacts, CoM and base,
    /// posture. Each step is cut to [`INITIAL_MAX_STEP`] in every coordinate, and the iterate kept
    /// is the best met (lexicographically: overlap of the closest pair, contact error, CoM and base
    /// error), so an unreachable task (a CoM above what the legs reach) ends at the nearest reachable
    /// pose instead of wherever the last damped step near the singularity threw it.
    #[allow(clippy::needless_range_loop)]
    fn solve_initial(&mut self) -> Result<(), WholeBodyError> {
        let nv = self.model.nv;
        let c0 = self.plan.sample(0.0).com;
        let (r_ref, _, _) = self.base_reference(0.0);
        let mut q = self.posture.clone();
        // Start upright at the reference yaw with the CoM over the plan's.
        let quat = spatial::matrix_to_quat(&r_ref);
        q[3..7].copy_from_slice(&quat);
        forward_kinematics(&self.model, &mut self.data, &q)?;
        update_com_jacobian(&self.model, &mut self.data);
        let com = self.data.com;
        for k in 0..3 {
            q[k] += c0[k] - com[k];
        }
        for (i, e) in self.effectors.iter().enumerate() {
            self.refs[i] = e.trajectory.reference(0.0).filter(|r| r.contact);
        }
        let mut next = q.clone();
        let mut iterations = 0;
        let mut worst = (0.0, String::new());
        let tolerance = self.settings.initial_tolerance;
        let mut best: Option<BestIterate> = None;
        for it in 0..self.settings.initial_iterations {
            iterations = it + 1;
            forward_kinematics(&self.model, &mut self.data, &q)?;
            self.fill_collisions(None);
            let overlap = self.near.first().map_or(0.0, |p| (-p.distance).max(0.0));
            worst = (0.0, String::new());
            let mut contact_error = 0.0_f64;
            let com_error;
            // Level 1: contacts.
            let mut rows = 0;
            let dims: usize = self.refs.iter().flatten().map(|r| r.dims).sum();
            {
                let model = &self.model;
                let data = &mut self.data;
                let mut lvl = self.hqp.level_mut(LEVEL_CONTACTS, dims);
                for (i, e) in self.effectors.iter().enumerate() {
                    let Some(r) = &self.refs[i] else { continue };
                    let pl = frame_placement(model, data, e.frame);
                    let err = pose_error(&r.placement, &pl);
                    update_frame_jacobian(model, data, e.frame, ReferenceFrame::WorldAligned)?;
                    let j = &data.frame_jacobian;
                    for d in 0..r.dims {
                        for c in 0..nv {
                            lvl.a[(rows + d, c)] = j[(d, c)];
                        }
                        lvl.b[rows + d] = err[d];
                    }
                    let (ep, eo) = (
                        norm3(&err[..3]),
                        if r.dims == 6 { norm3(&err[3..]) } else { 0.0 },
                    );
                    let name = model.frames[e.frame].name.clone();
                    contact_error = contact_error.max(ep.max(eo));
                    if ep.max(eo) > worst.0 {
                        worst = (ep.max(eo), format!("contact {name}"));
                    }
                    rows += r.dims;
                }
            }
            // Level 2: CoM and base orientation.
            {
                let model = &self.model;
                let data = &mut self.data;
                update_com_jacobian(model, data);
                let jc = &data.com_jacobian;
                let com = data.com;
                let rb = data.body_placements[0].rotation;
                let eo = log3(&spatial::mm(&r_ref, &spatial::transpose(&rb)));
                let mut lvl = self.hqp.level_mut(LEVEL_COM, 6);
                lvl.clear();
                for d in 0..3 {
                    for c in 0..nv {
                        lvl.a[(d, c)] = jc[(d, c)];
                    }
                    lvl.b[d] = c0[d] - com[d];
                    // World angular velocity of the base: R w_local.
                    for k in 0..3 {
                        lvl.a[(3 + d, 3 + k)] = rb[d][k];
                    }
                    lvl.b[3 + d] = eo[d];
                }
                let ec = norm3(&[c0[0] - com[0], c0[1] - com[1], c0[2] - com[2]]);
                com_error = ec.max(norm3(&eo));
                if ec > worst.0 {
                    worst = (ec, "com".into());
                }
                if norm3(&eo) > worst.0 {
                    worst = (norm3(&eo), "base orientation".into());
                }
            }
            // Level 3: posture.
            self.fill_posture(&q, None, 1.0, 0.0);
            self.clear_slack_columns();
            let key = [
                overlap,
                if contact_error <= INITIAL_AIM {
                    0.0
                } else {
                    contact_error
                },
                com_error,
            ];
            if best.as_ref().is_none_or(|(b, _, _)| key < *b) {
                best = Some((key, q.clone(), worst.clone()));
            }
            if worst.0 <= 1e-12 && overlap == 0.0 {
                break;
            }
            // Bounds: q + dq within the position limits.
            {
                let (lo, hi) = self.hqp.bounds_mut();
                for j in &self.model.joints {
                    if matches!(
                        j.kind,
                        JointKind::Revolute { .. } | JointKind::Prismatic { .. }
                    ) {
                        lo[j.idx_v] = self.model.lower_limits[j.idx_q] - q[j.idx_q];
                        hi[j.idx_v] = self.model.upper_limits[j.idx_q] - q[j.idx_q];
                    }
                }
            }
            self.hqp.solve();
            let mut dq = self.hqp.solution()[..nv].to_vec();
            let largest = dq.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            if largest > INITIAL_MAX_STEP {
                dq.iter_mut().for_each(|x| *x *= INITIAL_MAX_STEP / largest);
            }
            integrate_exponential(&self.model, &q, &dq, &mut next)?;
            std::mem::swap(&mut q, &mut next);
            if dq.iter().fold(0.0_f64, |m, v| m.max(v.abs())) < 1e-14 {
                break;
            }
        }
        if let Some((_, q_best, w)) = best {
            q = q_best;
            worst = w;
        }
        self.initial = InitialPosture {
            iterations,
            largest_error: worst.0,
            task: worst.1,
            reached: worst.0 <= tolerance,
        };
        self.q0 = q;
        Ok(())
    }

    /// Writes the posture level: `a_j = Kp (q_ref - q) - Kd v` (`v = None`: position level,
    /// `dq_j = q_ref - q`).
    fn fill_posture(&mut self, q: &[f64], v: Option<&[f64]>, kp: f64, kd: f64) {
        let nv = self.model.nv;
        let mut lvl = self.hqp.level_mut(LEVEL_POSTURE, nv - 6);
        lvl.a.rb_mut().fill(0.0);
        for j in &self.model.joints {
            if !matches!(
                j.kind,
                JointKind::Revolute { .. } | JointKind::Prismatic { .. }
            ) {
                continue;
            }
            let row = j.idx_v - 6;
            lvl.a[(row, j.idx_v)] = 1.0;
            let e = self.posture[j.idx_q] - q[j.idx_q];
            lvl.b[row] = kp * e - kd * v.map_or(0.0, |v| v[j.idx_v]);
        }
    }

    /// The task errors at `t` for the configuration and velocity in `self.data` (after the forward
    /// passes), and the task rows when `fill` is set.
    #[allow(clippy::needless_range_loop)]
    fn assemble(
        &mut self,
        t: f64,
        q: &[f64],
        v: &[f64],
        fill: bool,
    ) -> Result<Errors, WholeBodyError> {
        let nv = self.model.nv;
        let dt = self.dt;
        // The gains (Copy); cloning the settings would allocate their strings.
        let s = Gainset {
            contact: self.settings.contact,
            swing: self.settings.swing,
            com: self.settings.com,
            base: self.settings.base,
            posture: self.settings.posture,
            angular_momentum: self.settings.angular_momentum,
        };
        let mut out = Errors::default();
        out.sample.time = t;
        for (i, e) in self.effectors.iter().enumerate() {
            self.refs[i] = e.trajectory.reference(t);
        }
        // Level 1: contacts and swings.
        let dims: usize = self.refs.iter().flatten().map(|r| r.dims).sum();
        {
            let model = &self.model;
            let data = &mut self.data;
            let mut lvl = self.hqp.level_mut(LEVEL_CONTACTS, dims);
            let mut rows = 0;
            for (i, e) in self.effectors.iter().enumerate() {
                let Some(r) = &self.refs[i] else { continue };
                let pl = frame_placement(model, data, e.frame);
                let err = pose_error(&r.placement, &pl);
                let (ep, eo) = (
                    norm3(&err[..3]),
                    if r.dims == 6 { norm3(&err[3..]) } else { 0.0 },
                );
                if r.contact {
                    if ep > out.sample.stance_position {
                        out.sample.stance_position = ep;
                        out.worst_stance = Some(i);
                    }
                    out.sample.stance_orientation = out.sample.stance_orientation.max(eo);
                } else {
                    if ep > out.sample.swing_position {
                        out.sample.swing_position = ep;
                        out.worst_swing = Some(i);
                    }
                    out.sample.swing_orientation = out.sample.swing_orientation.max(eo);
                }
                if fill {
                    let g = if r.contact { s.contact } else { s.swing };
                    // The feed-forward at mid-step: the constant acceleration of a step then
                    // changes the velocity as the reference does over it (to second order).
                    let ff = if r.contact {
                        [0.0; 6]
                    } else {
                        e.trajectory
                            .reference(t + 0.5 * dt)
                            .map_or(r.acceleration, |m| m.acceleration)
                    };
                    let m = frame_motion(model, data, e.frame)?;
                    update_frame_jacobian(model, data, e.frame, ReferenceFrame::WorldAligned)?;
                    let j = &data.frame_jacobian;
                    for d in 0..r.dims {
                        for c in 0..nv {
                            lvl.a[(rows + d, c)] = j[(d, c)];
                        }
                        lvl.b[rows + d] = ff[d]
                            + g.damping * (r.velocity[d] - m.velocity[d])
                            + g.stiffness * err[d]
                            - m.bias_acceleration[d];
                    }
                }
                rows += r.dims;
            }
        }
        // Level 2: CoM, base orientation, angular momentum.
        let p = self.plan.sample(t);
        let ff = self.plan.sample(t + 0.5 * dt);
        let (r_ref, yaw_rate, yaw_acc) = self.base_reference(t);
        {
            let model = &self.model;
            let data = &mut self.data;
            let (h, h_bias) = centroidal_momentum_motion(model, data);
            let mass = data.mass;
            let rows2 = if s.angular_momentum.is_some() { 9 } else { 6 };
            let (vc, ac) = com_motion(model, data);
            update_com_jacobian(model, data);
            let com = data.com;
            let rb = data.body_placements[0].rotation;
            let w = data.body_velocities[0];
            let eo = log3(&spatial::mm(&r_ref, &spatial::transpose(&rb)));
            let mut ec = [0.0; 3];
            for d in 0..3 {
                ec[d] = p.com[d] - com[d];
            }
            out.sample.com = norm3(&ec);
            out.sample.base_orientation = norm3(&eo);
            let mut dl = [0.0; 3];
            for d in 0..3 {
                dl[d] = h[3 + d] - mass * p.angular_momentum[d];
            }
            out.sample.angular_momentum = norm3(&dl);
            if fill {
                let mut lvl = self.hqp.level_mut(LEVEL_COM, rows2);
                let jc = &data.com_jacobian;
                for d in 0..3 {
                    for c in 0..nv {
                        lvl.a[(d, c)] = jc[(d, c)];
                    }
                    lvl.b[d] = ff.com_acceleration[d]
                        + s.com.damping * (p.com_velocity[d] - vc[d])
                        + s.com.stiffness * ec[d]
                        - ac[d];
                    for c in 0..nv {
                        lvl.a[(3 + d, c)] = 0.0;
                    }
                    for k in 0..3 {
                        lvl.a[(3 + d, 3 + k)] = rb[d][k];
                    }
                    let (w_ref, a_ref) = if d == 2 {
                        (yaw_rate, yaw_acc)
                    } else {
                        (0.0, 0.0)
                    };
                    lvl.b[3 + d] =
                        a_ref + s.base.damping * (w_ref - w[3 + d]) + s.base.stiffness * eo[d];
                }
                if let Some(task) = s.angular_momentum {
                    let scale = task.weight.sqrt() / mass;
                    update_centroidal_momentum_matrix(model, data);
                    let ag = &data.ag;
                    for d in 0..3 {
                        for c in 0..nv {
                            lvl.a[(6 + d, c)] = scale * ag[(3 + d, c)];
                        }
                        lvl.b[6 + d] = scale
                            * (mass * p.angular_momentum_rate[d]
                                - task.damping * dl[d]
                                - h_bias[3 + d]);
                    }
                }
            }
        }
        if fill {
            let (kp, kd) = (s.posture.stiffness, s.posture.damping);
            self.fill_posture(q, Some(v), kp, kd);
            // Bounds: q + v dt + a dt²/2 and v + a dt within the limits.
            let (lo, hi) = self.hqp.bounds_mut();
            for j in &self.model.joints {
                if !matches!(
                    j.kind,
                    JointKind::Revolute { .. } | JointKind::Prismatic { .. }
                ) {
                    continue;
                }
                let (iq, iv) = (j.idx_q, j.idx_v);
                let (qmin, qmax) = (self.model.lower_limits[iq], self.model.upper_limits[iq]);
                let vmax = self.model.velocity_limits[iv];
                let drift = q[iq] + v[iv] * dt;
                let k = 2.0 / (dt * dt);
                lo[iv] = ((qmin - drift) * k).max((-vmax - v[iv]) / dt);
                hi[iv] = ((qmax - drift) * k).min((vmax - v[iv]) / dt);
            }
        }
        Ok(out)
    }

    /// One control step at time `t` from `(q, v)`: the task errors there and the accelerations of the
    /// hierarchy (in [`Self::acceleration`]). Does not allocate.
    ///
    /// # Errors
    /// [`WholeBodyError::Model`] on wrong lengths of `q` or `v`.
    pub fn step(&mut self, t: f64, q: &[f64], v: &[f64]) -> Result<SampleErrors, WholeBodyError> {
        Ok(self.step_inner(t, q, v)?.sample)
    }

    fn step_inner(&mut self, t: f64, q: &[f64], v: &[f64]) -> Result<Errors, WholeBodyError> {
        forward_kinematics(&self.model, &mut self.data, q)?;
        update_velocities(&self.model, &mut self.data, v)?;
        self.fill_collisions(Some(v));
        let mut e = self.assemble(t, q, v, true)?;
        self.clear_slack_columns();
        self.hqp.solve();
        let info = self.hqp.level_info();
        e.sample.residuals = [
            info[LEVEL_CONTACTS].residual,
            info[LEVEL_COM].residual,
            info[LEVEL_POSTURE].residual,
        ];
        e.sample.collision_pairs = self.near.len();
        e.sample.collision_residual = info[LEVEL_COLLISIONS].residual;
        e.sample.hqp_ok = self.hqp.status() == HqpStatus::Solved;
        Ok(e)
    }

    /// Level 0: one row per pair closer than the activation distance (see [`CollisionAvoidance`]),
    /// with `c = nᵀ (J_b(p_b) - J_a(p_a))` the rate of the pair's distance and `s >= 0` its slack.
    /// With a velocity `v`, the velocity damper on the accelerations,
    /// `c a - s = (-xi (d - d_s) / (d_i - d_s) - c v) / dt`; without (the initial configuration's
    /// Gauss-Newton steps `dq`), the linearized distance after the step kept at the safety distance,
    /// `c dq - s = d_s - d`.
    fn fill_collisions(&mut self, v: Option<&[f64]>) {
        let nv = self.model.nv;
        let (Some(ca), Some((cm, cd))) =
            (self.settings.collision_avoidance, self.collision.as_mut())
        else {
            self.hqp.set_variables(nv);
            self.hqp.level_mut(LEVEL_COLLISIONS, 0);
            return;
        };
        cm.place(&self.data.body_placements, cd);
        cm.proximities(cd, ca.activation, &mut self.near);
        self.near.truncate(ca.max_pairs);
        let k = self.near.len();
        self.hqp.set_variables(nv + k);
        let dt = self.dt;
        let mut lvl = self.hqp.level_mut(LEVEL_COLLISIONS, k);
        for (r, p) in self.near.iter().enumerate() {
            self.row.fill(0.0);
            let (oa, ob) = (&cm.objects[p.objects.0], &cm.objects[p.objects.1]);
            add_point_row(
                &self.model,
                &self.data,
                ob.body,
                &p.point_b,
                &p.normal,
                1.0,
                &mut self.row,
            );
            add_point_row(
                &self.model,
                &self.data,
                oa.body,
                &p.point_a,
                &p.normal,
                -1.0,
                &mut self.row,
            );
            let target = match v {
                Some(v) => {
                    let rate: f64 = (0..nv).map(|c| self.row[c] * v[c]).sum();
                    let allowed =
                        -ca.approach_speed * (p.distance - ca.safety) / (ca.activation - ca.safety);
                    (allowed - rate) / dt
                }
                None => ca.safety - p.distance,
            };
            for c in 0..nv + k {
                lvl.a[(r, c)] = if c < nv {
                    self.row[c]
                } else if c == nv + r {
                    -1.0
                } else {
                    0.0
                };
            }
            lvl.b[r] = target;
        }
        let (lo, hi) = self.hqp.bounds_mut();
        for c in nv..nv + k {
            lo[c] = 0.0;
            hi[c] = f64::INFINITY;
        }
    }

    /// Zeroes the slack columns of the levels below the collisions' (the slacks belong to the
    /// collision rows only).
    fn clear_slack_columns(&mut self) {
        let (nv, n) = (self.model.nv, self.hqp.variables());
        for level in [LEVEL_CONTACTS, LEVEL_COM, LEVEL_POSTURE] {
            let rows = self.hqp.level(level).1.len();
            let mut lvl = self.hqp.level_mut(level, rows);
            for c in nv..n {
                for r in 0..rows {
                    lvl.a[(r, c)] = 0.0;
                }
            }
        }
    }

    /// The accelerations of the last [`Self::step`].
    pub fn acceleration(&self) -> &[f64] {
        &self.hqp.solution()[..self.model.nv]
    }

    /// The hierarchical QP (its last solve's level figures).
    pub fn hqp(&self) -> &HierarchicalQp {
        &self.hqp
    }

    /// The whole motion: from the initial configuration at rest, one step per control period up to
    /// the plan's end, every sample's configuration, velocity and acceleration and the tracking
    /// report (without the self-collision part: see [`super::report::self_collision`]).
    ///
    /// # Errors
    /// [`WholeBodyError::Model`] if the kinematics reject a configuration (not expected).
    pub fn run(&mut self) -> Result<WholeBodyMotion, WholeBodyError> {
        let duration = self.plan.duration();
        let steps = (duration / self.dt).round().max(1.0) as usize;
        let nv = self.model.nv;
        let mut q = self.q0.clone();
        let mut v = vec![0.0; nv];
        let mut delta = vec![0.0; nv];
        let mut next = q.clone();
        let mut times = Vec::with_capacity(steps + 1);
        let mut configurations = Vec::with_capacity(steps + 1);
        let mut velocities = Vec::with_capacity(steps + 1);
        let mut accelerations = Vec::with_capacity(steps + 1);
        let mut samples = Vec::with_capacity(steps + 1);
        let mut stats: Vec<EffectorStats> = self
            .effectors
            .iter()
            .map(|e| EffectorStats::new(&self.model.frames[e.frame].name))
            .collect();
        let th = self.settings.thresholds;
        let mut failures = FailureTracker::default();
        if !self.initial.reached {
            failures.observe(
                &format!("initial configuration: {}", self.initial.task),
                0,
                0.0,
                self.initial.largest_error,
                self.settings.initial_tolerance,
                0.0,
            );
        }
        let names: Vec<String> = self
            .effectors
            .iter()
            .map(|e| self.model.frames[e.frame].name.clone())
            .collect();
        let dt = self.dt;
        for k in 0..=steps {
            let t = (k as f64 * dt).min(duration);
            let e = if k < steps {
                self.step_inner(t, &q, &v)?
            } else {
                forward_kinematics(&self.model, &mut self.data, &q)?;
                update_velocities(&self.model, &mut self.data, &v)?;
                self.assemble(t, &q, &v, false)?
            };
            // Per end effector figures.
            for (i, st) in stats.iter_mut().enumerate() {
                let Some(r) = self.refs[i] else { continue };
                let pl = frame_placement(&self.model, &self.data, self.effectors[i].frame);
                let err = pose_error(&r.placement, &pl);
                let ep = norm3(&err[..3]);
                let eo = if r.dims == 6 { norm3(&err[3..]) } else { 0.0 };
                let (task, pos_th, rot_th) = if r.contact {
                    ("contact", th.contact_position, th.contact_orientation)
                } else {
                    ("swing", th.swing_position, th.swing_orientation)
                };
                st.observe(r.contact, ep, eo, t);
                let level_res = e.sample.residuals[0];
                failures.observe(
                    &format!("{task} {} position", names[i]),
                    1,
                    t,
                    ep,
                    pos_th,
                    level_res,
                );
                if r.dims == 6 {
                    failures.observe(
                        &format!("{task} {} orientation", names[i]),
                        1,
                        t,
                        eo,
                        rot_th,
                        level_res,
                    );
                }
            }
            failures.observe("com", 2, t, e.sample.com, th.com, e.sample.residuals[1]);
            failures.observe(
                "base orientation",
                2,
                t,
                e.sample.base_orientation,
                th.base_orientation,
                e.sample.residuals[1],
            );
            times.push(t);
            configurations.push(q.clone());
            velocities.push(v.clone());
            samples.push(e.sample);
            if k == steps {
                accelerations.push(vec![0.0; nv]);
                break;
            }
            let a = &self.hqp.solution()[..nv];
            accelerations.push(a.to_vec());
            for i in 0..nv {
                delta[i] = v[i] * dt + 0.5 * a[i] * dt * dt;
            }
            integrate_exponential(&self.model, &q, &delta, &mut next)?;
            std::mem::swap(&mut q, &mut next);
            for i in 0..nv {
                v[i] += a[i] * dt;
            }
        }
        let report = TrackingReport::new(
            &self.model,
            &samples,
            &configurations,
            &velocities,
            stats,
            failures.into_failures(),
            self.initial.clone(),
            dt,
        );
        Ok(WholeBodyMotion {
            robot: self.model.name.clone(),
            dt,
            times,
            configurations,
            velocities,
            accelerations,
            samples,
            report,
        })
    }
}

/// Adds `sign nᵀ J(p)` to `row`: the velocity along `n` of the point `p` (world) carried by `body`,
/// as a row over the velocity coordinates, from the last forward kinematics.
fn add_point_row(
    model: &RobotModel,
    data: &RobotData,
    body: usize,
    p: &V3<f64>,
    n: &V3<f64>,
    sign: f64,
    row: &mut [f64],
) {
    let mut b = Some(body);
    while let Some(i) = b {
        let j = &model.joints[i];
        let pl = &data.body_placements[i];
        let d = spatial::sub(p, &pl.translation);
        match j.kind {
            JointKind::Anchor => {}
            JointKind::FreeFlyer => {
                for k in 0..3 {
                    let e = [pl.rotation[0][k], pl.rotation[1][k], pl.rotation[2][k]];
                    row[j.idx_v + k] += sign * spatial::dot(n, &e);
                    row[j.idx_v + 3 + k] += sign * spatial::dot(n, &spatial::cross(&e, &d));
                }
            }
            JointKind::Revolute { .. } => {
                let a = data.joint_axes[i];
                row[j.idx_v] += sign * spatial::dot(n, &spatial::cross(&a, &d));
            }
            JointKind::Prismatic { .. } => {
                row[j.idx_v] += sign * spatial::dot(n, &data.joint_axes[i]);
            }
        }
        b = j.parent;
    }
}

/// The circular mean of angles (`None` for none).
fn mean_angle(angles: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut c, mut n) = (0.0, 0.0, 0);
    for a in angles {
        s += a.sin();
        c += a.cos();
        n += 1;
    }
    (n > 0).then(|| s.atan2(c))
}

fn norm3(v: &[f64]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// `(p_ref - p, log(R_ref Rᵀ))`: the world-axes error taking the current placement to the reference.
fn pose_error(reference: &Placement, current: &Placement) -> [f64; 6] {
    let rot = log3(&spatial::mm(
        &reference.rotation,
        &spatial::transpose(&current.rotation),
    ));
    [
        reference.translation[0] - current.translation[0],
        reference.translation[1] - current.translation[1],
        reference.translation[2] - current.translation[2],
        rot[0],
        rot[1],
        rot[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::WalkParams;
    use crate::model::HumanoidPreset;
    use crate::wholebody::plan::PlanInterval;

    /// A generated walk with the CoM held still over the first feet (no OCP needed).
    fn still_plan() -> CentroidalPlan {
        let seq = WalkParams {
            steps: 2,
            ..WalkParams::default()
        }
        .build()
        .unwrap();
        let mut times = vec![0.0];
        for p in &seq.phases {
            times.push(times.last().unwrap() + p.duration);
        }
        let n = (times.last().unwrap() / 0.1).round() as usize;
        let c = [0.0, 0.0, 0.83];
        let intervals = (0..n)
            .map(|i| {
                let mut state = [0.0; 9];
                state[..3].copy_from_slice(&c);
                PlanInterval {
                    start: 0.1 * i as f64,
                    duration: 0.1,
                    state,
                    wrench: [0.0, 0.0, 1.0, c[1], -c[0], 0.0],
                }
            })
            .collect();
        CentroidalPlan {
            mass: 93.0,
            intervals,
            contacts: seq,
            phase_times: times,
        }
    }

    #[test]
    fn a_control_step_does_not_allocate() {
        let model = RobotModel::builtin(HumanoidPreset::Talos).unwrap();
        let plan = still_plan();
        // A wide activation distance so that the collision level has rows too.
        let settings = WholeBodySettings {
            collision_avoidance: Some(CollisionAvoidance {
                activation: 0.2,
                ..CollisionAvoidance::default()
            }),
            ..WholeBodySettings::default()
        };
        let mut wb = WholeBody::new(&model, &plan, &settings, &[]).unwrap();
        let q = wb.initial_configuration().to_vec();
        let v = vec![0.01; wb.model().nv];
        // In a swing (1.5 s: the right foot is in the air) and in double support.
        for t in [1.5, 0.5] {
            let e = wb.step(t, &q, &v).unwrap();
            assert!(e.collision_pairs > 0);
            let n = crate::test_alloc::allocations(|| {
                wb.step(t, &q, &v).unwrap();
            });
            assert_eq!(n, 0, "t = {t}");
        }
    }

    #[test]
    fn the_initial_configuration_meets_the_first_contacts() {
        // Feet on the plan's first contacts, CoM on the plan's (1e-9, the solve's tolerance), base
        // upright, joints within their limits.
        let model = RobotModel::builtin(HumanoidPreset::Talos).unwrap();
        let plan = still_plan();
        let wb = WholeBody::new(&model, &plan, &WholeBodySettings::default(), &[]).unwrap();
        assert!(wb.initial.reached, "{:?}", wb.initial);
        let q = wb.initial_configuration();
        let m = wb.model();
        let mut d = RobotData::new(m);
        let c = crate::kinematics::center_of_mass(m, &mut d, q).unwrap();
        for (ck, pk) in c.iter().zip(plan.sample(0.0).com) {
            assert!((ck - pk).abs() < 1e-9);
        }
        for ct in &plan.contacts.phases[0].contacts {
            let f = m.frame_id(&ct.effector).unwrap();
            let p = frame_placement(m, &d, f);
            for k in 0..3 {
                assert!((p.translation[k] - ct.placement.translation[k]).abs() < 1e-9);
            }
        }
        for ((x, lo), hi) in q.iter().zip(&m.lower_limits).zip(&m.upper_limits).skip(7) {
            assert!(x >= lo && x <= hi);
        }
    }
}
