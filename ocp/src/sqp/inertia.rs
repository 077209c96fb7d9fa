//! Inertia correction of the whole QP (Wächter and Biegler 2006, IPOPT's Algorithm IC), for the
//! Hessians [`super::convexify`] does not cover: free durations, global parameters, several phases,
//! and iterates where its Riccati test fails.
//!
//! The QP needs its Hessian positive definite only on the null space of its equality rows (the
//! dynamics, the gaps and the equality constraints), not everywhere: per-block eigenvalue projection
//! changes the curvature along the dynamics even where the reduced Hessian is already positive
//! definite, and the SQP then converges linearly. Here the exact Hessian is kept whenever the
//! equality-constrained KKT matrix has the right inertia (read off the structured interior point's
//! own LDLᵀ, see [`ConicQp::convex_on_equalities`]); otherwise the smallest shift `γ I` of IPOPT's
//! search that gives it is added. Near a solution where the reduced Hessian is positive definite
//! `γ = 0`: Newton steps, superlinear convergence.
use crate::qp::ConicQp;
use crate::transcription::{Transcription, Workspace};

/// IPOPT's first trial shift `δ̄_w⁰` (its `first_hessian_perturbation`).
const FIRST_SHIFT: f64 = 1e-4;
/// Growth of the trial shift when the last iteration needed none (`κ̄_w⁺`) ...
const FIRST_GROWTH: f64 = 100.0;
/// ... and when it needed one (`κ_w⁺`).
const GROWTH: f64 = 8.0;
/// The next iteration's first trial is the last shift times this (`κ_w⁻`).
const DECREASE: f64 = 1.0 / 3.0;
/// Smallest trial shift (`δ_w^min`).
const MIN_SHIFT: f64 = 1e-20;
/// Largest trial shift: beyond it the QP is given the per-block projection instead.
const MAX_SHIFT: f64 = 1e10;

/// Steps shorter than this, taken along an inertia-corrected Hessian, pause the correction ...
const SHORT_STEP: f64 = 0.5;
/// ... until this many consecutive full steps of the per-block projection (also at the start of a
/// solve). Measured on the suite at N = 100 (1, 2, 3 full steps): 3 gave the fewest iterations on
/// the quadrotor (19, 17, 9), orbit raising (37, 17, 13) and the car (9, 8, 7), the same on the hang
/// glider (8, 9, 9).
const RESUME_AFTER: u32 = 3;

/// The search's state: the diagonal slots of the Hessian, the last shift and whether the correction
/// is paused.
///
/// A QP that is convex on its equality rows only may still give a poor step far from a solution: a
/// reduced Hessian that is barely positive definite makes the step long and the line search cut it
/// to a few thousandths, iteration after iteration (the brachistochrone, the car among obstacles).
/// So a step shorter than [`SHORT_STEP`] along a corrected Hessian pauses the correction, and the
/// per-block projection (shorter steps, linear convergence) runs until it gives [`RESUME_AFTER`]
/// full steps; the exact Hessian then takes over again for the superlinear end game.
#[derive(Debug, Clone)]
pub(crate) struct InertiaCorrection {
    diagonal: Vec<usize>,
    last: f64,
    paused: bool,
    /// Consecutive full steps of the per-block projection while paused.
    full_steps: u32,
    /// The current QP's Hessian came from [`Self::apply`] (it need not be PSD).
    pub(crate) in_use: bool,
}

impl InertiaCorrection {
    /// The diagonal slots of `tr`'s Hessian pattern (every diagonal entry is in the pattern).
    pub(crate) fn new(tr: &Transcription) -> Self {
        let h = tr.hessian_pattern();
        let diagonal = (0..h.ncols)
            .filter_map(|c| {
                let rows = &h.rowval[h.colptr[c]..h.colptr[c + 1]];
                rows.binary_search(&c).ok().map(|i| h.colptr[c] + i)
            })
            .collect();
        Self {
            diagonal,
            last: 0.0,
            paused: true,
            full_steps: 0,
            in_use: false,
        }
    }

    /// Forgets the last shift and any pause (a new solve).
    pub(crate) fn reset(&mut self) {
        self.last = 0.0;
        self.paused = true;
        self.full_steps = 0;
        self.in_use = false;
    }

    /// Records the step length the line search accepted for the current QP's Hessian.
    pub(crate) fn record_step(&mut self, alpha: f64) {
        if self.in_use {
            self.paused = alpha < SHORT_STEP;
            self.full_steps = 0;
        } else if alpha >= 1.0 {
            self.full_steps += 1;
            self.paused = self.full_steps < RESUME_AFTER;
        } else {
            self.full_steps = 0;
        }
    }

    /// Adds to the assembled exact Hessian in `ws` the smallest shift `γ I` of the search for which
    /// the QP is strictly convex on its equality rows, and returns `γ` (0: the Hessian is kept).
    /// Loads the QP from `ws` for each test. `None` while paused; with `ws.hessian` to be re-assembled, when the
    /// test is unavailable (Clarabel backend, unsupported cones, a non-finite factorization) or no
    /// shift up to [`MAX_SHIFT`] passes.
    pub(crate) fn apply(&mut self, ws: &mut Workspace, qp: &mut ConicQp) -> Option<f64> {
        self.in_use = false;
        if self.paused {
            return None;
        }
        qp.load(ws, 0.0, 0.0);
        if qp.convex_on_equalities()? {
            self.last = 0.0;
            self.in_use = true;
            return Some(0.0);
        }
        let mut shift = if self.last == 0.0 {
            FIRST_SHIFT
        } else {
            (DECREASE * self.last).max(MIN_SHIFT)
        };
        let mut added = 0.0;
        loop {
            for &d in &self.diagonal {
                ws.hessian[d] += shift - added;
            }
            added = shift;
            qp.load(ws, 0.0, 0.0);
            if qp.convex_on_equalities()? {
                self.last = shift;
                self.in_use = true;
                return Some(shift);
            }
            shift *= if self.last == 0.0 {
                FIRST_GROWTH
            } else {
                GROWTH
            };
            if shift > MAX_SHIFT {
                return None;
            }
        }
    }
}
