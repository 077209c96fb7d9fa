//! Duplicated constraints, found when the problem is built: two equality rows that are the same
//! function (an error: the QP's equality rows would be rank-deficient; two such inequality rows get
//! a note, as they are harmless until active), and a terminal equality
//! that pins a state to one of its bounds (the bound is lifted at that node, with a note: the two
//! active rows would make the QP degenerate).
//!
//! User functions are opaque, so rows are compared by their values at a few fixed probe points:
//! two rows equal at three generic points are treated as the same function, and a row whose
//! differences along each node variable show one state with a constant slope is a selection
//! `a (x_j - c)` (checked for affinity at a second point).
use super::{Phase, Placement};
use crate::autodiff::{Eval, FunctionObject};
use crate::error::{OcpError, Result};
use crate::problem::Cone;

/// Probe points in `[0.2, 1.2)`: positive (so `sqrt`, `ln` of a state stay defined), distinct per
/// coordinate, deterministic.
fn probe(point: usize, nn: usize) -> Vec<f64> {
    (0..nn)
        .map(|i| {
            let t = ((i * 7919 + point * 104_729 + 13) % 1000) as f64 / 1000.0;
            0.2 + t
        })
        .collect()
}

fn eval_at(f: &dyn FunctionObject, z: &[f64], nx: usize, nu: usize) -> Vec<f64> {
    let mut out = vec![0.0; f.dim()];
    Eval::<f64>::eval(f, &z[..nx], &z[nx..nx + nu], &z[nx + nu..], &mut out);
    out
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

/// The equality rows at one node class of a phase, checked for duplicates.
struct Row<'a> {
    nonnegative: bool,
    term: &'a str,
    row: usize,
    values: [f64; 3],
}

pub(super) fn check(ph: &mut Phase, k: usize, np: usize, notes: &mut Vec<String>) -> Result<()> {
    let (nx, nu) = (ph.nx, ph.nu);
    let nn = nx + nu + np;
    let points: Vec<Vec<f64>> = (0..3).map(|q| probe(q, nn)).collect();
    for node in [Placement::Initial, Placement::Terminal] {
        let mut rows: Vec<Row> = Vec::new();
        for c in &ph.constraints {
            let nonnegative = match c.cone {
                Cone::Zero(_) => false,
                Cone::Nonnegative(_) => true,
                _ => continue,
            };
            // A term of a free duration reads one more input than the probes have.
            if c.reads_duration || !(c.placement == node || c.placement == Placement::Path) {
                continue;
            }
            let vals: Vec<Vec<f64>> = points.iter().map(|z| eval_at(&*c.f, z, nx, nu)).collect();
            for r in 0..c.f.dim() {
                let values = [vals[0][r], vals[1][r], vals[2][r]];
                // A constant row constrains nothing the probes can tell apart.
                let constant = close(values[0], values[1]) && close(values[0], values[2]);
                if constant || values.iter().any(|v| !v.is_finite()) {
                    continue;
                }
                if let Some(prev) = rows.iter().find(|p| {
                    p.nonnegative == nonnegative && (0..3).all(|q| close(p.values[q], values[q]))
                }) {
                    if nonnegative {
                        // Harmless while inactive, degenerate where active: reported, kept.
                        let note = format!(
                            "phase {k} ('{}'): inequality '{}' row {r} repeats '{}' row {} \
                             (kept; the QP's rows are degenerate where it is active)",
                            ph.name, c.name, prev.term, prev.row
                        );
                        if !notes.contains(&note) {
                            notes.push(note);
                        }
                        continue;
                    }
                    return Err(OcpError::InvalidValue {
                        what: format!("phase {k} ('{}'): equality '{}' row {r}", ph.name, c.name),
                        value: format!("same as '{}' row {}", prev.term, prev.row),
                        reason: "an equality given twice makes the QP's equality rows \
                                 rank-deficient; remove one"
                            .into(),
                    });
                }
                rows.push(Row {
                    nonnegative,
                    term: &c.name,
                    row: r,
                    values,
                });
            }
        }
    }
    let Some((lo, hi)) = ph.state_bounds.clone() else {
        return Ok(());
    };
    let mut exempt = Vec::new();
    for c in &ph.constraints {
        if !matches!(c.cone, Cone::Zero(_))
            || c.placement != Placement::Terminal
            || c.reads_duration
        {
            continue;
        }
        let z0 = &points[0];
        let g0 = eval_at(&*c.f, z0, nx, nu);
        let slopes: Vec<Vec<f64>> = (0..nn)
            .map(|i| {
                let mut z = z0.clone();
                z[i] += 1.0;
                eval_at(&*c.f, &z, nx, nu)
                    .iter()
                    .zip(&g0)
                    .map(|(a, b)| a - b)
                    .collect()
            })
            .collect();
        let g1 = eval_at(&*c.f, &points[1], nx, nu);
        for r in 0..c.f.dim() {
            let moving: Vec<usize> = (0..nn).filter(|&i| slopes[i][r] != 0.0).collect();
            let [j] = moving[..] else { continue };
            let a = slopes[j][r];
            // Affine in x_j: the second probe point must sit on the same line.
            if j >= nx || !close(g1[r], g0[r] + a * (points[1][j] - z0[j])) {
                continue;
            }
            let value = z0[j] - g0[r] / a;
            let (l, u) = (lo[j], hi[j]);
            let name = ph.state_name(j);
            if value < l - 1e-9 * (1.0 + l.abs()) || value > u + 1e-9 * (1.0 + u.abs()) {
                return Err(OcpError::InvalidValue {
                    what: format!(
                        "phase {k} ('{}'): terminal equality '{}' row {r}",
                        ph.name, c.name
                    ),
                    value: format!("{name} = {value}"),
                    reason: format!("outside the bounds [{l}, {u}] of {name}"),
                });
            }
            let at_bound = (l.is_finite() && close(value, l)) || (u.is_finite() && close(value, u));
            if at_bound && !exempt.contains(&j) {
                exempt.push(j);
                notes.push(format!(
                    "phase {k} ('{}'): the bound of {name} at {value} is lifted at the final node, \
                     where terminal equality '{}' pins {name} to it",
                    ph.name, c.name
                ));
            }
        }
    }
    ph.final_bound_exempt = exempt;
    Ok(())
}
