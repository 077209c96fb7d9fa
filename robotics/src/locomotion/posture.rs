//! What a plan asks of the legs, node by node: a per-node posture by IK and its knee figures.
//!
//! The centroidal plan says where the CoM is, not how the robot stands; a whole-body stage (its own
//! module) tracks it over time. This report checks each node on its own: the base upright with the
//! heading of the stance feet, the stance soles where the contacts put them, every other joint in
//! the model's reference posture, the stance legs by IK ([`crate::legs`]) and the base position
//! solved (Newton's method, finite-difference Jacobian) so that the robot's CoM is the plan's. It
//! reports the CoM height over the stance soles, the knee flexions, the static knee torques, and the
//! nodes no such posture reaches (the plan asks for more than the legs have: a CoM above the
//! straight-leg height, a stance too wide).
//!
//! Static torques ([`crate::legs::static_torques`]) hold the posture still under gravity: with one
//! foot down it carries the whole weight at the vertical of the CoM; with two, the weight is split by
//! the lever rule along the line between the sole centres and applied there. Hands carry nothing
//! (on the handrail the knees get more than they would: an upper bound).
// Fixed 3x3 index loops read as the formulas they implement.
#![allow(clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

use super::report::for_each_node;
use super::{LocomotionError, LocomotionSolution, ResolvedProblem};
use crate::centroidal::G0;
use crate::contact::Contact;
use crate::kinematics::center_of_mass;
use crate::legs::{Biped, Support, static_torques};
use crate::model::spatial::{self, Placement};
use crate::model::{RobotData, RobotModel};

/// Settings of [`posture_report`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PostureSettings {
    /// The CoM must match the plan's to this distance (m).
    pub tolerance: f64,
    /// Newton iterations per node at most.
    pub max_iter: usize,
}

impl Default for PostureSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-6,
            max_iter: 30,
        }
    }
}

/// Knee figures of a plan (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PostureReport {
    /// Nodes with at least one foot down (the others are not checked).
    pub nodes: usize,
    /// Of those, nodes no posture reaches.
    pub unreachable: usize,
    /// The first unreachable node: its time (s) and why.
    pub first_unreachable: Option<(f64, String)>,
    /// Smallest and largest CoM height over a stance sole (m, in the sole's frame), over every node
    /// and stance foot (reached or not).
    pub com_height: [f64; 2],
    /// Smallest and largest knee flexion of a stance leg over the reached nodes (rad).
    pub knee_flexion: [f64; 2],
    /// Largest static knee torque of a stance leg over the reached nodes (N m, absolute value).
    pub peak_knee_torque: f64,
    /// The static knee torque of the reference posture standing on one foot (N m): the scale of the
    /// single-support peaks.
    pub reference_knee_torque: f64,
    /// The robot's straight-leg CoM height (m), when known.
    pub straight_leg_height: Option<f64>,
}

impl PostureReport {
    /// Whether every node has a posture.
    pub fn reachable_everywhere(&self) -> bool {
        self.unreachable == 0
    }

    /// A few lines for a terminal.
    ///
    /// # Errors
    /// I/O errors of the writer.
    pub fn write_text(&self, label: &str, w: &mut dyn std::io::Write) -> std::io::Result<()> {
        writeln!(
            w,
            "postures [{label}]: CoM {:.3}-{:.3} m over the stance soles{}, knees {:.0}-{:.0} deg, peak static knee torque {:.0} N m ({:+.0} % of standing on one foot at the reference posture), {} of {} nodes out of the legs' reach{}",
            self.com_height[0],
            self.com_height[1],
            self.straight_leg_height
                .map_or(String::new(), |h| format!(" (straight legs: {h:.3} m)")),
            self.knee_flexion[0].to_degrees(),
            self.knee_flexion[1].to_degrees(),
            self.peak_knee_torque,
            100.0 * (self.peak_knee_torque / self.reference_knee_torque - 1.0),
            self.unreachable,
            self.nodes,
            match &self.first_unreachable {
                Some((t, why)) => format!(" (first at t = {t:.2} s: {why})"),
                None => String::new(),
            }
        )
    }
}

/// Yaw (rad) of a placement's x axis.
fn yaw(r: &[[f64; 3]; 3]) -> f64 {
    r[1][0].atan2(r[0][0])
}

/// The placement of a contact as a [`Placement`].
fn placement_of(c: &Contact) -> Placement {
    Placement {
        rotation: c.placement.rotation,
        translation: c.placement.translation,
    }
}

struct Solver<'a> {
    model: &'a RobotModel,
    biped: &'a Biped,
    data: RobotData,
    q: Vec<f64>,
    tau: Vec<f64>,
}

impl Solver<'_> {
    /// The CoM of the posture with the base at `p` (heading `r`) and the given soles.
    fn com_at(
        &mut self,
        p: [f64; 3],
        r: &[[f64; 3]; 3],
        soles: [Option<&Placement>; 2],
    ) -> Result<[f64; 3], String> {
        let base = Placement {
            rotation: *r,
            translation: p,
        };
        self.biped
            .pose(self.model, &mut self.data, &base, soles, &mut self.q)
            .map_err(|e| e.to_string())?;
        center_of_mass(self.model, &mut self.data, &self.q).map_err(|e| e.to_string())
    }

    /// Newton's method on the base position until the CoM is `target`.
    fn solve(
        &mut self,
        target: [f64; 3],
        r: &[[f64; 3]; 3],
        soles: [Option<&Placement>; 2],
        offset: [f64; 3],
        s: &PostureSettings,
    ) -> Result<(), String> {
        let mut p = spatial::sub(&target, &spatial::mv(r, &offset));
        let mut c = self.com_at(p, r, soles)?;
        for _ in 0..s.max_iter {
            let e = spatial::sub(&target, &c);
            if spatial::dot(&e, &e).sqrt() < s.tolerance {
                return Ok(());
            }
            // The CoM follows the base almost one to one; central differences of 1e-6 m.
            let h = 1e-6;
            let mut jac = nalgebra::Matrix3::<f64>::zeros();
            for k in 0..3 {
                let (mut a, mut b) = (p, p);
                a[k] += h;
                b[k] -= h;
                let (ca, cb) = (self.com_at(a, r, soles)?, self.com_at(b, r, soles)?);
                for i in 0..3 {
                    jac[(i, k)] = (ca[i] - cb[i]) / (2.0 * h);
                }
            }
            let step = jac
                .lu()
                .solve(&nalgebra::Vector3::from(e))
                .ok_or("singular CoM Jacobian")?;
            // Halve the step until the legs reach.
            let mut t = 1.0;
            let mut last = String::new();
            let next = loop {
                let cand = [p[0] + t * step[0], p[1] + t * step[1], p[2] + t * step[2]];
                match self.com_at(cand, r, soles) {
                    Ok(cn) => break Some((cand, cn)),
                    Err(why) => last = why,
                }
                t *= 0.5;
                if t < 1e-4 {
                    break None;
                }
            };
            match next {
                Some((pn, cn)) => (p, c) = (pn, cn),
                None => {
                    let miss = spatial::dot(&e, &e).sqrt();
                    return Err(format!(
                        "the CoM stays {:.0} mm from the plan's: {last}",
                        1e3 * miss
                    ));
                }
            }
        }
        // The last step: keep the posture at `p`.
        self.com_at(p, r, soles)?;
        let e = spatial::sub(&target, &c);
        let miss = spatial::dot(&e, &e).sqrt();
        if miss < 1e3 * s.tolerance {
            Ok(())
        } else {
            Err(format!("no convergence ({:.1} mm off)", 1e3 * miss))
        }
    }
}

/// Checks every node of `sol` against `model` (see the module docs).
///
/// # Errors
/// [`LocomotionError::Model`] when the model has no biped legs ([`Biped::new`]) or its reference
/// posture cannot be evaluated.
pub fn posture_report(
    model: &RobotModel,
    problem: &ResolvedProblem,
    sol: &LocomotionSolution,
    settings: &PostureSettings,
) -> Result<PostureReport, LocomotionError> {
    let model_err = |message: String| LocomotionError::Model {
        path: model.name.clone(),
        message,
    };
    let mut model = model.clone();
    model.add_standard_frame_aliases();
    let model = &model;
    let biped = Biped::new(model).map_err(|e| model_err(e.to_string()))?;
    let mut solver = Solver {
        model,
        biped: &biped,
        data: RobotData::new(model),
        q: biped.reference.clone(),
        tau: vec![0.0; model.nv],
    };
    let weight = model.total_mass() * G0;
    // The CoM's offset from the base at the reference posture, in the base frame.
    let q_ref = biped.reference.clone();
    let c_ref =
        center_of_mass(model, &mut solver.data, &q_ref).map_err(|e| model_err(e.to_string()))?;
    let base_ref = solver.data.body_placements[0];
    let offset = base_ref.act_inv(&c_ref);
    // The reference posture's static knee torque standing on one foot (the whole weight at the
    // vertical of the CoM), the scale of the single-support peaks; the mean of both legs.
    let mut data = RobotData::new(model);
    let mut tau = vec![0.0; model.nv];
    let knee_tau =
        |tau: &[f64], k: usize| tau[model.joints[biped.legs[k].knee_joint()].idx_v].abs();
    let mut reference_knee_torque = 0.0;
    for k in 0..2 {
        crate::kinematics::forward_kinematics(model, &mut data, &q_ref)
            .map_err(|e| model_err(e.to_string()))?;
        let sole = crate::kinematics::frame_placement(model, &data, biped.legs[k].frame);
        let l = sole.act_inv(&c_ref);
        let support = Support {
            leg: &biped.legs[k],
            point: sole.act(&[l[0], l[1], 0.0]),
            force: [0.0, 0.0, weight],
        };
        static_torques(model, &mut data, &q_ref, &[support], &mut tau)
            .map_err(|e| model_err(e.to_string()))?;
        reference_knee_torque += 0.5 * knee_tau(&tau, k);
    }

    let names = ["left_foot", "right_foot"];
    let mut out = PostureReport {
        nodes: 0,
        unreachable: 0,
        first_unreachable: None,
        com_height: [f64::INFINITY, f64::NEG_INFINITY],
        knee_flexion: [f64::INFINITY, f64::NEG_INFINITY],
        peak_knee_torque: 0.0,
        reference_knee_torque,
        straight_leg_height: problem.robot.straight_leg_height,
    };
    let mut err = None;
    for_each_node(sol, |k, _i, t, x, _u| {
        if err.is_some() {
            return;
        }
        let ph = &problem.phases[k];
        let soles: [Option<Placement>; 2] = names.map(|n| {
            ph.contacts
                .iter()
                .find(|c| c.effector == n)
                .map(placement_of)
        });
        let down: Vec<usize> = (0..2).filter(|&j| soles[j].is_some()).collect();
        if down.is_empty() {
            return;
        }
        out.nodes += 1;
        let c = [x[0], x[1], x[2]];
        for &j in &down {
            let z = soles[j].as_ref().map_or(0.0, |s| s.act_inv(&c)[2]);
            out.com_height[0] = out.com_height[0].min(z);
            out.com_height[1] = out.com_height[1].max(z);
        }
        // Heading: the circular mean of the stance feet's yaws.
        let (sy, cy) = down.iter().fold((0.0, 0.0), |(s, co), &j| {
            let a = yaw(&soles[j].as_ref().map_or([[0.0; 3]; 3], |p| p.rotation));
            (s + a.sin(), co + a.cos())
        });
        let heading = spatial::axis_angle(&[0.0, 0.0, 1.0], sy.atan2(cy));
        let refs = [soles[0].as_ref(), soles[1].as_ref()];
        match solver.solve(c, &heading, refs, offset, settings) {
            Err(why) => {
                out.unreachable += 1;
                if out.first_unreachable.is_none() {
                    out.first_unreachable = Some((t, why));
                }
            }
            Ok(()) => {
                for &j in &down {
                    let f = biped.legs[j].knee_flexion(model, &solver.q);
                    out.knee_flexion[0] = out.knee_flexion[0].min(f);
                    out.knee_flexion[1] = out.knee_flexion[1].max(f);
                }
                let supports: Vec<Support<'_>> = if down.len() == 1 {
                    let s = soles[down[0]]
                        .as_ref()
                        .map_or(Placement::identity(), |p| *p);
                    let l = s.act_inv(&c);
                    vec![Support {
                        leg: &biped.legs[down[0]],
                        point: s.act(&[l[0], l[1], 0.0]),
                        force: [0.0, 0.0, weight],
                    }]
                } else {
                    let (a, b) = (
                        soles[0].map_or([0.0; 3], |p| p.translation),
                        soles[1].map_or([0.0; 3], |p| p.translation),
                    );
                    let ab = [b[0] - a[0], b[1] - a[1]];
                    let len2 = (ab[0] * ab[0] + ab[1] * ab[1]).max(1e-12);
                    let share =
                        (((c[0] - a[0]) * ab[0] + (c[1] - a[1]) * ab[1]) / len2).clamp(0.0, 1.0);
                    vec![
                        Support {
                            leg: &biped.legs[0],
                            point: a,
                            force: [0.0, 0.0, (1.0 - share) * weight],
                        },
                        Support {
                            leg: &biped.legs[1],
                            point: b,
                            force: [0.0, 0.0, share * weight],
                        },
                    ]
                };
                let q = solver.q.clone();
                match static_torques(model, &mut solver.data, &q, &supports, &mut solver.tau) {
                    Ok(()) => {
                        for &j in &down {
                            out.peak_knee_torque =
                                out.peak_knee_torque.max(knee_tau(&solver.tau, j));
                        }
                    }
                    Err(e) => err = Some(model_err(e.to_string())),
                }
            }
        }
    });
    if let Some(e) = err {
        return Err(e);
    }
    Ok(out)
}
