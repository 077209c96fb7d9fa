//! Receding-horizon control of the centroidal model with real-time iterations (RTI): `stride mpc`.
//!
//! 1. **Plan.** The full OCP of thesis eq. 4.20 is solved once ([`super::solve`]); its state trajectory
//!    `x*(t)` is the reference.
//! 2. **Window OCP.** One phase of `N = round(horizon / dt)` shooting intervals of the scenario's
//!    `dt = 1 / intervals_per_second` (the control period), wrench control (eq. 4.5), RK4 with
//!    [`MpcSettings::window_substeps`] steps per interval (1 by default: the plant mismatch it adds is far
//!    below what the feedback corrects, and it measured 10-20 % off the step time). The state carries a **clock** `τ` (`τ' = 1`, fixed at the window start by the
//!    initial state), so every node knows its absolute time without any change of the problem:
//!    - running least squares `w_a ||c_ddot||² + w_L ||l_dot||² + w_c ||c - c*(τ)||² + w_v ||c_dot - c_dot*(τ)||²
//!      + w_l ||l - l*(τ)||²`, the reference interpolated linearly in `τ` (differentiably);
//!    - terminal least squares `f_T (w_c, w_v, w_l)` on the same tracking residual at the window end;
//!    - at every node the inner CWC SOC(6) of the contact phase active on that node's control interval,
//!      looked up from `τ` (piecewise constant in `τ`, so its `τ`-derivative is zero; the Jacobian block is
//!      dense in `u` whatever the phase, so the sparsity pattern never depends on the data);
//!    - optionally ([`MpcSettings::kinematic_box`], off by default) the kinematic box: the CoM in the
//!      intersection of the stance feet's boxes (world-aligned feet), 6 rows at every node.
//!
//!    Past the end of the scenario the last contact set and the final rest state are held.
//!    **No occupancy term** in the window (the plan may carry it; tracking the plan inherits its shape).
//! 3. **Loop.** At `t_k = k dt`: [`ocp::Sqp::shift`], the measured state (and `τ = t_k`) as initial
//!    state, one [`ocp::Sqp::rti_step`], apply the first control. The plant is the centroidal model
//!    (eq. 4.5) integrated by RK4 ([`MpcSettings::plant_substeps`] per period) plus an external push at the
//!    CoM (force / mass added to `c_ddot`, no moment about the CoM).
//!
//! Why a clock state rather than one phase per interval with a shared data slot: with one-interval
//! phases [`ocp::Sqp::shift`] shifts inside each phase (i.e. not at all) and node states are duplicated at
//! every junction; with the clock the one-phase window keeps `shift` and the transcription's layout, and
//! the node data follow the window by construction. The only shared values are the window's start and
//! end times (atomics, set before each step): the last node's control is the last interval's, so its cone
//! (already imposed at the node before) becomes a constant point inside the cone, and the first node's
//! CoM is measured, so its box rows become constants (a measured CoM outside the box must not make every
//! QP infeasible; the verdict reports it).
//!
//! The window is not exactly optimal at the plan (effort and tracking are traded), so without a push
//! the closed loop follows the plan to about a millimetre, not exactly (see the tests).
//!
//! Balance is judged by [`BalanceVerdict`]: every QP solved, every applied wrench in the **exact** CWC of
//! the active contacts, the CoM inside the stance feet's kinematic boxes at every control step, the final
//! state at rest at the scenario's final CoM within tolerances, no fall (CoM farther than
//! [`BalanceTolerances::fall_distance`] from the plan, which also ends the run).
// Index loops over parallel small arrays read closer to the equations than zipped iterators.
#![allow(clippy::needless_range_loop)]
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use ocp::{Cone, Dynamics, Function, Guess, HessianMode, Phase, PhaseGuess, Problem, Scalar};
use ocp::{Sqp, SqpSettings, SqpStatus};
use serde::{Deserialize, Serialize};

use super::{LocomotionError, LocomotionSettings, LocomotionSolution, Mixtures, ResolvedProblem};
use super::{Scenario, rest_control, solve};
use crate::centroidal::{CentroidalDynamics, ControlKind, NX, wrench_rates};
use crate::cwc::{ExactCwc, WrenchRays, membership::DEPTH_TOLERANCE};

mod plant;
mod report;
mod window;

pub use plant::{Push, plant_step};
pub use report::{BalanceVerdict, Criterion, MpcReport, MpcSample, SolveInfo, StepOutput};
use window::{
    Timeline, WindowBox, WindowCone, WindowDynamics, WindowResidual, WindowTerminal, window_guess,
};

/// State size of the window OCP: the centroidal state and the clock `τ`.
const NXC: usize = NX + 1;
/// Wrench control size.
const NU: usize = 6;

/// Tolerances of the balance verdict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BalanceTolerances {
    /// Largest distance of the final CoM from the scenario's final CoM (m).
    pub final_com: f64,
    /// Largest final CoM speed (m/s).
    pub final_velocity: f64,
    /// Largest final angular momentum per unit mass `|l|` (m²/s).
    pub final_momentum: f64,
    /// Largest kinematic-box violation of the CoM at any control step (m). The plan touches its boxes
    /// (active constraints) and the window does not enforce them by default, so the closed loop may pass
    /// them by part of its tracking error: measured 0.04 mm on `walk`, 0.64 mm on `long-steps` and
    /// 0.13 mm on `stairs-10cm` (24 s, step-to) with the default weights; 1 mm by default.
    pub kinematic_box: f64,
    /// The robot has fallen when its CoM is farther than this from the plan (m): the loop stops there.
    pub fall_distance: f64,
}

impl Default for BalanceTolerances {
    fn default() -> Self {
        Self {
            final_com: 0.01,
            final_velocity: 0.01,
            final_momentum: 0.01,
            kinematic_box: 1e-3,
            fall_distance: 1.0,
        }
    }
}

/// Settings of the receding-horizon loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcSettings {
    /// Window length (s); rounded to whole control periods.
    pub horizon: f64,
    /// Control steps to run (`None`: the scenario's duration plus [`Self::settle`]).
    pub steps: Option<usize>,
    /// Time run past the end of the scenario when `steps` is `None` (s).
    pub settle: f64,
    /// The external push (`None`: no disturbance).
    pub push: Option<Push>,
    /// Tracking weight on the CoM position, `w_c`.
    pub w_position: f64,
    /// Tracking weight on the CoM velocity, `w_v`.
    pub w_velocity: f64,
    /// Tracking weight on the angular momentum per unit mass, `w_l`.
    pub w_momentum: f64,
    /// Factor of the terminal tracking weights over the running ones.
    pub terminal_factor: f64,
    /// Kinematic boxes of the stance feet as hard constraints in the window (off by default: the plan
    /// has them and the balance verdict checks them on the closed loop; in the window they add 6 rows per
    /// node, measured ~1.5-2x the step time on `walk`).
    pub kinematic_box: bool,
    /// RK4 steps per shooting interval of the window (`None`: the scenario's).
    pub window_substeps: Option<usize>,
    /// RK4 steps of the plant per control period.
    pub plant_substeps: usize,
    /// Settings of the plan (the full OCP; must use wrench control). Its effort weights are also the
    /// window's.
    pub plan: LocomotionSettings,
    /// Settings of the window SQP. Its QP tolerances are those of the RTI steps; the first window's full
    /// solve uses the same settings with the default (tight) QP tolerances.
    pub sqp: SqpSettings,
    /// Balance tolerances.
    pub balance: BalanceTolerances,
}

impl Default for MpcSettings {
    fn default() -> Self {
        let mut sqp = SqpSettings {
            hessian: HessianMode::GaussNewton,
            max_iter: 50,
            ..SqpSettings::default()
        };
        // An RTI step's QP needs no more digits than the model mismatch it corrects, and the interior-point
        // iterate is strictly inside the cones whatever the tolerance; the data are O(1) (body-weight
        // units), so equilibration and iterative refinement cost more than they give. Measured on `walk`
        // (see the README): 1e-5 takes ~6.5 interior-point iterations per step against ~11 at 1e-7, with
        // the same closed loop to 0.1 mm.
        sqp.qp.tol_gap_abs = 1e-5;
        sqp.qp.tol_gap_rel = 1e-5;
        sqp.qp.tol_feas = 1e-5;
        sqp.qp.adaptive_tolerance = false;
        sqp.qp.iterative_refinement = false;
        sqp.qp.equilibrate = false;
        Self {
            horizon: 2.5,
            steps: None,
            settle: 1.0,
            push: Some(Push::lateral(100.0, 2.0, 0.1)),
            w_position: 1e4,
            w_velocity: 1e3,
            w_momentum: 1e3,
            terminal_factor: 10.0,
            kinematic_box: false,
            window_substeps: Some(1),
            plant_substeps: 20,
            plan: LocomotionSettings {
                occupancy: false,
                ..LocomotionSettings::default()
            },
            sqp,
            balance: BalanceTolerances::default(),
        }
    }
}

/// The receding-horizon controller: the plan, the window OCP and its SQP, and the step counter.
pub struct Mpc {
    settings: MpcSettings,
    problem: ResolvedProblem,
    plan: LocomotionSolution,
    plan_info: SolveInfo,
    initial: SolveInfo,
    tl: Arc<Timeline>,
    /// The RTI solver (QP tolerances of [`MpcSettings::sqp`]).
    sqp: Sqp,
    /// Whether the verdict checks the kinematic boxes (the plan has them, on world-aligned feet).
    check_boxes: bool,
    /// A solver with the default (tight) QP tolerances for the first window's full solve.
    init: Sqp,
    first_guess: Guess,
    n: usize,
    dt: f64,
    x0: [f64; NXC],
    k: usize,
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("scenario", &self.problem.scenario)
            .field("window_intervals", &self.n)
            .field("dt", &self.dt)
            .field("k", &self.k)
            .finish_non_exhaustive()
    }
}

fn invalid(field: &str, value: impl ToString, reason: &str) -> LocomotionError {
    LocomotionError::InvalidSetting {
        field: field.into(),
        value: value.to_string(),
        reason: reason.into(),
    }
}

impl Mpc {
    /// Solves the plan, builds the window OCP and solves the first window to convergence.
    ///
    /// # Errors
    /// [`LocomotionError::InvalidSetting`] for bad settings (non-positive horizon, force control, a kinematic
    /// box with a yawed foot), [`LocomotionError::PlanNotConverged`], or errors of
    /// [`ResolvedProblem::new`] and of the OCP layer.
    pub fn new(
        scenario: &Scenario,
        settings: &MpcSettings,
        mixtures: Option<&Mixtures>,
    ) -> Result<Self, LocomotionError> {
        if settings.plan.control != ControlKind::Wrench {
            return Err(invalid(
                "plan.control",
                "forces",
                "the MPC uses wrench control (the number of force controls changes with the contact set)",
            ));
        }
        if settings.plan.optimize_durations {
            return Err(invalid(
                "plan.optimize_durations",
                true,
                "the MPC follows the scenario's fixed timeline",
            ));
        }
        for (f, v) in [
            ("w_position", settings.w_position),
            ("w_velocity", settings.w_velocity),
            ("w_momentum", settings.w_momentum),
            ("terminal_factor", settings.terminal_factor),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(f, v, "must be finite and >= 0"));
            }
        }
        if !(settings.settle.is_finite() && settings.settle >= 0.0) {
            return Err(invalid(
                "settle",
                settings.settle,
                "must be finite and >= 0",
            ));
        }
        if settings.window_substeps == Some(0) {
            return Err(invalid("window_substeps", 0, "at least one RK4 step"));
        }
        if settings.plant_substeps == 0 {
            return Err(invalid("plant_substeps", 0, "at least one RK4 step"));
        }
        if let Some(p) = &settings.push {
            if p.force.iter().any(|v| !v.is_finite()) {
                return Err(invalid(
                    "push.force",
                    format!("{:?}", p.force),
                    "must be finite",
                ));
            }
            if !(p.start.is_finite() && p.duration.is_finite() && p.duration >= 0.0) {
                return Err(invalid(
                    "push",
                    format!("start {} duration {}", p.start, p.duration),
                    "start finite, duration finite and >= 0",
                ));
            }
        }
        let problem = ResolvedProblem::new(scenario, &settings.plan, mixtures)?;
        let dt = 1.0 / scenario.intervals_per_second;
        if !(settings.horizon.is_finite() && settings.horizon >= dt) {
            return Err(invalid(
                "horizon",
                settings.horizon,
                "must be finite and at least one control period (1 / intervals_per_second)",
            ));
        }
        // Window intervals and control steps are sizes read from the input: bounded before any
        // allocation, by the plan's interval limit.
        let max = settings.plan.limits.max_intervals;
        let n_f = (settings.horizon / dt).round();
        if n_f > max as f64 {
            return Err(invalid(
                "horizon",
                settings.horizon,
                &format!(
                    "gives {n_f:e} window intervals, more than the limit {max} (`max_intervals`)"
                ),
            ));
        }
        let n = n_f as usize;
        let steps_f = match settings.steps {
            Some(k) => k as f64,
            None => {
                ((problem.duration() + settings.settle) * scenario.intervals_per_second).round()
            }
        };
        if steps_f > max as f64 {
            return Err(invalid(
                if settings.steps.is_some() {
                    "steps"
                } else {
                    "settle"
                },
                steps_f,
                &format!("gives more than {max} control steps (the `max_intervals` limit)"),
            ));
        }
        // The timeline: contact phases, their cones and boxes.
        let mut starts = Vec::new();
        let mut cones = Vec::new();
        let mut boxes = Vec::new();
        let (mut boxes_aligned, mut has_boxes) = (true, false);
        let mut t = 0.0;
        for ph in &problem.phases {
            starts.push(t);
            t += ph.duration;
            let cone = ph
                .cwc
                .as_ref()
                .ok_or_else(|| invalid("plan.control", "forces", "no CWC in the resolved phase"))?;
            cones.push(cone.rows());
            let (mut lo, mut hi) = ([-1e3; 3], [1e3; 3]);
            for b in &ph.boxes {
                let r = b.frame.rotation();
                let aligned = (0..3)
                    .all(|i| (0..3).all(|j| (r[i][j] - f64::from(u8::from(i == j))).abs() < 1e-9));
                if !aligned {
                    boxes_aligned = false;
                }
                let tr = b.frame.translation();
                for i in 0..3 {
                    lo[i] = f64::max(lo[i], tr[i] + b.bounds.lower[i]);
                    hi[i] = f64::min(hi[i], tr[i] + b.bounds.upper[i]);
                }
                has_boxes = true;
            }
            boxes.push((lo, hi));
        }
        if settings.kinematic_box && !(boxes_aligned && has_boxes) {
            return Err(invalid(
                "kinematic_box",
                true,
                "the window's box needs the plan's kinematic boxes (plan.kinematic_box) on world-aligned feet (yaw 0)",
            ));
        }
        let check_boxes = boxes_aligned && has_boxes;
        // The plan.
        let t0 = Instant::now();
        let plan = solve(&problem, None)?;
        let plan_info = SolveInfo {
            status: plan.sqp.status.clone(),
            iterations: plan.sqp.iterations,
            time: t0.elapsed().as_secs_f64(),
        };
        if !plan.converged() {
            return Err(LocomotionError::PlanNotConverged {
                status: format!("{:?}", plan.sqp.status),
                message: plan.sqp.message.clone(),
            });
        }
        let (mut plan_t, mut plan_x, mut plan_ut, mut plan_u) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut tp = 0.0;
        for (k, ph) in plan.sqp.trajectory.phases.iter().enumerate() {
            let m = ph.controls.len();
            let h = ph.duration / m as f64;
            for (i, x) in ph.states.iter().enumerate() {
                // Junction nodes are duplicated (state continuity): keep one.
                if k > 0 && i == 0 {
                    continue;
                }
                let mut s = [0.0; NX];
                s.copy_from_slice(&x[..NX]);
                plan_t.push(tp + i as f64 * h);
                plan_x.push(s);
            }
            for (i, u) in ph.controls.iter().enumerate() {
                let mut s = [0.0; NU];
                s.copy_from_slice(&u[..NU]);
                plan_ut.push(tp + i as f64 * h);
                plan_u.push(s);
            }
            tp += ph.duration;
        }
        let rest = rest_control(&CentroidalDynamics::Wrench, &problem.final_com);
        let mut rest_u = [0.0; NU];
        rest_u.copy_from_slice(&rest);
        let tl = Arc::new(Timeline {
            dt,
            starts,
            cones,
            boxes,
            plan_t,
            plan_x,
            plan_ut,
            plan_u,
            rest_u,
            window_start: AtomicU64::new(0f64.to_bits()),
            window_end: AtomicU64::new((n as f64 * dt).to_bits()),
        });
        let w = &settings.plan;
        let (wc, wv, wl) = (
            settings.w_position,
            settings.w_velocity,
            settings.w_momentum,
        );
        let running = [
            w.w_acceleration,
            w.w_acceleration,
            w.w_acceleration,
            w.w_angular,
            w.w_angular,
            w.w_angular,
            wc,
            wc,
            wc,
            wv,
            wv,
            wv,
            wl,
            wl,
            wl,
        ];
        let f = settings.terminal_factor;
        let terminal = [
            f * wc,
            f * wc,
            f * wc,
            f * wv,
            f * wv,
            f * wv,
            f * wl,
            f * wl,
            f * wl,
        ];
        let mut phase = Phase::new("mpc window", WindowDynamics, n)
            .substeps(settings.window_substeps.unwrap_or(scenario.substeps))
            .duration(n as f64 * dt)
            .running_least_squares("effort and tracking", WindowResidual(tl.clone()), &running)
            .path_constraint("cwc", WindowCone(tl.clone()), Cone::SecondOrder(6))
            .terminal_least_squares("terminal tracking", WindowTerminal(tl.clone()), &terminal);
        if settings.kinematic_box {
            phase = phase.path_constraint("box", WindowBox(tl.clone()), Cone::Nonnegative(6));
        }
        let mut x0 = [0.0; NXC];
        x0[..NX].copy_from_slice(&problem.initial_state);
        let window: Problem = Problem::builder()
            .initial_state(&x0)
            .phase(phase)
            .limits(settings.plan.limits)
            .build()?;
        let first_guess = window_guess(&tl, n, dt, 0.0);
        let sqp = Sqp::try_new(&window, settings.sqp.clone())?;
        let init = Sqp::try_new(
            &window,
            SqpSettings {
                qp: ocp::QpSettings::default(),
                ..settings.sqp.clone()
            },
        )?;
        let mut mpc = Self {
            settings: settings.clone(),
            problem,
            plan,
            plan_info,
            initial: SolveInfo {
                status: SqpStatus::Converged,
                iterations: 0,
                time: 0.0,
            },
            tl,
            sqp,
            check_boxes,
            init,
            first_guess,
            n,
            dt,
            x0,
            k: 0,
        };
        mpc.reset()?;
        Ok(mpc)
    }

    /// Back to `t = 0` at the plan's initial state: the first window is solved to convergence again.
    ///
    /// # Errors
    /// [`LocomotionError::Ocp`] if the OCP layer rejects the state or guess.
    pub fn reset(&mut self) -> Result<(), LocomotionError> {
        self.k = 0;
        self.x0 = [0.0; NXC];
        self.x0[..NX].copy_from_slice(&self.problem.initial_state);
        self.tl.set_window(0.0, self.n as f64 * self.dt);
        self.sqp.set_initial_state(&self.x0)?;
        self.init.set_initial_state(&self.x0)?;
        let t0 = Instant::now();
        let sol = self.init.solve(&self.first_guess)?;
        self.sqp.set_guess(&sol.trajectory)?;
        self.initial = SolveInfo {
            status: sol.status,
            iterations: sol.iterations,
            time: t0.elapsed().as_secs_f64(),
        };
        Ok(())
    }

    /// The settings.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// Changes the push of the next [`Self::run`] (the plan and the window are unchanged).
    pub fn set_push(&mut self, push: Option<Push>) {
        self.settings.push = push;
    }

    /// The control period (s): one shooting interval of the scenario.
    pub fn control_period(&self) -> f64 {
        self.dt
    }

    /// Shooting intervals of the window.
    pub fn window_intervals(&self) -> usize {
        self.n
    }

    /// The time of the next control step (s).
    pub fn time(&self) -> f64 {
        self.k as f64 * self.dt
    }

    /// The resolved problem of the plan.
    pub fn problem(&self) -> &ResolvedProblem {
        &self.problem
    }

    /// The plan (the full OCP's solution).
    pub fn plan(&self) -> &LocomotionSolution {
        &self.plan
    }

    /// The plan state at `t` (linear between nodes; the final rest state after the end).
    pub fn plan_state(&self, t: f64) -> [f64; NX] {
        self.tl.reference_f64(t)
    }

    /// The initial state of the scenario.
    pub fn initial_state(&self) -> [f64; NX] {
        self.problem.initial_state
    }

    /// The first window's full solve.
    pub fn initial_window(&self) -> &SolveInfo {
        &self.initial
    }

    /// One control step at [`Self::time`] from the measured state `x`: shift the window (after the first
    /// step), set the initial state, one real-time iteration, read the first control.
    ///
    /// The window's node functions allocate nothing; reading the control goes through
    /// [`ocp::Sqp::current`], which unpacks the whole window (allocations per step, not measured separately:
    /// the `ocp` API has no accessor for a single control).
    ///
    /// # Errors
    /// [`LocomotionError::InvalidSetting`] for a non-finite state.
    pub fn step(&mut self, x: &[f64; NX]) -> Result<StepOutput, LocomotionError> {
        if let Some(v) = x.iter().find(|v| !v.is_finite()) {
            return Err(invalid("measured state", v, "must be finite"));
        }
        let t = self.time();
        let t0 = Instant::now();
        if self.k > 0 {
            self.sqp.shift();
        }
        self.tl.set_window(t, t + self.n as f64 * self.dt);
        self.x0[..NX].copy_from_slice(x);
        self.x0[NX] = t;
        self.sqp.set_initial_state(&self.x0)?;
        let (status, info) = self.sqp.rti_step();
        let mut control = [0.0; NU];
        let first = self
            .sqp
            .control(0, 0)
            .ok_or_else(|| invalid("window intervals", 0.0, "the window has no control"))?;
        control.copy_from_slice(&first[..NU]);
        let time = t0.elapsed().as_secs_f64();
        self.k += 1;
        Ok(StepOutput {
            control,
            time,
            qp_solved: status.is_converged(),
            qp_iterations: info.qp_iterations,
        })
    }
}

/// Convenience: builds the controller and runs the closed loop once.
///
/// # Errors
/// As [`Mpc::new`] and [`Mpc::run`].
pub fn run_mpc(
    scenario: &Scenario,
    settings: &MpcSettings,
    mixtures: Option<&Mixtures>,
) -> Result<MpcReport, LocomotionError> {
    Mpc::new(scenario, settings, mixtures)?.run()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plant_without_push_matches_the_model() {
        // A rest wrench keeps the plant at rest exactly (c_ddot = 0, l_dot = 0 up to rounding).
        let mut x = [0.0; NX];
        x[2] = 0.84;
        let u = rest_control(&CentroidalDynamics::Wrench, &[0.0, 0.0, 0.84]);
        let mut uu = [0.0; NU];
        uu.copy_from_slice(&u);
        let y = plant_step(&x, &uu, 0.0, 0.1, None, 93.0, 10);
        assert!(y.iter().zip(&x).all(|(a, b)| (a - b).abs() < 1e-14));
    }

    #[test]
    fn push_gives_its_impulse() {
        // At rest under a rest wrench, a push F for T (inside one period, cut exactly) changes the CoM
        // velocity by F T / m exactly (constant acceleration: RK4 is exact on polynomials of degree <= 4).
        let mut x = [0.0; NX];
        x[2] = 0.84;
        let u = rest_control(&CentroidalDynamics::Wrench, &[0.0, 0.0, 0.84]);
        let mut uu = [0.0; NU];
        uu.copy_from_slice(&u);
        let p = Push::lateral(100.0, 2.03, 0.05);
        let y = plant_step(&x, &uu, 2.0, 0.1, Some(&p), 93.0, 3);
        assert!((y[4] - 100.0 * 0.05 / 93.0).abs() < 1e-12, "{}", y[4]);
        // Position: 1/2 a T^2 during the push, then a T (0.1 - 0.08) after it.
        let a = 100.0 / 93.0;
        let py = 0.5 * a * 0.05 * 0.05 + a * 0.05 * 0.02;
        assert!((y[1] - py).abs() < 1e-12, "{} vs {py}", y[1]);
    }
}
