//! The convex conic QP of every SQP iteration:
//!
//! ```text
//! min ½ Δᵀ H Δ + ∇fᵀ Δ   s.t.   g(z) + J Δ ∈ K      (Clarabel form: A = -J, b = g, s ∈ K)
//! ```
//!
//! Gaps and equalities land in the zero cone, inequalities and bounds in the nonnegative cone, every
//! second-order-cone constraint in a native `SecondOrderConeT` (exact when affine, linearized
//! otherwise). The sparsity pattern is fixed when the solver is set up (presolve off, structural zeros
//! kept); each iteration only overwrites values through `update_P/q/A/b`. The solver is rebuilt only
//! if Clarabel refuses an update.
//!
//! Two interior points read these arrays ([`crate::QpBackend`]): stride's structured one (`ipm.rs`, on
//! the envelope LDLᵀ of `envelope.rs`, after the leaf elimination of `kkt.rs`), tried first by default, and Clarabel, which solves what the
//! first one does not (and alone certifies infeasibility, which sends the SQP to the elastic QP).
//!
//! The *elastic* variant (used when the QP is infeasible) relaxes every row with nonnegative slacks
//! `t` penalized by `ρ Σ t`: zero rows as `g + JΔ = t⁺ - t⁻`, nonnegative rows as `g + JΔ + t >= 0`,
//! and each Lorentz cone's first row by `+ t`. It is always feasible; it can be unbounded where the
//! Hessian has no curvature along a direction the gradient descends, and then its phase-1 form
//! ([`ConicQp::load_phase_one`]: the violation alone, plus a proximal term) is solved instead, which
//! cannot be.
mod cones;
mod envelope;
mod gather;
mod ipm;
mod kkt;
mod settings;

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::problem::Cone;
use crate::transcription::{CscPattern, Transcription, Workspace};
pub use settings::{QpBackend, QpSettings};

use ipm::{IpmStatus, IpmTolerances, QpData, StructuredIpm};

/// The outcome of one QP solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpOutcome {
    /// Clarabel's status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solve time (seconds).
    pub time: f64,
}

fn csc(p: &CscPattern) -> CscMatrix<f64> {
    CscMatrix::new(
        p.nrows,
        p.ncols,
        p.colptr.clone(),
        p.rowval.clone(),
        vec![0.0; p.nnz()],
    )
}

/// A conic QP with a fixed structure, refilled in place.
pub struct ConicQp {
    n: usize,
    m: usize,
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    diag: Vec<usize>,
    /// For the elastic variant: CSC position in `A` of every Jacobian entry.
    jac_pos: Option<Vec<usize>>,
    /// Number of slacks (elastic variant).
    slacks: usize,
    /// How many times the Clarabel solver was (re)built.
    pub builds: usize,
    /// The live solver still runs with the fallback settings of [`ConicQp::retry_safe`].
    restore_settings: bool,
    backend: QpBackend,
    /// Warm-start the structured interior point from its last solution ([`QpSettings::warm_start`]).
    warm_start: bool,
    /// Two threads for the structured interior point's leaves and cones ([`QpSettings::parallel`]).
    parallel: bool,
    /// stride's structured interior point (built at the first solve; `None` inside if unsupported).
    ipm: Option<Option<Box<StructuredIpm>>>,
    /// The last solution came from the structured interior point (else from Clarabel).
    last_ipm: bool,
    /// QPs the structured interior point handed to Clarabel (did not converge there).
    pub handed_to_clarabel: usize,
}

/// Iteration cap of the structured interior point: it converges in 10-25 iterations where it works at
/// all, and a QP it cannot solve should reach Clarabel quickly.
const STRUCTURED_MAX_ITER: u32 = 60;

/// Ceiling of the structured interior point's KKT regularization. Each solve starts from the
/// settings' static regularization (1e-8 by default) and raises it where a factorization loses a
/// pivot (see `ipm`): the cone block holds `W⁻²`, which reaches 1e9-1e10 on friction cones at their
/// apex near the optimum, and round-off of that size swamps a smaller shift, so pivots of cost-free
/// force directions come out with the wrong sign. 1e-6 keeps every force-control QP of the bundled
/// scenarios solvable; refinement on the full system and termination on the true residuals keep the
/// answer exact.
const STRUCTURED_STATIC_REGULARIZATION: f64 = 1e-6;

fn clarabel_settings(s: &QpSettings) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .tol_gap_abs(s.tol_gap_abs)
        .tol_gap_rel(s.tol_gap_rel)
        .tol_feas(s.tol_feas)
        .max_iter(s.max_iter)
        .iterative_refinement_enable(s.iterative_refinement)
        .equilibrate_enable(s.equilibrate)
        .static_regularization_constant(s.static_regularization)
        .direct_solve_method(s.linear_solver.clone())
        .build()
        .expect("valid Clarabel settings")
}

fn to_clarabel(c: &Cone) -> SupportedConeT<f64> {
    match *c {
        Cone::Zero(n) => SupportedConeT::ZeroConeT(n),
        Cone::Nonnegative(n) => SupportedConeT::NonnegativeConeT(n),
        Cone::SecondOrder(n) => SupportedConeT::SecondOrderConeT(n),
    }
}

fn diag_positions(p: &CscMatrix<f64>) -> Vec<usize> {
    diag_positions_upto(p, p.n)
}

impl ConicQp {
    /// The QP of a transcription.
    pub fn new(tr: &Transcription, settings: &QpSettings) -> Self {
        let p = csc(tr.hessian_pattern());
        let a = csc(tr.jacobian_pattern());
        let diag = diag_positions(&p);
        Self {
            n: tr.n(),
            m: tr.m(),
            p,
            a,
            q: vec![0.0; tr.n()],
            b: vec![0.0; tr.m()],
            cones: tr.cones().iter().map(to_clarabel).collect(),
            settings: clarabel_settings(settings),
            solver: None,
            diag,
            jac_pos: None,
            slacks: 0,
            builds: 0,
            restore_settings: false,
            backend: settings.backend,
            warm_start: settings.warm_start,
            parallel: settings.parallel,
            ipm: None,
            last_ipm: false,
            handed_to_clarabel: 0,
        }
    }

    /// The elastic QP of a transcription (always feasible; see the module docs).
    pub fn elastic(tr: &Transcription, settings: &QpSettings) -> Self {
        let (n, m) = (tr.n(), tr.m());
        let jp = tr.jacobian_pattern();
        let mut entries: Vec<(usize, usize)> = Vec::with_capacity(jp.nnz() + 3 * m);
        for c in 0..n {
            for k in jp.colptr[c]..jp.colptr[c + 1] {
                entries.push((jp.rowval[k], c));
            }
        }
        let nj = entries.len();
        // Slack columns and their constant coefficients.
        let mut consts: Vec<f64> = Vec::new();
        let mut col = n;
        for (row0, cone) in tr.row_cones() {
            match cone {
                Cone::Zero(d) => {
                    for r in 0..d {
                        entries.push((row0 + r, col));
                        consts.push(1.0);
                        entries.push((row0 + r, col + 1));
                        consts.push(-1.0);
                        col += 2;
                    }
                }
                Cone::Nonnegative(d) => {
                    for r in 0..d {
                        entries.push((row0 + r, col));
                        consts.push(-1.0);
                        col += 1;
                    }
                }
                Cone::SecondOrder(_) => {
                    entries.push((row0, col));
                    consts.push(-1.0);
                    col += 1;
                }
            }
        }
        let ns = col - n;
        for s in 0..ns {
            entries.push((m + s, n + s));
            consts.push(-1.0);
        }
        let (pat, map) = CscPattern::from_entries(m + ns, n + ns, &entries);
        let mut a = csc(&pat);
        for (t, v) in consts.iter().enumerate() {
            a.nzval[map[nj + t]] = *v;
        }
        let hp = tr.hessian_pattern();
        let mut colptr = hp.colptr.clone();
        colptr.extend(std::iter::repeat_n(hp.nnz(), ns));
        let p = CscMatrix::new(
            n + ns,
            n + ns,
            colptr,
            hp.rowval.clone(),
            vec![0.0; hp.nnz()],
        );
        let diag = diag_positions_upto(&p, n);
        let mut cones: Vec<SupportedConeT<f64>> = tr.cones().iter().map(to_clarabel).collect();
        cones.push(SupportedConeT::NonnegativeConeT(ns));
        Self {
            n: n + ns,
            m: m + ns,
            p,
            a,
            q: vec![0.0; n + ns],
            b: vec![0.0; m + ns],
            cones,
            settings: clarabel_settings(settings),
            solver: None,
            diag,
            jac_pos: Some(map[..nj].to_vec()),
            slacks: ns,
            builds: 0,
            restore_settings: false,
            backend: settings.backend,
            warm_start: settings.warm_start,
            parallel: settings.parallel,
            ipm: None,
            last_ipm: false,
            handed_to_clarabel: 0,
        }
    }

    /// Number of elastic slacks (0 for the plain QP).
    pub fn slacks(&self) -> usize {
        self.slacks
    }

    /// Loads the values of an evaluation: `P = H + levenberg I`, `q = ∇f` (plus `ρ` on the slacks),
    /// `A = -J`, `b = g`.
    pub fn load(&mut self, ws: &Workspace, levenberg: f64, rho: f64) {
        let nh = ws.hessian.len();
        self.p.nzval[..nh].copy_from_slice(&ws.hessian);
        if levenberg != 0.0 {
            for &d in &self.diag {
                self.p.nzval[d] += levenberg;
            }
        }
        let nz = ws.gradient.len();
        self.q[..nz].copy_from_slice(&ws.gradient);
        self.q[nz..].fill(rho);
        match &self.jac_pos {
            None => {
                for (a, j) in self.a.nzval.iter_mut().zip(&ws.jacobian) {
                    *a = -j;
                }
            }
            Some(pos) => {
                for (t, j) in ws.jacobian.iter().enumerate() {
                    self.a.nzval[pos[t]] = -j;
                }
            }
        }
        let mg = ws.constraints.len();
        self.b[..mg].copy_from_slice(&ws.constraints);
        self.b[mg..].fill(0.0);
    }

    /// Turns the loaded elastic QP into its feasibility (phase-1) problem: `min Σ t + ½ δ ‖Δ‖²` over the
    /// same rows, which is bounded below by zero whatever the Hessian and gradient are, so it never comes
    /// back unbounded; `δ` picks the shortest of the steps that reduce the linearized violation most.
    /// The fallback for an elastic QP with an objective that is unbounded along a direction of zero
    /// curvature (a Lagrangian Hessian whose constraint curvature cancels the cost's).
    ///
    /// # Panics
    /// On the plain QP (no slacks).
    pub fn load_phase_one(&mut self, delta: f64) {
        assert!(
            self.slacks > 0,
            "the phase-1 problem is a variant of the elastic QP"
        );
        let n = self.n - self.slacks;
        self.p.nzval.fill(0.0);
        for &d in &self.diag {
            self.p.nzval[d] = delta;
        }
        self.q[..n].fill(0.0);
        self.q[n..].fill(1.0);
    }

    /// Sets the QP tolerances for the next solves (gap and feasibility), with iterative refinement on
    /// only when `tol` is tighter than `refine_below`. Cheap: Clarabel updates its settings in place.
    pub fn set_tolerance(&mut self, tol: f64, refine_below: f64) {
        self.settings.tol_gap_abs = tol;
        self.settings.tol_gap_rel = tol;
        self.settings.tol_feas = tol;
        self.settings.iterative_refinement_enable = tol < refine_below;
        self.restore_settings = false;
        if let Some(s) = self.solver.as_mut()
            && s.update_settings(self.settings.clone()).is_err()
        {
            self.solver = None;
        }
    }

    /// Re-solves the loaded QP once with safer KKT settings: iterative refinement on and the static
    /// regularization raised to `static_reg` (tolerances unchanged). The fallback for a solve that ended
    /// in `NumericalError`/`InsufficientProgress`. The configured settings come back at the next
    /// [`ConicQp::solve`] (a second-order correction re-solve of this QP keeps the safe ones). Clarabel
    /// accepts both changes in place, without a rebuild.
    pub fn retry_safe(&mut self, static_reg: f64) -> QpOutcome {
        let mut safe = self.settings.clone();
        safe.iterative_refinement_enable = true;
        safe.static_regularization_constant = static_reg;
        if let Some(s) = self.solver.as_mut()
            && s.update_settings(safe.clone()).is_err()
        {
            self.solver = None;
        }
        let configured = std::mem::replace(&mut self.settings, safe);
        let out = self.solve_clarabel();
        self.settings = configured;
        self.restore_settings = true;
        out
    }

    /// Changes the solver settings (kept for the next solve).
    pub fn set_settings(&mut self, settings: &QpSettings) {
        self.settings = clarabel_settings(settings);
        self.backend = settings.backend;
        self.warm_start = settings.warm_start;
        if self.parallel != settings.parallel {
            self.parallel = settings.parallel;
            self.ipm = None;
        }
        self.solver = None;
    }

    /// Solves the loaded QP: with the structured interior point first when the backend says so, and
    /// with Clarabel if that one is not configured, does not support the cones, or does not converge.
    pub fn solve(&mut self) -> QpOutcome {
        if let Some(out) = self.solve_structured() {
            return out;
        }
        self.solve_clarabel()
    }

    /// The structured interior point's attempt alone, without Clarabel after it: `None` when it is
    /// not the backend, does not support the cones or does not converge (not counted in
    /// [`ConicQp::handed_to_clarabel`]). For QPs whose failure the caller can afford.
    pub(crate) fn solve_structured_only(&mut self) -> Option<QpOutcome> {
        let handed = self.handed_to_clarabel;
        let out = self.solve_structured();
        self.handed_to_clarabel = handed;
        out
    }

    /// Whether the loaded QP's Hessian is positive definite on the null space of its equality rows
    /// (the dynamics, gaps and equality constraints), read off the signs of the structured interior
    /// point's LDLᵀ of the equality-constrained KKT matrix regularized by the settings' static
    /// regularization (see `StructuredIpm::convex_on_equalities`). The QP is then strictly convex on
    /// its feasible set, whatever the Hessian's own eigenvalues. `None` where the structured interior
    /// point is not the backend or does not support the cones, or the factorization is not finite.
    pub fn convex_on_equalities(&mut self) -> Option<bool> {
        let delta = self
            .settings
            .static_regularization_constant
            .min(STRUCTURED_STATIC_REGULARIZATION);
        self.structured()?;
        let ipm = self.ipm.as_mut()?.as_deref_mut()?;
        let data = QpData {
            p: &self.p.nzval,
            q: &self.q,
            a: &self.a.nzval,
            b: &self.b,
        };
        ipm.convex_on_equalities(&data, delta)
    }

    /// The structured interior point (analysed at the first call); `None` when it is not the backend
    /// or does not support the cones.
    fn structured(&mut self) -> Option<&mut StructuredIpm> {
        if self.backend != QpBackend::Structured {
            return None;
        }
        let (n, m, parallel) = (self.n, self.m, self.parallel);
        self.ipm
            .get_or_insert_with(|| {
                StructuredIpm::new(
                    parallel,
                    n,
                    &self.p.colptr,
                    &self.p.rowval,
                    &self.a.colptr,
                    &self.a.rowval,
                    m,
                    &self.cones,
                )
                .map(Box::new)
            })
            .as_deref_mut()
    }

    /// The structured interior point's attempt; `None` when Clarabel must solve this QP.
    fn solve_structured(&mut self) -> Option<QpOutcome> {
        let t0 = Instant::now();
        self.structured()?;
        let ipm = self.ipm.as_mut()?.as_deref_mut()?;
        let data = QpData {
            p: &self.p.nzval,
            q: &self.q,
            a: &self.a.nzval,
            b: &self.b,
        };
        let s = &self.settings;
        let tol = IpmTolerances {
            gap_abs: s.tol_gap_abs,
            gap_rel: s.tol_gap_rel,
            feas: s.tol_feas,
            max_iter: s.max_iter.min(STRUCTURED_MAX_ITER),
            static_regularization: s
                .static_regularization_constant
                .min(STRUCTURED_STATIC_REGULARIZATION),
            max_static_regularization: STRUCTURED_STATIC_REGULARIZATION,
        };
        let mut status = ipm.solve(&data, &tol, self.warm_start);
        if status == IpmStatus::Failed && ipm.warm_started {
            // A start near the last QP's boundary can stall where the cold start does not.
            status = ipm.solve(&data, &tol, false);
        }
        match status {
            IpmStatus::Solved => {
                self.last_ipm = true;
                Some(QpOutcome {
                    status: SolverStatus::Solved,
                    iterations: ipm.iterations,
                    time: t0.elapsed().as_secs_f64(),
                })
            }
            IpmStatus::Failed => {
                self.handed_to_clarabel += 1;
                None
            }
        }
    }

    /// Solves the loaded QP with Clarabel, updating the existing solver in place when it can.
    fn solve_clarabel(&mut self) -> QpOutcome {
        self.last_ipm = false;
        let t0 = Instant::now();
        #[cfg(feature = "fault-injection")]
        if crate::fault::take_clarabel_breakdown() {
            return QpOutcome {
                status: SolverStatus::NumericalError,
                iterations: 0,
                time: t0.elapsed().as_secs_f64(),
            };
        }
        if std::mem::take(&mut self.restore_settings)
            && let Some(s) = self.solver.as_mut()
            && s.update_settings(self.settings.clone()).is_err()
        {
            self.solver = None;
        }
        let updated = match &mut self.solver {
            Some(s) => s
                .update_P(&self.p.nzval)
                .and_then(|_| s.update_q(&self.q))
                .and_then(|_| s.update_A(&self.a.nzval))
                .and_then(|_| s.update_b(&self.b))
                .is_ok(),
            None => false,
        };
        if !updated {
            match DefaultSolver::new(
                &self.p,
                &self.q,
                &self.a,
                &self.b,
                &self.cones,
                self.settings.clone(),
            ) {
                Ok(s) => {
                    self.solver = Some(s);
                    self.builds += 1;
                }
                Err(_) => {
                    return QpOutcome {
                        status: SolverStatus::NumericalError,
                        iterations: 0,
                        time: t0.elapsed().as_secs_f64(),
                    };
                }
            }
        }
        let s = self.solver.as_mut().expect("solver just built");
        s.solve();
        QpOutcome {
            status: s.solution.status,
            iterations: s.solution.iterations,
            time: t0.elapsed().as_secs_f64(),
        }
    }

    /// Makes the next structured solve start cold ([`QpSettings::warm_start`]): for a QP whose rows
    /// no longer mean what they meant at the last solve.
    pub fn forget_warm_start(&mut self) {
        if let Some(Some(ipm)) = &mut self.ipm {
            ipm.forget_solution();
        }
    }

    /// Replaces the linear term `q` of the loaded QP (its first `q.len()` entries).
    pub fn set_linear_term(&mut self, q: &[f64]) {
        self.q[..q.len()].copy_from_slice(q);
    }

    /// Re-solves the last loaded QP with a new constant vector `b` (second-order corrections) and
    /// optionally a new linear term `q`. Clarabel keeps its factorization structure.
    pub fn resolve_with_b(&mut self, q: Option<&[f64]>, b: &[f64]) -> QpOutcome {
        self.b[..b.len()].copy_from_slice(b);
        if let Some(q) = q {
            self.q[..q.len()].copy_from_slice(q);
        }
        if self.last_ipm {
            // Clarabel's copy of P and A may be stale: solve afresh.
            return self.solve();
        }
        let t0 = Instant::now();
        let Some(s) = self.solver.as_mut() else {
            return self.solve_clarabel();
        };
        if s.update_b(&self.b)
            .and_then(|_| s.update_q(&self.q))
            .is_err()
        {
            return self.solve_clarabel();
        }
        s.solve();
        QpOutcome {
            status: s.solution.status,
            iterations: s.solution.iterations,
            time: t0.elapsed().as_secs_f64(),
        }
    }

    /// Primal solution of the last solve (the step `Δ`, then slacks for the elastic QP).
    pub fn primal(&self) -> &[f64] {
        if self.last_ipm
            && let Some(Some(ipm)) = &self.ipm
        {
            return ipm.primal();
        }
        self.solver.as_ref().map_or(&[], |s| &s.solution.x)
    }
    /// Dual solution (constraint multipliers, Clarabel's sign convention) of the last solve.
    pub fn dual(&self) -> &[f64] {
        if self.last_ipm
            && let Some(Some(ipm)) = &self.ipm
        {
            return ipm.dual();
        }
        self.solver.as_ref().map_or(&[], |s| &s.solution.z)
    }
    /// Number of QP variables.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Number of QP rows.
    pub fn m(&self) -> usize {
        self.m
    }
}

fn diag_positions_upto(p: &CscMatrix<f64>, n: usize) -> Vec<usize> {
    (0..n)
        .map(|j| {
            (p.colptr[j]..p.colptr[j + 1])
                .find(|&k| p.rowval[k] == j)
                .expect("Hessian pattern holds the diagonal")
        })
        .collect()
}
