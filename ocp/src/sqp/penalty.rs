//! The l1 merit's penalty `ν`: raised from the QP multipliers so that the QP step is a descent
//! direction of `φ = f + ν Σ viol`, and lowered again once the iterate is nearly feasible.
//!
//! A penalty that only grows keeps the largest multiplier estimate ever seen, typically from the
//! first iterations far from the solution. Near a feasible point such a `ν` makes the merit weigh the
//! second-order growth of the violation along the step far above the objective's decrease, so the
//! line search takes steps of 1e-3 and the SQP stalls (the brachistochrone under
//! [`crate::Regularization::InertiaCorrection`]: `ν` ≈ 240 against multipliers ≈ 0.3). The rule here
//! is the usual one for the l1 merit in SQP methods (Nocedal & Wright, Numerical Optimization, ch. 18;
//! SNOPT lets its penalties decrease likewise): `ν` stays above the multipliers' norm with a margin,
//! and may come down to that margin when the iterate is nearly feasible. Lowering `ν` to twice the multipliers keeps the QP step a
//! descent direction of the merit (the condition `ν ≥ ‖λ‖_D`); the factor `DECREASE_RATIO` between
//! the current and the new value keeps the penalty from oscillating with small changes of the
//! multipliers.

/// The margin of the penalty over the multipliers' dual norm, after a raise or a decrease.
const MARGIN: f64 = 2.0;
/// A raise happens when the multipliers reach this fraction of the penalty.
const RAISE_AT: f64 = 1.0 / 1.1;
/// A decrease happens only when the penalty is this many times its target.
const DECREASE_RATIO: f64 = 10.0;

/// The penalty for the next line search.
///
/// `lam_max` is the QP multipliers' dual norm (largest per cone block), `primal` the scaled primal
/// residual of the current iterate, `near_feasible` the residual below which the iterate counts as
/// nearly feasible and `floor` the smallest penalty ever used (the initial one).
pub(super) fn update(nu: f64, lam_max: f64, primal: f64, near_feasible: f64, floor: f64) -> f64 {
    let target = (MARGIN * lam_max).max(floor);
    let too_small = nu * RAISE_AT < lam_max;
    let too_large_when_feasible = primal <= near_feasible && nu > DECREASE_RATIO * target;
    if too_small || too_large_when_feasible {
        target
    } else {
        nu
    }
}

#[cfg(test)]
mod tests {
    use super::update;

    #[test]
    fn raises_above_the_multipliers() {
        // Multipliers above 1/1.1 of the penalty: raised to twice them, feasible or not.
        assert_eq!(update(1.0, 3.0, 1.0, 1e-4, 1.0), 6.0);
        assert_eq!(update(1.0, 3.0, 0.0, 1e-4, 1.0), 6.0);
        // Just below the raise threshold: kept.
        assert_eq!(update(10.0, 9.0, 1.0, 1e-4, 1.0), 10.0);
    }

    #[test]
    fn comes_down_only_when_nearly_feasible() {
        // The brachistochrone's stall: ν = 243 with multipliers 0.31 at a primal residual 1.2e-6.
        let nu = update(243.0, 0.31, 1.2e-6, 1e-4, 1.0);
        assert_eq!(
            nu, 1.0,
            "lowered to the floor (twice the multipliers is below it)"
        );
        assert_eq!(update(243.0, 5.0, 1.2e-6, 1e-4, 1.0), 10.0);
        // Infeasible: kept, whatever the multipliers.
        assert_eq!(update(243.0, 0.31, 1e-2, 1e-4, 1.0), 243.0);
        // Feasible but within the ratio of its target: kept (no oscillation with the multipliers).
        assert_eq!(update(50.0, 5.0, 0.0, 1e-4, 1.0), 50.0);
    }

    #[test]
    fn never_below_the_descent_condition() {
        // From any penalty at or above the floor (the solver starts at the floor), the result stays
        // at or above the multipliers (descent of the merit) and the floor.
        for &nu in &[1.0, 1.05, 30.0, 1e4] {
            for &lam in &[0.0, 0.2, 7.0, 1e3] {
                for &primal in &[0.0, 1e-6, 1.0] {
                    let next = update(nu, lam, primal, 1e-4, 1.0);
                    assert!(next >= lam, "ν {nu}, λ {lam}, primal {primal}: {next}");
                    assert!(next >= 1.0);
                }
            }
        }
    }
}
