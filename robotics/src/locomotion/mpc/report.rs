//! What the closed loop reports: each step's output and solve, the balance verdict with its
//! criteria, the sampled trajectory; and the loop itself ([`Mpc::run`]).
use std::io::Write;

use serde::{Deserialize, Serialize};

use super::*;

/// One control step's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepOutput {
    /// The control applied (wrench, body-weight units, torque about the world origin).
    pub control: [f64; NU],
    /// Wall-clock time of the step: shift, initial state, RTI (linearize + QP + step), control read-out (s).
    pub time: f64,
    /// Whether the QP of the RTI step was solved (otherwise the shifted previous control is applied).
    pub qp_solved: bool,
    /// Interior-point iterations of the QP.
    pub qp_iterations: u32,
}

/// The outcome of a full solve (plan or first window).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveInfo {
    /// Status.
    pub status: SqpStatus,
    /// SQP iterations.
    pub iterations: usize,
    /// Wall-clock time (s).
    pub time: f64,
}

/// One criterion of the balance verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Criterion {
    /// What is measured.
    pub name: String,
    /// Measured value.
    pub value: f64,
    /// Limit (the criterion holds when `value <= limit`).
    pub limit: f64,
    /// Whether it holds.
    pub ok: bool,
}

/// Whether balance was kept, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BalanceVerdict {
    /// All criteria hold.
    pub kept: bool,
    /// The criteria: QP failures (count, limit 0), steps whose applied wrench is outside the exact CWC
    /// (count, limit 0), the largest kinematic-box violation of the CoM (m), the final CoM error (m), speed
    /// (m/s) and angular momentum per unit mass (m²/s), whether the plant state stayed finite, and
    /// whether the robot fell (CoM beyond [`BalanceTolerances::fall_distance`] from the plan).
    pub criteria: Vec<Criterion>,
}

/// One closed-loop sample (at the start of a control step).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcSample {
    /// Time (s).
    pub t: f64,
    /// Measured state `(c, c_dot, l)`.
    pub x: [f64; NX],
    /// Applied wrench.
    pub u: [f64; NU],
    /// External push force during the step (N; at the step's start).
    pub push: [f64; 3],
    /// Plan CoM at `t`.
    pub plan_com: [f64; 3],
    /// Step time (s).
    pub step_time: f64,
    /// QP iterations.
    pub qp_iterations: u32,
    /// QP solved.
    pub qp_solved: bool,
    /// Exact-CWC depth of the applied wrench (`<= 1e-9` inside).
    pub cwc_depth: f64,
}

/// The report of a closed-loop run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcReport {
    /// Scenario name.
    pub scenario: String,
    /// Robot mass (kg).
    pub mass: f64,
    /// Window length (s).
    pub horizon: f64,
    /// Control period (s).
    pub control_period: f64,
    /// Shooting intervals of the window.
    pub window_intervals: usize,
    /// The push.
    pub push: Option<Push>,
    /// The plan solve.
    pub plan: SolveInfo,
    /// The first window's full solve (not part of the step times).
    pub initial_window: SolveInfo,
    /// Time of every control step (s).
    pub step_times: Vec<f64>,
    /// Median step time (s).
    pub median_step_time: f64,
    /// Worst step time (s).
    pub worst_step_time: f64,
    /// Largest CoM distance from the plan over the scenario's duration (m).
    pub max_plan_deviation: f64,
    /// Final state.
    pub final_state: [f64; NX],
    /// The balance verdict.
    pub balance: BalanceVerdict,
    /// When the robot fell (the loop stopped early), the time (s).
    pub fell_at: Option<f64>,
    /// The closed-loop trajectory.
    pub trajectory: Vec<MpcSample>,
}

impl MpcReport {
    /// Writes the closed-loop trajectory as CSV (one row per control step).
    ///
    /// # Errors
    /// I/O errors of `w`.
    pub fn write_csv(&self, w: &mut dyn Write) -> std::io::Result<()> {
        writeln!(
            w,
            "t,cx,cy,cz,vx,vy,vz,lx,ly,lz,fx,fy,fz,tx,ty,tz,push_x,push_y,push_z,plan_cx,plan_cy,plan_cz,step_ms,qp_iterations,qp_solved,cwc_depth"
        )?;
        for s in &self.trajectory {
            write!(w, "{:.6}", s.t)?;
            for v in s.x.iter().chain(&s.u).chain(&s.push).chain(&s.plan_com) {
                write!(w, ",{v:.9e}")?;
            }
            writeln!(
                w,
                ",{:.6},{},{},{:.3e}",
                s.step_time * 1e3,
                s.qp_iterations,
                u8::from(s.qp_solved),
                s.cwc_depth
            )?;
        }
        Ok(())
    }
}

impl Mpc {
    /// Runs the closed loop from the plan's initial state (after [`Self::reset`]) with the plant and the
    /// push of the settings, and judges balance.
    ///
    /// # Errors
    /// [`LocomotionError::Cwc`] if the exact-CWC membership program fails, or the errors of
    /// [`Self::reset`].
    pub fn run(&mut self) -> Result<MpcReport, LocomotionError> {
        self.reset()?;
        let s = self.settings.clone();
        let duration = self.problem.duration();
        let steps = s
            .steps
            .unwrap_or(((duration + s.settle) / self.dt).round() as usize);
        let mass = self.problem.robot.mass;
        let mut exact = Vec::with_capacity(self.problem.phases.len());
        for (k, ph) in self.problem.phases.iter().enumerate() {
            let cones: Vec<_> = ph
                .contacts
                .iter()
                .flat_map(|c| c.friction_cones())
                .collect();
            let e = WrenchRays::from_cones(&cones, 4)
                .and_then(|r| ExactCwc::new(&r))
                .map_err(|source| LocomotionError::Cwc { phase: k, source })?;
            exact.push(e);
        }
        let mut x = self.problem.initial_state;
        let mut traj = Vec::with_capacity(steps);
        let (mut qp_failures, mut outside, mut box_viol, mut dev) =
            (0usize, 0usize, 0.0f64, 0.0f64);
        let mut finite = true;
        let mut fell = None;
        for _ in 0..steps {
            let t = self.time();
            let out = self.step(&x)?;
            let ph = self.tl.phase_at(t + 0.5 * self.dt);
            let depth = exact[ph]
                .depth(&out.control)
                .map_err(|source| LocomotionError::Cwc { phase: ph, source })?;
            if depth > DEPTH_TOLERANCE {
                outside += 1;
            }
            if !out.qp_solved {
                qp_failures += 1;
            }
            box_viol = box_viol.max(self.tl.box_violation(t, &x));
            let plan = self.tl.reference_f64(t);
            if t <= duration {
                let d = (0..3).map(|i| (x[i] - plan[i]).powi(2)).sum::<f64>().sqrt();
                dev = dev.max(d);
            }
            let push = match &s.push {
                Some(p) if p.active(t) => p.force,
                _ => [0.0; 3],
            };
            traj.push(MpcSample {
                t,
                x,
                u: out.control,
                push,
                plan_com: [plan[0], plan[1], plan[2]],
                step_time: out.time,
                qp_iterations: out.qp_iterations,
                qp_solved: out.qp_solved,
                cwc_depth: depth,
            });
            x = plant_step(
                &x,
                &out.control,
                t,
                self.dt,
                s.push.as_ref(),
                mass,
                s.plant_substeps,
            );
            if x.iter().any(|v| !v.is_finite()) {
                finite = false;
                break;
            }
            let plan = self.tl.reference_f64(self.time());
            let d = (0..3).map(|i| (x[i] - plan[i]).powi(2)).sum::<f64>().sqrt();
            if d > s.balance.fall_distance {
                fell = Some(self.time());
                break;
            }
        }
        let cf = self.problem.final_com;
        let norm3 = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        let (ec, ev, el) = if finite {
            (
                norm3([x[0] - cf[0], x[1] - cf[1], x[2] - cf[2]]),
                norm3([x[3], x[4], x[5]]),
                norm3([x[6], x[7], x[8]]),
            )
        } else {
            (f64::INFINITY, f64::INFINITY, f64::INFINITY)
        };
        let b = &s.balance;
        let crit = |name: &str, value: f64, limit: f64| Criterion {
            name: name.into(),
            value,
            limit,
            ok: value <= limit,
        };
        let mut criteria = vec![
            crit("QP failures (count)", qp_failures as f64, 0.0),
            crit(
                "applied wrenches outside the exact CWC (count)",
                outside as f64,
                0.0,
            ),
            crit(
                "kinematic-box violation of the CoM (m)",
                box_viol,
                b.kinematic_box,
            ),
            crit("final CoM distance to the final CoM (m)", ec, b.final_com),
            crit("final CoM speed (m/s)", ev, b.final_velocity),
            crit("final |l| = |L|/m (m^2/s)", el, b.final_momentum),
            crit(
                "plant state non-finite (0/1)",
                f64::from(u8::from(!finite)),
                0.0,
            ),
            crit(
                "fell: CoM beyond fall_distance from the plan (0/1)",
                f64::from(u8::from(fell.is_some())),
                0.0,
            ),
        ];
        if !self.check_boxes {
            criteria.remove(2);
        }
        let kept = criteria.iter().all(|c| c.ok);
        let step_times: Vec<f64> = traj.iter().map(|s| s.step_time).collect();
        let mut sorted = step_times.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
        let worst = sorted.last().copied().unwrap_or(0.0);
        Ok(MpcReport {
            scenario: self.problem.scenario.clone(),
            mass,
            horizon: self.n as f64 * self.dt,
            control_period: self.dt,
            window_intervals: self.n,
            push: s.push,
            plan: self.plan_info.clone(),
            initial_window: self.initial.clone(),
            step_times,
            median_step_time: median,
            worst_step_time: worst,
            max_plan_deviation: dev,
            final_state: x,
            balance: BalanceVerdict { kept, criteria },
            fell_at: fell,
            trajectory: traj,
        })
    }
}
