//! Cones as data (Clarabel's convention): every constraint says `g(z) ∈ K` for one cone `K`.
use serde::{Deserialize, Serialize};

/// The cone a constraint function must lie in.
///
/// `SecondOrder(n)` reads `g_0 >= ||(g_1, ..., g_{n-1})||_2`, as Clarabel's `SecondOrderConeT(n)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum Cone {
    /// `g = 0` (equalities), of the given dimension.
    Zero(usize),
    /// `g >= 0` componentwise (inequalities).
    Nonnegative(usize),
    /// `g_0 >= ||g_1..||`, a Lorentz cone of the given dimension (at least 1).
    SecondOrder(usize),
}

impl Cone {
    /// Dimension of the cone.
    pub fn dim(&self) -> usize {
        match *self {
            Cone::Zero(n) | Cone::Nonnegative(n) | Cone::SecondOrder(n) => n,
        }
    }

    /// Order of the rows in the assembled problem: zero cones first, then nonnegative, then SOC.
    pub(crate) fn rank(&self) -> u8 {
        match self {
            Cone::Zero(_) => 0,
            Cone::Nonnegative(_) => 1,
            Cone::SecondOrder(_) => 2,
        }
    }

    /// A violation measure (0 when `g ∈ K`): l1 norm for zero cones, sum of negative parts for
    /// nonnegative cones, and `max(0, ||g_1..|| - g_0)` for Lorentz cones.
    pub fn violation(&self, g: &[f64]) -> f64 {
        match self {
            Cone::Zero(_) => g.iter().map(|v| v.abs()).sum(),
            Cone::Nonnegative(_) => g.iter().map(|v| (-v).max(0.0)).sum(),
            Cone::SecondOrder(_) => {
                let tail = g[1..].iter().map(|v| v * v).sum::<f64>().sqrt();
                (tail - g[0]).max(0.0)
            }
        }
    }

    /// The largest single violation (infinity norm analogue of [`Cone::violation`]).
    pub fn max_violation(&self, g: &[f64]) -> f64 {
        match self {
            Cone::Zero(_) => g.iter().fold(0.0, |m, v| m.max(v.abs())),
            Cone::Nonnegative(_) => g.iter().fold(0.0, |m, v| m.max(-v)),
            Cone::SecondOrder(_) => self.violation(g),
        }
    }
}
