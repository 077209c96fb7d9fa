//! The LIPM cross-section of the CWC and its approximations (thesis Fig. 4.7).
//!
//! With zero angular-momentum rate and zero vertical CoM acceleration, eq. (4.5) gives the wrench as an
//! affine function of the horizontal CoM acceleration `a = (a_x, a_y)` for a CoM at `c`:
//! `y(a) = m (a_x, a_y, g, c x (a_x, a_y, g))`. Each cone's section is the convex set of accelerations `a`
//! whose wrench it contains. On flat ground this is the ZMP picture: the ZMP is `c_xy - (c_z / g) a`, so
//! the section is the support region mirrored about the CoM and scaled by `g / c_z`. The boundary is found
//! along rays from `a = 0` (standing still): one conic program per direction for the exact and linearized
//! CWC, a bisection on the closed-form margin for the Lorentz cones.
use serde::{Deserialize, Serialize};

use super::escape;
use crate::cwc::validation::GRAVITY;
use crate::cwc::{CwcError, ExactCwc, LinearCwc, LorentzApproximation, WrenchRays};

/// `(base, dir) -> max r` with `base + r dir` in a cone.
type RayScale<'a> = dyn Fn(&[f64; 6], &[f64; 6]) -> Result<f64, CwcError> + 'a;

/// What to compute.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SectionSettings {
    /// Mass (kg).
    pub mass: f64,
    /// CoM position (m).
    pub com: [f64; 3],
    /// Number of directions around `a = 0`.
    pub directions: usize,
    /// Largest acceleration searched (m/s^2): sections are clipped to it.
    pub r_max: f64,
    /// Inner factors to draw.
    pub alphas: Vec<f64>,
}

/// One closed curve of the section (accelerations in m/s^2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SectionCurve {
    /// Legend label.
    pub label: String,
    /// Boundary points `(a_x, a_y)`, one per direction; empty if `a = 0` is outside the cone.
    pub points: Vec<[f64; 2]>,
}

fn cross(c: &[f64; 3], f: &[f64; 3]) -> [f64; 3] {
    [
        c[1] * f[2] - c[2] * f[1],
        c[2] * f[0] - c[0] * f[2],
        c[0] * f[1] - c[1] * f[0],
    ]
}

fn wrench(m: f64, c: &[f64; 3], f: [f64; 3]) -> [f64; 6] {
    let f = [m * f[0], m * f[1], m * f[2]];
    let t = cross(c, &f);
    [f[0], f[1], f[2], t[0], t[1], t[2]]
}

/// Computes the section curves: exact, linearized, outer (alpha = 1), then each inner factor.
///
/// # Errors
/// [`CwcError::InvalidParameter`] for fewer than 8 directions, a non-positive mass or `r_max`, or a bad
/// alpha; membership set-up errors.
pub fn lipm_section(
    rays: &WrenchRays,
    approx: &LorentzApproximation,
    s: &SectionSettings,
) -> Result<Vec<SectionCurve>, CwcError> {
    if s.directions < 8 {
        return Err(CwcError::InvalidParameter {
            field: "directions",
            value: s.directions as f64,
            reason: "need at least 8",
        });
    }
    if !(s.mass.is_finite() && s.mass > 0.0 && s.r_max.is_finite() && s.r_max > 0.0) {
        return Err(CwcError::InvalidParameter {
            field: "mass/r_max",
            value: s.mass,
            reason: "must be > 0",
        });
    }
    let base = wrench(s.mass, &s.com, [0.0, 0.0, GRAVITY]);
    let dirs: Vec<[f64; 2]> = (0..s.directions)
        .map(|k| {
            let th = 2.0 * std::f64::consts::PI * k as f64 / s.directions as f64;
            [th.cos(), th.sin()]
        })
        .collect();
    let dir6 = |u: &[f64; 2]| wrench(s.mass, &s.com, [u[0], u[1], 0.0]);
    let exact = ExactCwc::new(rays)?;
    let linear = LinearCwc::new(rays)?;
    let mut out = Vec::new();
    let mut conic = |label: &str, f: &RayScale| {
        let pts: Result<Vec<[f64; 2]>, CwcError> = dirs
            .iter()
            .map(|u| f(&base, &dir6(u)).map(|r| [r * u[0], r * u[1]]))
            .collect();
        // A failed program means a = 0 is outside this cone: the curve stays empty.
        out.push(SectionCurve {
            label: label.to_string(),
            points: pts.unwrap_or_default(),
        });
    };
    conic("exact CWC", &|b, d| exact.max_scale(b, d, s.r_max));
    conic("linearized CWC", &|b, d| linear.max_scale(b, d, s.r_max));
    let mut cones = vec![("outer (alpha = 1)".to_string(), approx.outer)];
    for &a in &s.alphas {
        cones.push((format!("inner (alpha = {a:.3})"), approx.inner(a)?));
    }
    for (label, cone) in cones {
        let points = if cone.margin(&base) < 0.0 {
            Vec::new()
        } else {
            dirs.iter()
                .map(|u| {
                    let d = dir6(u);
                    let at = |r: f64| -> [f64; 6] { std::array::from_fn(|i| base[i] + r * d[i]) };
                    let (mut lo, mut hi) = (0.0, s.r_max);
                    if cone.margin(&at(hi)) >= 0.0 {
                        lo = hi;
                    } else {
                        // The margin is concave in r and >= 0 at 0: bisection finds the crossing.
                        for _ in 0..60 {
                            let mid = 0.5 * (lo + hi);
                            if cone.margin(&at(mid)) >= 0.0 {
                                lo = mid
                            } else {
                                hi = mid
                            }
                        }
                    }
                    [lo * u[0], lo * u[1]]
                })
                .collect()
        };
        out.push(SectionCurve { label, points });
    }
    Ok(out)
}

const STYLES: [(&str, &str, &str, &str); 6] = [
    ("#c6dbef", "#2171b5", "2.5", "none"),
    ("none", "#08306b", "1.5", "6,3"),
    ("none", "#d94801", "2", "none"),
    ("none", "#238b45", "2", "none"),
    ("none", "#6a51a3", "2", "4,2"),
    ("none", "#e7298a", "2", "2,2"),
];

/// Writes the section as an SVG document.
///
/// # Errors
/// I/O errors of the writer.
pub fn write_section_svg(
    curves: &[SectionCurve],
    title: &str,
    subtitle: &str,
    w: &mut dyn std::io::Write,
) -> std::io::Result<()> {
    let (width, height): (f64, f64) = (760.0, 700.0);
    let (left, right, top, bottom): (f64, f64, f64, f64) = (80.0, 230.0, 70.0, 70.0);
    let pw = width - left - right;
    let ph = height - top - bottom;
    let mut ext: f64 = 0.5;
    for c in curves {
        for p in &c.points {
            ext = ext.max(p[0].abs()).max(p[1].abs());
        }
    }
    let step = nice_step(2.0 * ext / 6.0);
    let ext = (ext / step).ceil() * step;
    // Equal scales on both axes so shapes are not distorted.
    let scale = pw.min(ph) / (2.0 * ext);
    let cx = left + pw / 2.0;
    let cy = top + ph / 2.0;
    let x = |v: f64| cx + v * scale;
    let y = |v: f64| cy - v * scale;
    writeln!(
        w,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif">"#
    )?;
    writeln!(w, r##"<rect width="100%" height="100%" fill="white"/>"##
    )?;
    writeln!(
        w,
        r##"<text x="{}" y="28" font-size="18" text-anchor="middle">{}</text>"##,
        width / 2.0,
        escape(title)
    )?;
    writeln!(
        w,
        r##"<text x="{}" y="50" font-size="12" text-anchor="middle" fill="#444">{}</text>"##,
        width / 2.0,
        escape(subtitle)
    )?;
    // Grid and ticks.
    let n = (ext / step).round() as i64;
    for k in -n..=n {
        let v = k as f64 * step;
        let stroke = if k == 0 { "#888" } else { "#e5e5e5" };
        writeln!(
            w,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{stroke}"/>"##,
            x(v),
            y(-ext),
            x(v),
            y(ext)
        )?;
        writeln!(
            w,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{stroke}"/>"##,
            x(-ext),
            y(v),
            x(ext),
            y(v)
        )?;
        writeln!(
            w,
            r##"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"##,
            x(v),
            y(-ext) + 16.0,
            fmt_tick(v)
        )?;
        writeln!(
            w,
            r##"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"##,
            x(-ext) - 6.0,
            y(v) + 4.0,
            fmt_tick(v)
        )?;
    }
    writeln!(
        w,
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#333"/>"##,
        x(-ext),
        y(ext),
        2.0 * ext * scale,
        2.0 * ext * scale
    )?;
    writeln!(
        w,
        r##"<text x="{:.1}" y="{:.1}" font-size="13" text-anchor="middle">CoM acceleration a_x (m/s²)</text>"##,
        cx,
        y(-ext) + 40.0
    )?;
    writeln!(
        w,
        r##"<text transform="translate({:.1},{:.1}) rotate(-90)" font-size="13" text-anchor="middle">CoM acceleration a_y (m/s²)</text>"##,
        x(-ext) - 45.0,
        cy
    )?;
    let mut legend_y = top + 10.0;
    for (i, c) in curves.iter().enumerate() {
        let (fill, stroke, sw, dash) = STYLES[i.min(STYLES.len() - 1)];
        if !c.points.is_empty() {
            let pts: Vec<String> = c
                .points
                .iter()
                .map(|p| format!("{:.2},{:.2}", x(p[0]), y(p[1])))
                .collect();
            writeln!(
                w,
                r##"<polygon points="{}" fill="{fill}" fill-opacity="0.6" stroke="{stroke}" stroke-width="{sw}" stroke-dasharray="{dash}"/>"##,
                pts.join(" ")
            )?;
        }
        let lx = width - right + 20.0;
        writeln!(
            w,
            r##"<line x1="{lx:.1}" y1="{legend_y:.1}" x2="{:.1}" y2="{legend_y:.1}" stroke="{stroke}" stroke-width="{sw}" stroke-dasharray="{dash}"/>"##,
            lx + 30.0
        )?;
        let label = if c.points.is_empty() {
            format!("{} (a = 0 outside)", c.label)
        } else {
            c.label.clone()
        };
        writeln!(
            w,
            r##"<text x="{:.1}" y="{:.1}" font-size="12">{}</text>"##,
            lx + 36.0,
            legend_y + 4.0,
            escape(&label)
        )?;
        legend_y += 22.0;
    }
    writeln!(
        w,
        r##"<circle cx="{:.1}" cy="{:.1}" r="3" fill="black"/>"##,
        x(0.0),
        y(0.0)
    )?;
    writeln!(w, "</svg>")?;
    Ok(())
}

fn nice_step(raw: f64) -> f64 {
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let k = if m <= 1.0 {
        1.0
    } else if m <= 2.0 {
        2.0
    } else if m <= 5.0 {
        5.0
    } else {
        10.0
    };
    k * p
}

fn fmt_tick(v: f64) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}
