//! Failures on purpose, for the tests of the recovery paths (feature `fault-injection`, which only
//! the test builds enable). The counts are per thread, so that tests running side by side do not take
//! each other's failures: a solve runs its QPs on the calling thread.
use std::cell::Cell;

thread_local! {
    static CLARABEL_BREAKDOWNS: Cell<usize> = const { Cell::new(0) };
}

/// The next `n` Clarabel solves on this thread end in `NumericalError` without solving, as a
/// breakdown of its KKT factorization does.
pub fn break_next_clarabel_solves(n: usize) {
    CLARABEL_BREAKDOWNS.with(|c| c.set(n));
}

/// Clarabel solves still to be broken on this thread.
pub fn pending_clarabel_breakdowns() -> usize {
    CLARABEL_BREAKDOWNS.with(Cell::get)
}

/// Whether this Clarabel solve is to be broken (and counts it).
pub(crate) fn take_clarabel_breakdown() -> bool {
    CLARABEL_BREAKDOWNS.with(|c| {
        let n = c.get();
        c.set(n.saturating_sub(1));
        n > 0
    })
}
