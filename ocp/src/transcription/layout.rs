//! Where every decision variable lives in the NLP vector.
//!
//! Stage-ordered, phase after phase, so that the KKT matrix is banded apart from the parameters:
//!
//! ```text
//! phase k:  [T_k]  x_0 u_0  x_1 u_1  ...  x_{N-1} u_{N-1}  x_N  [u_N]
//! then:     p (global parameters)
//! ```
//! `T_k` is present only for a free duration, `u_N` only for piecewise-linear controls.
use serde::{Deserialize, Serialize};

use crate::problem::{ControlParametrization, Problem};

/// Variable offsets of one phase.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PhaseLayout {
    /// Index of the free duration, if any.
    pub duration: Option<usize>,
    /// Index of the first component of `x_0`.
    pub first_state: usize,
    /// Number of states.
    pub nx: usize,
    /// Number of controls.
    pub nu: usize,
    /// Number of shooting intervals `N`.
    pub intervals: usize,
    /// Number of control vectors (`N`, or `N + 1` for piecewise-linear controls).
    pub control_nodes: usize,
    /// One past the last variable of the phase.
    pub end: usize,
}

impl PhaseLayout {
    /// Index of the first component of node state `x_i`, `i = 0..=N`.
    pub fn state(&self, i: usize) -> usize {
        self.first_state + i * (self.nx + self.nu)
    }
    /// Index of the first component of control `u_i`.
    pub fn control(&self, i: usize) -> usize {
        self.state(i) + self.nx
    }
    /// The control used at node `i` by node functions (the last interval's at `i = N` when controls
    /// are piecewise constant).
    pub fn node_control(&self, i: usize) -> usize {
        self.control(i.min(self.control_nodes - 1))
    }
    /// Whether controls are interpolated linearly.
    pub fn piecewise_linear(&self) -> bool {
        self.control_nodes == self.intervals + 1
    }
}

/// The whole variable layout.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    /// One entry per phase.
    pub phases: Vec<PhaseLayout>,
    /// Index of the first global parameter.
    pub parameters: usize,
    /// Number of global parameters.
    pub np: usize,
    /// Total number of variables.
    pub n: usize,
}

impl Layout {
    /// Computes the layout of a problem.
    pub fn new(problem: &Problem) -> Self {
        let mut off = 0;
        let phases = problem
            .phases()
            .iter()
            .map(|ph| {
                let duration = ph.duration_spec().is_free().then(|| {
                    off += 1;
                    off - 1
                });
                let control_nodes = match ph.control_parametrization() {
                    ControlParametrization::PiecewiseConstant => ph.intervals(),
                    ControlParametrization::PiecewiseLinear => ph.intervals() + 1,
                };
                let first_state = off;
                off += ph.intervals() * (ph.nx() + ph.nu()) + ph.nx();
                if control_nodes > ph.intervals() {
                    off += ph.nu();
                }
                PhaseLayout {
                    duration,
                    first_state,
                    nx: ph.nx(),
                    nu: ph.nu(),
                    intervals: ph.intervals(),
                    control_nodes,
                    end: off,
                }
            })
            .collect();
        let np = problem.np();
        Self {
            phases,
            parameters: off,
            np,
            n: off + np,
        }
    }

    /// Local variables of interval `i` of phase `k`: `[x_i, u_i, (u_{i+1}), (T), p]`.
    pub fn interval_vars(&self, k: usize, i: usize, out: &mut Vec<usize>) {
        let ph = &self.phases[k];
        out.clear();
        out.extend(ph.state(i)..ph.state(i) + ph.nx);
        out.extend(ph.control(i)..ph.control(i) + ph.nu);
        if ph.piecewise_linear() {
            out.extend(ph.control(i + 1)..ph.control(i + 1) + ph.nu);
        }
        out.extend(ph.duration);
        out.extend(self.parameters..self.parameters + self.np);
    }

    /// Local variables of node `i` of phase `k`: `[x_i, u(i), p]`. Node `i = N + 1` stands for the
    /// final node as the terminal terms that read a free duration see it: `[x_N, u(N), p, T]`.
    pub fn node_vars(&self, k: usize, i: usize, out: &mut Vec<usize>) {
        let ph = &self.phases[k];
        let n = i.min(ph.intervals);
        out.clear();
        out.extend(ph.state(n)..ph.state(n) + ph.nx);
        let c = ph.node_control(n);
        out.extend(c..c + ph.nu);
        out.extend(self.parameters..self.parameters + self.np);
        if i > ph.intervals {
            out.extend(ph.duration);
        }
    }
}
