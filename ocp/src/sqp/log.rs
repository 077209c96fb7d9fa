//! The iteration log, in IPOPT's fixed-width style, written to any `io::Write`.
use std::io::Write;

use super::SqpInfo;

/// Writes the table header.
pub fn header(w: &mut dyn Write) -> std::io::Result<()> {
    writeln!(
        w,
        "iter    objective     inf_pr    inf_du    compl   lg(rg)  alpha   qp_it  time[ms]"
    )
}

/// Writes one row.
pub fn row(w: &mut dyn Write, i: &SqpInfo) -> std::io::Result<()> {
    let rg = if i.regularization > 0.0 {
        format!("{:6.1}", i.regularization.log10())
    } else {
        "     -".to_string()
    };
    writeln!(
        w,
        "{:4}{} {:14.7e} {:9.2e} {:9.2e} {:8.1e} {} {:6.2e} {:5} {:9.2}",
        i.iter,
        if i.elastic { "e" } else { " " },
        i.objective,
        i.residuals.primal,
        i.residuals.stationarity,
        i.residuals.complementarity,
        rg,
        i.step,
        i.qp_iterations,
        i.time * 1e3
    )
}
