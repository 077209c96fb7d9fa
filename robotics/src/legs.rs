//! Legs: the joint chain from the base to a sole frame, and its inverse kinematics (IK).
//!
//! Stance-conditioned occupancy sampling (thesis §4.3.3.2 samples "configurations with respect to
//! end-effector placements" with an analytical IK), the kinematic boxes of [`crate::locomotion`] and
//! the per-node postures of a plan all need the leg joints that put a sole at a given placement for a
//! given base placement. A [`Leg`] finds its chain in the model and solves that problem:
//!
//! - **analytically** when the chain has the structure of TALOS, HRP-2 and the built-in humanoids: six
//!   revolute joints hanging from the root body, hip yaw, roll, pitch about the world `z`, `x`, `y`
//!   axes (at `q = 0`, any signs) on one point, the knee pitch below it, the ankle pitch and roll on one
//!   point below the knee, the thigh and shank offsets along `-z` and every joint frame parallel to its
//!   parent's (the closed form of Kajita et al., "Introduction to Humanoid Robotics", §2.5: the knee
//!   from the hip-ankle distance, the ankle angles from the hip's direction in the foot frame, the hip
//!   angles from the remaining rotation). The knee takes the sign of its joint range, the ankle roll
//!   the branch facing the hip;
//! - **numerically** otherwise (damped least squares on the chain's frame Jacobian, from the
//!   configuration given).
//!
//! Both leave the rest of the configuration untouched and report failures as [`LegIkError`] (the
//! target out of reach, a joint out of its limits, no convergence), never by panicking.
// Fixed 3x3 index loops read as the formulas they implement.
#![allow(clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

use crate::kinematics::{ReferenceFrame, forward_kinematics, frame_jacobian, frame_placement};
use crate::model::spatial::{self, M3, Placement, V3};
use crate::model::{JointKind, ModelError, RobotData, RobotModel};

/// Why a leg's IK has no solution within the joint limits.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize, Deserialize)]
#[non_exhaustive]
pub enum LegIkError {
    /// The hip-to-ankle distance exceeds the stretched leg (or is below the folded one).
    #[error(
        "ankle out of reach: hip-to-ankle distance {distance:.4} m, reachable [{min:.4}, {max:.4}] m"
    )]
    Unreachable {
        /// Hip-to-ankle distance asked for (m).
        distance: f64,
        /// Folded leg (m).
        min: f64,
        /// Stretched leg (m).
        max: f64,
    },
    /// A joint of the solution lies outside its limits.
    #[error("joint `{joint}` at {value:.4} rad, outside its limits [{lower:.4}, {upper:.4}]")]
    OutOfLimits {
        /// Joint name.
        joint: String,
        /// Its value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// The numerical IK did not converge.
    #[error("numerical leg IK did not converge (residual {residual:.3e})")]
    NotConverged {
        /// Final pose error (m and rad).
        residual: f64,
    },
    /// The configuration has the wrong length.
    #[error("q: expected length {expected}, got {got}")]
    Dimension {
        /// `nq` of the model.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

/// The closed-form solver of a leg with the structure described in the module docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct AnalyticLeg {
    /// Placement of the hip centre (the first joint's frame) in the root body.
    hip: Placement,
    /// Hip centre to knee (m).
    thigh: f64,
    /// Knee to ankle centre (m).
    shank: f64,
    /// The sole frame in the last body's frame.
    sole: Placement,
    /// Axis signs (`±1`) of the six joints.
    signs: [f64; 6],
    /// Sign of the knee flexion (that of the knee's joint range).
    knee_sign: f64,
}

/// A leg: the revolute joints from the root body to a sole frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Leg {
    /// Name of the sole frame.
    pub foot: String,
    /// Frame index of the sole.
    pub frame: usize,
    /// Model joint indices of the chain, hip first.
    pub joints: Vec<usize>,
    /// Position of the knee in [`Leg::joints`] (the joint farthest from the line through the first
    /// and last joints, at the configuration the leg was built from).
    pub knee: usize,
    analytic: Option<AnalyticLeg>,
}

/// Settings of the numerical IK (used where the closed form does not apply).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NumericIkSettings {
    /// Iterations at most.
    pub max_iter: usize,
    /// Converged when the pose error (m, rad) is below this.
    pub tolerance: f64,
    /// Damping of the least-squares steps.
    pub damping: f64,
}

impl Default for NumericIkSettings {
    fn default() -> Self {
        Self {
            max_iter: 100,
            tolerance: 1e-10,
            damping: 1e-3,
        }
    }
}

/// `(axis index, sign)` of a revolute joint whose axis is `±e_k`.
fn axis_of(kind: &JointKind) -> Option<(usize, f64)> {
    let JointKind::Revolute { axis, .. } = kind else {
        return None;
    };
    let k = (0..3).find(|&k| (axis[k].abs() - 1.0).abs() < 1e-12)?;
    Some((k, axis[k].signum()))
}

fn is_identity(m: &M3<f64>) -> bool {
    (0..3).all(|i| (0..3).all(|j| (m[i][j] - f64::from(u8::from(i == j))).abs() < 1e-12))
}

fn rot(k: usize, angle: f64) -> M3<f64> {
    let mut axis = [0.0; 3];
    axis[k] = 1.0;
    spatial::axis_angle(&axis, angle)
}

/// The placement of the root body at `q` (free-floating base or anchored root).
fn root_placement(model: &RobotModel, q: &[f64]) -> Placement {
    let j = &model.joints[0];
    match j.kind {
        JointKind::FreeFlyer => {
            let b = &q[j.idx_q..j.idx_q + 7];
            j.placement.compose(&Placement {
                rotation: spatial::quat_to_matrix(b[3], b[4], b[5], b[6]),
                translation: [b[0], b[1], b[2]],
            })
        }
        _ => j.placement,
    }
}

/// Rotation vector of a rotation matrix (the inverse of [`spatial::exp_so3`]).
pub fn log_so3(r: &M3<f64>) -> V3<f64> {
    let tr = r[0][0] + r[1][1] + r[2][2];
    let cos = ((tr - 1.0) * 0.5).clamp(-1.0, 1.0);
    let angle = cos.acos();
    let w = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]];
    if angle < 1e-6 {
        // sin(angle) ~ angle: w / 2 to second order.
        return [0.5 * w[0], 0.5 * w[1], 0.5 * w[2]];
    }
    if std::f64::consts::PI - angle < 1e-6 {
        // Near pi: the axis from the diagonal (R = 2 a a^T - I).
        let k = (0..3)
            .max_by(|&a, &b| r[a][a].total_cmp(&r[b][b]))
            .unwrap_or(0);
        let mut a = [0.0; 3];
        a[k] = ((r[k][k] + 1.0) * 0.5).max(0.0).sqrt();
        for i in 0..3 {
            if i != k {
                a[i] = (r[i][k] + r[k][i]) / (4.0 * a[k]);
            }
        }
        let n = spatial::dot(&a, &a).sqrt();
        return [a[0] / n * angle, a[1] / n * angle, a[2] / n * angle];
    }
    let s = angle / (2.0 * angle.sin());
    [w[0] * s, w[1] * s, w[2] * s]
}

impl Leg {
    /// The leg ending at the frame `foot` (e.g. `left_foot`): the revolute joints from the root body
    /// to that frame's body, with the closed-form solver when the chain allows it.
    ///
    /// # Errors
    /// [`ModelError::UnknownFrame`] for an unknown frame; [`ModelError::BadTree`] when the chain from
    /// the root to the frame holds a joint that is not revolute or fewer than six joints.
    pub fn new(model: &RobotModel, foot: &str) -> Result<Self, ModelError> {
        let frame = model.frame_id(foot)?;
        let bad = |problem: String| ModelError::BadTree {
            file: model.name.clone(),
            problem,
        };
        let mut joints = Vec::new();
        let mut b = model.frames[frame].body;
        while let Some(parent) = model.joints[b].parent {
            joints.push(b);
            b = parent;
        }
        joints.reverse();
        if let Some(&j) = joints
            .iter()
            .find(|&&j| !matches!(model.joints[j].kind, JointKind::Revolute { .. }))
        {
            return Err(bad(format!(
                "leg of `{foot}`: joint `{}` is not revolute",
                model.joints[j].name
            )));
        }
        if joints.len() < 6 {
            return Err(bad(format!(
                "leg of `{foot}`: {} joints between the root and the sole, at least 6 are needed to place a sole",
                joints.len()
            )));
        }
        let analytic = Self::closed_form(model, &joints, frame);
        // The knee: the joint farthest from the hip-ankle line at the reference posture (joint frames
        // at the configuration `half_sitting`, else neutral).
        let q = model
            .reference_configuration("half_sitting")
            .map_or_else(|_| model.neutral(), <[f64]>::to_vec);
        let mut data = RobotData::new(model);
        forward_kinematics(model, &mut data, &q).map_err(|e| bad(e.to_string()))?;
        let p = |j: usize| data.body_placements[j].translation;
        let (h, a) = (p(joints[0]), p(joints[joints.len() - 1]));
        let ha = spatial::sub(&a, &h);
        let len = spatial::dot(&ha, &ha).sqrt().max(1e-12);
        let off_line = |j: usize| {
            let d = spatial::sub(&p(j), &h);
            let c = spatial::cross(&d, &ha);
            spatial::dot(&c, &c).sqrt() / len + 1e-9 * spatial::dot(&d, &d).sqrt()
        };
        let knee = match &analytic {
            Some(_) => 3,
            None => (1..joints.len() - 1)
                .max_by(|&x, &y| off_line(joints[x]).total_cmp(&off_line(joints[y])))
                .unwrap_or(joints.len() / 2),
        };
        Ok(Self {
            foot: foot.to_string(),
            frame,
            joints,
            knee,
            analytic,
        })
    }

    /// The closed-form structure of the chain, if it has it (see the module docs).
    fn closed_form(model: &RobotModel, joints: &[usize], frame: usize) -> Option<AnalyticLeg> {
        if joints.len() != 6 || model.joints[joints[0]].parent != Some(0) {
            return None;
        }
        const AXES: [usize; 6] = [2, 0, 1, 1, 1, 0];
        let mut signs = [0.0; 6];
        for (i, &j) in joints.iter().enumerate() {
            let (k, s) = axis_of(&model.joints[j].kind)?;
            if k != AXES[i] {
                return None;
            }
            signs[i] = s;
            let pl = &model.joints[j].placement;
            if i > 0 && !is_identity(&pl.rotation) {
                return None;
            }
            let t = pl.translation;
            let along_z = t[0].abs() < 1e-12 && t[1].abs() < 1e-12;
            match i {
                1 | 2 | 5 if t.iter().any(|v| v.abs() > 1e-12) => return None,
                3 | 4 if !(along_z && t[2] < 0.0) => return None,
                _ => {}
            }
        }
        let knee = &model.joints[joints[3]];
        let mid = 0.5 * (model.lower_limits[knee.idx_q] + model.upper_limits[knee.idx_q]);
        let f = &model.frames[frame];
        if f.body != joints[5] {
            return None;
        }
        Some(AnalyticLeg {
            hip: model.joints[joints[0]].placement,
            thigh: -model.joints[joints[3]].placement.translation[2],
            shank: -model.joints[joints[4]].placement.translation[2],
            sole: f.placement,
            signs,
            knee_sign: if mid < 0.0 { -1.0 } else { 1.0 },
        })
    }

    /// Whether the closed-form solver applies.
    pub fn is_analytic(&self) -> bool {
        self.analytic.is_some()
    }

    /// Thigh and shank lengths of a closed-form leg (m).
    pub fn segment_lengths(&self) -> Option<(f64, f64)> {
        self.analytic.as_ref().map(|a| (a.thigh, a.shank))
    }

    /// The knee joint's model index.
    pub fn knee_joint(&self) -> usize {
        self.joints[self.knee]
    }

    /// The knee's flexion at `q`: its angle, taken positive in the direction of its joint range.
    pub fn knee_flexion(&self, model: &RobotModel, q: &[f64]) -> f64 {
        let j = &model.joints[self.knee_joint()];
        let mid = 0.5 * (model.lower_limits[j.idx_q] + model.upper_limits[j.idx_q]);
        if mid < 0.0 { -q[j.idx_q] } else { q[j.idx_q] }
    }

    /// Sets the leg's joints in `q` so that the sole frame is at `sole` (world placement), the root
    /// placement and every other joint being those of `q`; then checks the joint limits. The
    /// numerical solver starts from the leg joints of `q` and uses `data` for its kinematics.
    ///
    /// # Errors
    /// [`LegIkError`]: out of reach, out of limits (the solution is left in `q`), no convergence.
    pub fn solve(
        &self,
        model: &RobotModel,
        data: &mut RobotData,
        q: &mut [f64],
        sole: &Placement,
    ) -> Result<(), LegIkError> {
        if q.len() != model.nq {
            return Err(LegIkError::Dimension {
                expected: model.nq,
                got: q.len(),
            });
        }
        match &self.analytic {
            Some(a) => self.solve_closed_form(a, model, q, sole)?,
            None => self.solve_numeric(model, data, q, sole, &NumericIkSettings::default())?,
        }
        self.check_limits(model, q)
    }

    /// Checks the leg's joints of `q` against their limits.
    ///
    /// # Errors
    /// [`LegIkError::OutOfLimits`] naming the first joint out of its range.
    pub fn check_limits(&self, model: &RobotModel, q: &[f64]) -> Result<(), LegIkError> {
        for &j in &self.joints {
            let iq = model.joints[j].idx_q;
            let (lo, hi) = (model.lower_limits[iq], model.upper_limits[iq]);
            if !(q[iq] >= lo && q[iq] <= hi) {
                return Err(LegIkError::OutOfLimits {
                    joint: model.joints[j].name.clone(),
                    value: q[iq],
                    lower: lo,
                    upper: hi,
                });
            }
        }
        Ok(())
    }

    fn solve_closed_form(
        &self,
        a: &AnalyticLeg,
        model: &RobotModel,
        q: &mut [f64],
        sole: &Placement,
    ) -> Result<(), LegIkError> {
        // Hip frame (first joint's frame at zero angle) and ankle frame (last body) in the world.
        let hip = root_placement(model, q).compose(&a.hip);
        let ankle = sole.compose(&invert(&a.sole));
        // The hip centre in the ankle frame: r = Rx(-t5) Ry(-t4) v, v = (-A sin t3, 0, A cos t3 + B).
        let r = ankle.act_inv(&hip.translation);
        let (ta, tb) = (a.thigh, a.shank);
        let d2 = spatial::dot(&r, &r);
        let c3 = (d2 - ta * ta - tb * tb) / (2.0 * ta * tb);
        if !(-1.0..=1.0).contains(&c3) {
            return Err(LegIkError::Unreachable {
                distance: d2.sqrt(),
                min: (ta - tb).abs(),
                max: ta + tb,
            });
        }
        let t3 = a.knee_sign * a.signs[3] * c3.acos();
        // Two ankle-roll branches give the same hip centre: (t5, uz) and (t5 + π, -uz). The first
        // (|t5| <= π/2 when the hip is above the ankle) is that of standing postures; the second
        // serves folded legs whose hip is below the ankle. The first within the joint limits wins.
        let uz = (r[1] * r[1] + r[2] * r[2]).sqrt();
        let t5 = r[1].atan2(r[2]);
        let flipped = if t5 > 0.0 {
            t5 - std::f64::consts::PI
        } else {
            t5 + std::f64::consts::PI
        };
        let (vx, vz) = (-ta * t3.sin(), ta * t3.cos() + tb);
        let angles = |t5: f64, uz: f64| {
            let t4 = vx.atan2(vz) - r[0].atan2(uz);
            // Rz(t0) Rx(t1) Ry(t2) = R_hip^T R_ankle Rx(-t5) Ry(-(t3 + t4)).
            let m = spatial::mm(
                &spatial::mm(
                    &spatial::transpose(&hip.rotation),
                    &spatial::mm(&ankle.rotation, &rot(0, -t5)),
                ),
                &rot(1, -(t3 + t4)),
            );
            let t0 = (-m[0][1]).atan2(m[1][1]);
            let t1 = m[2][1].clamp(-1.0, 1.0).asin();
            let t2 = (-m[2][0]).atan2(m[2][2]);
            [t0, t1, t2, t3, t4, t5]
        };
        let within = |t: &[f64; 6]| {
            t.iter().enumerate().all(|(i, &t)| {
                let iq = model.joints[self.joints[i]].idx_q;
                let v = a.signs[i] * t;
                v >= model.lower_limits[iq] && v <= model.upper_limits[iq]
            })
        };
        let first = angles(t5, uz);
        let chosen = if within(&first) {
            first
        } else {
            let second = angles(flipped, -uz);
            if within(&second) { second } else { first }
        };
        for (i, t) in chosen.into_iter().enumerate() {
            q[model.joints[self.joints[i]].idx_q] = a.signs[i] * t;
        }
        Ok(())
    }

    /// Damped least squares on the chain's columns of the world-aligned frame Jacobian.
    fn solve_numeric(
        &self,
        model: &RobotModel,
        data: &mut RobotData,
        q: &mut [f64],
        sole: &Placement,
        settings: &NumericIkSettings,
    ) -> Result<(), LegIkError> {
        let n = self.joints.len();
        let mut residual = f64::INFINITY;
        for _ in 0..settings.max_iter {
            let jac = frame_jacobian(model, data, q, self.frame, ReferenceFrame::WorldAligned)
                .map_err(|_| LegIkError::Dimension {
                    expected: model.nq,
                    got: q.len(),
                })?;
            let mut j = nalgebra::DMatrix::<f64>::zeros(6, n);
            for (c, &ji) in self.joints.iter().enumerate() {
                let iv = model.joints[ji].idx_v;
                for r in 0..6 {
                    j[(r, c)] = jac[(r, iv)];
                }
            }
            let cur = frame_placement(model, data, self.frame);
            let dp = spatial::sub(&sole.translation, &cur.translation);
            let dr = log_so3(&spatial::mm(
                &sole.rotation,
                &spatial::transpose(&cur.rotation),
            ));
            let e = nalgebra::Vector6::new(dp[0], dp[1], dp[2], dr[0], dr[1], dr[2]);
            residual = e.norm();
            if residual < settings.tolerance {
                return Ok(());
            }
            let lambda2 = settings.damping * settings.damping;
            let jjt = &j * j.transpose() + nalgebra::DMatrix::<f64>::identity(6, 6) * lambda2;
            let Some(chol) = jjt.cholesky() else {
                break;
            };
            let y = chol.solve(&nalgebra::DVector::from_column_slice(e.as_slice()));
            let dq = j.transpose() * y;
            for (c, &ji) in self.joints.iter().enumerate() {
                q[model.joints[ji].idx_q] += dq[c];
            }
        }
        Err(LegIkError::NotConverged { residual })
    }
}

/// The inverse of a placement.
pub fn invert(p: &Placement) -> Placement {
    let rt = spatial::transpose(&p.rotation);
    Placement {
        rotation: rt,
        translation: spatial::scale(&spatial::mv(&rt, &p.translation), -1.0),
    }
}

/// The placement of a free-floating base written into `q[0..7]`.
///
/// # Panics
/// Never; `q` shorter than 7 is left untouched.
pub fn set_base(q: &mut [f64], base: &Placement) {
    if q.len() < 7 {
        return;
    }
    let qu = spatial::matrix_to_quat(&base.rotation);
    q[..3].copy_from_slice(&base.translation);
    q[3..7].copy_from_slice(&qu);
}

/// A biped's two legs (`left_foot` and `right_foot` frames, see
/// [`RobotModel::add_standard_frame_aliases`]) and the configuration the rest of its body keeps
/// (`half_sitting` when the model has it, else neutral): postures from a base placement and sole
/// placements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Biped {
    /// Left and right legs.
    pub legs: [Leg; 2],
    /// The configuration of every joint that is not a leg's.
    pub reference: Vec<f64>,
}

impl Biped {
    /// The legs of `model` and its reference posture.
    ///
    /// # Errors
    /// Those of [`Leg::new`] (no `left_foot`/`right_foot` frame, legs of fewer than six revolute
    /// joints).
    pub fn new(model: &RobotModel) -> Result<Self, ModelError> {
        let reference = model
            .reference_configuration("half_sitting")
            .map_or_else(|_| model.neutral(), <[f64]>::to_vec);
        Ok(Self {
            legs: [
                Leg::new(model, "left_foot")?,
                Leg::new(model, "right_foot")?,
            ],
            reference,
        })
    }

    /// Writes into `q` the reference posture with the base at `base` and each leg whose sole
    /// placement is given solved to it (the others keep their reference joints).
    ///
    /// # Errors
    /// The first leg's [`LegIkError`] (`q` then holds the partial posture).
    pub fn pose(
        &self,
        model: &RobotModel,
        data: &mut RobotData,
        base: &Placement,
        soles: [Option<&Placement>; 2],
        q: &mut [f64],
    ) -> Result<(), LegIkError> {
        if q.len() != self.reference.len() {
            return Err(LegIkError::Dimension {
                expected: self.reference.len(),
                got: q.len(),
            });
        }
        q.copy_from_slice(&self.reference);
        set_base(q, base);
        for (leg, sole) in self.legs.iter().zip(soles) {
            if let Some(sole) = sole {
                leg.solve(model, data, q, sole)?;
            }
        }
        Ok(())
    }
}

/// A vertical support force on a leg's sole (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Support<'a> {
    /// The leg carrying it.
    pub leg: &'a Leg,
    /// Point of application (world).
    pub point: V3<f64>,
    /// The force (world, N).
    pub force: V3<f64>,
}

/// Static joint torques: what each joint exerts to hold `q` still under gravity while `supports`
/// push on the soles, `tau[j.idx_v] = -a_j . M_j` with `M_j` the moment about joint `j` of gravity
/// on the bodies beyond it and of the supports on those bodies (the base's six entries are zero).
/// With supports carrying the whole weight, the torques are those of a robot standing still. Runs
/// forward kinematics.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] for wrong lengths of `q` or `tau`.
pub fn static_torques(
    model: &RobotModel,
    data: &mut RobotData,
    q: &[f64],
    supports: &[Support<'_>],
    tau: &mut [f64],
) -> Result<(), ModelError> {
    if tau.len() != model.nv {
        return Err(ModelError::DimensionMismatch {
            what: "tau",
            expected: model.nv,
            got: tau.len(),
        });
    }
    forward_kinematics(model, data, q)?;
    crate::kinematics::fill_com(model, data);
    crate::kinematics::subtree_first_moments(model, data);
    let g = [0.0, 0.0, -crate::centroidal::G0];
    tau.fill(0.0);
    for (i, j) in model.joints.iter().enumerate() {
        let a = data.joint_axes[i];
        let p = data.body_placements[i].translation;
        let arm = spatial::sub(&data.sub_first[i], &spatial::scale(&p, data.sub_mass[i]));
        let mut moment = spatial::cross(&arm, &g);
        let mut force = spatial::scale(&g, data.sub_mass[i]);
        for s in supports.iter().filter(|s| s.leg.joints.contains(&i)) {
            moment = spatial::add(
                &moment,
                &spatial::cross(&spatial::sub(&s.point, &p), &s.force),
            );
            force = spatial::add(&force, &s.force);
        }
        match j.kind {
            JointKind::Revolute { .. } => tau[j.idx_v] = -spatial::dot(&a, &moment),
            JointKind::Prismatic { .. } => tau[j.idx_v] = -spatial::dot(&a, &force),
            _ => {}
        }
    }
    Ok(())
}

/// Whether every `|tau|` is within the model's effort limits; the first joint over its limit
/// otherwise, with its torque.
pub fn first_over_effort(model: &RobotModel, tau: &[f64]) -> Option<(usize, f64)> {
    model.joints.iter().enumerate().find_map(|(i, j)| {
        let e = model.effort_limits.get(j.idx_v)?;
        let t = *tau.get(j.idx_v)?;
        (j.kind.nv() == 1 && t.abs() > *e).then_some((i, t))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::HumanoidPreset;
    use rand::{RngExt, SeedableRng};

    fn talos() -> RobotModel {
        let mut m = RobotModel::builtin(HumanoidPreset::Talos).unwrap();
        m.add_standard_frame_aliases();
        m
    }

    fn dist(a: &Placement, b: &Placement) -> f64 {
        let dp = spatial::sub(&a.translation, &b.translation);
        let dr = log_so3(&spatial::mm(&a.rotation, &spatial::transpose(&b.rotation)));
        spatial::dot(&dp, &dp).sqrt() + spatial::dot(&dr, &dr).sqrt()
    }

    /// IK of the poses that forward kinematics gives for random joint angles (within the limits,
    /// random base placement) reproduces those poses: 1e-9 (m + rad) is rounding of a few dozen
    /// operations on unit-size numbers. The solver may return another branch of the same pose only
    /// if it also lies in the limits; checked through the pose, not the angles.
    #[test]
    fn closed_form_reproduces_forward_kinematics() {
        let m = talos();
        let mut data = RobotData::new(&m);
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(5);
        for foot in ["left_foot", "right_foot"] {
            let leg = Leg::new(&m, foot).unwrap();
            assert!(leg.is_analytic(), "{foot}");
            let mut checked = 0;
            for _ in 0..300 {
                let mut q = m.neutral();
                let base = Placement {
                    rotation: spatial::exp_so3(&[
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-1.0..1.0),
                    ]),
                    translation: [rng.random_range(-1.0..1.0), 0.3, 0.9],
                };
                set_base(&mut q, &base);
                for &j in &leg.joints {
                    let iq = m.joints[j].idx_q;
                    // Knee away from 0 (its limit) so the branch is unique.
                    let lo =
                        m.lower_limits[iq].max(if j == leg.knee_joint() { 0.05 } else { -3.0 });
                    q[iq] = rng.random_range(lo..m.upper_limits[iq]);
                }
                forward_kinematics(&m, &mut data, &q).unwrap();
                let target = frame_placement(&m, &data, leg.frame);
                let mut q2 = q.clone();
                for &j in &leg.joints {
                    q2[m.joints[j].idx_q] = 0.0;
                }
                leg.solve(&m, &mut data, &mut q2, &target).unwrap();
                forward_kinematics(&m, &mut data, &q2).unwrap();
                let got = frame_placement(&m, &data, leg.frame);
                assert!(dist(&got, &target) < 1e-9, "{foot}: {got:?} vs {target:?}");
                checked += 1;
            }
            assert_eq!(checked, 300);
        }
    }

    /// A leg whose knee sits 2 cm forward of the hip axis has no closed form: the numerical solver
    /// takes over and reaches the same kind of targets (1e-9, its convergence tolerance being 1e-10).
    #[test]
    fn numeric_fallback_on_an_offset_knee() {
        use crate::model::{AnthropometricParams, RootJoint};
        let p = AnthropometricParams::preset(HumanoidPreset::Talos);
        let mut d = p.description();
        for j in &mut d.joints {
            if j.name == "leg_left_4_joint" {
                j.xyz[0] = 0.02;
            }
        }
        let mut m = RobotModel::from_description(&d, RootJoint::FreeFlyer, "offset").unwrap();
        m.add_standard_frame_aliases();
        let left = Leg::new(&m, "left_foot").unwrap();
        let right = Leg::new(&m, "right_foot").unwrap();
        assert!(!left.is_analytic() && right.is_analytic());
        assert_eq!(left.knee_joint(), m.joint_id("leg_left_4_joint").unwrap());
        let mut data = RobotData::new(&m);
        let mut q = m.neutral();
        set_base(&mut q, &Placement::from_translation([0.0, 0.0, 0.9]));
        let seed = q.clone();
        let iq = |n: &str| m.joints[m.joint_id(n).unwrap()].idx_q;
        q[iq("leg_left_3_joint")] = -0.5;
        q[iq("leg_left_4_joint")] = 1.0;
        q[iq("leg_left_5_joint")] = -0.45;
        q[iq("leg_left_2_joint")] = 0.1;
        forward_kinematics(&m, &mut data, &q).unwrap();
        let target = frame_placement(&m, &data, left.frame);
        let mut q2 = seed;
        q2[iq("leg_left_4_joint")] = 0.5;
        left.solve(&m, &mut data, &mut q2, &target).unwrap();
        forward_kinematics(&m, &mut data, &q2).unwrap();
        assert!(dist(&frame_placement(&m, &data, left.frame), &target) < 1e-9);
    }

    /// A sole farther than the stretched leg is reported with the distances; a solution outside the
    /// joint limits names the joint.
    #[test]
    fn failures_are_reported() {
        let m = talos();
        let leg = Leg::new(&m, "left_foot").unwrap();
        let mut data = RobotData::new(&m);
        let mut q = m.neutral();
        set_base(&mut q, &Placement::from_translation([0.0, 0.0, 2.0]));
        let sole = Placement::from_translation([0.0, 0.085, 0.0]);
        match leg.solve(&m, &mut data, &mut q, &sole) {
            Err(LegIkError::Unreachable { distance, max, .. }) => {
                assert!(distance > max && (max - 0.705).abs() < 1e-12)
            }
            other => panic!("{other:?}"),
        }
        // The sole turned 90 degrees about x: the ankle roll would leave its range.
        set_base(&mut q, &Placement::from_translation([0.0, 0.0, 0.8]));
        let turned = Placement {
            rotation: rot(0, 1.2),
            translation: [0.0, 0.085, 0.0],
        };
        assert!(matches!(
            leg.solve(&m, &mut data, &mut q, &turned),
            Err(LegIkError::OutOfLimits { .. })
        ));
    }

    /// Static torques are generalized forces: without supports, the gradient of the potential
    /// energy `M g c_z(q)`; with a force `F` at a point `p` of the left sole, that gradient minus
    /// `F . dp/dq`. Central differences of step 1e-6 on energies of ~800 J: rounding ~1e-7 N m,
    /// truncation smaller; tolerance 1e-5 N m on torques of tens of N m.
    #[test]
    fn static_torques_are_generalized_forces() {
        let m = talos();
        let leg = Leg::new(&m, "left_foot").unwrap();
        let mut data = RobotData::new(&m);
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(9);
        let mut q = m.neutral();
        set_base(
            &mut q,
            &Placement {
                rotation: spatial::exp_so3(&[0.1, -0.2, 0.3]),
                translation: [0.1, 0.2, 0.9],
            },
        );
        for iq in 7..m.nq {
            q[iq] = rng.random_range(m.lower_limits[iq]..m.upper_limits[iq]);
        }
        let local = [0.03, -0.02, 0.0];
        let force = [5.0, -3.0, 400.0];
        let mass = m.total_mass();
        let energy = |q: &[f64], data: &mut RobotData| {
            let c = crate::kinematics::center_of_mass(&m, data, q).unwrap();
            let p = frame_placement(&m, data, leg.frame).act(&local);
            (
                mass * crate::centroidal::G0 * c[2],
                spatial::dot(&force, &p),
            )
        };
        forward_kinematics(&m, &mut data, &q).unwrap();
        let point = frame_placement(&m, &data, leg.frame).act(&local);
        let (mut free, mut held) = (vec![0.0; m.nv], vec![0.0; m.nv]);
        static_torques(&m, &mut data, &q, &[], &mut free).unwrap();
        let support = Support {
            leg: &leg,
            point,
            force,
        };
        static_torques(&m, &mut data, &q, &[support], &mut held).unwrap();
        let h = 1e-6;
        for j in m.joints.iter().skip(1) {
            let (mut a, mut b) = (q.clone(), q.clone());
            a[j.idx_q] += h;
            b[j.idx_q] -= h;
            let ((va, wa), (vb, wb)) = (energy(&a, &mut data), energy(&b, &mut data));
            let dv = (va - vb) / (2.0 * h);
            let dw = (wa - wb) / (2.0 * h);
            assert!(
                (free[j.idx_v] - dv).abs() < 1e-5,
                "{}: {} vs {dv}",
                j.name,
                free[j.idx_v]
            );
            assert!(
                (held[j.idx_v] - (dv - dw)).abs() < 1e-5,
                "{}: {} vs {}",
                j.name,
                held[j.idx_v],
                dv - dw
            );
        }
        // The base has no torque.
        assert!(free[..6].iter().all(|&t| t == 0.0));
    }

    #[test]
    fn log_is_the_inverse_of_exp() {
        for w in [
            [0.1, -0.2, 0.3],
            [1e-9, 0.0, 0.0],
            [0.0, 3.1, 0.0],
            [2.0, 1.0, -0.5],
        ] {
            let r = spatial::exp_so3(&w);
            let l = log_so3(&r);
            for k in 0..3 {
                assert!((l[k] - w[k]).abs() < 1e-6, "{w:?} -> {l:?}");
            }
        }
    }
}
