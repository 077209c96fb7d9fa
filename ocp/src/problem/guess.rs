//! Initial guesses (and warm starts): node states, controls, durations and parameters.
use serde::{Deserialize, Serialize};

use super::{ControlParametrization, Problem};
use crate::error::{OcpError, Result, check_vector};

/// The guess for one phase. States may be discontinuous at the nodes: multiple shooting closes the gaps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PhaseGuess {
    /// `N + 1` node states.
    pub states: Vec<Vec<f64>>,
    /// `N` (piecewise-constant) or `N + 1` (piecewise-linear) controls.
    pub controls: Vec<Vec<f64>>,
    /// Phase duration (used only as the starting point of a free duration).
    pub duration: f64,
}

/// A full initial guess.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Guess {
    /// One entry per phase.
    pub phases: Vec<PhaseGuess>,
    /// Global parameters.
    pub parameters: Vec<f64>,
}

fn clip(v: f64, b: Option<&(Vec<f64>, Vec<f64>)>, i: usize) -> f64 {
    match b {
        Some((l, u)) => v.max(l[i]).min(u[i]),
        None => v,
    }
}

/// Whether `v` lies outside `[l, u]` by more than rounding (a relative 1e-9).
fn beyond(v: f64, l: f64, u: f64) -> bool {
    v < l - 1e-9 * (1.0 + l.abs()) || v > u + 1e-9 * (1.0 + u.abs())
}

/// The first entry of `v` outside its box, as an error naming the phase, the variable and the node.
fn outside(
    k: usize,
    ph: &super::Phase,
    what: &str,
    v: &[f64],
    bounds: Option<&(Vec<f64>, Vec<f64>)>,
    name: impl Fn(usize) -> String,
) -> Result<()> {
    let Some((l, u)) = bounds else {
        return Ok(());
    };
    match (0..v.len()).find(|&j| beyond(v[j], l[j], u[j])) {
        None => Ok(()),
        Some(j) => Err(OcpError::InvalidValue {
            what: format!("guess: phase {k} ('{}') {} {what}", ph.name, name(j)),
            value: v[j].to_string(),
            reason: format!("outside its bounds [{}, {}]", l[j], u[j]),
        }),
    }
}

impl Guess {
    /// A default guess: every node at the fixed initial state (or zero), clipped into the state
    /// bounds; zero controls clipped into the control bounds; the durations' initial values.
    pub fn new(problem: &Problem) -> Self {
        let phases = problem
            .phases
            .iter()
            .map(|ph| {
                let x: Vec<f64> = (0..ph.nx)
                    .map(|i| {
                        let base = problem
                            .initial_state
                            .as_ref()
                            .filter(|x0| x0.len() == ph.nx)
                            .map_or(0.0, |x0| x0[i]);
                        clip(base, ph.state_bounds.as_ref(), i)
                    })
                    .collect();
                let u: Vec<f64> = (0..ph.nu)
                    .map(|i| clip(0.0, ph.control_bounds.as_ref(), i))
                    .collect();
                PhaseGuess {
                    states: vec![x; ph.intervals + 1],
                    controls: vec![u; ph.control_nodes()],
                    duration: ph.duration.initial(),
                }
            })
            .collect();
        Self {
            phases,
            parameters: problem.params.guess.clone(),
        }
    }

    /// Checks every dimension and value against the problem.
    ///
    /// # Errors
    /// [`OcpError::DimensionMismatch`] or [`OcpError::NotFinite`] naming the phase, node and field;
    /// [`OcpError::InvalidValue`] naming the variable (by its name, see [`super::Phase::state_names`])
    /// and the node of a value outside its bounds (beyond a relative 1e-9 of rounding).
    pub fn validate(&self, problem: &Problem) -> Result<()> {
        if self.phases.len() != problem.phases.len() {
            return Err(OcpError::DimensionMismatch {
                what: "guess: number of phases".into(),
                expected: problem.phases.len(),
                got: self.phases.len(),
            });
        }
        check_vector("guess: parameters", &self.parameters, problem.np())?;
        for (j, &v) in self.parameters.iter().enumerate() {
            let (l, u) = (problem.params.lower[j], problem.params.upper[j]);
            if beyond(v, l, u) {
                return Err(OcpError::InvalidValue {
                    what: format!("guess: parameter {j}"),
                    value: v.to_string(),
                    reason: format!("outside its bounds [{l}, {u}]"),
                });
            }
        }
        for (k, (g, ph)) in self.phases.iter().zip(&problem.phases).enumerate() {
            if g.states.len() != ph.intervals + 1 {
                return Err(OcpError::DimensionMismatch {
                    what: format!("guess: phase {k} ('{}') number of node states", ph.name),
                    expected: ph.intervals + 1,
                    got: g.states.len(),
                });
            }
            let nc = match ph.controls {
                ControlParametrization::PiecewiseConstant => ph.intervals,
                ControlParametrization::PiecewiseLinear => ph.intervals + 1,
            };
            if g.controls.len() != nc {
                return Err(OcpError::DimensionMismatch {
                    what: format!("guess: phase {k} ('{}') number of controls", ph.name),
                    expected: nc,
                    got: g.controls.len(),
                });
            }
            for (i, x) in g.states.iter().enumerate() {
                check_vector(
                    &format!("guess: phase {k} ('{}') state {i}", ph.name),
                    x,
                    ph.nx,
                )?;
            }
            for (i, u) in g.controls.iter().enumerate() {
                check_vector(
                    &format!("guess: phase {k} ('{}') control {i}", ph.name),
                    u,
                    ph.nu,
                )?;
            }
            for (i, x) in g.states.iter().enumerate() {
                outside(
                    k,
                    ph,
                    &format!("at node {i}"),
                    x,
                    ph.state_bounds.as_ref(),
                    |j| ph.state_name(j),
                )?;
            }
            for (i, u) in g.controls.iter().enumerate() {
                outside(
                    k,
                    ph,
                    &format!("at node {i}"),
                    u,
                    ph.control_bounds.as_ref(),
                    |j| ph.control_name(j),
                )?;
            }
            check_vector(
                &format!("guess: phase {k} ('{}') duration", ph.name),
                &[g.duration],
                1,
            )?;
            if let crate::Duration::Free { lower, upper, .. } = ph.duration {
                let b = (vec![lower], vec![upper]);
                outside(k, ph, "duration", &[g.duration], Some(&b), |_| "T".into())?;
            }
            if g.duration <= 0.0 {
                return Err(OcpError::InvalidValue {
                    what: format!("guess: phase {k} ('{}') duration", ph.name),
                    value: g.duration.to_string(),
                    reason: "must be > 0".into(),
                });
            }
        }
        Ok(())
    }
}
