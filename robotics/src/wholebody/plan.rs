//! The centroidal plan the whole body follows: the OCP's CoM and angular momentum between its nodes,
//! and its contact phases in time.
//!
//! The plan is read from the locomotion solution's public results (node states, controls, phase
//! durations; [`CentroidalPlan::from_solution`]) and evaluated between the nodes with the OCP's own
//! dynamics, not by linear interpolation: on each shooting interval the control is constant, so
//! eq. 4.5 (`c_ddot = |g| f + g`, `l_dot = |g| (tau - c x f)`, wrench in body-weight units) gives the
//! CoM as a quadratic and `l` as a cubic in time,
//!
//! ```text
//! c(s) = c + c_dot s + a s²/2,        a = |g| f + g
//! l(s) = l + |g| (tau s - (c s + c_dot s²/2 + a s³/6) x f)
//! ```
//!
//! which is exactly what the OCP's RK4 computes (RK4 is exact here: the state's equations are a
//! nilpotent linear system under a constant control), so the samples are those of the OCP's own
//! integration, nodes included up to the SQP's continuity tolerance. Force control has the same
//! wrench in its first six entries.
use serde::{Deserialize, Serialize};

use super::WholeBodyError;
use crate::centroidal::{G0, NX, cross};
use crate::contact::{ContactPhase, ContactSequence};
use crate::locomotion::{LocomotionSolution, ResolvedProblem};

/// One shooting interval of the plan: start time, length, start state `(c, c_dot, l)` and the
/// constant wrench `(f, tau)` (body-weight units, torque about the world origin).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanInterval {
    /// Start time (s).
    pub start: f64,
    /// Length (s).
    pub duration: f64,
    /// State at the start: CoM (m), CoM velocity (m/s), angular momentum about the CoM per unit mass
    /// (m²/s).
    pub state: [f64; NX],
    /// The wrench held over the interval.
    pub wrench: [f64; 6],
}

/// The plan at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanSample {
    /// CoM (m).
    pub com: [f64; 3],
    /// CoM velocity (m/s).
    pub com_velocity: [f64; 3],
    /// CoM acceleration (m/s²).
    pub com_acceleration: [f64; 3],
    /// Angular momentum about the CoM per unit mass, `L / m` (m²/s).
    pub angular_momentum: [f64; 3],
    /// Its rate (m²/s²).
    pub angular_momentum_rate: [f64; 3],
}

/// A centroidal trajectory with its contact phases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CentroidalPlan {
    /// Robot mass the plan was made for (kg): converts the per-unit-mass momentum.
    pub mass: f64,
    /// The intervals, in time order and contiguous.
    pub intervals: Vec<PlanInterval>,
    /// The contact phases (their `duration` fields are the plan's phase durations).
    pub contacts: ContactSequence,
    /// Start time of each phase, then the end of the motion (`phases + 1` entries).
    pub phase_times: Vec<f64>,
}

impl CentroidalPlan {
    /// The plan of a locomotion solution: its node states and controls, and the phases with the
    /// solution's durations (which differ from the nominal ones when they were optimized).
    ///
    /// # Errors
    /// [`WholeBodyError::InvalidPlan`] when the solution does not match the problem (phase or
    /// interval counts, state sizes) or holds non-finite values.
    pub fn from_solution(
        problem: &ResolvedProblem,
        solution: &LocomotionSolution,
    ) -> Result<Self, WholeBodyError> {
        let bad = |field: String, reason: &str| WholeBodyError::InvalidPlan {
            field,
            reason: reason.to_string(),
        };
        let traj = &solution.sqp.trajectory;
        if traj.phases.len() != problem.phases.len() {
            return Err(bad(
                "trajectory.phases".into(),
                "the solution's phase count differs from the problem's",
            ));
        }
        let mut intervals = Vec::new();
        let mut phases = Vec::with_capacity(problem.phases.len());
        let mut times = vec![0.0];
        let mut t = 0.0;
        for (k, (ph, rp)) in traj.phases.iter().zip(&problem.phases).enumerate() {
            let n = ph.controls.len();
            if n == 0 || ph.states.len() != n + 1 {
                return Err(bad(
                    format!("trajectory.phases[{k}]"),
                    "needs N controls and N + 1 states",
                ));
            }
            if !(ph.duration.is_finite() && ph.duration > 0.0) {
                return Err(bad(
                    format!("trajectory.phases[{k}].duration"),
                    "must be finite and > 0",
                ));
            }
            let dt = ph.duration / n as f64;
            for i in 0..n {
                let (x, u) = (&ph.states[i], &ph.controls[i]);
                if x.len() < NX || u.len() < 6 {
                    return Err(bad(
                        format!("trajectory.phases[{k}] node {i}"),
                        "a state has 9 entries and a control at least 6",
                    ));
                }
                if x[..NX].iter().chain(&u[..6]).any(|v| !v.is_finite()) {
                    return Err(bad(
                        format!("trajectory.phases[{k}] node {i}"),
                        "non-finite state or control",
                    ));
                }
                let mut state = [0.0; NX];
                state.copy_from_slice(&x[..NX]);
                let mut wrench = [0.0; 6];
                wrench.copy_from_slice(&u[..6]);
                intervals.push(PlanInterval {
                    start: t + i as f64 * dt,
                    duration: dt,
                    state,
                    wrench,
                });
            }
            t += ph.duration;
            times.push(t);
            phases.push(ContactPhase {
                contacts: rp.contacts.clone(),
                duration: ph.duration,
                duration_bounds: None,
            });
        }
        Ok(Self {
            mass: problem.robot.mass,
            intervals,
            contacts: ContactSequence { phases },
            phase_times: times,
        })
    }

    /// Duration of the motion (s).
    pub fn duration(&self) -> f64 {
        self.phase_times.last().copied().unwrap_or(0.0)
    }

    /// The phase active at `t` (the later one at a boundary; clamped to the motion).
    pub fn phase_at(&self, t: f64) -> usize {
        let n = self.contacts.phases.len();
        let k = self.phase_times[1..n].partition_point(|&s| s <= t);
        k.min(n - 1)
    }

    /// The plan at `t` (clamped to `[0, duration]`): the interval's closed-form solution (module docs).
    pub fn sample(&self, t: f64) -> PlanSample {
        let i = self
            .intervals
            .partition_point(|iv| iv.start <= t)
            .saturating_sub(1);
        let iv = &self.intervals[i];
        let s = (t - iv.start).clamp(0.0, iv.duration);
        let x = &iv.state;
        let (c, cd, l) = ([x[0], x[1], x[2]], [x[3], x[4], x[5]], [x[6], x[7], x[8]]);
        let f = [iv.wrench[0], iv.wrench[1], iv.wrench[2]];
        let tau = [iv.wrench[3], iv.wrench[4], iv.wrench[5]];
        let a = [G0 * f[0], G0 * f[1], G0 * f[2] - G0];
        let mut out = PlanSample::default();
        let mut moment = [0.0; 3];
        for j in 0..3 {
            out.com[j] = c[j] + cd[j] * s + 0.5 * a[j] * s * s;
            out.com_velocity[j] = cd[j] + a[j] * s;
            out.com_acceleration[j] = a[j];
            // ∫_0^s c(r) dr.
            moment[j] = c[j] * s + 0.5 * cd[j] * s * s + a[j] * s * s * s / 6.0;
        }
        let mf = cross(moment, f);
        let cf = cross(out.com, f);
        for j in 0..3 {
            out.angular_momentum[j] = l[j] + G0 * (tau[j] * s - mf[j]);
            out.angular_momentum_rate[j] = G0 * (tau[j] - cf[j]);
        }
        out
    }
}
