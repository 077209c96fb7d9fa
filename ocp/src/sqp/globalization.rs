//! The watchdog of the SQP's l1-merit line search (Chamberlain, Powell, Lemaréchal and Pedersen 1982,
//! as IPOPT uses it with its filter): a run of short steps is the line search cutting steps that the
//! merit function rejects although they lead towards the solution (the Maratos effect near curved
//! constraints, a penalty far above the multipliers), and cutting them again at every iteration stalls
//! the solve (thousandths of the step for tens of iterations on the shuttle reentry). After
//! [`TRIGGER`] consecutive steps shorter than [`SHORT_STEP`] the next rejected full step is taken
//! anyway and the point before it kept; within [`TRIALS`] iterations the merit must fall below that
//! point's by the Armijo fraction of its predicted decrease, else the solve returns to the kept point
//! and takes the backtracking step from there (so the merit still decreases over every watchdog
//! round and the convergence of the monotone search is kept).
//!
//! The relaxed steps are taken only with [`super::SqpSettings::watchdog`] (off by default: on the
//! suite's problems at N = 100 no stall ended sooner with it, see that setting). Whatever the setting,
//! the count of short steps tightens the QP: after a short step the next QP is solved to the tightest
//! tolerance ([`crate::QpSettings::tol_gap_abs`]) instead of the adaptive one, since an inexact QP
//! solution is the other usual reason a step is not a descent direction.

/// Consecutive short steps that arm the watchdog (IPOPT's `watchdog_shortened_iter_trigger` is 10;
/// fewer iterations are lost to a stall here).
pub(super) const TRIGGER: usize = 3;

/// A step length below which a step counts as short.
pub(super) const SHORT_STEP: f64 = 0.1;

/// Iterations after a relaxed step within which the merit must have decreased enough.
pub(super) const TRIALS: usize = 3;

/// How the line search at the current iterate may end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Mode {
    /// Armijo's test (or the second-order correction) only.
    Monotone,
    /// A full step that fails Armijo's test is taken anyway (a relaxed step).
    Relaxed,
}

/// A step the line search ended with, for [`Watchdog::advance`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Taken {
    /// Its length.
    pub alpha: f64,
    /// Whether it failed Armijo's test and was taken as a relaxed step.
    pub relaxed: bool,
    /// Objective and l1 violation at the iterate it starts from.
    pub from: (f64, f64),
    /// Objective and l1 violation at the point it reaches.
    pub to: (f64, f64),
    /// The penalty of the merit function.
    pub penalty: f64,
    /// The Armijo fraction of the merit's predicted decrease (negative).
    pub decrease: f64,
}

/// The watchdog's state over one solve; the kept point is preallocated.
#[derive(Debug, Clone)]
pub(super) struct Watchdog {
    z: Vec<f64>,
    lam: Vec<f64>,
    /// Objective, violation and Armijo decrease of the kept point; `None` when no round is open.
    kept: Option<(f64, f64, f64)>,
    trials_left: usize,
    short_steps: usize,
    /// The solve has just returned to the kept point: its step is the monotone one.
    returned: bool,
    /// Rounds that ended by returning to the kept point, this solve.
    pub returns: usize,
}

impl Watchdog {
    /// A watchdog for `n` variables and `m` constraint rows.
    pub(super) fn new(n: usize, m: usize) -> Self {
        Self {
            z: vec![0.0; n],
            lam: vec![0.0; m],
            kept: None,
            trials_left: 0,
            short_steps: 0,
            returned: false,
            returns: 0,
        }
    }

    /// Forgets the last solve.
    pub(super) fn reset(&mut self) {
        self.kept = None;
        self.trials_left = 0;
        self.short_steps = 0;
        self.returned = false;
        self.returns = 0;
    }

    /// The line search's mode at the current iterate, for a watchdog that is `enabled`.
    pub(super) fn mode(&self, enabled: bool) -> Mode {
        if enabled && !self.returned && (self.kept.is_some() || self.short_steps >= TRIGGER) {
            Mode::Relaxed
        } else {
            Mode::Monotone
        }
    }

    /// Whether the next QP is solved to the tightest tolerance: the last step was short.
    pub(super) fn tight_qp(&self) -> bool {
        self.short_steps > 0
    }

    /// Moves the primal-dual point `(z, lam)` along the step (`z += alpha dz`, `lam = lam_qp`), or
    /// back to the kept point when a round fails. Returns whether it went back.
    pub(super) fn advance(
        &mut self,
        t: Taken,
        z: &mut [f64],
        lam: &mut [f64],
        dz: &[f64],
        lam_qp: &[f64],
    ) -> bool {
        self.returned = false;
        if t.relaxed && self.kept.is_none() {
            self.z.copy_from_slice(z);
            self.lam.copy_from_slice(lam);
            self.kept = Some((t.from.0, t.from.1, t.decrease));
            self.trials_left = TRIALS;
        }
        if t.alpha < SHORT_STEP {
            self.short_steps += 1;
        } else {
            self.short_steps = 0;
        }
        for (zj, dj) in z.iter_mut().zip(dz) {
            *zj += t.alpha * dj;
        }
        lam.copy_from_slice(lam_qp);
        let Some((f, v, decrease)) = self.kept else {
            return false;
        };
        let nu = t.penalty;
        if t.to.0 + nu * t.to.1 <= f + nu * v + decrease {
            // The round succeeded: the merit fell enough below the kept point's.
            self.kept = None;
            self.short_steps = 0;
            return false;
        }
        self.trials_left -= 1;
        if self.trials_left > 0 {
            return false;
        }
        z.copy_from_slice(&self.z);
        lam.copy_from_slice(&self.lam);
        self.kept = None;
        self.short_steps = 0;
        self.returned = true;
        self.returns += 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(alpha: f64, relaxed: bool, from: f64, to: f64) -> Taken {
        Taken {
            alpha,
            relaxed,
            from: (from, 0.0),
            to: (to, 0.0),
            penalty: 1.0,
            decrease: -0.1,
        }
    }

    #[test]
    fn short_steps_arm_it_and_a_failed_round_returns_to_the_kept_point() {
        let mut w = Watchdog::new(1, 1);
        let (mut z, mut lam) = ([0.0], [0.0]);
        for k in 0..TRIGGER {
            assert_eq!(w.mode(true), Mode::Monotone, "after {k} short steps");
            assert!(!w.advance(
                step(0.01, false, 10.0, 9.99),
                &mut z,
                &mut lam,
                &[1.0],
                &[2.0]
            ));
            assert!(w.tight_qp());
        }
        assert_eq!(w.mode(true), Mode::Relaxed);
        let kept = z[0];
        // A relaxed full step that raises the merit, then TRIALS - 1 more without enough decrease.
        assert!(!w.advance(
            step(1.0, true, 9.97, 12.0),
            &mut z,
            &mut lam,
            &[1.0],
            &[3.0]
        ));
        for _ in 1..TRIALS - 1 {
            assert_eq!(w.mode(true), Mode::Relaxed);
            assert!(!w.advance(
                step(1.0, true, 12.0, 11.0),
                &mut z,
                &mut lam,
                &[1.0],
                &[3.0]
            ));
        }
        assert!(w.advance(
            step(1.0, true, 11.0, 9.95),
            &mut z,
            &mut lam,
            &[1.0],
            &[3.0]
        ));
        // Back where the round started, multipliers included, and the next search is monotone.
        assert_eq!((z[0], lam[0]), (kept, 2.0));
        assert_eq!(w.mode(true), Mode::Monotone);
        assert_eq!(w.returns, 1);
    }

    #[test]
    fn a_round_whose_merit_falls_enough_keeps_its_steps() {
        let mut w = Watchdog::new(1, 1);
        let (mut z, mut lam) = ([0.0], [0.0]);
        for _ in 0..TRIGGER {
            w.advance(
                step(0.01, false, 10.0, 9.99),
                &mut z,
                &mut lam,
                &[1.0],
                &[0.0],
            );
        }
        assert!(!w.advance(
            step(1.0, true, 10.0, 10.5),
            &mut z,
            &mut lam,
            &[1.0],
            &[0.0]
        ));
        // 9.8 <= 10.0 - 0.1: the round succeeds, the watchdog is disarmed.
        assert!(!w.advance(step(1.0, true, 10.5, 9.8), &mut z, &mut lam, &[1.0], &[0.0]));
        assert!((z[0] - 2.03).abs() < 1e-12, "{}", z[0]);
        assert_eq!(w.mode(true), Mode::Monotone);
        assert!(!w.tight_qp());
        assert_eq!(w.returns, 0);
    }
}
