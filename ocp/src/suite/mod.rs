//! A benchmark suite of standard optimal control problems from the literature, written with the
//! crate's public API only (as a user would), each with its source and its known optimum; and the
//! runner that solves them under solver configurations and compares the configurations by
//! Dolan-Moré performance profiles.
//!
//! The problems cover free final times ([`problems::brachistochrone`], [`problems::zermelo`],
//! [`problems::moon_lander`]), state constraints ([`problems::bryson_denham`]), bang-bang arcs
//! ([`problems::moon_lander`], [`problems::min_time_parameter`]), stiff boundary layers
//! ([`problems::hypersensitive`]), nonlinear terminal equalities ([`problems::orbit_raising`]),
//! global parameters ([`problems::min_time_parameter`]), several linked phases
//! ([`problems::bryson_denham_two_phases`]), swing-ups from trivial guesses
//! ([`problems::cart_pole`]), bad scaling ([`problems::shuttle_reentry`]), second-order cones and
//! nonconvex obstacles ([`problems::car_obstacles`]) and Mayer costs of a free final time
//! ([`problems::hang_glider`], [`problems::brachistochrone`]). Nothing here is used by the solver:
//! the module only reads the API.
//!
//! ```no_run
//! use ocp::suite;
//! let problems = suite::all(&suite::Sizes::test());
//! let results = suite::run(&problems, &[suite::Configuration::default()]);
//! for r in &results {
//!     println!("{} {:?} {} its, error {:.1e}", r.problem, r.status, r.iterations, r.error);
//! }
//! ```
pub mod problems;

use serde::{Deserialize, Serialize};

use crate::{Guess, HessianMode, Problem, QpBackend, Sqp, SqpSettings};

/// The known optimum of a suite problem and the tolerance on the relative error
/// `|J - J*| / max(1, |J*|)` within which a solve counts as reaching it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Optimum {
    /// The optimal objective, `None` when no reference is recorded for this size.
    pub value: Option<f64>,
    /// Tolerance on the relative error.
    pub tolerance: f64,
    /// Whether the value is the continuous problem's (closed form or literature, so `tolerance`
    /// covers the discretization error) or another solver's optimum of the same discretization.
    pub same_discretization: bool,
}

impl Optimum {
    /// A closed-form or literature value of the continuous problem.
    pub fn closed_form(value: f64, tolerance: f64) -> Self {
        Self {
            value: Some(value),
            tolerance,
            same_discretization: false,
        }
    }
    /// Another solver's optimum of the same discretization at `n` intervals, from a table of
    /// `(N, J)`; relative tolerance 1e-6 (both solvers stop at a KKT tolerance of 1e-8 or better).
    pub fn reference(n: usize, table: &[(usize, f64)]) -> Self {
        Self {
            value: table.iter().find(|r| r.0 == n).map(|r| r.1),
            tolerance: 1e-6,
            same_discretization: true,
        }
    }
    /// The relative error of `objective` (NaN when no value is known).
    pub fn error(&self, objective: f64) -> f64 {
        match self.value {
            Some(v) => (objective - v).abs() / v.abs().max(1.0),
            None => f64::NAN,
        }
    }
}

/// One problem of the suite.
#[derive(Debug, Clone)]
pub struct SuiteProblem {
    /// Name and size, `family/N=n`.
    pub name: String,
    /// Where the problem and its optimum come from.
    pub source: &'static str,
    /// What makes it hard (free time, bang-bang, path constraints, ...).
    pub features: &'static str,
    /// The problem.
    pub problem: Problem,
    /// The starting point.
    pub guess: Guess,
    /// The known optimum.
    pub optimum: Optimum,
}

/// The interval counts of the suite: one per problem, and the sweep of the problems solved at
/// several sizes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sizes {
    /// Intervals of every problem.
    pub n: usize,
    /// The sizes of the swept problems (Bryson-Denham and the hypersensitive problem).
    pub sweep: Vec<usize>,
}

impl Sizes {
    /// Modest sizes for the debug test build: N = 40, no sweep.
    pub fn test() -> Self {
        Self {
            n: 40,
            sweep: Vec::new(),
        }
    }
    /// The runner's sizes: N = 100, the swept problems also at 50, 200, 500 and 1000.
    pub fn full() -> Self {
        Self {
            n: 100,
            sweep: vec![50, 200, 500, 1000],
        }
    }
}

/// Every problem of the suite at the given sizes, in the order of the list above.
pub fn all(sizes: &Sizes) -> Vec<SuiteProblem> {
    use problems::*;
    let n = sizes.n;
    let mut list = vec![
        van_der_pol(n),
        bryson_denham(n),
        hypersensitive(n.max(100)),
        zermelo(n),
        brachistochrone(n),
        moon_lander(n),
        orbit_raising(n),
        cart_pole(n),
        min_time_parameter(n),
        bryson_denham_two_phases(n),
        alp_rider(n),
        quadrotor(n),
        acrobot(n),
        hang_glider(n),
        shuttle_reentry(n),
        car_obstacles(n),
        chain_of_masses(n),
    ];
    // The sweep, without repeating the sizes above (the hypersensitive problem needs N >= 100).
    for &m in &sizes.sweep {
        if m != n {
            list.push(bryson_denham(m));
        }
        if m >= 100 && m != n.max(100) {
            list.push(hypersensitive(m));
        }
    }
    list
}

/// A solver configuration of the runner: a name and the settings it stands for.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Configuration {
    /// Short name (a row of the profile).
    pub name: String,
    /// The settings.
    pub settings: SqpSettings,
}

impl Default for Configuration {
    /// The default settings.
    fn default() -> Self {
        Self {
            name: "default".into(),
            settings: SqpSettings::default(),
        }
    }
}

impl Configuration {
    /// The configurations the runner knows by name: `default`, `gauss-newton` (Gauss-Newton
    /// Hessian), `clarabel` (Clarabel as the QP backend), `cold` (no QP warm start), `tight`
    /// (tolerances 1e-10), `inertia` ([`crate::Regularization::InertiaCorrection`]).
    pub fn named(name: &str) -> Option<Self> {
        let mut s = SqpSettings::default();
        match name {
            "default" => {}
            "gauss-newton" => s.hessian = HessianMode::GaussNewton,
            "clarabel" => s.qp.backend = QpBackend::Clarabel,
            "cold" => s.qp.warm_start = false,
            "tight" => {
                s.tol_stationarity = 1e-10;
                s.tol_feasibility = 1e-10;
                s.tol_complementarity = 1e-10;
            }
            "inertia" => {
                s.regularization = crate::Regularization::InertiaCorrection {
                    min_eigenvalue: 1e-8,
                }
            }
            _ => return None,
        }
        Some(Self {
            name: name.into(),
            settings: s,
        })
    }
    /// The names [`Configuration::named`] knows.
    pub const NAMES: &'static [&'static str] = &[
        "default",
        "gauss-newton",
        "clarabel",
        "cold",
        "tight",
        "inertia",
    ];
}

/// The outcome of one problem under one configuration.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunResult {
    /// Problem name.
    pub problem: String,
    /// Configuration name.
    pub configuration: String,
    /// The solver's status, as text (`Converged`, `MaxIterations`, ...).
    pub status: String,
    /// Its message.
    pub message: String,
    /// SQP iterations.
    pub iterations: usize,
    /// Final objective.
    pub objective: f64,
    /// The known optimum (None where not recorded).
    pub optimum: Option<f64>,
    /// Relative error to the optimum (NaN where unknown).
    pub error: f64,
    /// Its tolerance.
    pub tolerance: f64,
    /// Converged and within the tolerance of the known optimum (or converged where none is known).
    pub solved: bool,
    /// Wall-clock seconds of the SQP solve ([`Sqp::solve`]: the transcription and its workspaces are
    /// built before the clock starts, as a peer's records should time its solver call alone).
    pub seconds: f64,
}

/// Solves every problem under every configuration, one at a time (time measured around `solve`).
pub fn run(problems: &[SuiteProblem], configurations: &[Configuration]) -> Vec<RunResult> {
    let mut out = Vec::new();
    for c in configurations {
        for p in problems {
            out.push(solve(p, c));
        }
    }
    out
}

/// Solves one problem under one configuration.
pub fn solve(p: &SuiteProblem, c: &Configuration) -> RunResult {
    let mut sqp = Sqp::new(&p.problem, c.settings.clone());
    let start = std::time::Instant::now();
    let result = sqp.solve(&p.guess);
    let seconds = start.elapsed().as_secs_f64();
    match result {
        Ok(sol) => {
            let error = p.optimum.error(sol.objective);
            let converged = sol.status.is_converged();
            RunResult {
                problem: p.name.clone(),
                configuration: c.name.clone(),
                status: format!("{:?}", sol.status),
                message: sol.message,
                iterations: sol.iterations,
                objective: sol.objective,
                optimum: p.optimum.value,
                error,
                tolerance: p.optimum.tolerance,
                solved: converged && (error.is_nan() || error <= p.optimum.tolerance),
                seconds,
            }
        }
        Err(e) => RunResult {
            problem: p.name.clone(),
            configuration: c.name.clone(),
            status: "InputError".into(),
            message: e.to_string(),
            iterations: 0,
            objective: f64::NAN,
            optimum: p.optimum.value,
            error: f64::NAN,
            tolerance: p.optimum.tolerance,
            solved: false,
            seconds,
        },
    }
}

/// A Dolan-Moré performance profile: for each solver, `ρ(τ)` = the fraction of problems it solves
/// within a factor `τ` of the best solver's cost (time or iterations) on that problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    /// The solvers, in the order given.
    pub solvers: Vec<String>,
    /// For each solver, its sorted finite ratios `r_{p,s} = t_{p,s} / min_s t_{p,s}` (unsolved
    /// problems have none): `ρ_s(τ) = #{r <= τ} / problems`.
    pub ratios: Vec<Vec<f64>>,
    /// Number of problems.
    pub problems: usize,
}

impl Profile {
    /// The profile of `cost[s][p]` (`None` where solver `s` did not solve problem `p`).
    ///
    /// E. D. Dolan, J. J. Moré, Benchmarking optimization software with performance profiles,
    /// Math. Program. 91 (2002).
    pub fn new(solvers: Vec<String>, cost: &[Vec<Option<f64>>]) -> Self {
        let problems = cost.first().map_or(0, |c| c.len());
        let best: Vec<f64> = (0..problems)
            .map(|p| {
                cost.iter()
                    .filter_map(|c| c[p])
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let ratios = cost
            .iter()
            .map(|c| {
                let mut r: Vec<f64> = (0..problems)
                    .filter_map(|p| c[p].map(|t| t / best[p].max(f64::MIN_POSITIVE)))
                    .collect();
                r.sort_by(f64::total_cmp);
                r
            })
            .collect();
        Self {
            solvers,
            ratios,
            problems,
        }
    }
    /// `ρ_s(τ)`.
    pub fn rho(&self, s: usize, tau: f64) -> f64 {
        if self.problems == 0 {
            return 0.0;
        }
        self.ratios[s].iter().filter(|&&r| r <= tau).count() as f64 / self.problems as f64
    }
}
