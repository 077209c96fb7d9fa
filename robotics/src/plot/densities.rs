//! SVG figures of learned occupancy measures: the marginal densities along X, Y and Z of the KDE and
//! of Gaussian mixtures (thesis Figs. 4.2 and 4.4), and KL(KDE || GMM) against the number of
//! components (Fig. 4.3). The SVG is written as text; functions return a `String` or write to a
//! given writer.

use std::fmt::Write as _;
use std::io::Write;

use crate::occupancy::{GaussianMixture, Kde, KlPoint, OccupancyError};

/// Colours of successive mixtures / curves.
const PALETTE: [&str; 8] = [
    "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf",
];

/// Layout of the density figure.
#[derive(Debug, Clone, PartialEq)]
pub struct DensityPlotSettings {
    /// Width of one panel (px).
    pub panel_width: f64,
    /// Height of one panel (px).
    pub panel_height: f64,
    /// Points per curve.
    pub resolution: usize,
    /// Title above the panels.
    pub title: String,
    /// Axis names (the frame's X, Y, Z).
    pub axis_names: [String; 3],
}

impl Default for DensityPlotSettings {
    fn default() -> Self {
        DensityPlotSettings {
            panel_width: 320.0,
            panel_height: 240.0,
            resolution: 200,
            title: "CoM density in the end-effector frame".into(),
            axis_names: ["X (m)".into(), "Y (m)".into(), "Z (m)".into()],
        }
    }
}

const MARGIN_L: f64 = 55.0;
const MARGIN_R: f64 = 15.0;
const MARGIN_T: f64 = 45.0;
const MARGIN_B: f64 = 45.0;

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// "Nice" tick values covering `[lo, hi]` (1, 2, 5 times a power of ten).
pub(crate) fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= n as f64)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * step {
        out.push(if t.abs() < 1e-12 * step { 0.0 } else { t });
        t += step;
    }
    out
}

/// Axes frame, ticks and labels of one panel whose plot area starts at `(x0, y0)`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn axes(
    svg: &mut String,
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
    xr: (f64, f64),
    yr: (f64, f64),
    xlabel: &str,
    ylabel: &str,
) {
    let _ = writeln!(
        svg,
        r##"<rect x="{x0:.2}" y="{y0:.2}" width="{w:.2}" height="{h:.2}" fill="none" stroke="#000"/>"##
    );
    for t in ticks(xr.0, xr.1, 5) {
        let x = x0 + (t - xr.0) / (xr.1 - xr.0) * w;
        let _ = writeln!(
            svg,
            r##"<line x1="{x:.2}" y1="{:.2}" x2="{x:.2}" y2="{:.2}" stroke="#000"/><text x="{x:.2}" y="{:.2}" font-size="11" text-anchor="middle">{}</text>"##,
            y0 + h,
            y0 + h + 4.0,
            y0 + h + 16.0,
            fmt_tick(t)
        );
    }
    for t in ticks(yr.0, yr.1, 4) {
        let y = y0 + h - (t - yr.0) / (yr.1 - yr.0) * h;
        let _ = writeln!(
            svg,
            r##"<line x1="{:.2}" y1="{y:.2}" x2="{x0:.2}" y2="{y:.2}" stroke="#000"/><text x="{:.2}" y="{:.2}" font-size="11" text-anchor="end">{}</text>"##,
            x0 - 4.0,
            x0 - 6.0,
            y + 4.0,
            fmt_tick(t)
        );
    }
    let _ = writeln!(
        svg,
        r##"<text x="{:.2}" y="{:.2}" font-size="12" text-anchor="middle">{}</text>"##,
        x0 + w / 2.0,
        y0 + h + 34.0,
        escape(xlabel)
    );
    let (lx, ly) = (x0 - 42.0, y0 + h / 2.0);
    let _ = writeln!(
        svg,
        r##"<text x="{lx:.2}" y="{ly:.2}" font-size="12" text-anchor="middle" transform="rotate(-90 {lx:.2} {ly:.2})">{}</text>"##,
        escape(ylabel)
    );
}

pub(crate) fn fmt_tick(t: f64) -> String {
    let s = format!("{t:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

fn polyline(svg: &mut String, pts: &[(f64, f64)], colour: &str, dash: bool) {
    let d: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.2},{y:.2}")).collect();
    let dash = if dash {
        r#" stroke-dasharray="6 3""#
    } else {
        ""
    };
    let _ = writeln!(
        svg,
        r#"<polyline fill="none" stroke="{colour}" stroke-width="1.6"{dash} points="{}"/>"#,
        d.join(" ")
    );
}

/// The marginal densities along the three axes of `kde` (black) and of each labelled mixture
/// (coloured, dashed), as an SVG document of three panels.
///
/// # Errors
/// [`OccupancyError::DimensionMismatch`] unless the KDE and every mixture are 3-D;
/// [`OccupancyError::InvalidSetting`] if `resolution < 2`.
pub fn marginal_densities_svg(
    kde: &Kde,
    mixtures: &[(&str, &GaussianMixture)],
    settings: &DensityPlotSettings,
) -> Result<String, OccupancyError> {
    if kde.dim() != 3 {
        return Err(OccupancyError::DimensionMismatch {
            what: "KDE dimension",
            expected: 3,
            got: kde.dim(),
        });
    }
    if let Some((_, g)) = mixtures.iter().find(|(_, g)| g.dim() != 3) {
        return Err(OccupancyError::DimensionMismatch {
            what: "mixture dimension",
            expected: 3,
            got: g.dim(),
        });
    }
    let n = settings.resolution;
    if n < 2 {
        return Err(OccupancyError::InvalidSetting {
            field: "resolution",
            value: n.to_string(),
            reason: "must be >= 2",
        });
    }
    let (pw, ph) = (settings.panel_width, settings.panel_height);
    let legend_h = 18.0 * (mixtures.len() as f64 + 1.0);
    let width = 3.0 * (pw + MARGIN_L + MARGIN_R);
    let height = ph + MARGIN_T + MARGIN_B + legend_h;
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
        width / 2.0,
        escape(&settings.title)
    );
    let h = kde.bandwidth();
    let marginals: Vec<Vec<GaussianMixture>> = mixtures
        .iter()
        .map(|(_, g)| (0..3).map(|a| g.marginal(a)).collect::<Result<Vec<_>, _>>())
        .collect::<Result<_, _>>()?;
    for axis in 0..3 {
        let coords = kde.centres().iter().skip(axis).step_by(3);
        let (lo, hi) = coords.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
        let (lo, hi) = (lo - 3.0 * h, hi + 3.0 * h);
        let xs: Vec<f64> = (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect();
        let kde_y: Vec<f64> = xs.iter().map(|&t| kde.marginal_density(axis, t)).collect();
        let mix_y: Vec<Vec<f64>> = marginals
            .iter()
            .map(|m| {
                xs.iter()
                    .map(|&t| m[axis].log_density(&[t]).exp())
                    .collect()
            })
            .collect();
        let ymax = kde_y
            .iter()
            .chain(mix_y.iter().flatten())
            .copied()
            .fold(0.0, f64::max)
            .max(1e-300)
            * 1.05;
        let x0 = axis as f64 * (pw + MARGIN_L + MARGIN_R) + MARGIN_L;
        let y0 = MARGIN_T;
        axes(
            &mut svg,
            x0,
            y0,
            pw,
            ph,
            (lo, hi),
            (0.0, ymax),
            &settings.axis_names[axis],
            "density",
        );
        let map = |ys: &[f64]| -> Vec<(f64, f64)> {
            xs.iter()
                .zip(ys)
                .map(|(&x, &y)| (x0 + (x - lo) / (hi - lo) * pw, y0 + ph - y / ymax * ph))
                .collect()
        };
        polyline(&mut svg, &map(&kde_y), "#000", false);
        for (i, ys) in mix_y.iter().enumerate() {
            polyline(&mut svg, &map(ys), PALETTE[i % PALETTE.len()], true);
        }
    }
    // Legend.
    let ly = MARGIN_T + ph + MARGIN_B;
    let mut entries = vec![(format!("KDE (h = {h:.4})"), "#000", false)];
    for (i, (label, g)) in mixtures.iter().enumerate() {
        entries.push((
            format!("{label} (K = {})", g.n_components()),
            PALETTE[i % PALETTE.len()],
            true,
        ));
    }
    for (i, (label, colour, dash)) in entries.iter().enumerate() {
        let y = ly + 18.0 * i as f64;
        let x = MARGIN_L;
        polyline(&mut svg, &[(x, y), (x + 30.0, y)], colour, *dash);
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" font-size="12">{}</text>"#,
            x + 36.0,
            y + 4.0,
            escape(label)
        );
    }
    svg.push_str("</svg>\n");
    Ok(svg)
}

/// [`marginal_densities_svg`] written to `w`.
///
/// # Errors
/// As [`marginal_densities_svg`], plus [`OccupancyError::Io`].
pub fn write_marginal_densities_svg(
    w: &mut dyn Write,
    kde: &Kde,
    mixtures: &[(&str, &GaussianMixture)],
    settings: &DensityPlotSettings,
) -> Result<(), OccupancyError> {
    let s = marginal_densities_svg(kde, mixtures, settings)?;
    w.write_all(s.as_bytes()).map_err(|e| OccupancyError::Io {
        message: e.to_string(),
    })
}

/// KL(KDE || GMM) against the number of components, one labelled curve per end-effector, with
/// error bars of two standard errors and the chosen size circled.
///
/// # Errors
/// [`OccupancyError::InvalidSetting`] if no curve has a point.
pub fn kl_curve_svg(
    curves: &[(&str, &[KlPoint], Option<usize>)],
    title: &str,
) -> Result<String, OccupancyError> {
    let pts = curves.iter().flat_map(|c| c.1.iter());
    let (mut kmin, mut kmax, mut lo, mut hi) =
        (usize::MAX, 0usize, f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        kmin = kmin.min(p.k);
        kmax = kmax.max(p.k);
        lo = lo.min(p.kl - 2.0 * p.std_error);
        hi = hi.max(p.kl + 2.0 * p.std_error);
    }
    if kmax == 0 || !lo.is_finite() || !hi.is_finite() {
        return Err(OccupancyError::InvalidSetting {
            field: "curves",
            value: "empty".into(),
            reason: "need a point",
        });
    }
    let (lo, hi) = (lo.min(0.0), if hi > lo { hi * 1.05 } else { lo + 1.0 });
    let (kr0, kr1) = (kmin as f64 - 0.5, kmax as f64 + 0.5);
    let (pw, ph) = (520.0, 320.0);
    let legend_w = 160.0;
    let width = MARGIN_L + pw + MARGIN_R + legend_w;
    let height = MARGIN_T + ph + MARGIN_B;
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
        MARGIN_L + pw / 2.0,
        escape(title)
    );
    let (x0, y0) = (MARGIN_L, MARGIN_T);
    axes(
        &mut svg,
        x0,
        y0,
        pw,
        ph,
        (kr0, kr1),
        (lo, hi),
        "number of components K",
        "KL(KDE || GMM) (nats)",
    );
    let map = |k: f64, v: f64| {
        (
            x0 + (k - kr0) / (kr1 - kr0) * pw,
            y0 + ph - (v - lo) / (hi - lo) * ph,
        )
    };
    for (i, (label, curve, chosen)) in curves.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let line: Vec<(f64, f64)> = curve.iter().map(|p| map(p.k as f64, p.kl)).collect();
        polyline(&mut svg, &line, colour, false);
        for p in curve.iter() {
            let (x, y) = map(p.k as f64, p.kl);
            let (_, ya) = map(p.k as f64, p.kl - 2.0 * p.std_error);
            let (_, yb) = map(p.k as f64, p.kl + 2.0 * p.std_error);
            let _ = writeln!(
                svg,
                r#"<line x1="{x:.2}" y1="{ya:.2}" x2="{x:.2}" y2="{yb:.2}" stroke="{colour}"/><circle cx="{x:.2}" cy="{y:.2}" r="2.5" fill="{colour}"/>"#
            );
            if Some(p.k) == *chosen {
                let _ = writeln!(
                    svg,
                    r#"<circle cx="{x:.2}" cy="{y:.2}" r="7" fill="none" stroke="{colour}" stroke-width="1.5"/>"#
                );
            }
        }
        let ly = y0 + 10.0 + 18.0 * i as f64;
        let lx = x0 + pw + 20.0;
        polyline(&mut svg, &[(lx, ly), (lx + 25.0, ly)], colour, false);
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" font-size="12">{}</text>"#,
            lx + 30.0,
            ly + 4.0,
            escape(label)
        );
    }
    svg.push_str("</svg>\n");
    Ok(svg)
}

/// [`kl_curve_svg`] written to `w`.
///
/// # Errors
/// As [`kl_curve_svg`], plus [`OccupancyError::Io`].
pub fn write_kl_curve_svg(
    w: &mut dyn Write,
    curves: &[(&str, &[KlPoint], Option<usize>)],
    title: &str,
) -> Result<(), OccupancyError> {
    let s = kl_curve_svg(curves, title)?;
    w.write_all(s.as_bytes()).map_err(|e| OccupancyError::Io {
        message: e.to_string(),
    })
}
