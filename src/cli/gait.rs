//! `stride gait`: the curtate-cycloid model of a C3D walking trial (thesis ch. 3): the CoM of
//! `stride com`, both cycloid fits (shared `r` and separate `r_x`, `r_z`) over the trial and per step,
//! the segmentation table against the force plates' contact events, and the figure.
use std::io::Write;

use anyhow::Context;
use clap::Args;
use robotics::gait::{CycloidFit, EventKind, FitSettings, GaitAnalysis};
use robotics::plot::gait::write_cycloid_svg;

use super::com::{ComArgs, print_summary};
use super::options::OutArgs;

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
        "{label},{},{:.4},{:.4},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{:.3},{:.3},{:.3},{:.3},{},{}",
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
        f.converged
    )
}

/// Runs the subcommand.
pub fn run(args: GaitArgs) -> anyhow::Result<()> {
    let rec = args.com.recording()?;
    let g = GaitAnalysis::run(&rec, &args.com.settings(), &FitSettings::default())?;
    let dir = args.out.create()?;
    let stem = args.com.stem();
    let mut out = std::io::stdout().lock();
    print_summary(&mut out, &rec, &g.com)?;
    let header = "window,form,t_start,t_end,R,r_x,r_z,z0,omega,theta0,rms_x_mm,rms_z_mm,rms_mm,max_mm,iterations,converged";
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
                "{label:<8} {:<18} {:>8.4} {:>8.4} {:>8.4} {:>7.4} {:>7.3} {:>7.2} {:>7.2} {:>7.2}",
                f.form.to_string(),
                p.big_r,
                p.r_x,
                p.r_z,
                p.z0,
                p.omega,
                1e3 * f.rms_x,
                1e3 * f.rms_z,
                1e3 * f.max_error
            )?;
        }
    }
    let fits = dir.join(format!("{stem}_cycloid.csv"));
    std::fs::write(&fits, table.join("\n") + "\n")
        .with_context(|| format!("writing `{}`", fits.display()))?;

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
    let segp = dir.join(format!("{stem}_segmentation.csv"));
    std::fs::write(&segp, seg.join("\n") + "\n")
        .with_context(|| format!("writing `{}`", segp.display()))?;
    let svg = dir.join(format!("{stem}_cycloid.svg"));
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(&svg).with_context(|| format!("creating `{}`", svg.display()))?,
    );
    write_cycloid_svg(
        &g,
        &format!("{stem} - curtate cycloid of the fused CoM"),
        &mut w,
    )?;
    w.flush()?;
    writeln!(
        out,
        "\nwrote {}, {} and {}",
        fits.display(),
        segp.display(),
        svg.display()
    )?;
    Ok(())
}
