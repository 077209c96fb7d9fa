//! `stride gait`: the curtate-cycloid model of a C3D walking trial (thesis ch. 3): the CoM of
//! `stride com`, both cycloid fits (shared `r` and separate `r_x`, `r_z`) over the trial and per step,
//! the segmentation table against the force plates' contact events, and the figure.
use std::io::Write;

use clap::Args;
use robotics::gait::{CycloidFit, EventKind, FitSettings, GaitAnalysis};
use robotics::plot::gait::write_cycloid_svg;

use super::com::{ComArgs, print_summary};
use super::options::OutArgs;
use super::output::{Inputs, Outputs};

/// Arguments of `stride gait`.
#[derive(Debug, Args)]
pub struct GaitArgs {
    #[command(flatten)]
    pub com: ComArgs,
    #[command(flatten)]
    pub out: OutArgs,
}

fn fit_row(label: &str, f: &CycloidFit) -> String {
    let p = &f.params;
    format!(
        "{label},{},{:.4},{:.4},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{:.3},{:.3},{:.3},{:.3},{},{},{}",
        f.form,
        f.span.0,
        f.span.1,
        p.big_r,
        p.r_x,
        p.r_z,
        p.z0,
        p.omega,
        p.theta0,
        1e3 * f.rms_x,
        1e3 * f.rms_z,
        1e3 * f.rms,
        1e3 * f.max_error,
        f.iterations,
        f.converged,
        f.omega_at_bound
    )
}

/// Runs the subcommand.
pub fn run(args: GaitArgs) -> anyhow::Result<()> {
    let stem = args.com.stem();
    let names = [
        format!("{stem}_cycloid.csv"),
        format!("{stem}_segmentation.csv"),
        format!("{stem}_cycloid.svg"),
    ];
    let inputs = Inputs::new([args.com.file.as_path()]);
    let mut outputs = Outputs::new(
        &args.out.out,
        &names.iter().map(String::as_str).collect::<Vec<_>>(),
        &inputs,
    )?;
    let rec = args.com.recording()?;
    let fit_settings = FitSettings::default();
    let g = GaitAnalysis::run(&rec, &args.com.settings(), &fit_settings)?;
    let mut out = std::io::stdout().lock();
    print_summary(&mut out, &rec, &g.com)?;
    let header = "window,form,t_start,t_end,R,r_x,r_z,z0,omega,theta0,rms_x_mm,rms_z_mm,rms_mm,max_mm,iterations,converged,omega_at_bound";
    let mut table = vec![header.to_string()];
    for k in 0..2 {
        table.push(fit_row("trial", &g.trial[k]));
        for (i, s) in g.steps[k].iter().enumerate() {
            table.push(fit_row(&format!("step {}", i + 1), s));
        }
    }
    writeln!(out, "\ncycloid fits of the fused CoM (x forward, z up):")?;
    writeln!(
        out,
        "{:<8} {:<18} {:>8} {:>8} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7}",
        "window",
        "form",
        "R (m)",
        "r_x (m)",
        "r_z (m)",
        "z0 (m)",
        "w (1/s)",
        "rms x",
        "rms z",
        "max mm"
    )?;
    let mut bounded = false;
    for k in 0..2 {
        for (label, f) in std::iter::once(("trial".to_string(), &g.trial[k])).chain(
            g.steps[k]
                .iter()
                .enumerate()
                .map(|(i, s)| (format!("step {}", i + 1), s)),
        ) {
            let p = &f.params;
            writeln!(
                out,
                "{label:<8} {:<18} {:>8.4} {:>8.4} {:>8.4} {:>7.4} {:>7.3} {:>7.2} {:>7.2} {:>7.2}{}",
                f.form.to_string(),
                p.big_r,
                p.r_x,
                p.r_z,
                p.z0,
                p.omega,
                1e3 * f.rms_x,
                1e3 * f.rms_z,
                1e3 * f.max_error,
                if f.omega_at_bound { " *" } else { "" }
            )?;
            bounded |= f.omega_at_bound;
        }
    }
    if bounded {
        writeln!(
            out,
            "* w on a bound of its search range ({}-{} turns/s): no wheel of a step's frequency fits",
            fit_settings.frequency_range.0, fit_settings.frequency_range.1
        )?;
    }
    outputs.stage(&names[0], (table.join("\n") + "\n").as_bytes())?;

    writeln!(
        out,
        "\nsegmentation: plate events vs the cycloid (predicted - measured, ms):"
    )?;
    writeln!(
        out,
        "{:<6} {:<7} {:>8} | {:>10} {:>10} {:>10} | {:>10} {:>10} {:>10}",
        "plate",
        "event",
        "t (s)",
        "down (sh)",
        "up (sh)",
        "low (sh)",
        "down (sep)",
        "up (sep)",
        "low (sep)"
    )?;
    let mut seg = vec!["plate,event,time,shared_down_ms,shared_up_ms,shared_lowest_ms,separate_down_ms,separate_up_ms,separate_lowest_ms".to_string()];
    let ms = |v: Option<f64>| v.map_or("".into(), |x| format!("{:.1}", 1e3 * x));
    for (a, b) in g.segmentation[0].iter().zip(&g.segmentation[1]) {
        let kind = if a.event.kind == EventKind::Onset {
            "onset"
        } else {
            "offset"
        };
        writeln!(
            out,
            "{:<6} {:<7} {:>8.3} | {:>10} {:>10} {:>10} | {:>10} {:>10} {:>10}",
            a.event.plate + 1,
            kind,
            a.event.time,
            ms(a.to_down),
            ms(a.to_up),
            ms(a.to_lowest),
            ms(b.to_down),
            ms(b.to_up),
            ms(b.to_lowest)
        )?;
        seg.push(format!(
            "{},{kind},{:.4},{},{},{},{},{},{}",
            a.event.plate + 1,
            a.event.time,
            ms(a.to_down),
            ms(a.to_up),
            ms(a.to_lowest),
            ms(b.to_down),
            ms(b.to_up),
            ms(b.to_lowest)
        ));
    }
    outputs.stage(&names[1], (seg.join("\n") + "\n").as_bytes())?;
    let mut svg = Vec::new();
    write_cycloid_svg(
        &g,
        &format!("{stem} - curtate cycloid of the fused CoM"),
        &mut svg,
    )?;
    outputs.stage(&names[2], &svg)?;
    let dir = outputs.dir().to_path_buf();
    let written = outputs.commit()?;
    writeln!(out, "\nwrote {} to {}", written.join(", "), dir.display())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::{Cli, Command, com};
    use clap::Parser;
    use std::path::PathBuf;

    fn recording() -> Option<PathBuf> {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/data/gait/walking_hybrid_1_1.c3d");
        if p.is_file() {
            Some(p)
        } else {
            eprintln!("skipped: {} is absent", p.display());
            None
        }
    }

    /// Rows of a CSV file, each split at the commas.
    fn csv(path: &std::path::Path) -> Vec<Vec<String>> {
        std::fs::read_to_string(path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .lines()
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    }

    #[test]
    fn com_and_gait_parse_and_write_their_files() {
        let Some(file) = recording() else { return };
        let dir = std::env::temp_dir().join(format!("stride-cli-gait-{}", std::process::id()));
        let out = dir.to_string_lossy().into_owned();
        let f = file.to_string_lossy().into_owned();
        let parse = |args: &[&str]| Cli::try_parse_from(args).unwrap().command.unwrap();
        let Command::Com(a) = parse(&["stride", "com", &f, "--offline", "--out", &out]) else {
            panic!("not com")
        };
        assert!(a.com.offline && a.com.mass.is_none() && a.com.f1 == 4.0 && a.com.f2 == 0.4);
        com::run(a).unwrap();
        let Command::Gait(g) = parse(&["stride", "gait", &f, "--mass", "84", "--out", &out]) else {
            panic!("not gait")
        };
        assert_eq!(g.com.mass, Some(84.0));
        super::run(g).unwrap();

        // The CoM table: one header of 20 columns, then one finite row per analysed sample (the
        // trial is 240 Hz; more than a second of it is analysed).
        let rows = csv(&dir.join("walking_hybrid_1_1_com.csv"));
        assert_eq!(rows[0].len(), 20);
        assert_eq!(rows[0][0], "t");
        assert!(rows.len() > 240, "{} rows", rows.len());
        for r in &rows[1..] {
            assert_eq!(r.len(), 20);
            assert!(
                r.iter().all(|v| v.parse::<f64>().is_ok_and(f64::is_finite)),
                "{r:?}"
            );
        }
        // The fits: the trial and at least one step for each of the two forms, with finite errors.
        let fits = csv(&dir.join("walking_hybrid_1_1_cycloid.csv"));
        assert_eq!(fits[0].len(), 17);
        let trials = fits.iter().filter(|r| r[0] == "trial").count();
        assert_eq!(trials, 2);
        assert!(fits.iter().filter(|r| r[0].starts_with("step")).count() >= 2);
        for r in &fits[1..] {
            assert!(
                r[10..14]
                    .iter()
                    .all(|v| v.parse::<f64>().is_ok_and(f64::is_finite)),
                "{r:?}"
            );
        }
        // The segmentation: one row per plate event.
        let seg = csv(&dir.join("walking_hybrid_1_1_segmentation.csv"));
        assert!(seg.len() >= 3, "{seg:?}");
        assert!(seg[1..].iter().all(|r| r[1] == "onset" || r[1] == "offset"));
        for svg in [
            "walking_hybrid_1_1_com.svg",
            "walking_hybrid_1_1_cycloid.svg",
        ] {
            let text = std::fs::read_to_string(dir.join(svg)).unwrap();
            assert!(
                text.starts_with("<svg") && text.trim_end().ends_with("</svg>"),
                "{svg}"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_absent_file_is_an_error_naming_it() {
        let Command::Com(a) = Cli::try_parse_from(["stride", "com", "/nonexistent/x.c3d"])
            .unwrap()
            .command
            .unwrap()
        else {
            panic!("not com")
        };
        let e = com::run(a).unwrap_err();
        assert!(format!("{e:#}").contains("/nonexistent/x.c3d"), "{e:#}");
        assert_eq!(super::super::exit_code(&e), 2);
    }
}
