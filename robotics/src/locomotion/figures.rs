//! SVG figures of locomotion solutions: CoM, CoM velocity and angular momentum against time, one panel
//! per quantity and axis (thesis Fig. 4.8), several solutions overlaid (e.g. wrench vs forces).
use std::io::Write;

use super::LocomotionSolution;
use super::report::for_each_node;

const COLORS: [&str; 4] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"];

/// Writes the 3x3 grid (rows: c (m), c_dot (m/s), L (kg m²/s); columns x, y, z). `mass` converts the
/// per-unit-mass momentum of the state to SI. Each series is `(label, solution)`.
///
/// # Errors
/// I/O errors of the writer.
pub fn write_state_svg(
    series: &[(&str, &LocomotionSolution)],
    mass: f64,
    w: &mut dyn Write,
) -> std::io::Result<()> {
    let (pw, ph, ml, mt, gap) = (300.0, 170.0, 60.0, 30.0, 40.0);
    let width = ml + 3.0 * (pw + gap);
    let height = mt + 3.0 * (ph + gap) + 20.0;
    // Collect (t, 9 values) per series.
    let data: Vec<Vec<(f64, [f64; 9])>> = series
        .iter()
        .map(|(_, s)| {
            let mut v = Vec::new();
            for_each_node(s, |_, _, t, x, _| {
                let mut y = [0.0; 9];
                y.copy_from_slice(&x[..9]);
                for l in &mut y[6..9] {
                    *l *= mass;
                }
                v.push((t, y));
            });
            v
        })
        .collect();
    writeln!(
        w,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="11">"#
    )?;
    writeln!(w, r#"<rect width="100%" height="100%" fill="white"/>"#)?;
    let rows = ["c [m]", "c_dot [m/s]", "L [kg m^2/s]"];
    let cols = ["x", "y", "z"];
    let t_max = data
        .iter()
        .flat_map(|d| d.last().map(|p| p.0))
        .fold(1e-9_f64, f64::max);
    for r in 0..3 {
        for c in 0..3 {
            let q = 3 * r + c;
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for d in &data {
                for (_, y) in d {
                    lo = lo.min(y[q]);
                    hi = hi.max(y[q]);
                }
            }
            if !(hi - lo).is_normal() || hi - lo < 1e-9 {
                lo -= 0.5;
                hi += 0.5;
            }
            let pad = 0.05 * (hi - lo);
            let (lo, hi) = (lo - pad, hi + pad);
            let x0 = ml + c as f64 * (pw + gap);
            let y0 = mt + r as f64 * (ph + gap);
            writeln!(
                w,
                r#"<rect x="{x0}" y="{y0}" width="{pw}" height="{ph}" fill="none" stroke="gray"/>"#
            )?;
            writeln!(
                w,
                r#"<text x="{}" y="{}" text-anchor="middle">{} {}</text>"#,
                x0 + pw / 2.0,
                y0 - 6.0,
                rows[r],
                cols[c]
            )?;
            writeln!(
                w,
                r#"<text x="{}" y="{}" text-anchor="end">{hi:.3}</text><text x="{}" y="{}" text-anchor="end">{lo:.3}</text>"#,
                x0 - 4.0,
                y0 + 10.0,
                x0 - 4.0,
                y0 + ph
            )?;
            writeln!(
                w,
                r#"<text x="{}" y="{}" text-anchor="end">{t_max:.1} s</text>"#,
                x0 + pw,
                y0 + ph + 14.0
            )?;
            for (si, d) in data.iter().enumerate() {
                let pts: Vec<String> = d
                    .iter()
                    .map(|(t, y)| {
                        format!(
                            "{:.2},{:.2}",
                            x0 + pw * t / t_max,
                            y0 + ph * (hi - y[q]) / (hi - lo)
                        )
                    })
                    .collect();
                writeln!(
                    w,
                    r#"<polyline fill="none" stroke="{}" stroke-width="1.3" points="{}"/>"#,
                    COLORS[si % COLORS.len()],
                    pts.join(" ")
                )?;
            }
        }
    }
    for (si, (label, _)) in series.iter().enumerate() {
        writeln!(
            w,
            r#"<text x="{}" y="{}" fill="{}">{label}</text>"#,
            ml + 120.0 * si as f64,
            height - 8.0,
            COLORS[si % COLORS.len()]
        )?;
    }
    writeln!(w, "</svg>")
}
