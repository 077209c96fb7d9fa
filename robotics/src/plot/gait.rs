//! SVG figures of the gait module: the CoM signals and estimates over a trial (thesis Figs. 2.7-2.9),
//! the cycloid fit (Fig. 3.3/3.5) and the error spectra of the simulated validation (Fig. 2.6).

use std::fmt::Write as _;
use std::io::Write;

use super::densities::axes;
use super::escape;
use crate::gait::simulate::ErrorModel;
use crate::gait::{ComAnalysis, EventKind, GaitAnalysis, GaitError};

/// One curve of a panel.
struct Series<'a> {
    label: &'a str,
    colour: &'a str,
    dash: Option<&'a str>,
    points: Vec<(f64, f64)>,
}

const W: f64 = 640.0;
const H: f64 = 150.0;
const LEFT: f64 = 70.0;
const GAP: f64 = 70.0;

fn range(series: &[Series<'_>], log_y: bool) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in series {
        for &(x, y) in &s.points {
            let y = if log_y { y.max(1e-12).log10() } else { y };
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let pad = 0.05 * (y1 - y0).max(1e-9);
    ((x0, x1.max(x0 + 1e-9)), (y0 - pad, y1 + pad))
}

/// One framed panel at `y0` with its curves and legend; `shade` are x intervals drawn grey.
#[allow(clippy::too_many_arguments)]
fn panel(
    svg: &mut String,
    y0: f64,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series<'_>],
    shade: &[(f64, f64)],
    log_y: bool,
) {
    let (xr, yr) = range(series, log_y);
    let map = |x: f64, y: f64| {
        let y = if log_y { y.max(1e-12).log10() } else { y };
        (
            LEFT + (x - xr.0) / (xr.1 - xr.0) * W,
            y0 + H - (y - yr.0) / (yr.1 - yr.0) * H,
        )
    };
    for &(a, b) in shade {
        let (xa, _) = map(a.max(xr.0), yr.0);
        let (xb, _) = map(b.min(xr.1), yr.0);
        let _ = writeln!(
            svg,
            r##"<rect x="{xa:.2}" y="{y0:.2}" width="{:.2}" height="{H:.2}" fill="#eeeeee"/>"##,
            (xb - xa).max(0.0)
        );
    }
    let ylabel = if log_y {
        format!("log10 {ylabel}")
    } else {
        ylabel.to_string()
    };
    axes(svg, LEFT, y0, W, H, xr, yr, xlabel, &ylabel);
    let _ = writeln!(
        svg,
        r##"<text x="{LEFT:.2}" y="{:.2}" font-size="13">{}</text>"##,
        y0 - 8.0,
        escape(title)
    );
    for (i, s) in series.iter().enumerate() {
        let d: Vec<String> = s
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| {
                let (px, py) = map(x, y);
                format!("{px:.2},{py:.2}")
            })
            .collect();
        let dash = s
            .dash
            .map(|d| format!(r#" stroke-dasharray="{d}""#))
            .unwrap_or_default();
        let _ = writeln!(
            svg,
            r#"<polyline fill="none" stroke="{}" stroke-width="1.3"{dash} points="{}"/>"#,
            s.colour,
            d.join(" ")
        );
        let lx = LEFT + W + 12.0;
        let ly = y0 + 14.0 + 16.0 * i as f64;
        let _ = writeln!(
            svg,
            r#"<line x1="{lx:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="{}" stroke-width="2"{dash}/><text x="{:.2}" y="{ly:.2}" font-size="11">{}</text>"#,
            ly - 4.0,
            lx + 18.0,
            ly - 4.0,
            s.colour,
            lx + 22.0,
            escape(s.label)
        );
    }
}

fn document(panels: usize, body: &str) -> String {
    let height = 40.0 + panels as f64 * (H + GAP);
    format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{height:.0}" font-family="sans-serif">
<rect width="100%" height="100%" fill="white"/>
{body}</svg>
"#,
        LEFT + W + 190.0
    )
}

fn io(e: std::io::Error) -> GaitError {
    GaitError::Io {
        file: "<svg writer>".into(),
        message: e.to_string(),
    }
}

/// The CoM over the trial (Figs. 2.7-2.9): per axis the kinematic CoM, its projection on the central
/// axis, the complementary and the Kalman estimates; the frames where the plates do not measure the
/// whole support are shaded; last, the vertical force.
///
/// # Errors
/// [`GaitError::Io`] if the writer fails.
pub fn write_com_svg(a: &ComAnalysis, title: &str, w: &mut dyn Write) -> Result<(), GaitError> {
    let s = &a.signals;
    let t = &s.time;
    let mut shade = Vec::new();
    let mut start = None;
    for (k, m) in s.measured.iter().enumerate() {
        match (m, start) {
            (false, None) => start = Some(t[k]),
            (true, Some(t0)) => {
                shade.push((t0, t[k]));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(t0) = start {
        shade.push((t0, t[t.len() - 1]));
    }
    let mut body = String::new();
    let _ = writeln!(
        body,
        r#"<text x="{LEFT}" y="22" font-size="15">{}</text>"#,
        escape(title)
    );
    for (ax, name) in ["x (forward)", "y (lateral)", "z (vertical)"]
        .iter()
        .enumerate()
    {
        let col = |v: &[[f64; 3]]| {
            t.iter()
                .zip(v)
                .map(|(t, c)| (*t, c[ax]))
                .collect::<Vec<_>>()
        };
        let series = [
            Series {
                label: "kinematic c~",
                colour: "#555555",
                dash: Some("2 2"),
                points: col(&s.kinematic),
            },
            Series {
                label: "projection c~_p",
                colour: "#2ca02c",
                dash: None,
                points: col(&s.projection),
            },
            Series {
                label: "Kalman",
                colour: "#ff7f0e",
                dash: Some("6 3"),
                points: col(&a.kalman),
            },
            Series {
                label: "complementary",
                colour: "#d62728",
                dash: None,
                points: col(&a.fused),
            },
        ];
        panel(
            &mut body,
            50.0 + ax as f64 * (H + GAP),
            &format!("CoM {name}"),
            "time (s)",
            "m",
            &series,
            &shade,
            false,
        );
    }
    let fz = [Series {
        label: "f_z (plates)",
        colour: "#1f77b4",
        dash: None,
        points: t.iter().zip(&s.force).map(|(t, f)| (*t, f[2])).collect(),
    }];
    panel(
        &mut body,
        50.0 + 3.0 * (H + GAP),
        "vertical ground reaction (grey: support not fully on the plates)",
        "time (s)",
        "N",
        &fz,
        &shade,
        false,
    );
    w.write_all(document(4, &body).as_bytes()).map_err(io)
}

/// The cycloid fits (Figs. 3.3, 3.5): the fused CoM and both fitted curves in the sagittal plane,
/// the height over time with `z0`, the plate events (onsets solid, offsets dashed) and the fit errors.
///
/// # Errors
/// [`GaitError::Io`] if the writer fails.
pub fn write_cycloid_svg(
    g: &GaitAnalysis,
    title: &str,
    w: &mut dyn Write,
) -> Result<(), GaitError> {
    let s = &g.com.signals;
    let t = &s.time;
    let curve =
        |k: usize| -> Vec<(f64, f64)> { t.iter().map(|&t| g.trial[k].params.eval(t)).collect() };
    let mut body = String::new();
    let _ = writeln!(
        body,
        r#"<text x="{LEFT}" y="22" font-size="15">{}</text>"#,
        escape(title)
    );
    let sag = [
        Series {
            label: "fused CoM",
            colour: "#000000",
            dash: Some("2 2"),
            points: g.com.fused.iter().map(|c| (c[0], c[2])).collect(),
        },
        Series {
            label: "cycloid, shared r",
            colour: "#1f77b4",
            dash: None,
            points: curve(0),
        },
        Series {
            label: "cycloid, r_x, r_z",
            colour: "#d62728",
            dash: Some("6 3"),
            points: curve(1),
        },
    ];
    panel(
        &mut body,
        50.0,
        "sagittal plane",
        "x (m)",
        "z (m)",
        &sag,
        &[],
        false,
    );
    let zt = [
        Series {
            label: "fused z",
            colour: "#000000",
            dash: Some("2 2"),
            points: t
                .iter()
                .zip(&g.com.fused)
                .map(|(t, c)| (*t, c[2]))
                .collect(),
        },
        Series {
            label: "shared r",
            colour: "#1f77b4",
            dash: None,
            points: t.iter().zip(curve(0)).map(|(t, p)| (*t, p.1)).collect(),
        },
        Series {
            label: "r_x, r_z",
            colour: "#d62728",
            dash: Some("6 3"),
            points: t.iter().zip(curve(1)).map(|(t, p)| (*t, p.1)).collect(),
        },
        Series {
            label: "z0 (r_x, r_z)",
            colour: "#999999",
            dash: Some("1 3"),
            points: vec![
                (t[0], g.trial[1].params.z0),
                (t[t.len() - 1], g.trial[1].params.z0),
            ],
        },
    ];
    let y0 = 50.0 + H + GAP;
    panel(
        &mut body,
        y0,
        "height; plate events: onset (solid), offset (dashed)",
        "time (s)",
        "z (m)",
        &zt,
        &[],
        false,
    );
    let (xr, _) = range(&zt, false);
    for e in &g.events {
        if e.time < xr.0 || e.time > xr.1 {
            continue;
        }
        let x = LEFT + (e.time - xr.0) / (xr.1 - xr.0) * W;
        let dash = if e.kind == EventKind::Offset {
            r#" stroke-dasharray="4 3""#
        } else {
            ""
        };
        let _ = writeln!(
            body,
            r##"<line x1="{x:.2}" y1="{y0:.2}" x2="{x:.2}" y2="{:.2}" stroke="#9467bd"{dash}/>"##,
            y0 + H
        );
    }
    let err = |k: usize, ax: usize| -> Vec<(f64, f64)> {
        t.iter()
            .zip(&g.com.fused)
            .map(|(&t, c)| {
                let (x, z) = g.trial[k].params.eval(t);
                (t, 1000.0 * if ax == 0 { x - c[0] } else { z - c[2] })
            })
            .collect()
    };
    let es = [
        Series {
            label: "x, shared r",
            colour: "#1f77b4",
            dash: None,
            points: err(0, 0),
        },
        Series {
            label: "z, shared r",
            colour: "#1f77b4",
            dash: Some("6 3"),
            points: err(0, 1),
        },
        Series {
            label: "x, r_x, r_z",
            colour: "#d62728",
            dash: None,
            points: err(1, 0),
        },
        Series {
            label: "z, r_x, r_z",
            colour: "#d62728",
            dash: Some("6 3"),
            points: err(1, 1),
        },
    ];
    panel(
        &mut body,
        50.0 + 2.0 * (H + GAP),
        "fit error",
        "time (s)",
        "mm",
        &es,
        &[],
        false,
    );
    w.write_all(document(3, &body).as_bytes()).map_err(io)
}

/// Error spectra of the simulated validation (Fig. 2.6): one panel per signal, the amplitude of each
/// axis's error against frequency (log scale), up to `max_frequency`.
///
/// # Errors
/// [`GaitError::Io`] if the writer fails.
pub fn write_spectra_svg(
    freqs: &[f64],
    spectra: &[(&str, [Vec<f64>; 3])],
    max_frequency: f64,
    model: &ErrorModel,
    w: &mut dyn Write,
) -> Result<(), GaitError> {
    let mut body = String::new();
    let _ = writeln!(
        body,
        r#"<text x="{LEFT}" y="22" font-size="15">Error spectra (force noise {} N, moment noise {} N·m, kinematic noise {} m, seed {})</text>"#,
        model.force_noise, model.moment_noise, model.kinematic_noise, model.seed
    );
    let colours = ["#d62728", "#2ca02c", "#1f77b4"];
    let dashes = [None, Some("2 2"), Some("6 3")];
    for (i, (name, amps)) in spectra.iter().enumerate() {
        let series: Vec<Series<'_>> = (0..3)
            .map(|a| Series {
                label: ["x", "y", "z"][a],
                colour: colours[a],
                dash: dashes[a],
                points: freqs
                    .iter()
                    .zip(&amps[a])
                    .skip(1)
                    .filter(|(f, _)| **f <= max_frequency)
                    .map(|(f, v)| (*f, *v))
                    .collect(),
            })
            .collect();
        panel(
            &mut body,
            50.0 + i as f64 * (H + GAP),
            name,
            "frequency (Hz)",
            "amplitude",
            &series,
            &[],
            true,
        );
    }
    w.write_all(document(spectra.len(), &body).as_bytes())
        .map_err(io)
}
