//! Sequential quadratic programming on the transcription, with conic QP subproblems (the structured
//! interior point of [`crate::qp`], Clarabel as fallback and infeasibility certificate).
//!
//! Each iteration evaluates the transcription and its derivatives, makes the Hessian PSD
//! ([`Regularization`]), solves one conic QP ([`crate::qp`]) and takes a step chosen by a backtracking
//! line search on the l1 merit function `φ(z) = f(z) + ν Σ viol(g(z))`, whose penalty `ν` is raised
//! from the QP multipliers so that the QP step is a descent direction, and lowered again near
//! feasibility (`penalty`) (the choice over a filter: it
//! has one parameter and a proof of descent for every cone type; its known weakness, the Maratos
//! effect, is mitigated by accepting a step that is a descent for the objective with a non-increasing
//! violation).
//!
//! A QP that Clarabel reports infeasible is replaced by the elastic QP (every row relaxed with
//! penalized slacks); when that still cannot reduce the violation the status is
//! [`SqpStatus::LocallyInfeasible`] and the message names the most violated constraint group. A QP
//! reported unbounded is retried with a growing Levenberg shift. Termination is on the scaled KKT
//! residuals ([`KktResiduals`]), `max_iter` and `time_limit`.
mod convexify;
mod globalization;
mod inertia;
mod log;
mod penalty;
mod regularization;
mod settings;
mod solution;

use std::io::Write;
use std::time::Instant;

use clarabel::solver::SolverStatus;

pub use regularization::{Regularization, RegularizationScratch};
pub use settings::SqpSettings;
pub use solution::{KktResiduals, SqpInfo, SqpSolution, SqpStatus, SqpTiming};

use crate::problem::Cone;
use crate::qp::ConicQp;
use crate::transcription::{EvalRequest, Transcription, Workspace};
use crate::{Guess, OcpError, Problem, Result};

/// The SQP solver: owns the transcription, its workspaces, the QP and the current primal-dual point.
/// Set up once per problem structure, then solve, warm-start, shift or iterate in real time.
pub struct Sqp {
    tr: Transcription,
    /// Settings (may be changed between solves).
    pub settings: SqpSettings,
    ws: Workspace,
    trial: Workspace,
    qp: ConicQp,
    elastic: Option<ConicQp>,
    z: Vec<f64>,
    lam: Vec<f64>,
    z_trial: Vec<f64>,
    dz: Vec<f64>,
    dz_soc: Vec<f64>,
    lam_qp: Vec<f64>,
    b_soc: Vec<f64>,
    reg_scratch: RegularizationScratch,
    row_cones: Vec<(usize, Cone)>,
    row_groups: Vec<usize>,
    penalty: f64,
    /// Structure of the convexification, when the problem admits it.
    convexify: Option<convexify::Convexify>,
    /// Whether the Hessian of the current QP is convexified (its `q` and multipliers then differ).
    convexified: bool,
    /// The inertia correction where the convexification does not apply.
    inertia: inertia::InertiaCorrection,
    /// QP solves of the current run that needed the safe-settings retry ([`QpSettings::retry_on_failure`]).
    qp_retries: usize,
    /// Steps of the current run taken from the phase-1 problem ([`ConicQp::load_phase_one`]).
    phase_one_steps: usize,
    /// The line search's watchdog against runs of short steps.
    watchdog: globalization::Watchdog,
    log: Option<Box<dyn Write + Send>>,
}

/// The proximal weight `δ` of the phase-1 problem: small beside the violation's unit weight, so the
/// step is the shortest of those that reduce the linearized violation most, not a compromise.
const PHASE_ONE_PROXIMAL: f64 = 1e-6;

impl std::fmt::Debug for Sqp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sqp")
            .field("n", &self.tr.n())
            .field("m", &self.tr.m())
            .field("settings", &self.settings)
            .finish_non_exhaustive()
    }
}

enum Step {
    Taken {
        alpha: f64,
        qp_iterations: u32,
        elastic: bool,
        reg: f64,
    },
    Stop(SqpStatus, String, u32, f64),
    /// The KKT residuals passed and the QP step confirms it: it would change the objective by no
    /// more than [`SqpSettings::tol_objective_change`] (no step is taken).
    Confirmed {
        qp_iterations: u32,
        change: f64,
    },
}

impl Sqp {
    /// Transcribes the problem and sets up every workspace and the QP structure.
    ///
    /// # Panics
    /// When the transcription exceeds the problem's [`crate::ProblemLimits`]; [`Self::try_new`]
    /// returns that as an error.
    pub fn new(problem: &Problem, settings: SqpSettings) -> Self {
        match Self::try_new(problem, settings) {
            Ok(s) => s,
            Err(e) => panic!("Sqp::new: {e}"),
        }
    }

    /// [`Self::new`], with the transcription's sizes checked against the problem's
    /// [`crate::ProblemLimits`] before its workspaces are allocated.
    ///
    /// # Errors
    /// [`OcpError::TooLarge`].
    pub fn try_new(problem: &Problem, settings: SqpSettings) -> Result<Self> {
        let tr = Transcription::try_new(problem)?;
        let (mut ws, mut trial) = (Workspace::new(&tr), Workspace::new(&tr));
        if !settings.parallel_evaluation {
            ws.set_parallel(&tr, false);
            trial.set_parallel(&tr, false);
        }
        let qp = ConicQp::new(&tr, &settings.qp);
        let (n, m) = (tr.n(), tr.m());
        let row_cones = tr.row_cones();
        let row_groups = tr.row_groups();
        let convexify = convexify::Convexify::new(&tr);
        Ok(Self {
            convexify,
            convexified: false,
            inertia: inertia::InertiaCorrection::new(&tr),
            z: tr
                .pack(&Guess::new(problem))
                .unwrap_or_else(|_| vec![0.0; n]),
            lam: vec![0.0; m],
            z_trial: vec![0.0; n],
            dz: vec![0.0; n],
            dz_soc: vec![0.0; n],
            lam_qp: vec![0.0; m],
            b_soc: vec![0.0; m],
            tr,
            penalty: settings.penalty_init,
            settings,
            ws,
            trial,
            qp,
            elastic: None,
            reg_scratch: RegularizationScratch::default(),
            row_cones,
            row_groups,
            qp_retries: 0,
            phase_one_steps: 0,
            watchdog: globalization::Watchdog::new(n, m),
            log: None,
        })
    }

    /// Sends the iteration table to `w` (off by default).
    pub fn set_log(&mut self, w: Option<Box<dyn Write + Send>>) {
        self.log = w;
    }

    /// The transcription being solved.
    pub fn transcription(&self) -> &Transcription {
        &self.tr
    }

    /// Changes the fixed initial state (receding horizon / real-time iterations).
    ///
    /// # Errors
    /// See [`Transcription::set_initial_state`].
    pub fn set_initial_state(&mut self, x0: &[f64]) -> Result<()> {
        self.tr.set_initial_state(x0)
    }

    /// Solves from a guess (multipliers start at zero).
    ///
    /// # Errors
    /// Only for a guess that does not match the problem; solver outcomes are statuses.
    pub fn solve(&mut self, guess: &Guess) -> Result<SqpSolution> {
        self.z = self.tr.pack(guess)?;
        // A solve depends on its starting point only, as with a fresh solver.
        self.forget_qp_warm_starts();
        self.lam.fill(0.0);
        self.penalty = self.settings.penalty_init;
        Ok(self.run())
    }

    /// Solves from a previous solution's primal and dual point (warm start).
    ///
    /// # Errors
    /// When the solution's vectors do not match this problem.
    pub fn solve_warm(&mut self, previous: &SqpSolution) -> Result<SqpSolution> {
        crate::error::check_vector("warm start z", &previous.z, self.tr.n())?;
        crate::error::check_vector("warm start multipliers", &previous.multipliers, self.tr.m())?;
        self.z.copy_from_slice(&previous.z);
        self.lam.copy_from_slice(&previous.multipliers);
        self.forget_qp_warm_starts();
        self.penalty = self.settings.penalty_init;
        Ok(self.run())
    }

    /// Drops the warm starts of the QP and of the elastic QP ([`crate::QpSettings::warm_start`]).
    fn forget_qp_warm_starts(&mut self) {
        self.qp.forget_warm_start();
        if let Some(el) = &mut self.elastic {
            el.forget_warm_start();
        }
    }

    /// Continues from the solver's current point (e.g. after [`Sqp::shift`]).
    pub fn resolve(&mut self) -> SqpSolution {
        self.run()
    }

    /// Shifts the current trajectory by one interval in every phase (receding horizon): node states and
    /// controls move one slot earlier, the last ones are repeated. Multipliers are kept; the QP's warm
    /// start is dropped (its rows no longer line up with the shifted problem's: on the MPC it cost 50 %
    /// more interior-point iterations per step).
    pub fn shift(&mut self) {
        self.forget_qp_warm_starts();
        for lay in &self.tr.layout().phases {
            for i in 0..lay.intervals {
                let (a, b) = (lay.state(i), lay.state(i + 1));
                self.z.copy_within(b..b + lay.nx, a);
            }
            for i in 0..lay.control_nodes.saturating_sub(1) {
                let (a, b) = (lay.control(i), lay.control(i + 1));
                self.z.copy_within(b..b + lay.nu, a);
            }
        }
    }

    /// Sets the current primal point from a guess, keeping multipliers (the QP's warm start is
    /// dropped, so what follows does not depend on earlier solves).
    ///
    /// # Errors
    /// When the guess does not match the problem.
    pub fn set_guess(&mut self, guess: &Guess) -> Result<()> {
        self.z = self.tr.pack(guess)?;
        self.forget_qp_warm_starts();
        Ok(())
    }

    /// The current point as a trajectory (allocates; see [`Sqp::control`] for the hot path).
    pub fn current(&self) -> Guess {
        self.tr.unpack(&self.z)
    }

    /// The current control of `interval` of `phase` (its control node, for piecewise-linear controls),
    /// read in place: what a model-predictive controller applies after [`Sqp::rti_step`]. `None` when
    /// the phase or interval does not exist.
    pub fn control(&self, phase: usize, interval: usize) -> Option<&[f64]> {
        let lay = self.tr.layout().phases.get(phase)?;
        (interval < lay.control_nodes).then(|| {
            let c = lay.control(interval);
            &self.z[c..c + lay.nu]
        })
    }

    /// One real-time iteration (RTI) for model-predictive control: linearize at the current point, solve
    /// one QP and take the full step. Returns the iteration's statistics; the new point is in
    /// [`Sqp::current`].
    pub fn rti_step(&mut self) -> (SqpStatus, SqpInfo) {
        let t0 = Instant::now();
        let mut timing = SqpTiming::default();
        if let Err(e) = self.linearize(&mut timing) {
            return (
                SqpStatus::NumericalError,
                self.info_row(0, 0.0, 0, false, 0.0, t0, &e.to_string()),
            );
        }
        let reg = self.regularize();
        self.load_qp(self.settings.levenberg);
        let mut out = self.qp.solve();
        // The same defined fallback as in a full solve: one re-solve with safe settings, logged.
        if self.settings.qp.retry_on_failure && qp_breakdown(out.status) {
            let first = out;
            out = self
                .qp
                .retry_safe(self.settings.qp.retry_static_regularization);
            out.iterations += first.iterations;
            self.note_retry("QP (real-time iteration)", first.status, out.status);
        }
        let ok = matches!(
            out.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        );
        if ok {
            let n = self.tr.n();
            self.dz.copy_from_slice(&self.qp.primal()[..n]);
            self.take_qp_multipliers();
            for j in 0..n {
                self.z[j] += self.dz[j];
            }
            self.lam.copy_from_slice(&self.lam_qp);
        }
        let status = if ok {
            SqpStatus::Converged
        } else {
            SqpStatus::QpFailure {
                qp_status: format!("{:?}", out.status),
            }
        };
        (
            status,
            self.info_row(
                0,
                if ok { 1.0 } else { 0.0 },
                out.iterations,
                false,
                reg,
                t0,
                "",
            ),
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn info_row(
        &self,
        iter: usize,
        step: f64,
        qp_iterations: u32,
        elastic: bool,
        regularization: f64,
        t0: Instant,
        _msg: &str,
    ) -> SqpInfo {
        SqpInfo {
            iter,
            objective: self.ws.objective,
            residuals: self.residuals(&self.ws),
            regularization,
            step,
            qp_iterations,
            elastic,
            time: t0.elapsed().as_secs_f64(),
        }
    }

    fn linearize(&mut self, timing: &mut SqpTiming) -> Result<()> {
        let t = Instant::now();
        let r = self.tr.evaluate(
            &self.z,
            &mut self.ws,
            EvalRequest::Derivatives {
                hessian: self.settings.hessian,
                multipliers: Some(&self.lam),
            },
        );
        timing.derivatives += t.elapsed().as_secs_f64();
        r
    }

    /// Builds the QP Hessian in `ws.hessian` (PSD); returns the regularization to log.
    fn regularize(&mut self) -> f64 {
        let reg = self.settings.regularization;
        self.convexified = false;
        self.inertia.in_use = false;
        let convexify = matches!(
            reg,
            Regularization::Convexify { .. } | Regularization::InertiaCorrection { .. }
        );
        if let (true, Some(cv)) = (convexify, self.convexify.as_mut()) {
            self.tr.assemble_hessian(&mut self.ws, |_, _| 0.0);
            if cv.apply(&mut self.ws).is_some() {
                self.convexified = true;
                return 0.0;
            }
        }
        if let Regularization::InertiaCorrection { .. } = reg {
            // Blocks that are all PSD (Gauss-Newton) need nothing; otherwise the exact Hessian is
            // kept where the QP is convex on its equality rows, or shifted just enough.
            let scratch = &mut self.reg_scratch;
            let mut psd = true;
            self.tr.assemble_hessian(&mut self.ws, |b, n| {
                psd = psd && regularization::block_is_psd(b, n, scratch);
                0.0
            });
            if psd {
                return 0.0;
            }
            if let Some(shift) = self.inertia.apply(&mut self.ws, &mut self.qp) {
                return shift;
            }
        }
        self.project_hessian()
    }

    /// Assembles the Hessian with every block made PSD by the configured regularization (the
    /// projection's floor for [`Regularization::Convexify`] and [`Regularization::InertiaCorrection`]);
    /// returns the largest shift.
    fn project_hessian(&mut self) -> f64 {
        let reg = self.settings.regularization;
        self.convexified = false;
        self.inertia.in_use = false;
        let scratch = &mut self.reg_scratch;
        self.tr
            .assemble_hessian(&mut self.ws, |b, n| reg.apply(b, n, scratch))
    }

    /// Solves the plain QP loaded with `levenberg`. A Hessian of the inertia correction need not be
    /// PSD, which only the structured interior point accepts (the QP is convex on its equality
    /// rows): where that one does not solve it, the Hessian is projected block by block, `reg`
    /// updated, and the QP solved as any other (Clarabel, infeasibility, the elastic QP).
    fn solve_plain_qp(&mut self, levenberg: f64, reg: &mut f64) -> crate::qp::QpOutcome {
        if !self.inertia.in_use {
            return self.qp.solve();
        }
        let t0 = Instant::now();
        if let Some(o) = self.qp.solve_structured_only() {
            return o;
        }
        // The failed attempt's time belongs to this QP too.
        let failed = t0.elapsed().as_secs_f64();
        *reg = self.project_hessian();
        self.load_qp(levenberg);
        let mut o = self.qp.solve();
        o.time += failed;
        o
    }

    /// Loads the plain QP from `ws` (with the convexified linear term when it applies).
    fn load_qp(&mut self, levenberg: f64) {
        self.qp.load(&self.ws, levenberg, 0.0);
        if self.convexified
            && let Some(cv) = &self.convexify
        {
            self.qp.set_linear_term(&cv.q);
        }
    }

    /// Copies the plain QP's multipliers into `lam_qp`, converted back to the original QP's when the
    /// Hessian was convexified (the step in `dz` is the same for both).
    fn take_qp_multipliers(&mut self) {
        let m = self.tr.m();
        self.lam_qp.copy_from_slice(&self.qp.dual()[..m]);
        if self.convexified
            && let Some(cv) = &self.convexify
        {
            let lay = &self.tr.layout().phases[0];
            cv.recover_multipliers(&self.dz, &mut self.lam_qp, |k| lay.state(k + 1));
        }
    }

    /// Scaled KKT residuals of the current multipliers at the point evaluated in `ws`.
    fn residuals(&self, ws: &Workspace) -> KktResiduals {
        let jp = self.tr.jacobian_pattern();
        let m = self.tr.m().max(1);
        let l1: f64 = self.lam.iter().map(|v| v.abs()).sum();
        // IPOPT's multiplier scaling, and relative to the gradient's size so that the tolerance
        // means the same for objectives of any magnitude.
        let gmax = ws.gradient.iter().fold(1.0f64, |a, b| a.max(b.abs()));
        let sd = (100f64).max(l1 / m as f64) / 100.0;
        let mut stat: f64 = 0.0;
        for c in 0..jp.ncols {
            let mut r = ws.gradient[c];
            for k in jp.colptr[c]..jp.colptr[c + 1] {
                r -= ws.jacobian[k] * self.lam[jp.rowval[k]];
            }
            stat = stat.max(r.abs());
        }
        let (mut prim, mut comp): (f64, f64) = (0.0, 0.0);
        for &(r0, cone) in &self.row_cones {
            let d = cone.dim();
            let g = &ws.constraints[r0..r0 + d];
            prim = prim.max(cone.max_violation(g));
            match cone {
                Cone::Zero(_) => {}
                Cone::Nonnegative(_) => {
                    for (gi, li) in g.iter().zip(&self.lam[r0..r0 + d]) {
                        comp = comp.max((gi * li).abs());
                    }
                }
                Cone::SecondOrder(_) => {
                    let dot: f64 = g
                        .iter()
                        .zip(&self.lam[r0..r0 + d])
                        .map(|(a, b)| a * b)
                        .sum();
                    comp = comp.max(dot.abs());
                }
            }
        }
        KktResiduals {
            stationarity: stat / (sd * gmax),
            primal: prim,
            complementarity: comp / sd,
        }
    }

    fn violation_l1(&self, g: &[f64]) -> f64 {
        self.row_cones
            .iter()
            .map(|&(r0, c)| c.violation(&g[r0..r0 + c.dim()]))
            .sum()
    }

    /// Why the line search along `self.dz` found no acceptable step, for the message.
    fn line_search_failure(&self, dphi: f64, qp_status: SolverStatus) -> String {
        let dz_max = self.dz.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let z_max = self.z.iter().fold(1.0f64, |a, b| a.max(b.abs()));
        let why = if dphi >= 0.0 {
            "the QP step is uphill for the merit function (an inaccurate QP solution or \
             multipliers, or a penalty too small for them)"
                .to_string()
        } else if dz_max > 1e6 * z_max {
            let gn = if self.settings.hessian == crate::HessianMode::GaussNewton {
                " (a Gauss-Newton Hessian has none along variables the least-squares terms do not \
                 reach, e.g. with a terminal cost only: use the exact Hessian or a Levenberg shift)"
            } else {
                " (add a Levenberg shift)"
            };
            format!(
                "the QP step is {dz_max:.1e} long beside iterates of size {z_max:.1e}: the model has \
                 almost no curvature along it{gn}"
            )
        } else if qp_status == SolverStatus::AlmostSolved {
            "the QP was solved only to reduced accuracy (Clarabel's AlmostSolved): its step does not \
             decrease the merit function"
                .to_string()
        } else {
            "no step length down to `min_step` decreases the merit function: the linearization \
             does not predict the functions along the step"
                .to_string()
        };
        let (g, v) = self.worst_group(&self.ws.constraints);
        let worst = if v > self.settings.tol_feasibility {
            format!("most violated: {g} (by {v:.3e})")
        } else {
            format!(
                "every constraint holds to the tolerance {:.0e}",
                self.settings.tol_feasibility
            )
        };
        format!("line search failed (directional derivative {dphi:.3e}): {why}; {worst}")
    }

    /// The constraint group with the largest violation at the evaluated point.
    fn worst_group(&self, g: &[f64]) -> (String, f64) {
        let mut best = (0usize, 0.0f64);
        for &(r0, c) in &self.row_cones {
            let v = c.max_violation(&g[r0..r0 + c.dim()]);
            if v > best.1 {
                best = (self.row_groups[r0], v);
            }
        }
        (
            self.tr
                .group_names()
                .get(best.0)
                .cloned()
                .unwrap_or_default(),
            best.1,
        )
    }

    fn merit_at(
        &mut self,
        alpha: f64,
        dz: &[f64],
        nu: f64,
        timing: &mut SqpTiming,
    ) -> Option<(f64, f64, f64)> {
        for (j, zt) in self.z_trial.iter_mut().enumerate() {
            *zt = self.z[j] + alpha * dz[j];
        }
        let t = Instant::now();
        let r = self
            .tr
            .evaluate(&self.z_trial, &mut self.trial, EvalRequest::Values);
        timing.line_search += t.elapsed().as_secs_f64();
        r.ok()?;
        let v = self.violation_l1(&self.trial.constraints);
        let f = self.trial.objective;
        (f.is_finite() && v.is_finite()).then_some((f + nu * v, f, v))
    }

    /// Second-order correction: with `self.trial` holding `g(z + Δ)`, re-solves the QP with the
    /// constant term `g(z + Δ) - JΔ` and accepts `z + Δ_soc` if the merit decreases enough. On success
    /// `self.dz`/`self.lam_qp` hold the corrected step and its multipliers.
    fn second_order_correction(
        &mut self,
        phi0: f64,
        decrease: f64,
        nu: f64,
        timing: &mut SqpTiming,
    ) -> Option<u32> {
        let jp = self.tr.jacobian_pattern();
        self.b_soc.copy_from_slice(&self.trial.constraints);
        for c in 0..jp.ncols {
            let d = self.dz[c];
            if d != 0.0 {
                for k in jp.colptr[c]..jp.colptr[c + 1] {
                    self.b_soc[jp.rowval[k]] -= self.ws.jacobian[k] * d;
                }
            }
        }
        let q = if self.convexified
            && let Some(cv) = self.convexify.as_mut()
        {
            cv.gradient_for(&self.ws, &self.b_soc);
            Some(&cv.q[..])
        } else {
            None
        };
        let out = self.qp.resolve_with_b(q, &self.b_soc);
        timing.qp += out.time;
        if !matches!(
            out.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            return None;
        }
        let n = self.tr.n();
        // The corrected step goes into `dz_soc` (preallocated); `dz` keeps the plain step for backtracking.
        let mut corrected = std::mem::take(&mut self.dz_soc);
        corrected.copy_from_slice(&self.qp.primal()[..n]);
        let ok = self
            .merit_at(1.0, &corrected, nu, timing)
            .is_some_and(|(phi, _, _)| phi <= phi0 + decrease);
        if ok {
            self.dz.copy_from_slice(&corrected);
            self.take_qp_multipliers();
        }
        self.dz_soc = corrected;
        ok.then_some(out.iterations)
    }

    /// One SQP step from the point evaluated in `ws`. `kkt_passed`: the residuals meet the
    /// tolerances, so the step only has to confirm convergence ([`Step::Confirmed`]).
    fn step(&mut self, timing: &mut SqpTiming, res: KktResiduals, kkt_passed: bool) -> Step {
        let q = &self.settings.qp;
        if q.adaptive_tolerance {
            let tol = (0.01 * res.primal.max(res.stationarity))
                .clamp(q.tol_gap_abs, q.loose_tol.max(q.tol_gap_abs));
            let tol = if self.watchdog.tight_qp() {
                q.tol_gap_abs
            } else {
                tol
            };
            self.qp.set_tolerance(tol, q.refine_below);
        }
        let mut reg = self.regularize();
        let (n, m) = (self.tr.n(), self.tr.m());
        let mut lev = self.settings.levenberg;
        let mut out = None;
        // The confirming QP sits at a solution, where many constraints are active and cones at
        // their apex: when the structured interior point does not solve it, the residuals decide
        // (a Clarabel solve would cost more than the whole confirmation is worth).
        if kkt_passed && self.settings.qp.backend == crate::QpBackend::Structured {
            self.load_qp(lev);
            match self.qp.solve_structured_only() {
                Some(o) => {
                    timing.qp += o.time;
                    out = Some(o);
                }
                None => {
                    return Step::Stop(
                        SqpStatus::Converged,
                        "the structured interior point did not solve the confirming QP".into(),
                        0,
                        reg,
                    );
                }
            }
        }
        for _ in 0..4 {
            if out.is_some() {
                break;
            }
            self.load_qp(lev);
            let o = self.solve_plain_qp(lev, &mut reg);
            timing.qp += o.time;
            if matches!(
                o.status,
                SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible
            ) {
                // Unbounded model: the Hessian is too flat along a feasible direction. Shift it.
                lev = if lev == 0.0 { 1e-6 } else { lev * 100.0 };
                continue;
            }
            out = Some(o);
            break;
        }
        let Some(mut out) = out else {
            return Step::Stop(
                SqpStatus::QpFailure { qp_status: "DualInfeasible".into() },
                "the QP stayed unbounded after Levenberg shifts up to 1e0: the problem may be unbounded below".into(),
                0,
                reg,
            );
        };
        // The defined fallback for a breakdown of Clarabel's KKT solves (see `QpSettings::retry_on_failure`).
        let mut retried = false;
        if self.settings.qp.retry_on_failure && qp_breakdown(out.status) {
            let first = out;
            out = self
                .qp
                .retry_safe(self.settings.qp.retry_static_regularization);
            timing.qp += out.time;
            out.iterations += first.iterations;
            retried = true;
            self.note_retry("QP", first.status, out.status);
        }
        let accept_almost = self.settings.qp.accept_almost_solved;
        let solved = out.status == SolverStatus::Solved
            || (accept_almost && out.status == SolverStatus::AlmostSolved);
        let infeasible = matches!(
            out.status,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
        );
        let viol = self.violation_l1(&self.ws.constraints);
        let (viol_lin, elastic, mut qp_its): (f64, bool, u32);
        if solved {
            self.dz.copy_from_slice(&self.qp.primal()[..n]);
            self.take_qp_multipliers();
            viol_lin = 0.0;
            elastic = false;
            qp_its = out.iterations;
        } else if infeasible {
            let rho = (self.penalty * 10.0).max(10.0);
            let el = self
                .elastic
                .get_or_insert_with(|| ConicQp::elastic(&self.tr, &self.settings.qp));
            el.load(&self.ws, lev.max(1e-8), rho);
            let mut o = el.solve();
            timing.qp += o.time;
            let mut el_retry = None;
            if self.settings.qp.retry_on_failure && qp_breakdown(o.status) {
                let first = o;
                o = el.retry_safe(self.settings.qp.retry_static_regularization);
                timing.qp += o.time;
                o.iterations += first.iterations;
                el_retry = Some(first.status);
            }
            if let Some(first) = el_retry {
                self.note_retry("elastic QP", first, o.status);
            }
            let el_solved = |st| matches!(st, SolverStatus::Solved | SolverStatus::AlmostSolved);
            if !el_solved(o.status) {
                // The elastic QP's objective is unbounded (or it broke down): the phase-1 problem, the
                // linearized violation alone, is bounded by construction.
                let first = o.status;
                let el = self.elastic.as_mut().expect("elastic QP set up above");
                el.load_phase_one(PHASE_ONE_PROXIMAL);
                let p1 = el.solve();
                timing.qp += p1.time;
                o.iterations += p1.iterations;
                o.status = p1.status;
                self.phase_one_steps += 1;
                if !el_solved(o.status) {
                    return Step::Stop(
                        SqpStatus::QpFailure {
                            qp_status: format!("{:?}", o.status),
                        },
                        format!(
                            "the QP was infeasible, the elastic QP failed ({first:?}) and so did its phase-1 problem ({:?})",
                            o.status
                        ),
                        o.iterations,
                        reg,
                    );
                }
            }
            let el = self.elastic.as_ref().expect("elastic QP set up above");
            self.dz.copy_from_slice(&el.primal()[..n]);
            self.lam_qp.copy_from_slice(&el.dual()[..m]);
            viol_lin = el.primal()[n..].iter().sum();
            elastic = true;
            qp_its = out.iterations + o.iterations;
            self.penalty = self.penalty.max(rho);
            let dz_max = self.dz.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            let z_max = self.z.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            if viol_lin > self.settings.tol_feasibility
                && (viol - viol_lin) <= 1e-6 * (1.0 + viol)
                && dz_max <= 1e-8 * (1.0 + z_max)
            {
                let (g, v) = self.worst_group(&self.ws.constraints);
                return Step::Stop(
                    SqpStatus::LocallyInfeasible,
                    format!(
                        "the constraints cannot be satisfied: the infeasibility stalls at {viol:.3e}; most violated: {g} (by {v:.3e})"
                    ),
                    qp_its,
                    reg,
                );
            }
        } else {
            return Step::Stop(
                SqpStatus::QpFailure {
                    qp_status: format!("{:?}", out.status),
                },
                if retried {
                    format!(
                        "Clarabel could not solve the QP: {:?}, also after the retry with iterative refinement and static regularization {:.0e}",
                        out.status, self.settings.qp.retry_static_regularization
                    )
                } else {
                    format!("Clarabel could not solve the QP: {:?}", out.status)
                },
                out.iterations,
                reg,
            );
        }
        // Penalty from the multipliers (dual norm per cone block), then the l1-merit line search.
        let mut lam_max: f64 = 0.0;
        for &(r0, c) in &self.row_cones {
            let l = &self.lam_qp[r0..r0 + c.dim()];
            lam_max = lam_max.max(match c {
                Cone::SecondOrder(_) => l.iter().map(|v| v * v).sum::<f64>().sqrt(),
                _ => l.iter().fold(0.0, |a, b| a.max(b.abs())),
            });
        }
        // Nearly feasible: within the square root of the feasibility tolerance (1e-4 by default).
        let near_feasible = self.settings.tol_feasibility.sqrt();
        self.penalty = penalty::update(
            self.penalty,
            lam_max,
            res.primal,
            near_feasible,
            self.settings.penalty_init,
        );
        let nu = self.penalty;
        let f0 = self.ws.objective;
        let phi0 = f0 + nu * viol;
        let gdz: f64 = self
            .ws
            .gradient
            .iter()
            .zip(&self.dz)
            .map(|(g, d)| g * d)
            .sum();
        let dphi = gdz - nu * (viol - viol_lin);
        // The residuals are scaled by the gradient's largest entry, which says little where many
        // variables each carry a small share of the objective (the controls of a fine grid, each
        // weighted by its interval): there a residual of 1e-6 can leave the objective 1e-6 above its
        // optimum. The QP step, a Newton step this close to a solution, measures what is left.
        let change = gdz.abs();
        if kkt_passed && !elastic && change <= self.settings.tol_objective_change * (1.0 + f0.abs())
        {
            return Step::Confirmed {
                qp_iterations: qp_its,
                change,
            };
        }
        let mut alpha = 1.0;
        let tiny = 1e-12 * (1.0 + phi0.abs());
        let eta = self.settings.armijo;
        let mut tried_soc = false;
        let relax =
            !elastic && self.watchdog.mode(self.settings.watchdog) == globalization::Mode::Relaxed;
        let mut relaxed = None;
        loop {
            let dz = std::mem::take(&mut self.dz);
            let trial = self.merit_at(alpha, &dz, nu, timing);
            self.dz = dz;
            if let Some((phi, f, v)) = trial {
                let armijo = phi <= phi0 + eta * alpha * dphi.min(0.0) + tiny;
                // A full step that lowers the objective without raising the violation is accepted too.
                let safe = alpha == 1.0 && v <= viol + tiny && f <= f0 + tiny;
                if armijo || safe {
                    break;
                }
                // Maratos effect: before shortening a rejected full step, try a second-order
                // correction (same QP, constant term re-linearized at the trial point).
                if alpha == 1.0 && !elastic && !tried_soc && self.settings.second_order_correction {
                    tried_soc = true;
                    if let Some(its) =
                        self.second_order_correction(phi0, eta * dphi.min(0.0) + tiny, nu, timing)
                    {
                        qp_its += its;
                        break;
                    }
                }
                if alpha == 1.0 && relax {
                    relaxed = Some((f, v));
                    break;
                }
            }
            alpha *= self.settings.backtrack;
            // No predicted decrease above round-off: the point is stationary to the QP's accuracy.
            if dphi >= -1e-9 * (1.0 + phi0.abs()) {
                let r = self.residuals(&self.ws);
                let s = &self.settings;
                if r.primal <= s.tol_feasibility
                    && r.stationarity <= 100.0 * s.tol_stationarity
                    && r.complementarity <= 100.0 * s.tol_complementarity
                {
                    return Step::Stop(
                        SqpStatus::Converged,
                        format!(
                            "converged to the attainable accuracy (stationarity {:.2e}): the QP step gives no merit decrease above round-off",
                            r.stationarity
                        ),
                        qp_its,
                        reg,
                    );
                }
            }
            if alpha < self.settings.min_step {
                let why = self.line_search_failure(dphi, out.status);
                return Step::Stop(SqpStatus::NumericalError, why, qp_its, reg);
            }
        }
        // Full dual step: the QP multipliers belong to the QP's step, whatever primal length is taken
        // (blending with `alpha` would freeze inexact multipliers after short steps). `trial` holds
        // the point reached unless the step is a relaxed one.
        let to = relaxed.unwrap_or_else(|| {
            let v = self.violation_l1(&self.trial.constraints);
            (self.trial.objective, v)
        });
        let taken = globalization::Taken {
            alpha,
            relaxed: relaxed.is_some(),
            from: (f0, viol),
            to,
            penalty: nu,
            decrease: eta * dphi.min(0.0),
        };
        let (z, lam) = (&mut self.z, &mut self.lam);
        self.watchdog.advance(taken, z, lam, &self.dz, &self.lam_qp);
        Step::Taken {
            alpha,
            qp_iterations: qp_its,
            elastic,
            reg,
        }
    }

    fn run(&mut self) -> SqpSolution {
        let t0 = Instant::now();
        let mut timing = SqpTiming::default();
        let mut info: Vec<SqpInfo> = Vec::new();
        if let Some(w) = self.log.as_mut() {
            let _ = log::header(w.as_mut());
        }
        let status;
        let message;
        let mut iter = 0;
        let mut stall = 0usize;
        let mut last_viol = f64::INFINITY;
        self.qp_retries = 0;
        self.phase_one_steps = 0;
        self.inertia.reset();
        self.watchdog.reset();
        let handoffs0 = self.handoffs();
        loop {
            if let Err(e) = self.linearize(&mut timing) {
                status = SqpStatus::NumericalError;
                message = match e {
                    OcpError::NonFiniteEvaluation { .. } => e.to_string(),
                    other => format!("evaluation failed: {other}"),
                };
                break;
            }
            let res = self.residuals(&self.ws);
            let row = SqpInfo {
                iter,
                objective: self.ws.objective,
                residuals: res,
                regularization: 0.0,
                step: 0.0,
                qp_iterations: 0,
                elastic: false,
                time: t0.elapsed().as_secs_f64(),
            };
            info.push(row);
            let s = &self.settings;
            let kkt_passed = res.stationarity <= s.tol_stationarity
                && res.primal <= s.tol_feasibility
                && res.complementarity <= s.tol_complementarity;
            // At the iteration limit the residuals decide (a confirming QP could not be acted on).
            if kkt_passed && (s.tol_objective_change.is_infinite() || iter >= s.max_iter) {
                status = SqpStatus::Converged;
                message = format!("converged in {iter} iterations");
                self.log_row(info.last());
                break;
            }
            if iter >= s.max_iter {
                status = SqpStatus::MaxIterations;
                message = format!(
                    "{} iterations without convergence (residuals {:.2e} / {:.2e} / {:.2e})",
                    s.max_iter, res.primal, res.stationarity, res.complementarity
                );
                self.log_row(info.last());
                break;
            }
            if t0.elapsed().as_secs_f64() >= s.time_limit {
                status = SqpStatus::TimeLimit;
                message = format!(
                    "time limit of {} s reached after {iter} iterations",
                    s.time_limit
                );
                self.log_row(info.last());
                break;
            }
            let step = self.step(&mut timing, res, kkt_passed);
            let last = info.last_mut().expect("row pushed");
            match step {
                Step::Confirmed {
                    qp_iterations,
                    change,
                } => {
                    last.qp_iterations = qp_iterations;
                    status = SqpStatus::Converged;
                    message = format!(
                        "converged in {iter} iterations (the QP step would change the objective by {change:.1e})"
                    );
                    self.log_row(info.last());
                    break;
                }
                // The residuals passed but the confirming step could not be computed or taken:
                // the residuals decide.
                Step::Stop(_, msg, qp_iterations, _) if kkt_passed => {
                    last.qp_iterations = qp_iterations;
                    status = SqpStatus::Converged;
                    message = format!(
                        "converged in {iter} iterations (KKT residuals; the confirming step failed: {msg})"
                    );
                    self.log_row(info.last());
                    break;
                }
                Step::Taken {
                    alpha,
                    qp_iterations,
                    elastic,
                    reg,
                } => {
                    last.step = alpha;
                    last.qp_iterations = qp_iterations;
                    last.elastic = elastic;
                    last.regularization = reg;
                    self.inertia.record_step(alpha);
                    // Elastic steps that no longer reduce the violation mean local infeasibility.
                    if elastic {
                        if res.primal > 0.999 * last_viol {
                            stall += 1;
                        } else {
                            stall = 0;
                        }
                        last_viol = last_viol.min(res.primal);
                    } else {
                        stall = 0;
                    }
                }
                Step::Stop(st, msg, qp_iterations, reg) => {
                    last.qp_iterations = qp_iterations;
                    last.regularization = reg;
                    status = st;
                    message = msg;
                    iter += 1;
                    self.log_row(info.last());
                    break;
                }
            }
            self.log_row(info.last());
            iter += 1;
            if stall >= 5 {
                let (g, v) = self.worst_group(&self.ws.constraints);
                status = SqpStatus::LocallyInfeasible;
                message = format!(
                    "the constraints cannot be satisfied: elastic steps stopped reducing the violation; most violated: {g} (by {v:.3e})"
                );
                break;
            }
        }
        timing.total = t0.elapsed().as_secs_f64();
        let mut message = message;
        if self.qp_retries > 0 {
            message.push_str(&format!(
                " ({} QP solve(s) retried with iterative refinement and static regularization {:.0e} after a Clarabel breakdown)",
                self.qp_retries, self.settings.qp.retry_static_regularization
            ));
        }
        if self.phase_one_steps > 0 {
            message.push_str(&format!(
                " ({} step(s) from the phase-1 problem, the linearized violation alone, after the elastic QP was unbounded)",
                self.phase_one_steps
            ));
        }
        if self.watchdog.returns > 0 {
            message.push_str(&format!(
                " ({} watchdog round(s) returned to their starting point: the relaxed steps did not decrease the merit function)",
                self.watchdog.returns
            ));
        }
        let qp_handoffs = self.handoffs() - handoffs0;
        if qp_handoffs > 0 {
            message.push_str(&format!(
                " ({qp_handoffs} QP(s) solved by Clarabel after the structured interior point did not converge)"
            ));
        }
        if let Some(w) = self.log.as_mut() {
            let _ = writeln!(w, "status: {status:?}: {message}");
        }
        let residuals = info.last().map(|r| r.residuals).unwrap_or_default();
        SqpSolution {
            status,
            message,
            objective: self.ws.objective,
            trajectory: self.tr.unpack(&self.z),
            z: self.z.clone(),
            multipliers: self.lam.clone(),
            residuals,
            iterations: iter,
            timing,
            info,
            qp_handoffs,
            qp_retries: self.qp_retries,
            phase_one_steps: self.phase_one_steps,
        }
    }

    /// QPs handed from the structured interior point to Clarabel so far (plain and elastic QPs).
    fn handoffs(&self) -> usize {
        self.qp.handed_to_clarabel + self.elastic.as_ref().map_or(0, |e| e.handed_to_clarabel)
    }

    /// Counts a safe-settings QP retry and writes it to the log.
    fn note_retry(&mut self, what: &str, first: SolverStatus, then: SolverStatus) {
        self.qp_retries += 1;
        let reg = self.settings.qp.retry_static_regularization;
        if let Some(w) = self.log.as_mut() {
            let _ = writeln!(
                w,
                "  {what}: Clarabel {first:?}; retried with iterative refinement and static regularization {reg:.0e}: {then:?}"
            );
        }
    }

    fn log_row(&mut self, row: Option<&SqpInfo>) {
        if let (Some(w), Some(r)) = (self.log.as_mut(), row) {
            let _ = log::row(w.as_mut(), r);
        }
    }
}

/// Clarabel statuses of a breakdown of its KKT solves or step lengths, as opposed to a verdict on the QP.
fn qp_breakdown(status: SolverStatus) -> bool {
    matches!(
        status,
        SolverStatus::NumericalError | SolverStatus::InsufficientProgress
    )
}
