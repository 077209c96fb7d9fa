//! SVG figures of locomotion solutions: CoM, CoM velocity and angular momentum against time, one panel
//! per quantity and axis (thesis Fig. 4.8), several solutions overlaid (e.g. wrench vs forces); the CoM in
//! the right-foot frame over the occupancy mixture's level sets (Fig. 4.9); the controls with their cone
//! margins.
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;

use super::report::for_each_node;
use super::{LocomotionError, LocomotionSolution, ResolvedProblem, transform_of};
use crate::centroidal::{ControlKind, G0, cross};
use crate::cwc::{ExactCwc, WrenchRays};
use crate::occupancy::GaussianMixture;
use crate::plot::contour::contour_segments;
use crate::plot::densities::{fmt_tick, ticks};
use crate::plot::escape;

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

/// Colours of the Fig. 4.9 trajectories: black with the occupancy term, green without (as in the thesis).
const TRAJ_COLORS: [&str; 4] = ["#000000", "#2ca02c", "#d62728", "#1f77b4"];
/// Colours of the level sets, darkest for the smallest region.
const LEVEL_COLORS: [&str; 3] = ["#08306b", "#2171b5", "#6baed6"];
/// Probability masses of the drawn level sets (of the 2-D marginal in each panel).
const LEVEL_MASSES: [f64; 3] = [0.5, 0.8, 0.95];

/// Settings of [`write_occupancy_svg`].
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyFigure {
    /// End effector whose frame and mixture are drawn (`right_foot` for Fig. 4.9).
    pub effector: String,
    /// Grid points per axis for the level sets.
    pub resolution: usize,
    /// Monte-Carlo draws per level (see [`GaussianMixture::mass_level`]).
    pub samples: usize,
    /// Seed of the draws.
    pub seed: u64,
}

impl Default for OccupancyFigure {
    fn default() -> Self {
        Self {
            effector: "right_foot".into(),
            resolution: 120,
            samples: 50_000,
            seed: 2026,
        }
    }
}

/// The CoM of a solution in the frame of `effector`, at the nodes where it is in contact, split into
/// runs of consecutive nodes on the same placement (a new step is a new frame).
pub fn com_in_effector_frame(
    problem: &ResolvedProblem,
    sol: &LocomotionSolution,
    effector: &str,
) -> Vec<Vec<[f64; 3]>> {
    let mut runs: Vec<Vec<[f64; 3]>> = Vec::new();
    let mut last: Option<(usize, [f64; 3])> = None;
    for_each_node(sol, |k, _, _, x, _| {
        let contact = problem
            .phases
            .get(k)
            .and_then(|p| p.contacts.iter().find(|c| c.effector == effector));
        let Some(c) = contact else {
            return;
        };
        let Ok(t) = transform_of(c) else {
            return;
        };
        let here = *t.translation();
        let continues = matches!(last, Some((kk, p)) if (kk == k || kk + 1 == k) && p == here);
        if !continues {
            runs.push(Vec::new());
        }
        last = Some((k, here));
        if let Some(r) = runs.last_mut() {
            r.push(t.to_local(&[x[0], x[1], x[2]]));
        }
    });
    runs
}

/// Thesis Fig. 4.9: the CoM expressed in one end effector's frame (the right foot's) at the nodes where
/// it is in contact, over the level sets of that end effector's mixture; one trajectory per series
/// (e.g. solved with and without the occupancy term). Two panels: the sagittal x-z plane (where the
/// thesis's right-foot density is banana-shaped, Fig. 4.2) and the frontal y-z plane. Each panel draws
/// the exact 2-D marginal of the 3-D mixture (a projection, not a slice) with the curves enclosing 50,
/// 80 and 95 % of its mass.
///
/// # Errors
/// [`LocomotionError::Occupancy`] for a mixture that is not 3-D or bad settings,
/// [`LocomotionError::Io`] if the writer fails.
pub fn write_occupancy_svg(
    series: &[(&str, &ResolvedProblem, &LocomotionSolution)],
    mixture: &GaussianMixture,
    fig: &OccupancyFigure,
    w: &mut dyn Write,
) -> Result<(), LocomotionError> {
    let occ = |source| LocomotionError::Occupancy {
        effector: fig.effector.clone(),
        source,
    };
    if mixture.dim() != 3 {
        return Err(occ(crate::occupancy::OccupancyError::DimensionMismatch {
            what: "mixture dimension",
            expected: 3,
            got: mixture.dim(),
        }));
    }
    let n = fig.resolution.max(8);
    let runs: Vec<Vec<Vec<[f64; 3]>>> = series
        .iter()
        .map(|(_, p, s)| com_in_effector_frame(p, s, &fig.effector))
        .collect();
    let (pw, ph, ml, mt, gap) = (360.0, 320.0, 60.0, 50.0, 70.0);
    let width = ml + 2.0 * (pw + gap);
    let height = mt + ph + 60.0 + 18.0 * (series.len() + LEVEL_MASSES.len()) as f64;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="20" font-size="14" text-anchor="middle">CoM in the {} frame over the level sets of its occupancy mixture (Fig. 4.9)</text>"#,
        width / 2.0,
        escape(&fig.effector)
    );
    for (pi, (a, name)) in [(0usize, "x"), (1, "y")].iter().enumerate() {
        let axes = [*a, 2];
        let marg = mixture.marginal_axes(&axes).map_err(occ)?;
        // Extent: every component to 3 sd, and every trajectory point.
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for k in 0..marg.n_components() {
            let (m, c) = (marg.mean(k), marg.covariance(k));
            for d in 0..2 {
                let sd = c[3 * d].sqrt();
                lo[d] = lo[d].min(m[d] - 3.0 * sd);
                hi[d] = hi[d].max(m[d] + 3.0 * sd);
            }
        }
        for p in runs.iter().flatten().flatten() {
            for d in 0..2 {
                lo[d] = lo[d].min(p[axes[d]]);
                hi[d] = hi[d].max(p[axes[d]]);
            }
        }
        // Equal scales on both axes (lengths in the foot frame), centred.
        let scale = (pw / (hi[0] - lo[0]).max(1e-6)).min(ph / (hi[1] - lo[1]).max(1e-6)) * 0.95;
        let cx = 0.5 * (lo[0] + hi[0]);
        let cz = 0.5 * (lo[1] + hi[1]);
        let (lo, hi) = (
            [cx - 0.5 * pw / scale, cz - 0.5 * ph / scale],
            [cx + 0.5 * pw / scale, cz + 0.5 * ph / scale],
        );
        let x0 = ml + pi as f64 * (pw + gap);
        let y0 = mt;
        let to_px = |u: f64, v: f64| (x0 + (u - lo[0]) * scale, y0 + ph - (v - lo[1]) * scale);
        // Level sets of the marginal.
        let mut grid = vec![0.0; n * n];
        let at = |i: f64, d: usize| lo[d] + (hi[d] - lo[d]) * i / (n - 1) as f64;
        for j in 0..n {
            for i in 0..n {
                grid[j * n + i] = marg.log_density(&[at(i as f64, 0), at(j as f64, 1)]);
            }
        }
        for (li, &mass) in LEVEL_MASSES.iter().enumerate() {
            let level = marg
                .mass_level(mass, fig.samples, fig.seed.wrapping_add(li as u64))
                .map_err(occ)?;
            let mut d = String::new();
            for seg in contour_segments(&grid, n, n, level) {
                let (ax, ay) = to_px(at(seg[0].0, 0), at(seg[0].1, 1));
                let (bx, by) = to_px(at(seg[1].0, 0), at(seg[1].1, 1));
                let _ = write!(d, "M{ax:.2},{ay:.2}L{bx:.2},{by:.2}");
            }
            let _ = writeln!(
                s,
                r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.2"/>"#,
                LEVEL_COLORS[li]
            );
        }
        let _ = writeln!(
            s,
            r#"<rect x="{x0}" y="{y0}" width="{pw}" height="{ph}" fill="none" stroke="gray"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{name} [m] (foot frame)</text><text x="{:.1}" y="{:.1}" text-anchor="middle" transform="rotate(-90 {:.1} {:.1})">z [m]</text>"#,
            x0 + pw / 2.0,
            y0 + ph + 30.0,
            x0 - 40.0,
            y0 + ph / 2.0,
            x0 - 40.0,
            y0 + ph / 2.0
        );
        for u in ticks(lo[0], hi[0], 6) {
            let (px, py) = to_px(u, lo[1]);
            let _ = writeln!(
                s,
                r##"<line x1="{px:.1}" y1="{py:.1}" x2="{px:.1}" y2="{:.1}" stroke="#000"/><text x="{px:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                py + 4.0,
                py + 15.0,
                fmt_tick(u)
            );
        }
        for v in ticks(lo[1], hi[1], 6) {
            let (px, py) = to_px(lo[0], v);
            let _ = writeln!(
                s,
                r##"<line x1="{:.1}" y1="{py:.1}" x2="{px:.1}" y2="{py:.1}" stroke="#000"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                px - 4.0,
                px - 6.0,
                py + 4.0,
                fmt_tick(v)
            );
        }
        for (si, sr) in runs.iter().enumerate() {
            let colour = TRAJ_COLORS[si % TRAJ_COLORS.len()];
            for run in sr {
                let pts: Vec<String> = run
                    .iter()
                    .map(|p| {
                        let (px, py) = to_px(p[axes[0]], p[axes[1]]);
                        format!("{px:.2},{py:.2}")
                    })
                    .collect();
                let _ = writeln!(
                    s,
                    r#"<polyline fill="none" stroke="{colour}" stroke-width="1.6" points="{}"/>"#,
                    pts.join(" ")
                );
            }
        }
    }
    let mut ly = mt + ph + 50.0;
    for (si, (label, _, _)) in series.iter().enumerate() {
        let colour = TRAJ_COLORS[si % TRAJ_COLORS.len()];
        let _ = writeln!(
            s,
            r#"<line x1="{ml}" y1="{ly}" x2="{}" y2="{ly}" stroke="{colour}" stroke-width="2"/><text x="{}" y="{}">{}</text>"#,
            ml + 30.0,
            ml + 36.0,
            ly + 4.0,
            escape(label)
        );
        ly += 18.0;
    }
    for (li, mass) in LEVEL_MASSES.iter().enumerate() {
        let _ = writeln!(
            s,
            r#"<line x1="{ml}" y1="{ly}" x2="{}" y2="{ly}" stroke="{}"/><text x="{}" y="{}">level set enclosing {:.0} % of the marginal mixture's mass</text>"#,
            ml + 30.0,
            LEVEL_COLORS[li],
            ml + 36.0,
            ly + 4.0,
            100.0 * mass
        );
        ly += 18.0;
    }
    s.push_str("</svg>\n");
    w.write_all(s.as_bytes())
        .map_err(|e| LocomotionError::Io(e.to_string()))
}

/// Runs of `(t, value)` points (a curve is broken where its series is absent).
type Runs = Vec<Vec<(f64, f64)>>;
/// One curve of a time-series panel: label, colour and its runs.
type Curve = (String, &'static str, Runs);
/// Series by key: the phase of its last point and its runs.
type SeriesMap = BTreeMap<String, (usize, Runs)>;

/// One panel of time series with a dashed zero line; `y0` is its top.
fn time_panel(s: &mut String, y0: f64, title: &str, t_max: f64, curves: &[Curve]) {
    let (ml, pw, ph) = (70.0, 760.0, 150.0);
    let (mut lo, mut hi) = (0.0_f64, 0.0_f64);
    for (_, _, runs) in curves {
        for &(_, v) in runs.iter().flatten() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if hi - lo < 1e-12 {
        hi += 1.0;
    }
    let pad = 0.05 * (hi - lo);
    let (lo, hi) = (lo - pad, hi + pad);
    let map = |t: f64, v: f64| (ml + pw * t / t_max, y0 + ph * (hi - v) / (hi - lo));
    let _ = writeln!(
        s,
        r#"<rect x="{ml}" y="{y0}" width="{pw}" height="{ph}" fill="none" stroke="gray"/><text x="{ml}" y="{:.1}">{}</text>"#,
        y0 - 6.0,
        escape(title)
    );
    let (_, zy) = map(0.0, 0.0);
    let _ = writeln!(
        s,
        r##"<line x1="{ml}" y1="{zy:.2}" x2="{}" y2="{zy:.2}" stroke="#888" stroke-dasharray="4 3"/>"##,
        ml + pw
    );
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{hi:.3}</text><text x="{:.1}" y="{:.1}" text-anchor="end">{lo:.3}</text><text x="{:.1}" y="{:.1}" text-anchor="end">{t_max:.1} s</text>"#,
        ml - 4.0,
        y0 + 10.0,
        ml - 4.0,
        y0 + ph,
        ml + pw,
        y0 + ph + 14.0
    );
    let mut lx = ml + pw + 12.0;
    let mut legend_y = y0 + 12.0;
    for (label, colour, runs) in curves {
        for run in runs {
            let pts: Vec<String> = run
                .iter()
                .map(|&(t, v)| {
                    let (x, y) = map(t, v);
                    format!("{x:.2},{y:.2}")
                })
                .collect();
            let _ = writeln!(
                s,
                r#"<polyline fill="none" stroke="{colour}" stroke-width="1.1" points="{}"/>"#,
                pts.join(" ")
            );
        }
        if !label.is_empty() {
            let _ = writeln!(
                s,
                r#"<text x="{lx:.1}" y="{legend_y:.1}" fill="{colour}">{}</text>"#,
                escape(label)
            );
            legend_y += 14.0;
            if legend_y > y0 + ph {
                legend_y = y0 + 12.0;
                lx += 110.0;
            }
        }
    }
}

/// Appends `(t, v)` to the run of `key`, starting a new run when the previous point is not from the
/// same or the preceding phase (the series is absent in between).
fn push_point(map: &mut SeriesMap, key: &str, phase: usize, t: f64, v: f64) {
    let e = map
        .entry(key.to_string())
        .or_insert((usize::MAX, Vec::new()));
    if e.0 == usize::MAX || !(e.0 == phase || e.0 + 1 == phase) {
        e.1.push(Vec::new());
    }
    e.0 = phase;
    if let Some(r) = e.1.last_mut() {
        r.push((t, v));
    }
}

/// The contact forces or the wrench of a solution against time with their cone margins (SI units).
///
/// Wrench control: the force `f_c` (N), the torque about the CoM `tau_c - c x f_c` (N m), the margin of
/// the inner CWC cone `alpha d'y - ||L y||` (N, the SOC(6) constraint of the OCP, `y` the wrench in
/// body-weight units times `m |g|`), and the exact-CWC margin `-t*`, minus the depth of the
/// unit-normalised wrench in the exact CWC (dimensionless, `>= 0` inside; [`ExactCwc::depth`]).
/// Force control: the normal force of each end effector (N, sum over its points) and each point's
/// friction-cone margin `mu f_n - ||f_t||` (N).
///
/// # Errors
/// [`LocomotionError::Cwc`] if the exact-CWC program fails, [`LocomotionError::Io`] if the writer fails.
pub fn write_cone_margins_svg(
    problem: &ResolvedProblem,
    sol: &LocomotionSolution,
    w: &mut dyn Write,
) -> Result<(), LocomotionError> {
    let weight = problem.robot.mass * G0;
    let t_max = sol.duration.max(1e-9);
    let mut series: SeriesMap = BTreeMap::new();
    let mut err = None;
    let panels: Vec<(&str, Vec<Curve>)>;
    match problem.settings.control {
        ControlKind::Wrench => {
            let mut exact = Vec::with_capacity(problem.phases.len());
            for (k, ph) in problem.phases.iter().enumerate() {
                let cones: Vec<_> = ph
                    .contacts
                    .iter()
                    .flat_map(|c| c.friction_cones())
                    .collect();
                let cwc = WrenchRays::from_cones(&cones, 4)
                    .and_then(|r| ExactCwc::new(&r))
                    .map_err(|source| LocomotionError::Cwc { phase: k, source })?;
                exact.push(cwc);
            }
            for_each_node(sol, |k, _, t, x, u| {
                let y = [u[0], u[1], u[2], u[3], u[4], u[5]];
                let f = [y[0], y[1], y[2]];
                let tc = cross([x[0], x[1], x[2]], f);
                for (j, a) in ["x", "y", "z"].iter().enumerate() {
                    push_point(&mut series, &format!("f{a}"), k, t, f[j] * weight);
                    push_point(
                        &mut series,
                        &format!("t{a}"),
                        k,
                        t,
                        (y[3 + j] - tc[j]) * weight,
                    );
                }
                if let Some(cone) = &problem.phases[k].cwc {
                    push_point(&mut series, "inner", k, t, cone.margin(&y) * weight);
                }
                match exact[k].depth(&y) {
                    Ok(d) => push_point(&mut series, "exact", k, t, -d),
                    Err(source) => err = Some(LocomotionError::Cwc { phase: k, source }),
                }
            });
            let mut take = |key: &str, label: &str, colour: &'static str| -> Curve {
                let runs = series.remove(key).map(|e| e.1).unwrap_or_default();
                (label.to_string(), colour, runs)
            };
            panels = vec![
                (
                    "contact force f_c [N]",
                    vec![
                        take("fx", "x", COLORS[0]),
                        take("fy", "y", COLORS[1]),
                        take("fz", "z", COLORS[2]),
                    ],
                ),
                (
                    "contact torque about the CoM tau_c - c x f_c [N m]",
                    vec![
                        take("tx", "x", COLORS[0]),
                        take("ty", "y", COLORS[1]),
                        take("tz", "z", COLORS[2]),
                    ],
                ),
                (
                    "inner CWC margin alpha d'y - ||L y|| [N] (>= 0: inside the OCP's cone)",
                    vec![take("inner", "inner SOC", COLORS[3])],
                ),
                (
                    "exact CWC margin -t* (unit-normalised wrench; >= 0: inside)",
                    vec![take("exact", "exact CWC", COLORS[0])],
                ),
            ];
        }
        ControlKind::Forces => {
            let mut effectors: Vec<String> = Vec::new();
            for_each_node(sol, |k, _, t, _, u| {
                let ph = &problem.phases[k];
                let mut normal: BTreeMap<&str, f64> = BTreeMap::new();
                let d = problem.dynamics(k);
                let uf = d.point_forces(u);
                for (p, pc) in ph.points.iter().enumerate() {
                    let f = [uf[3 * p], uf[3 * p + 1], uf[3 * p + 2]];
                    let v: [f64; 3] =
                        std::array::from_fn(|r| (0..3).map(|j| pc.cone.rows[r][j] * f[j]).sum());
                    *normal.entry(pc.effector.as_str()).or_default() += v[0] / pc.mu * weight;
                    let key = format!(
                        "m:{}:{:.4}:{:.4}:{:.4}",
                        pc.effector, pc.point[0], pc.point[1], pc.point[2]
                    );
                    push_point(&mut series, &key, k, t, (v[0] - v[1].hypot(v[2])) * weight);
                }
                for (e, fn_) in normal {
                    if !effectors.iter().any(|x| x == e) {
                        effectors.push(e.to_string());
                    }
                    push_point(&mut series, &format!("n:{e}"), k, t, fn_);
                }
            });
            let colour = |e: &str| {
                let i = effectors.iter().position(|x| x == e).unwrap_or(0);
                COLORS[i % COLORS.len()]
            };
            let mut normals = Vec::new();
            let mut margins = Vec::new();
            for (key, (_, runs)) in series {
                if let Some(e) = key.strip_prefix("n:") {
                    normals.push((e.to_string(), colour(e), runs));
                } else if let Some(rest) = key.strip_prefix("m:") {
                    let e = rest.split(':').next().unwrap_or("");
                    // One legend entry per end effector (its first point).
                    let label = if margins.iter().any(|m: &Curve| m.1 == colour(e)) {
                        String::new()
                    } else {
                        e.to_string()
                    };
                    margins.push((label, colour(e), runs));
                }
            }
            panels = vec![
                ("normal force per end effector [N]", normals),
                (
                    "friction-cone margin mu f_n - ||f_t|| per contact point [N] (>= 0: inside)",
                    margins,
                ),
            ];
        }
    }
    if let Some(e) = err {
        return Err(e);
    }
    let (mt, step) = (40.0, 200.0);
    let height = mt + step * panels.len() as f64;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="1000" height="{height}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="500" y="18" font-size="14" text-anchor="middle">{} ({:?} control): controls and cone margins against time</text>"#,
        escape(&problem.scenario),
        problem.settings.control
    );
    for (i, (title, curves)) in panels.iter().enumerate() {
        time_panel(&mut s, mt + 10.0 + step * i as f64, title, t_max, curves);
    }
    s.push_str("</svg>\n");
    w.write_all(s.as_bytes())
        .map_err(|e| LocomotionError::Io(e.to_string()))
}
