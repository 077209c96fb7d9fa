//! The motion and its tracking report: what was followed and how closely, what was not (the time,
//! the task, the residual), joint-limit margins and the self-collision distance; the CSV, JSON and
//! SVG writers (to writers the caller gives).
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::WholeBodyError;
use crate::collision::{CollisionData, CollisionModel};
use crate::kinematics::integrate_exponential;
use crate::model::{JointKind, RobotModel};
use crate::plot::escape;

/// The task errors at one sample (lengths in m, angles in rad, momentum in kg m²/s).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SampleErrors {
    /// Time (s).
    pub time: f64,
    /// `|c(q) - c_plan|`, the CoM of the kinematics at the sample's configuration.
    pub com: f64,
    /// Largest position drift of a stance end effector from its contact.
    pub stance_position: f64,
    /// Largest orientation drift of a stance end effector (surface contacts).
    pub stance_orientation: f64,
    /// Largest position error of a swinging end effector.
    pub swing_position: f64,
    /// Largest orientation error of a swinging end effector (6-D swings).
    pub swing_orientation: f64,
    /// Base orientation error.
    pub base_orientation: f64,
    /// `|L(q, v) - m l_plan|`, angular momentum about the CoM.
    pub angular_momentum: f64,
    /// `||A_k a - b_k||` of the three levels at this step's solution (0 at the last sample).
    pub residuals: [f64; 3],
    /// Whether the hierarchical QP solved every level.
    pub hqp_ok: bool,
    /// Pairs of geometries held apart by the collision level at this step.
    pub collision_pairs: usize,
    /// Residual of the collision level (0 when every pair's damper holds).
    pub collision_residual: f64,
}

/// Per end-effector figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectorStats {
    /// End effector.
    pub effector: String,
    /// Largest stance position drift (m).
    pub stance_position_max: f64,
    /// Largest stance orientation drift (rad).
    pub stance_orientation_max: f64,
    /// RMS of the swing position error over swing samples (m).
    pub swing_position_rms: f64,
    /// Largest swing position error (m).
    pub swing_position_max: f64,
    /// Largest swing orientation error (rad).
    pub swing_orientation_max: f64,
    /// Samples in contact.
    pub stance_samples: usize,
    /// Samples in a swing.
    pub swing_samples: usize,
    #[serde(skip)]
    swing_square_sum: f64,
}

impl EffectorStats {
    pub(crate) fn new(effector: &str) -> Self {
        Self {
            effector: effector.to_string(),
            stance_position_max: 0.0,
            stance_orientation_max: 0.0,
            swing_position_rms: 0.0,
            swing_position_max: 0.0,
            swing_orientation_max: 0.0,
            stance_samples: 0,
            swing_samples: 0,
            swing_square_sum: 0.0,
        }
    }

    pub(crate) fn observe(&mut self, contact: bool, position: f64, orientation: f64, _t: f64) {
        if contact {
            self.stance_samples += 1;
            self.stance_position_max = self.stance_position_max.max(position);
            self.stance_orientation_max = self.stance_orientation_max.max(orientation);
        } else {
            self.swing_samples += 1;
            self.swing_square_sum += position * position;
            self.swing_position_max = self.swing_position_max.max(position);
            self.swing_orientation_max = self.swing_orientation_max.max(orientation);
            self.swing_position_rms = (self.swing_square_sum / self.swing_samples as f64).sqrt();
        }
    }
}

/// A task that was not followed: its error passed the threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingFailure {
    /// The task, e.g. `com`, `contact left_foot position`, `swing right_foot position`.
    pub task: String,
    /// Its level in the hierarchy (1 contacts and swings, 2 CoM and base; 0 the initial
    /// configuration).
    pub level: usize,
    /// First time the error passed the threshold (s).
    pub time: f64,
    /// The error then (m or rad).
    pub error: f64,
    /// The threshold.
    pub threshold: f64,
    /// The residual `||A_k a - b_k||` of the task's level at that step (its acceleration could not
    /// be produced when this is not small).
    pub level_residual: f64,
    /// Largest error over the motion.
    pub max_error: f64,
    /// When it was largest (s).
    pub max_time: f64,
}

/// Collects the first threshold crossing and the worst error of each task.
#[derive(Debug, Default)]
pub(crate) struct FailureTracker {
    failures: BTreeMap<String, TrackingFailure>,
    order: Vec<String>,
}

impl FailureTracker {
    pub(crate) fn observe(
        &mut self,
        task: &str,
        level: usize,
        time: f64,
        error: f64,
        threshold: f64,
        level_residual: f64,
    ) {
        if let Some(f) = self.failures.get_mut(task) {
            if error > f.max_error {
                f.max_error = error;
                f.max_time = time;
            }
            return;
        }
        // A NaN error is a failure too.
        if error > threshold || error.is_nan() {
            self.failures.insert(
                task.to_string(),
                TrackingFailure {
                    task: task.to_string(),
                    level,
                    time,
                    error,
                    threshold,
                    level_residual,
                    max_error: error,
                    max_time: time,
                },
            );
            self.order.push(task.to_string());
        }
    }

    pub(crate) fn into_failures(mut self) -> Vec<TrackingFailure> {
        let mut v: Vec<TrackingFailure> = self
            .order
            .iter()
            .filter_map(|k| self.failures.remove(k))
            .collect();
        v.sort_by(|a, b| a.time.total_cmp(&b.time));
        v
    }
}

/// The initial configuration's solve.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct InitialPosture {
    /// Gauss-Newton iterations.
    pub iterations: usize,
    /// Largest task error left (m or rad).
    pub largest_error: f64,
    /// The task with that error.
    pub task: String,
    /// Whether every contact, the CoM and the base orientation were reached (to the tolerance).
    pub reached: bool,
}

/// The closest approach of one joint to its limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointMargin {
    /// URDF joint name.
    pub joint: String,
    /// Smallest `q - lower` over the motion (rad or m; `null` in JSON when unbounded).
    pub lower_margin: f64,
    /// Smallest `upper - q`.
    pub upper_margin: f64,
    /// Smallest `v_max - |v|` (rad/s or m/s).
    pub velocity_margin: f64,
    /// Time of the smaller position margin (s).
    pub time: f64,
}

/// The smallest self-collision distance along the motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollisionSummary {
    /// Smallest distance between two checked geometries (m; 0 when they touch or overlap).
    pub min_distance: f64,
    /// When (s).
    pub time: f64,
    /// The two links.
    pub links: (String, String),
    /// Samples checked (every `stride`-th).
    pub samples: usize,
    /// Pairs of geometries checked at each sample.
    pub pairs: usize,
    /// Samples whose configuration is in collision.
    pub colliding_samples: usize,
    /// The per-sample minimum distance, at the checked samples (`(time, distance)`).
    #[serde(skip)]
    pub series: Vec<(f64, f64)>,
}

/// The tracking report (printed by the CLI and written into `wholebody.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingReport {
    /// Samples (control steps + 1).
    pub samples: usize,
    /// Control period (s).
    pub dt: f64,
    /// RMS CoM error against the plan (m).
    pub com_error_rms: f64,
    /// Largest CoM error (m).
    pub com_error_max: f64,
    /// When (s).
    pub com_error_max_time: f64,
    /// Largest stance position drift over all end effectors (m).
    pub stance_position_drift_max: f64,
    /// Largest stance orientation drift (rad).
    pub stance_orientation_drift_max: f64,
    /// RMS swing position error over swing samples of all end effectors (m).
    pub swing_error_rms: f64,
    /// Largest swing position error (m).
    pub swing_error_max: f64,
    /// Largest base orientation error (rad).
    pub base_orientation_error_max: f64,
    /// RMS of `|L - m l_plan|` (kg m²/s).
    pub angular_momentum_difference_rms: f64,
    /// Largest `|L - m l_plan|` (kg m²/s).
    pub angular_momentum_difference_max: f64,
    /// Steps whose hierarchical QP did not solve every level.
    pub hqp_unsolved_steps: usize,
    /// Per end effector.
    pub effectors: Vec<EffectorStats>,
    /// Per joint, the closest approach to its limits.
    pub joint_limits: Vec<JointMargin>,
    /// Smallest position margin of any joint (rad or m) and its joint.
    pub min_position_margin: (String, f64),
    /// Smallest velocity margin of any joint (rad/s or m/s) and its joint.
    pub min_velocity_margin: (String, f64),
    /// Largest position-limit violation (0 when none; rad or m).
    pub position_limit_violation: f64,
    /// Largest velocity-limit violation (0 when none).
    pub velocity_limit_violation: f64,
    /// The self-collision distance (when checked).
    pub self_collision: Option<CollisionSummary>,
    /// The initial configuration.
    pub initial: InitialPosture,
    /// Every task that was not followed, by the time it first failed (empty: all followed).
    pub failures: Vec<TrackingFailure>,
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

impl TrackingReport {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        model: &RobotModel,
        samples: &[SampleErrors],
        configurations: &[Vec<f64>],
        velocities: &[Vec<f64>],
        effectors: Vec<EffectorStats>,
        failures: Vec<TrackingFailure>,
        initial: InitialPosture,
        dt: f64,
    ) -> Self {
        let argmax = |f: &dyn Fn(&SampleErrors) -> f64| {
            samples
                .iter()
                .map(|s| (f(s), s.time))
                .fold((0.0, 0.0), |m, x| if x.0 > m.0 { x } else { m })
        };
        let (com_max, com_t) = argmax(&|s| s.com);
        let mut joint_limits = Vec::new();
        let mut min_pos = (String::new(), f64::INFINITY);
        let mut min_vel = (String::new(), f64::INFINITY);
        let (mut pos_viol, mut vel_viol) = (0.0_f64, 0.0_f64);
        for j in &model.joints {
            if !matches!(
                j.kind,
                JointKind::Revolute { .. } | JointKind::Prismatic { .. }
            ) {
                continue;
            }
            let (lo, hi) = (model.lower_limits[j.idx_q], model.upper_limits[j.idx_q]);
            let vmax = model.velocity_limits[j.idx_v];
            let mut m = JointMargin {
                joint: j.name.clone(),
                lower_margin: f64::INFINITY,
                upper_margin: f64::INFINITY,
                velocity_margin: f64::INFINITY,
                time: 0.0,
            };
            for (k, (q, v)) in configurations.iter().zip(velocities).enumerate() {
                let (a, b) = (q[j.idx_q] - lo, hi - q[j.idx_q]);
                if a.min(b) < m.lower_margin.min(m.upper_margin) {
                    m.time = samples.get(k).map_or(0.0, |s| s.time);
                }
                m.lower_margin = m.lower_margin.min(a);
                m.upper_margin = m.upper_margin.min(b);
                m.velocity_margin = m.velocity_margin.min(vmax - v[j.idx_v].abs());
            }
            let pm = m.lower_margin.min(m.upper_margin);
            if pm < min_pos.1 {
                min_pos = (j.name.clone(), pm);
            }
            if m.velocity_margin < min_vel.1 {
                min_vel = (j.name.clone(), m.velocity_margin);
            }
            pos_viol = pos_viol.max(-pm);
            vel_viol = vel_viol.max(-m.velocity_margin);
            joint_limits.push(m);
        }
        let swing_sq: f64 = effectors
            .iter()
            .map(|e| e.swing_position_rms.powi(2) * e.swing_samples as f64)
            .sum();
        let swing_n: usize = effectors.iter().map(|e| e.swing_samples).sum();
        Self {
            samples: samples.len(),
            dt,
            com_error_rms: rms(samples.iter().map(|s| s.com)),
            com_error_max: com_max,
            com_error_max_time: com_t,
            stance_position_drift_max: argmax(&|s| s.stance_position).0,
            stance_orientation_drift_max: argmax(&|s| s.stance_orientation).0,
            swing_error_rms: if swing_n == 0 {
                0.0
            } else {
                (swing_sq / swing_n as f64).sqrt()
            },
            swing_error_max: argmax(&|s| s.swing_position).0,
            base_orientation_error_max: argmax(&|s| s.base_orientation).0,
            angular_momentum_difference_rms: rms(samples.iter().map(|s| s.angular_momentum)),
            angular_momentum_difference_max: argmax(&|s| s.angular_momentum).0,
            hqp_unsolved_steps: samples[..samples.len().saturating_sub(1)]
                .iter()
                .filter(|s| !s.hqp_ok)
                .count(),
            effectors,
            joint_limits,
            min_position_margin: min_pos,
            min_velocity_margin: min_vel,
            position_limit_violation: pos_viol.max(0.0),
            velocity_limit_violation: vel_viol.max(0.0),
            self_collision: None,
            initial,
            failures,
        }
    }

    /// Whether every task was followed (no failure, initial configuration reached).
    pub fn tracked(&self) -> bool {
        self.failures.is_empty() && self.initial.reached
    }

    /// The report as text (a few lines, then one per failure).
    ///
    /// # Errors
    /// I/O errors of the writer.
    pub fn write_text(&self, w: &mut dyn Write) -> std::io::Result<()> {
        writeln!(
            w,
            "whole body: {} samples at {:.0} Hz; CoM error rms {:.3} mm, max {:.3} mm (t = {:.3} s); stance drift max {:.4} mm, {:.4} mrad; swing error rms {:.3} mm, max {:.3} mm",
            self.samples,
            1.0 / self.dt,
            1e3 * self.com_error_rms,
            1e3 * self.com_error_max,
            self.com_error_max_time,
            1e3 * self.stance_position_drift_max,
            1e3 * self.stance_orientation_drift_max,
            1e3 * self.swing_error_rms,
            1e3 * self.swing_error_max
        )?;
        writeln!(
            w,
            "  base orientation error max {:.2} mrad; angular momentum vs plan rms {:.3}, max {:.3} kg m^2/s; closest to a position limit: {} ({:.4}), to a velocity limit: {} ({:.3}); limit violation {:.1e} (position), {:.1e} (velocity)",
            1e3 * self.base_orientation_error_max,
            self.angular_momentum_difference_rms,
            self.angular_momentum_difference_max,
            self.min_position_margin.0,
            self.min_position_margin.1,
            self.min_velocity_margin.0,
            self.min_velocity_margin.1,
            self.position_limit_violation,
            self.velocity_limit_violation
        )?;
        match &self.self_collision {
            Some(c) => writeln!(
                w,
                "  self-collision: min distance {:.2} mm at t = {:.3} s ({} - {}), {} colliding of {} checked samples ({} pairs)",
                1e3 * c.min_distance,
                c.time,
                c.links.0,
                c.links.1,
                c.colliding_samples,
                c.samples,
                c.pairs
            )?,
            None => writeln!(w, "  self-collision: not checked")?,
        }
        if !self.initial.reached {
            writeln!(
                w,
                "  initial configuration NOT reached: {} off by {:.3e} after {} iterations",
                self.initial.task, self.initial.largest_error, self.initial.iterations
            )?;
        }
        if self.failures.is_empty() {
            writeln!(w, "  every task followed")?;
        }
        for f in &self.failures {
            writeln!(
                w,
                "  NOT FOLLOWED: `{}` (level {}) from t = {:.3} s: error {:.3e} > {:.1e}, level residual {:.3e}; worst {:.3e} at t = {:.3} s",
                f.task,
                f.level,
                f.time,
                f.error,
                f.threshold,
                f.level_residual,
                f.max_error,
                f.max_time
            )?;
        }
        if self.hqp_unsolved_steps > 0 {
            writeln!(
                w,
                "  {} steps ended with a QP level unsolved (iteration limit or breakdown)",
                self.hqp_unsolved_steps
            )?;
        }
        Ok(())
    }
}

/// The whole-body motion: every sample's configuration, velocity and acceleration, with the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WholeBodyMotion {
    /// Robot name.
    pub robot: String,
    /// Control period (s).
    pub dt: f64,
    /// Sample times (s).
    pub times: Vec<f64>,
    /// Configurations (`nq`: base position, base quaternion `x y z w`, joints in model order).
    pub configurations: Vec<Vec<f64>>,
    /// Velocities (`nv`: base twist in the base frame, joints).
    pub velocities: Vec<Vec<f64>>,
    /// Accelerations applied from each sample to the next (zero at the last).
    pub accelerations: Vec<Vec<f64>>,
    /// Per-sample task errors.
    pub samples: Vec<SampleErrors>,
    /// The report.
    pub report: TrackingReport,
}

/// Integrates stored accelerations from `q0`, `v0` with the motion's scheme (`q <- q ⊕ (v dt + a
/// dt²/2)`, `v <- v + a dt`), returning every configuration (the first is `q0`).
///
/// # Errors
/// [`WholeBodyError::Model`] on wrong vector lengths.
pub fn replay(
    model: &RobotModel,
    q0: &[f64],
    v0: &[f64],
    accelerations: &[Vec<f64>],
    dt: f64,
) -> Result<Vec<Vec<f64>>, WholeBodyError> {
    let nv = model.nv;
    let mut q = q0.to_vec();
    let mut v = v0.to_vec();
    let mut next = q.clone();
    let mut delta = vec![0.0; nv];
    let mut out = vec![q.clone()];
    for a in &accelerations[..accelerations.len().saturating_sub(1)] {
        if a.len() != nv {
            return Err(WholeBodyError::Model(format!(
                "acceleration of length {} (nv = {nv})",
                a.len()
            )));
        }
        for i in 0..nv {
            delta[i] = v[i] * dt + 0.5 * a[i] * dt * dt;
        }
        integrate_exponential(model, &q, &delta, &mut next)?;
        std::mem::swap(&mut q, &mut next);
        for i in 0..nv {
            v[i] += a[i] * dt;
        }
        out.push(q.clone());
    }
    Ok(out)
}

/// The smallest self-collision distance over every `stride`-th configuration of a motion (and the
/// last), on the model's pairs (`cmodel`: disabled SRDF pairs and adjacent bodies removed by its
/// settings), samples split over the rayon pool.
///
/// # Errors
/// [`WholeBodyError::Model`] on a configuration of the wrong length.
pub fn self_collision(
    model: &RobotModel,
    cmodel: &CollisionModel,
    motion: &WholeBodyMotion,
    stride: usize,
) -> Result<CollisionSummary, WholeBodyError> {
    let stride = stride.max(1);
    let n = motion.configurations.len();
    let mut idx: Vec<usize> = (0..n).step_by(stride).collect();
    if idx.last() != Some(&(n - 1)) && n > 0 {
        idx.push(n - 1);
    }
    // Per checked sample: its index, the minimum distance and the pair's objects.
    type SampleDistance = (usize, f64, (usize, usize));
    let results: Vec<Result<SampleDistance, WholeBodyError>> = idx
        .par_chunks(64)
        .flat_map_iter(|chunk| {
            let mut data = CollisionData::new(model, cmodel);
            chunk
                .iter()
                .map(|&k| {
                    let d = cmodel.min_distance(model, &mut data, &motion.configurations[k])?;
                    Ok((
                        k,
                        d.map_or(f64::INFINITY, |x| x.0),
                        d.map_or((0, 0), |x| x.1),
                    ))
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let mut summary = CollisionSummary {
        min_distance: f64::INFINITY,
        time: 0.0,
        links: (String::new(), String::new()),
        samples: idx.len(),
        pairs: cmodel.pairs.len(),
        colliding_samples: 0,
        series: Vec::with_capacity(idx.len()),
    };
    for r in results {
        let (k, d, (a, b)) = r?;
        let t = motion.times[k];
        summary.series.push((t, d));
        if d <= 0.0 {
            summary.colliding_samples += 1;
        }
        if d < summary.min_distance {
            summary.min_distance = d;
            summary.time = t;
            summary.links = (
                cmodel.objects[a].link.clone(),
                cmodel.objects[b].link.clone(),
            );
        }
    }
    Ok(summary)
}

impl WholeBodyMotion {
    /// Writes `wholebody.csv`: a header, then one row per sample: `time`, the base position
    /// `base_x base_y base_z`, its quaternion `base_qx base_qy base_qz base_qw`, then every joint by
    /// its URDF name in the model's configuration order (depth-first over the URDF tree, children in
    /// file order; Pinocchio orders children by name: match columns by joint name). Numbers in
    /// shortest round-trip form.
    ///
    /// # Errors
    /// I/O errors of the writer.
    pub fn write_csv(&self, model: &RobotModel, w: &mut dyn Write) -> std::io::Result<()> {
        let mut header = String::from("time,base_x,base_y,base_z,base_qx,base_qy,base_qz,base_qw");
        for j in &model.joints {
            if j.kind.nq() == 1 {
                header.push(',');
                header.push_str(&j.name);
            }
        }
        writeln!(w, "{header}")?;
        let mut line = String::new();
        for (t, q) in self.times.iter().zip(&self.configurations) {
            line.clear();
            let _ = write!(line, "{t}");
            for x in q {
                let _ = write!(line, ",{x}");
            }
            writeln!(w, "{line}")?;
        }
        Ok(())
    }

    /// Writes `wholebody.json` (compact): the robot, the period, the joints with their limits, the
    /// samples (`times`, `configurations`, `velocities`, `accelerations`) and the report (see the
    /// README for the fields).
    ///
    /// # Errors
    /// I/O or serialisation errors.
    pub fn write_json(&self, model: &RobotModel, w: &mut dyn Write) -> std::io::Result<()> {
        #[derive(Serialize)]
        struct Joint<'a> {
            name: &'a str,
            index_q: usize,
            index_v: usize,
            lower: f64,
            upper: f64,
            velocity_limit: f64,
        }
        #[derive(Serialize)]
        struct File<'a> {
            format: &'static str,
            robot: &'a str,
            dt: f64,
            nq: usize,
            nv: usize,
            configuration_layout: &'static str,
            joints: Vec<Joint<'a>>,
            times: &'a [f64],
            configurations: &'a [Vec<f64>],
            velocities: &'a [Vec<f64>],
            accelerations: &'a [Vec<f64>],
            report: &'a TrackingReport,
        }
        let joints = model
            .joints
            .iter()
            .filter(|j| j.kind.nq() == 1)
            .map(|j| Joint {
                name: &j.name,
                index_q: j.idx_q,
                index_v: j.idx_v,
                lower: model.lower_limits[j.idx_q],
                upper: model.upper_limits[j.idx_q],
                velocity_limit: model.velocity_limits[j.idx_v],
            })
            .collect();
        let file = File {
            format: "stride whole-body motion 1",
            robot: &self.robot,
            dt: self.dt,
            nq: model.nq,
            nv: model.nv,
            configuration_layout: "q = [base x y z, base quaternion qx qy qz qw, joints]; v = [base linear velocity, base angular velocity (base frame), joints]; a = dv/dt",
            joints,
            times: &self.times,
            configurations: &self.configurations,
            velocities: &self.velocities,
            accelerations: &self.accelerations,
            report: &self.report,
        };
        serde_json::to_writer(&mut *w, &file).map_err(std::io::Error::other)?;
        writeln!(w)
    }

    /// Writes the SVG of the tracking errors against time: CoM error, stance drift (position and
    /// orientation), swing error, base orientation error, angular-momentum difference, and the
    /// self-collision distance when checked, one panel each, with the thresholds dashed.
    ///
    /// # Errors
    /// I/O errors of the writer.
    pub fn write_svg(
        &self,
        thresholds: &super::TrackingThresholds,
        w: &mut dyn Write,
    ) -> std::io::Result<()> {
        let s = &self.samples;
        let series = |f: &dyn Fn(&SampleErrors) -> f64| -> Vec<(f64, f64)> {
            s.iter().map(|x| (x.time, f(x))).collect()
        };
        // A panel: title, named series, threshold.
        type Panel<'a> = (String, Vec<(&'a str, Vec<(f64, f64)>)>, Option<f64>);
        let mut panels: Vec<Panel> = vec![
            (
                "CoM error [mm]".into(),
                vec![("|c(q) - c_plan|", series(&|x| 1e3 * x.com))],
                Some(1e3 * thresholds.com),
            ),
            (
                "stance drift [mm, mrad]".into(),
                vec![
                    ("position", series(&|x| 1e3 * x.stance_position)),
                    ("orientation", series(&|x| 1e3 * x.stance_orientation)),
                ],
                Some(1e3 * thresholds.contact_position),
            ),
            (
                "swing error [mm]".into(),
                vec![("position", series(&|x| 1e3 * x.swing_position))],
                Some(1e3 * thresholds.swing_position),
            ),
            (
                "base orientation error [mrad]".into(),
                vec![("angle", series(&|x| 1e3 * x.base_orientation))],
                Some(1e3 * thresholds.base_orientation),
            ),
            (
                "angular momentum - plan [kg m^2/s]".into(),
                vec![("|L - m l|", series(&|x| x.angular_momentum))],
                None,
            ),
        ];
        if let Some(c) = &self.report.self_collision {
            panels.push((
                "self-collision distance [mm]".into(),
                vec![(
                    "min over pairs",
                    c.series
                        .iter()
                        .map(|&(t, d)| (t, 1e3 * d.min(1.0)))
                        .collect(),
                )],
                Some(0.0),
            ));
        }
        let (pw, ph, ml, mt, gap) = (820.0, 120.0, 70.0, 30.0, 45.0);
        let width = ml + pw + 30.0;
        let height = mt + panels.len() as f64 * (ph + gap) + 10.0;
        let t_max = self.times.last().copied().unwrap_or(1.0).max(1e-9);
        writeln!(
            w,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="11">"#
        )?;
        writeln!(w, r#"<rect width="100%" height="100%" fill="white"/>"#)?;
        const COLORS: [&str; 3] = ["#1f77b4", "#d62728", "#2ca02c"];
        for (p, (title, lines, threshold)) in panels.iter().enumerate() {
            let y0 = mt + p as f64 * (ph + gap);
            let mut hi = lines
                .iter()
                .flat_map(|(_, v)| v.iter().map(|x| x.1))
                .filter(|v| v.is_finite())
                .fold(0.0_f64, f64::max);
            if let Some(th) = threshold {
                hi = hi.max(*th);
            }
            let lo = lines
                .iter()
                .flat_map(|(_, v)| v.iter().map(|x| x.1))
                .filter(|v| v.is_finite())
                .fold(0.0_f64, f64::min);
            let hi = if hi - lo < 1e-12 {
                lo + 1.0
            } else {
                hi + 0.05 * (hi - lo)
            };
            let ys = |v: f64| y0 + ph * (hi - v.clamp(lo, hi)) / (hi - lo);
            writeln!(
                w,
                r#"<rect x="{ml}" y="{y0}" width="{pw}" height="{ph}" fill="none" stroke="gray"/>"#
            )?;
            writeln!(
                w,
                r#"<text x="{}" y="{}">{}</text>"#,
                ml,
                y0 - 6.0,
                escape(title)
            )?;
            writeln!(
                w,
                r#"<text x="{}" y="{}" text-anchor="end">{hi:.3}</text><text x="{}" y="{}" text-anchor="end">{lo:.3}</text><text x="{}" y="{}" text-anchor="end">{t_max:.1} s</text>"#,
                ml - 4.0,
                y0 + 10.0,
                ml - 4.0,
                y0 + ph,
                ml + pw,
                y0 + ph + 13.0
            )?;
            if let Some(th) = threshold {
                let y = ys(*th);
                writeln!(
                    w,
                    r##"<line x1="{ml}" y1="{y:.2}" x2="{}" y2="{y:.2}" stroke="#555" stroke-dasharray="5,4"/>"##,
                    ml + pw
                )?;
            }
            for (l, (label, pts)) in lines.iter().enumerate() {
                let mut path = String::with_capacity(pts.len() * 14);
                for &(t, v) in pts {
                    if v.is_finite() {
                        let _ = write!(path, "{:.1},{:.2} ", ml + pw * t / t_max, ys(v));
                    }
                }
                writeln!(
                    w,
                    r#"<polyline fill="none" stroke="{}" stroke-width="1" points="{}"/>"#,
                    COLORS[l % COLORS.len()],
                    path.trim_end()
                )?;
                writeln!(
                    w,
                    r#"<text x="{}" y="{}" fill="{}">{}</text>"#,
                    ml + pw - 160.0 + 0.0 * l as f64,
                    y0 + 14.0 + 13.0 * l as f64,
                    COLORS[l % COLORS.len()],
                    escape(label)
                )?;
            }
        }
        writeln!(w, "</svg>")
    }
}
