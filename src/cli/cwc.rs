//! `stride cwc`: the centroidal wrench cone of one contact phase, its Lorentz approximations, the
//! containment table of thesis §4.4.4 and the LIPM cross-section of Fig. 4.7.
use std::io::Write;

use anyhow::Context;
use clap::Args;
use robotics::contact::ContactSequence;
use robotics::cwc::validation::{self, SampleBox};
use robotics::cwc::{ApproxSettings, LorentzApproximation, WrenchRays};
use robotics::plot::{SectionSettings, lipm_section, write_section_svg};

use super::output::{Inputs, write_file};

/// Arguments of `stride cwc`.
#[derive(Debug, Args)]
pub struct CwcArgs {
    /// A scenario JSON file (a contact sequence) or a built-in configuration: stairs-two-feet, handrail,
    /// four-contacts.
    #[arg(long, default_value = "handrail")]
    pub scenario: String,
    /// Phase index (default: the built-in configuration's phase, or 0 for a file).
    #[arg(long)]
    pub phase: Option<usize>,
    /// Inner-cone factor (in [1/5, 1/sqrt 5] for a safe cone).
    #[arg(long, default_value_t = 0.3)]
    pub alpha: f64,
    /// Number of sampled wrenches (at most 10^7).
    #[arg(long, default_value_t = 5000, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=10_000_000))]
    pub samples: usize,
    /// Random seed of the sampler.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Robot mass (kg).
    #[arg(long, default_value_t = 90.0)]
    pub mass: f64,
    /// CoM height above the contact points' centroid (m).
    #[arg(long, default_value_t = 0.9)]
    pub com_height: f64,
    /// Rays per friction cone (3 to 1024).
    #[arg(long, default_value_t = 4, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(3..=1024))]
    pub rays: usize,
    /// Write the LIPM cross-section here as SVG.
    #[arg(long)]
    pub svg: Option<std::path::PathBuf>,
}

/// Runs the subcommand.
pub fn run(args: CwcArgs) -> anyhow::Result<()> {
    let (name, sequence, default_phase) =
        if validation::BUILTIN_NAMES.contains(&args.scenario.as_str()) {
            let c = validation::builtin(&args.scenario)?;
            (
                format!("{} ({})", c.name, c.description),
                c.sequence,
                c.phase,
            )
        } else {
            let text = std::fs::read_to_string(&args.scenario).with_context(|| {
                format!(
                    "reading scenario `{}` (not a built-in name either)",
                    args.scenario
                )
            })?;
            (args.scenario.clone(), ContactSequence::from_json(&text)?, 0)
        };
    let k = args.phase.unwrap_or(default_phase);
    let phase = sequence.phase(k)?;
    let rays = WrenchRays::from_phase(phase, args.rays)?;
    let settings = ApproxSettings {
        rays_per_cone: args.rays,
        ..ApproxSettings::default()
    };
    let t = std::time::Instant::now();
    let approx = LorentzApproximation::compute(&rays, &settings)?;
    let elapsed = t.elapsed();
    let inner = approx.inner(args.alpha)?;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "scenario: {name}, phase {k} of {}",
        sequence.phases.len()
    )?;
    for c in &phase.contacts {
        let p = c.position();
        writeln!(
            out,
            "  {:<11} {} at ({:.3}, {:.3}, {:.3}), mu = {}",
            c.effector,
            kind(c),
            p.x,
            p.y,
            p.z,
            c.mu
        )?;
    }
    writeln!(
        out,
        "rays: {} ({} per cone); approximation in {:.3} ms: QP needed: {}, refinements {}, centre offset {:.1e}, MVEE iterations {}",
        rays.len(),
        args.rays,
        elapsed.as_secs_f64() * 1e3,
        approx.qp_used,
        approx.refinements,
        approx.center_offset,
        approx.mvee_iterations
    )?;
    writeln!(
        out,
        "axis d = {:?}",
        approx.outer.d.map(|v| (v * 1e4).round() / 1e4)
    )?;
    writeln!(
        out,
        "inner cone rows (alpha = {}), SecondOrderConeT(6) on (row0 . y, rows1..6 . y):",
        args.alpha
    )?;
    for r in inner.rows() {
        writeln!(
            out,
            "  [{}]",
            r.iter()
                .map(|v| format!("{v:+.5}"))
                .collect::<Vec<_>>()
                .join(", ")
        )?;
    }
    let bx = SampleBox::standing(phase, args.mass, args.com_height);
    let mut alphas = vec![0.2, args.alpha, 0.5];
    alphas.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    alphas.sort_by(f64::total_cmp);
    alphas.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    let t = std::time::Instant::now();
    let (rep, _) = validation::containment(&rays, &approx, &bx, args.samples, args.seed, &alphas)?;
    writeln!(
        out,
        "\n{} wrenches uniform in the box f0 +- {:?} m g, tau0 +- {:?} m g m around the standing wrench (m = {} kg, CoM {:?}); {:.2} s",
        args.samples,
        bx.force_half_width,
        bx.torque_half_width,
        args.mass,
        bx.com.map(|v| (v * 1e3).round() / 1e3),
        t.elapsed().as_secs_f64()
    )?;
    validation::write_table(&[(args.scenario.as_str(), &rep)], &mut out)?;
    if let Some(path) = &args.svg {
        let s = SectionSettings {
            mass: args.mass,
            com: bx.com,
            directions: 144,
            r_max: 40.0,
            alphas: vec![0.2, args.alpha],
        };
        let curves = lipm_section(&rays, &approx, &s)?;
        let mut buf = Vec::new();
        write_section_svg(
            &curves,
            &format!("CWC LIPM section: {}, phase {k}", args.scenario),
            &format!(
                "dL/dt = 0, ddc_z = 0, m = {} kg, CoM ({:.2}, {:.2}, {:.2}) m; ZMP (flat floor) = c_xy - (c_z/g) a",
                args.mass, bx.com[0], bx.com[1], bx.com[2]
            ),
            &mut buf,
        )?;
        // The scenario file read above is never the figure's destination.
        let inputs = Inputs::new([std::path::Path::new(&args.scenario)]);
        write_file(path, &buf, &inputs).with_context(|| format!("--svg {}", path.display()))?;
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}

fn kind(c: &robotics::contact::Contact) -> &'static str {
    match c.surface {
        robotics::contact::ContactSurface::Rectangle { .. } => "patch",
        robotics::contact::ContactSurface::Point => "point",
    }
}
