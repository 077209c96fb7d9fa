//! The optimal control problem as the user states it: phases with their dynamics, costs, constraints
//! and bounds; global parameters; the initial state. Built once by [`ProblemBuilder`], then immutable.
mod cone;
mod duplicates;
mod function;
mod guess;
mod limits;
mod macros;

use std::sync::Arc;

pub use cone::Cone;
pub use function::{Affine, Dynamics, Function, TerminalFunction};
pub use guess::{Guess, PhaseGuess};
pub use limits::ProblemLimits;
pub(crate) use limits::mul;

use crate::autodiff::FunctionObject;
use crate::error::{OcpError, Result, check_bounds, check_vector};
use function::{TerminalMaker, dynamics_object, function_object, terminal_maker};

/// How the duration of a phase is decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Duration {
    /// A fixed duration in seconds.
    Fixed(f64),
    /// A decision variable within `[lower, upper]`, starting from `guess`.
    Free {
        /// Lower bound (> 0).
        lower: f64,
        /// Upper bound.
        upper: f64,
        /// Initial guess.
        guess: f64,
    },
}

impl Duration {
    /// The initial or fixed value.
    pub fn initial(&self) -> f64 {
        match *self {
            Duration::Fixed(t) => t,
            Duration::Free { guess, .. } => guess,
        }
    }
    /// Whether the duration is a decision variable.
    pub fn is_free(&self) -> bool {
        matches!(self, Duration::Free { .. })
    }
}

/// How controls vary over a shooting interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ControlParametrization {
    /// One control per interval, held constant (the default).
    #[default]
    PiecewiseConstant,
    /// Controls at the nodes, interpolated linearly over each interval (N+1 control nodes).
    PiecewiseLinear,
}

/// Whether a cost is a least-squares residual (Gauss-Newton Hessian available) or a general scalar.
#[derive(Debug, Clone)]
pub(crate) enum CostForm {
    /// `sum_k w_k r_k^2`.
    LeastSquares { weights: Vec<f64> },
    /// A scalar function (dimension 1), Hessian by second-order duals.
    General,
}

/// One cost term of a phase.
#[derive(Clone)]
pub(crate) struct CostTerm {
    pub name: String,
    pub f: Arc<dyn FunctionObject>,
    pub form: CostForm,
    /// A terminal term of a free duration: `f` reads `[x_N, u_N, p, T]` (see [`TerminalFunction`]).
    pub reads_duration: bool,
}

/// Where a node constraint applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Placement {
    /// Every node 0..=N of the phase.
    Path,
    /// The first node of the phase.
    Initial,
    /// The last node of the phase.
    Terminal,
}

/// One constraint term `g(x, u, p) ∈ cone` of a phase.
#[derive(Clone)]
pub(crate) struct ConstraintTerm {
    pub name: String,
    pub f: Arc<dyn FunctionObject>,
    pub cone: Cone,
    pub placement: Placement,
    /// A terminal constraint of a free duration: `f` reads `[x_N, u_N, p, T]`.
    pub reads_duration: bool,
}

/// A terminal term given as a [`TerminalFunction`], turned into a node function when the problem is
/// built (the duration a constant or the free variable by then).
#[derive(Clone)]
struct FinalTerm {
    name: String,
    dim: usize,
    make: TerminalMaker,
    /// `None` for a cost, the cone of a constraint.
    cone: Option<Cone>,
}

/// One phase (stage) of a multi-phase problem (thesis eq. 4.9): its own dynamics, number of shooting
/// intervals, duration, costs and constraints.
#[derive(Clone)]
pub struct Phase {
    pub(crate) name: String,
    pub(crate) dynamics: Arc<dyn FunctionObject>,
    pub(crate) nx: usize,
    pub(crate) nu: usize,
    pub(crate) np: usize,
    pub(crate) intervals: usize,
    pub(crate) substeps: usize,
    pub(crate) duration: Duration,
    pub(crate) controls: ControlParametrization,
    pub(crate) running: Vec<CostTerm>,
    pub(crate) terminal: Vec<CostTerm>,
    pub(crate) constraints: Vec<ConstraintTerm>,
    pub(crate) state_bounds: Option<(Vec<f64>, Vec<f64>)>,
    pub(crate) control_bounds: Option<(Vec<f64>, Vec<f64>)>,
    pub(crate) transition: Option<Arc<dyn FunctionObject>>,
    pub(crate) state_names: Vec<String>,
    pub(crate) control_names: Vec<String>,
    /// Bounds given by name, applied over the boxes when the problem is built.
    named_bounds: Vec<(String, f64, f64)>,
    /// Final values given by index or name, gathered into one terminal equality at build.
    final_values: Vec<(Var, f64)>,
    /// States whose box bound is not applied at the final node, because a terminal equality pins
    /// them to that bound (found when the problem is built).
    pub(crate) final_bound_exempt: Vec<usize>,
    /// Terminal terms that read the duration, placed at build.
    final_terms: Vec<FinalTerm>,
}

/// A variable named by index or by name in the helpers.
#[derive(Debug, Clone)]
enum Var {
    Index(usize),
    Name(String),
}

/// The constant 1 of [`Phase::minimize_time`]: as a running cost its RK4 quadrature is exactly the
/// duration.
struct One;
impl Function for One {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: crate::Scalar>(&self, _x: &[D], _u: &[D], _p: &[D], out: &mut [D]) {
        out[0] = D::from(1.0);
    }
    fn linear(&self) -> bool {
        true
    }
    fn derivatives(
        &self,
        _x: &[f64],
        _u: &[f64],
        _p: &[f64],
        grad: &mut [f64],
        hess: &mut [f64],
    ) -> Option<f64> {
        grad.fill(0.0);
        hess.fill(0.0);
        Some(1.0)
    }
}

impl std::fmt::Debug for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Phase")
            .field("name", &self.name)
            .field("nx", &self.nx)
            .field("nu", &self.nu)
            .field("intervals", &self.intervals)
            .field("substeps", &self.substeps)
            .field("duration", &self.duration)
            .finish_non_exhaustive()
    }
}

impl Phase {
    /// A phase with the given dynamics and number of shooting intervals; one RK4 step per interval and
    /// a fixed duration of 1 s until said otherwise.
    pub fn new(name: impl Into<String>, dynamics: impl Dynamics, intervals: usize) -> Self {
        let (nx, nu, np) = (dynamics.nx(), dynamics.nu(), dynamics.np());
        Self {
            name: name.into(),
            dynamics: dynamics_object(dynamics),
            nx,
            nu,
            np,
            intervals,
            substeps: 1,
            duration: Duration::Fixed(1.0),
            controls: ControlParametrization::PiecewiseConstant,
            running: Vec::new(),
            terminal: Vec::new(),
            constraints: Vec::new(),
            state_bounds: None,
            control_bounds: None,
            transition: None,
            state_names: Vec::new(),
            control_names: Vec::new(),
            named_bounds: Vec::new(),
            final_values: Vec::new(),
            final_bound_exempt: Vec::new(),
            final_terms: Vec::new(),
        }
    }

    /// RK4 steps per shooting interval.
    pub fn substeps(mut self, substeps: usize) -> Self {
        self.substeps = substeps;
        self
    }

    /// A fixed duration (seconds).
    pub fn duration(mut self, seconds: f64) -> Self {
        self.duration = Duration::Fixed(seconds);
        self
    }

    /// The duration becomes a decision variable in `[lower, upper]`, starting at `guess`
    /// (`upper` may be `f64::INFINITY`; `lower` must be > 0, so that the intervals keep a length).
    pub fn free_duration(mut self, lower: f64, upper: f64, guess: f64) -> Self {
        self.duration = Duration::Free {
            lower,
            upper,
            guess,
        };
        self
    }

    /// Piecewise-linear controls (N+1 control nodes) instead of piecewise-constant ones.
    pub fn piecewise_linear_controls(mut self) -> Self {
        self.controls = ControlParametrization::PiecewiseLinear;
        self
    }

    /// A running (Lagrange) least-squares cost `∫ sum_k w_k r_k(x, u, p)^2 dt` over the phase.
    pub fn running_least_squares(
        mut self,
        name: impl Into<String>,
        residual: impl Function,
        weights: &[f64],
    ) -> Self {
        self.running.push(CostTerm {
            name: name.into(),
            f: function_object(residual),
            form: CostForm::LeastSquares {
                weights: weights.to_vec(),
            },
            reads_duration: false,
        });
        self
    }

    /// A general running cost `∫ l(x, u, p) dt` (`l` of dimension 1).
    pub fn running_cost(mut self, name: impl Into<String>, l: impl Function) -> Self {
        self.running.push(CostTerm {
            name: name.into(),
            f: function_object(l),
            form: CostForm::General,
            reads_duration: false,
        });
        self
    }

    /// A terminal (Mayer) least-squares cost `sum_k w_k r_k(x_N, u_N, p)^2` at the phase's last node.
    pub fn terminal_least_squares(
        mut self,
        name: impl Into<String>,
        residual: impl Function,
        weights: &[f64],
    ) -> Self {
        self.terminal.push(CostTerm {
            name: name.into(),
            f: function_object(residual),
            form: CostForm::LeastSquares {
                weights: weights.to_vec(),
            },
            reads_duration: false,
        });
        self
    }

    /// A general terminal (Mayer) cost at the phase's last node (dimension 1). For a cost that
    /// reads the phase duration too, see [`Phase::final_cost`].
    pub fn terminal_cost(mut self, name: impl Into<String>, m: impl Function) -> Self {
        self.terminal.push(CostTerm {
            name: name.into(),
            f: function_object(m),
            form: CostForm::General,
            reads_duration: false,
        });
        self
    }

    fn constraint(
        mut self,
        name: impl Into<String>,
        g: impl Function,
        cone: Cone,
        placement: Placement,
    ) -> Self {
        self.constraints.push(ConstraintTerm {
            name: name.into(),
            f: function_object(g),
            cone,
            placement,
            reads_duration: false,
        });
        self
    }

    /// A path constraint `g(x_i, u_i, p) ∈ cone` at every node `i = 0..=N` of the phase.
    pub fn path_constraint(self, name: impl Into<String>, g: impl Function, cone: Cone) -> Self {
        self.constraint(name, g, cone, Placement::Path)
    }

    /// A constraint at the phase's first node.
    pub fn initial_constraint(self, name: impl Into<String>, g: impl Function, cone: Cone) -> Self {
        self.constraint(name, g, cone, Placement::Initial)
    }

    /// A constraint at the phase's last node (reading the duration too: [`Phase::final_constraint`]).
    pub fn terminal_constraint(
        self,
        name: impl Into<String>,
        g: impl Function,
        cone: Cone,
    ) -> Self {
        self.constraint(name, g, cone, Placement::Terminal)
    }

    /// A general terminal (Mayer) cost that also reads the phase duration: `m(x_N, u_N, T, p)`
    /// (dimension 1). With a free duration, `T` is the decision variable, with its first and second
    /// derivatives; with a fixed one, the constant. `final_cost("time", terminal!(1, |_x, _u, t,
    /// _p| [t]))` is minimum time.
    pub fn final_cost(mut self, name: impl Into<String>, m: impl TerminalFunction) -> Self {
        let (dim, make) = terminal_maker(m);
        self.final_terms.push(FinalTerm {
            name: name.into(),
            dim,
            make,
            cone: None,
        });
        self
    }

    /// A constraint `g(x_N, u_N, T, p) ∈ cone` at the phase's last node that also reads the phase
    /// duration (see [`Phase::final_cost`]).
    pub fn final_constraint(
        mut self,
        name: impl Into<String>,
        g: impl TerminalFunction,
        cone: Cone,
    ) -> Self {
        let (dim, make) = terminal_maker(g);
        self.final_terms.push(FinalTerm {
            name: name.into(),
            dim,
            make,
            cone: Some(cone),
        });
        self
    }

    /// Minimum time: adds the running cost `∫ 1 dt`, which RK4 integrates exactly to the duration
    /// (give the phase a [`Phase::free_duration`]).
    pub fn minimize_time(self) -> Self {
        self.running_cost("time", One)
    }

    /// Names the states, for [`Phase::bound`], [`Phase::final_value`] and error messages.
    /// Checked against `nx` when the problem is built.
    pub fn state_names(mut self, names: &[&str]) -> Self {
        self.state_names = names.iter().map(|n| n.to_string()).collect();
        self
    }

    /// Names the controls (see [`Phase::state_names`]).
    pub fn control_names(mut self, names: &[&str]) -> Self {
        self.control_names = names.iter().map(|n| n.to_string()).collect();
        self
    }

    /// Bounds one state (at every node) or one control, given by its name: `lower <= v <= upper`
    /// (infinities for one-sided bounds). Applied over [`Phase::state_bounds`] and
    /// [`Phase::control_bounds`] when the problem is built, which fails on an unknown name.
    pub fn bound(mut self, name: &str, lower: f64, upper: f64) -> Self {
        self.named_bounds.push((name.to_string(), lower, upper));
        self
    }

    /// Fixes every state at the phase's last node: `x_N = values` (a terminal equality named
    /// "final state").
    pub fn final_state(mut self, values: &[f64]) -> Self {
        self.final_values
            .extend(values.iter().enumerate().map(|(j, &v)| (Var::Index(j), v)));
        self
    }

    /// Fixes one state, given by its name, at the phase's last node (joins the "final state"
    /// equality). A final value equal to a bound of its state lifts that bound at the last node
    /// (the rows would duplicate each other); a value fixed twice is an error at build.
    pub fn final_value(mut self, name: &str, value: f64) -> Self {
        self.final_values.push((Var::Name(name.to_string()), value));
        self
    }

    /// Box bounds on the states at every node (use infinities for one-sided bounds).
    pub fn state_bounds(mut self, lower: &[f64], upper: &[f64]) -> Self {
        self.state_bounds = Some((lower.to_vec(), upper.to_vec()));
        self
    }

    /// Box bounds on the controls.
    pub fn control_bounds(mut self, lower: &[f64], upper: &[f64]) -> Self {
        self.control_bounds = Some((lower.to_vec(), upper.to_vec()));
        self
    }

    /// How this phase starts from the previous one: `x_0 = Φ(x_prev_end, u_prev_end, p)`.
    /// Without it the transition is state continuity (which needs equal state dimensions).
    pub fn transition(mut self, map: impl Function) -> Self {
        self.transition = Some(function_object(map));
        self
    }

    /// Phase name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The name of state `j`: its given name, or `x[j]`.
    pub fn state_name(&self, j: usize) -> String {
        self.state_names
            .get(j)
            .cloned()
            .unwrap_or_else(|| format!("x[{j}]"))
    }
    /// The name of control `j`: its given name, or `u[j]`.
    pub fn control_name(&self, j: usize) -> String {
        self.control_names
            .get(j)
            .cloned()
            .unwrap_or_else(|| format!("u[{j}]"))
    }
    /// Number of states.
    pub fn nx(&self) -> usize {
        self.nx
    }
    /// Number of controls.
    pub fn nu(&self) -> usize {
        self.nu
    }
    /// Number of shooting intervals.
    pub fn intervals(&self) -> usize {
        self.intervals
    }
    /// RK4 steps per interval.
    pub fn rk4_substeps(&self) -> usize {
        self.substeps
    }
    /// The duration setting.
    pub fn duration_spec(&self) -> Duration {
        self.duration
    }
    /// The control parametrization.
    pub fn control_parametrization(&self) -> ControlParametrization {
        self.controls
    }
    /// Number of control vectors stored for this phase (N or N+1).
    pub fn control_nodes(&self) -> usize {
        match self.controls {
            ControlParametrization::PiecewiseConstant => self.intervals,
            ControlParametrization::PiecewiseLinear => self.intervals + 1,
        }
    }

    /// Applies the helpers given by name or index (named bounds, final values) to the boxes and
    /// constraints; checks the names.
    fn resolve(&mut self, k: usize, np: usize) -> Result<()> {
        let who = |s: &str| format!("phase {k} ('{}'): {s}", self.name);
        for (what, names, n) in [
            ("state names", &self.state_names, self.nx),
            ("control names", &self.control_names, self.nu),
        ] {
            if !names.is_empty() && names.len() != n {
                return Err(OcpError::DimensionMismatch {
                    what: who(what),
                    expected: n,
                    got: names.len(),
                });
            }
            if let Some((i, dup)) = names
                .iter()
                .enumerate()
                .find(|(i, a)| names[..*i].contains(a))
            {
                return Err(OcpError::InvalidValue {
                    what: who(&format!("{what} entry {i}")),
                    value: dup.clone(),
                    reason: "given twice".into(),
                });
            }
        }
        let state_index = |name: &str| self.state_names.iter().position(|n| n == name);
        let unknown = |name: &str| OcpError::InvalidValue {
            what: who("variable name"),
            value: name.to_string(),
            reason: format!(
                "not a state ({}) nor a control ({})",
                self.state_names.join(", "),
                self.control_names.join(", ")
            ),
        };
        let named = std::mem::take(&mut self.named_bounds);
        for (name, lo, hi) in named {
            let (bounds, j, n) = if let Some(j) = state_index(&name) {
                (&mut self.state_bounds, j, self.nx)
            } else if let Some(j) = self.control_names.iter().position(|n| *n == name) {
                (&mut self.control_bounds, j, self.nu)
            } else {
                return Err(unknown(&name));
            };
            let (l, u) =
                bounds.get_or_insert_with(|| (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]));
            if l.len() == n && u.len() == n {
                l[j] = lo;
                u[j] = hi;
            }
        }
        for t in std::mem::take(&mut self.final_terms) {
            let (fixed, reads_duration) = match self.duration {
                Duration::Fixed(t) => (Some(t), false),
                Duration::Free { .. } => (None, true),
            };
            let f = (t.make)(fixed);
            debug_assert_eq!(f.dim(), t.dim);
            match t.cone {
                None => self.terminal.push(CostTerm {
                    name: t.name,
                    f,
                    form: CostForm::General,
                    reads_duration,
                }),
                Some(cone) => self.constraints.push(ConstraintTerm {
                    name: t.name,
                    f,
                    cone,
                    placement: Placement::Terminal,
                    reads_duration,
                }),
            }
        }
        let finals = std::mem::take(&mut self.final_values);
        if finals.is_empty() {
            return Ok(());
        }
        let mut picks: Vec<(usize, f64, f64)> = Vec::new();
        for (var, value) in finals {
            let j = match var {
                Var::Index(j) if j < self.nx => j,
                Var::Index(j) => {
                    return Err(OcpError::DimensionMismatch {
                        what: who("final state"),
                        expected: self.nx,
                        got: j + 1,
                    });
                }
                Var::Name(name) => state_index(&name).ok_or_else(|| unknown(&name))?,
            };
            crate::error::check_vector(
                &who(&format!("final value of {}", self.state_name(j))),
                &[value],
                1,
            )?;
            if picks.iter().any(|&(i, _, _)| i == j) {
                return Err(OcpError::InvalidValue {
                    what: who(&format!("final value of {}", self.state_name(j))),
                    value: value.to_string(),
                    reason: "the final value of this state is given twice".into(),
                });
            }
            picks.push((j, 1.0, -value));
        }
        picks.sort_by_key(|p| p.0);
        let rows = picks.len();
        let affine = Affine::select(self.nx + self.nu + np, &picks)?;
        self.constraints.push(ConstraintTerm {
            name: "final state".into(),
            f: function_object(affine),
            cone: Cone::Zero(rows),
            placement: Placement::Terminal,
            reads_duration: false,
        });
        Ok(())
    }

    fn validate(&self, k: usize, np: usize) -> Result<()> {
        let who = |s: &str| format!("phase {k} ('{}'): {s}", self.name);
        if self.intervals == 0 {
            return Err(OcpError::InvalidValue {
                what: who("intervals"),
                value: "0".into(),
                reason: "a phase needs at least one shooting interval".into(),
            });
        }
        if self.substeps == 0 {
            return Err(OcpError::InvalidValue {
                what: who("substeps"),
                value: "0".into(),
                reason: "at least one RK4 step per interval".into(),
            });
        }
        if self.nx == 0 {
            return Err(OcpError::InvalidValue {
                what: who("dynamics nx"),
                value: "0".into(),
                reason: "a phase needs at least one state".into(),
            });
        }
        if self.np != np {
            return Err(OcpError::DimensionMismatch {
                what: who("dynamics parameters (np)"),
                expected: np,
                got: self.np,
            });
        }
        match self.duration {
            Duration::Fixed(t) => {
                if !(t.is_finite() && t > 0.0) {
                    return Err(OcpError::InvalidValue {
                        what: who("duration"),
                        value: t.to_string(),
                        reason: "must be finite and > 0".into(),
                    });
                }
            }
            Duration::Free {
                lower,
                upper,
                guess,
            } => {
                check_bounds(&who("duration bounds"), &[lower], &[upper], 1)?;
                if !(lower > 0.0 && lower.is_finite()) {
                    return Err(OcpError::InvalidValue {
                        what: who("duration bounds"),
                        value: format!("[{lower}, {upper}]"),
                        reason: "a free duration needs 0 < lower <= upper (upper may be inf)"
                            .into(),
                    });
                }
                check_vector(&who("duration guess"), &[guess], 1)?;
                if guess < lower || guess > upper {
                    return Err(OcpError::InvalidValue {
                        what: who("duration guess"),
                        value: guess.to_string(),
                        reason: format!("outside its bounds [{lower}, {upper}]"),
                    });
                }
            }
        }
        for t in self.running.iter().chain(&self.terminal) {
            if let CostForm::LeastSquares { weights } = &t.form {
                check_vector(
                    &who(&format!("least-squares weights of '{}'", t.name)),
                    weights,
                    t.f.dim(),
                )?;
                if let Some((i, w)) = weights.iter().enumerate().find(|(_, w)| **w < 0.0) {
                    return Err(OcpError::InvalidValue {
                        what: who(&format!("least-squares weight {i} of '{}'", t.name)),
                        value: w.to_string(),
                        reason: "weights must be >= 0".into(),
                    });
                }
            } else if t.f.dim() != 1 {
                return Err(OcpError::DimensionMismatch {
                    what: who(&format!("general cost '{}' (must be scalar)", t.name)),
                    expected: 1,
                    got: t.f.dim(),
                });
            }
        }
        let nn = self.nx + self.nu + np;
        let dynamics_name = "dynamics".to_string();
        let declared = self
            .running
            .iter()
            .chain(&self.terminal)
            .map(|t| (&t.name, &t.f))
            .chain(self.constraints.iter().map(|c| (&c.name, &c.f)))
            .chain(std::iter::once((&dynamics_name, &self.dynamics)));
        for (name, f) in declared {
            if let Some(ins) = f.inputs() {
                let bad = ins
                    .iter()
                    .enumerate()
                    .find(|&(i, &j)| j >= nn || (i > 0 && ins[i - 1] >= j));
                if let Some((i, j)) = bad {
                    return Err(OcpError::InvalidValue {
                        what: who(&format!("declared input {i} of '{name}'")),
                        value: j.to_string(),
                        reason: format!(
                            "inputs must be increasing indices into [x, u, p] (length {nn})"
                        ),
                    });
                }
            }
        }
        for c in &self.constraints {
            if c.cone.dim() != c.f.dim() || c.cone.dim() == 0 {
                return Err(OcpError::DimensionMismatch {
                    what: who(&format!("constraint '{}' (cone vs function)", c.name)),
                    expected: c.cone.dim(),
                    got: c.f.dim(),
                });
            }
        }
        if let Some((l, u)) = &self.state_bounds {
            check_bounds(&who("state bounds"), l, u, self.nx)?;
        }
        if let Some((l, u)) = &self.control_bounds {
            check_bounds(&who("control bounds"), l, u, self.nu)?;
        }
        Ok(())
    }
}

/// Global parameters shared by all phases: decision variables with bounds and a guess.
#[derive(Debug, Clone, Default)]
pub(crate) struct Parameters {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub guess: Vec<f64>,
}

/// An immutable multi-phase optimal control problem. Working memory lives in the transcription's and
/// the solver's workspaces, never here.
#[derive(Clone, Debug)]
pub struct Problem {
    pub(crate) phases: Vec<Phase>,
    pub(crate) params: Parameters,
    pub(crate) initial_state: Option<Vec<f64>>,
    pub(crate) limits: ProblemLimits,
    pub(crate) notes: Vec<String>,
}

impl Problem {
    /// Starts a builder.
    pub fn builder() -> ProblemBuilder {
        ProblemBuilder::default()
    }
    /// The phases, in order.
    pub fn phases(&self) -> &[Phase] {
        &self.phases
    }
    /// Number of global parameters.
    pub fn np(&self) -> usize {
        self.params.guess.len()
    }
    /// The fixed initial state, if any.
    pub fn initial_state(&self) -> Option<&[f64]> {
        self.initial_state.as_deref()
    }
    /// Initial guess of the parameters.
    pub fn parameter_guess(&self) -> &[f64] {
        &self.params.guess
    }
    /// The size limits the problem was built with (also those of its transcription).
    pub fn limits(&self) -> &ProblemLimits {
        &self.limits
    }
    /// Bounds of the parameters `(lower, upper)`.
    pub fn parameter_bounds(&self) -> (&[f64], &[f64]) {
        (&self.params.lower, &self.params.upper)
    }
    /// What the builder changed in the problem as stated, one sentence each (a bound lifted where an
    /// equality pins the same state to it, say).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }
}

/// Builds and validates a [`Problem`].
#[derive(Default)]
pub struct ProblemBuilder {
    phases: Vec<Phase>,
    params: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    initial_state: Option<Vec<f64>>,
    limits: ProblemLimits,
}

impl ProblemBuilder {
    /// Appends a phase.
    pub fn phase(mut self, phase: Phase) -> Self {
        self.phases.push(phase);
        self
    }

    /// Global parameters with bounds and initial guess (all of the same length).
    pub fn parameters(mut self, lower: &[f64], upper: &[f64], guess: &[f64]) -> Self {
        self.params = Some((lower.to_vec(), upper.to_vec(), guess.to_vec()));
        self
    }

    /// Fixes the initial state `x(0) = x0` of the first phase (thesis eq. 4.9e).
    pub fn initial_state(mut self, x0: &[f64]) -> Self {
        self.initial_state = Some(x0.to_vec());
        self
    }

    /// Size limits checked by [`Self::build`] and by the transcription (default:
    /// [`ProblemLimits::default`]).
    pub fn limits(mut self, limits: ProblemLimits) -> Self {
        self.limits = limits;
        self
    }

    /// Validates every dimension and value and returns the immutable problem.
    ///
    /// # Errors
    /// A typed [`OcpError`] naming the phase, the term and the mismatch: no phases, zero intervals,
    /// wrong weight/bound/cone dimensions, NaN, inverted bounds, inconsistent transitions, unknown
    /// variable names, equalities given twice (see [`Problem::notes`] for what is fixed instead);
    /// [`OcpError::TooLarge`] when a size exceeds its [limit](Self::limits).
    pub fn build(mut self) -> Result<Problem> {
        if self.phases.is_empty() {
            return Err(OcpError::Structure(
                "a problem needs at least one phase".into(),
            ));
        }
        self.check_sizes()?;
        let (lower, upper, guess) = self.params.unwrap_or_default();
        let np = guess.len();
        check_bounds("parameter bounds", &lower, &upper, np)?;
        check_vector("parameter guess", &guess, np)?;
        for (i, g) in guess.iter().enumerate() {
            if *g < lower[i] || *g > upper[i] {
                return Err(OcpError::InvalidValue {
                    what: format!("parameter guess {i}"),
                    value: g.to_string(),
                    reason: format!("outside its bounds [{}, {}]", lower[i], upper[i]),
                });
            }
        }
        for (k, ph) in self.phases.iter_mut().enumerate() {
            ph.resolve(k, np)?;
        }
        let mut notes = Vec::new();
        for (k, ph) in self.phases.iter_mut().enumerate() {
            ph.validate(k, np)?;
            duplicates::check(ph, k, np, &mut notes)?;
        }
        for (k, ph) in self.phases.iter().enumerate() {
            if k > 0 {
                let prev = &self.phases[k - 1];
                match &ph.transition {
                    None if prev.nx != ph.nx => {
                        return Err(OcpError::DimensionMismatch {
                            what: format!(
                                "phase {k} ('{}'): state continuity from phase {} needs equal nx; give a transition map",
                                ph.name,
                                k - 1
                            ),
                            expected: prev.nx,
                            got: ph.nx,
                        });
                    }
                    Some(t) if t.dim() != ph.nx => {
                        return Err(OcpError::DimensionMismatch {
                            what: format!("phase {k} ('{}'): transition map output", ph.name),
                            expected: ph.nx,
                            got: t.dim(),
                        });
                    }
                    _ => {}
                }
            } else if ph.transition.is_some() {
                return Err(OcpError::Structure(format!(
                    "phase 0 ('{}') has a transition map but no previous phase",
                    ph.name
                )));
            }
        }
        if let Some(x0) = &self.initial_state {
            check_vector("initial state", x0, self.phases[0].nx)?;
        }
        Ok(Problem {
            phases: self.phases,
            params: Parameters {
                lower,
                upper,
                guess,
            },
            initial_state: self.initial_state,
            limits: self.limits,
            notes,
        })
    }

    /// The problem's own sizes against the limits: substeps and intervals per phase, intervals and
    /// RK4 steps in all, decision variables (in `u128`, so no product can overflow).
    fn check_sizes(&self) -> Result<()> {
        let l = &self.limits;
        let np = self.params.as_ref().map_or(0, |p| p.2.len());
        let (mut intervals, mut steps, mut variables) = (0u128, 0u128, np as u128);
        for (k, ph) in self.phases.iter().enumerate() {
            let who = |s: &str| format!("phase {k} ('{}'): {s}", ph.name);
            ProblemLimits::check(
                &who("substeps"),
                ph.substeps as u128,
                l.max_substeps,
                "max_substeps",
            )?;
            ProblemLimits::check(
                &who("intervals"),
                ph.intervals as u128,
                l.max_intervals,
                "max_intervals",
            )?;
            intervals += ph.intervals as u128;
            steps += mul(ph.intervals, ph.substeps);
            let nodes = ph.intervals as u128 + 1;
            let controls = ph.control_nodes() as u128;
            variables += nodes * ph.nx as u128
                + controls * ph.nu as u128
                + u128::from(ph.duration.is_free());
        }
        ProblemLimits::check(
            "shooting intervals over all phases",
            intervals,
            l.max_intervals,
            "max_intervals",
        )?;
        ProblemLimits::check(
            "RK4 steps over all intervals (intervals x substeps)",
            steps,
            l.max_rk4_steps,
            "max_rk4_steps",
        )?;
        ProblemLimits::check(
            "decision variables",
            variables,
            l.max_variables,
            "max_variables",
        )
    }
}
