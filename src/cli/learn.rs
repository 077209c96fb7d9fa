//! `stride learn`: learn the CoM occupancy mixtures of a robot's end-effectors (thesis §4.3).
//!
//! Loads a robot (built-in or URDF [+ SRDF]), samples the CoM in each end-effector frame (standing
//! on a flat sole by default, or the thesis's uniform joints with `--sampling uniform`), fits
//! Gaussian mixtures by EM and selects the number of components on the KL curve, then writes the model as JSON, prints the per-end-effector table and
//! optionally the SVG figures (marginals of KDE vs GMM, Fig. 4.2; KL against K, Fig. 4.3). The
//! library reports progress through callbacks; only this command draws the bars (on stderr).
//!
//! The shipped built-in mixtures are made with
//! `stride learn --robot hrp2 --seed 2026 --out robotics/data/occupancy/hrp2.json` and
//! `stride learn --robot hrp2 --seed 2026 --sampling uniform --out
//! robotics/data/occupancy/hrp2_uniform.json` (and `talos`).
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::{Context, bail};
use clap::Args;

use super::options::{LimitArgs, RobotArgs};
use super::output::{Inputs, write_file};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use robotics::collision::{CollisionModel, CollisionSettings};
use robotics::model::{RobotModel, RootJoint};
use robotics::occupancy::{
    ComponentSearch, Kde, LearnLimits, LearnProgress, LearnSettings, STANDARD_END_EFFECTORS,
    SamplingMode, SamplingSettings, SelectionSettings, StanceSettings, learn_robot, summary_table,
};
use robotics::plot::densities::{
    DensityPlotSettings, write_kl_curve_svg, write_marginal_densities_svg,
};

/// Arguments of `stride learn`.
#[derive(Debug, Args)]
pub struct LearnArgs {
    /// The robot: `--robot hrp2|talos` or `--urdf FILE [--srdf FILE]`.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// End-effector frames, comma separated (default: left_foot,right_foot,left_hand,right_hand).
    #[arg(long, value_delimiter = ',')]
    pub end_effectors: Vec<String>,
    /// Accepted samples per end-effector.
    #[arg(long, default_value_t = 20_000)]
    pub samples: usize,
    /// Monte-Carlo samples of the KDE for the KL estimates (default: as many as --samples).
    #[arg(long)]
    pub kl_samples: Option<usize>,
    /// Number of components: `auto` (scan 1..=--max-components on the KL curve) or a number.
    #[arg(long, default_value = "auto")]
    pub components: String,
    /// Largest number of components scanned by `--components auto`.
    #[arg(long, default_value_t = 16)]
    pub max_components: usize,
    /// EM restarts per size (the best likelihood is kept).
    #[arg(long)]
    pub restarts: Option<usize>,
    /// How configurations are drawn: `stance` (standing on a flat sole: base within a tilt range,
    /// the stance leg by IK, joint limits, self-collisions and static torques rejected) or `uniform`
    /// (the thesis's §4.3.2.2: every joint uniform, base at the identity, self-collisions rejected).
    #[arg(long, default_value = "stance", value_parser = ["stance", "uniform"])]
    pub sampling: String,
    /// Stance sampling: largest tilt of the base from upright (degrees).
    #[arg(long, default_value_t = 15.0)]
    pub max_base_tilt: f64,
    /// Stance sampling: largest yaw of the base relative to the stance sole (degrees).
    #[arg(long, default_value_t = 20.0)]
    pub max_base_yaw: f64,
    /// Stance sampling: share of the weight on the stance sole in the static-torque check (0 skips
    /// the check).
    #[arg(long, default_value_t = 1.0)]
    pub torque_load: f64,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output JSON file.
    #[arg(long)]
    pub out: PathBuf,
    /// Directory for the SVG figures (created if absent).
    #[arg(long)]
    pub svg_dir: Option<PathBuf>,
    /// Size limits (`--limit max_samples=N`, ...).
    #[command(flatten)]
    pub limits: LimitArgs,
}

fn load(args: &LearnArgs) -> anyhow::Result<(String, RobotModel)> {
    let model = args.robot.model(RootJoint::FreeFlyer)?;
    // Built-ins are keyed by their preset name (as `OccupancyModel::builtin` looks them up).
    let name = match &args.robot.robot {
        Some(r) => r.to_ascii_lowercase(),
        None => model.name.clone(),
    };
    Ok((name, model))
}

/// The learning settings of the command line, checked against the limits.
pub(crate) fn settings(args: &LearnArgs) -> anyhow::Result<LearnSettings> {
    let mut limits = LearnLimits::default();
    args.limits.apply_learn(&mut limits)?;
    let search = match args.components.as_str() {
        "auto" => {
            if args.max_components == 0 {
                bail!("--max-components must be >= 1");
            }
            // Checked before the list of sizes is made.
            if args.max_components > limits.max_components {
                bail!(
                    "--max-components {} exceeds the limit {} (raise it with --limit max_components=N)",
                    args.max_components,
                    limits.max_components
                );
            }
            ComponentSearch::Scan {
                ks: (1..=args.max_components).collect(),
            }
        }
        k => {
            let k: usize = k
                .parse()
                .with_context(|| format!("--components wants auto or a number, got `{k}`"))?;
            ComponentSearch::Fixed(k)
        }
    };
    let mut selection = SelectionSettings {
        search,
        kl_samples: args.kl_samples.unwrap_or(args.samples),
        ..SelectionSettings::default()
    };
    if let Some(r) = args.restarts {
        selection.em.restarts = r;
    }
    let mode = match args.sampling.as_str() {
        "uniform" => SamplingMode::Uniform,
        _ => {
            let stance = StanceSettings {
                max_base_tilt: args.max_base_tilt.to_radians(),
                max_base_yaw: args.max_base_yaw.to_radians(),
                torque_load: args.torque_load,
            };
            stance
                .validate()
                .context("--max-base-tilt, --max-base-yaw, --torque-load")?;
            SamplingMode::Stance(stance)
        }
    };
    let settings = LearnSettings {
        seed: args.seed,
        sampling: SamplingSettings {
            samples: args.samples,
            seed: args.seed,
            ..SamplingSettings::default()
        },
        mode,
        selection,
        limits,
    };
    settings
        .limits
        .check(&settings.sampling, &settings.selection)?;
    Ok(settings)
}

/// The bars of one end-effector.
struct Bars {
    sampling: ProgressBar,
    fitting: ProgressBar,
}

/// Runs the subcommand.
pub fn run(args: LearnArgs) -> anyhow::Result<()> {
    // Outputs never overwrite an input: checked before the (long) learning.
    let inputs = Inputs::new(
        [args.robot.urdf.as_deref(), args.robot.srdf.as_deref()]
            .into_iter()
            .flatten(),
    );
    inputs.check(&args.out).context("--out")?;
    let settings = settings(&args)?;
    let (robot, model) = load(&args)?;
    let ees: Vec<String> = if args.end_effectors.is_empty() {
        STANDARD_END_EFFECTORS
            .iter()
            .map(|s| s.to_string())
            .collect()
    } else {
        args.end_effectors.clone()
    };
    for e in &ees {
        model
            .frame_id(e)
            .with_context(|| format!("--end-effectors: `{e}` is not a frame of {robot}"))?;
    }
    let collision = CollisionModel::new(&model, &CollisionSettings::default())?;

    let multi = MultiProgress::new();
    let sample_style = ProgressStyle::with_template(
        "{prefix:>12} sampling {bar:30} {pos}/{len} accepted {msg} [{elapsed}]",
    )?;
    let fit_style = ProgressStyle::with_template(
        "{prefix:>12} fitting  {bar:30} {pos}/{len} fits {msg} [{elapsed}]",
    )?;
    let bars: BTreeMap<&str, Bars> = ees
        .iter()
        .map(|e| {
            let s = multi.add(ProgressBar::new(args.samples as u64));
            s.set_style(sample_style.clone());
            s.set_prefix(e.clone());
            let f = multi.add(ProgressBar::new(1));
            f.set_style(fit_style.clone());
            f.set_prefix(e.clone());
            (
                e.as_str(),
                Bars {
                    sampling: s,
                    fitting: f,
                },
            )
        })
        .collect();
    // Sampling progress arrives from worker threads in any order: keep the bar monotone.
    let lock = Mutex::new(());
    let progress = |p: LearnProgress<'_>| {
        let _guard = lock.lock();
        match p {
            LearnProgress::Sampling {
                end_effector,
                progress,
            } => {
                if let Some(b) = bars.get(end_effector) {
                    let pos = (progress.accepted as u64).max(b.sampling.position());
                    b.sampling.set_position(pos);
                    b.sampling
                        .set_message(format!("({} draws)", progress.drawn));
                    if progress.accepted >= progress.target {
                        b.sampling.finish();
                    }
                }
            }
            LearnProgress::Fitting {
                end_effector,
                progress,
            } => {
                if let Some(b) = bars.get(end_effector) {
                    b.fitting.set_length(progress.expected as u64);
                    b.fitting.set_position(progress.done as u64);
                    b.fitting.set_message(format!("(K = {})", progress.k));
                    if progress.done >= progress.expected {
                        b.fitting.finish();
                    }
                }
            }
        }
    };
    let names: Vec<&str> = ees.iter().map(String::as_str).collect();
    let (occ, reports) = learn_robot(&robot, &model, &collision, &names, &settings, &progress)?;
    drop(bars);
    multi.clear()?;

    let mut json = Vec::new();
    occ.write_json(&mut json)?;
    write_file(&args.out, &json, &inputs)
        .with_context(|| format!("--out {}", args.out.display()))?;
    let fit_seconds: BTreeMap<String, Vec<f64>> = reports
        .iter()
        .map(|(k, r)| (k.clone(), r.fit_seconds.clone()))
        .collect();
    let mut out = std::io::stdout().lock();
    write!(out, "{}", summary_table(&occ, &fit_seconds))?;
    writeln!(out, "wrote {}", args.out.display())?;

    if let Some(dir) = &args.svg_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("--svg-dir {}", dir.display()))?;
        for (name, m) in &occ.end_effectors {
            let kde = Kde::new(reports[name].cloud.flat(), 3, occ.selection.bandwidth)?;
            let label = "GMM".to_string();
            let plot = DensityPlotSettings {
                title: format!("{robot}: CoM in the {name} frame, KDE vs GMM"),
                ..DensityPlotSettings::default()
            };
            let path = dir.join(format!("{robot}_{name}_marginals.svg"));
            let mut svg = Vec::new();
            write_marginal_densities_svg(&mut svg, &kde, &[(label.as_str(), &m.gmm)], &plot)?;
            write_file(&path, &svg, &inputs)?;
            writeln!(out, "wrote {}", path.display())?;
        }
        let curves: Vec<(&str, &[_], Option<usize>)> = occ
            .end_effectors
            .iter()
            .map(|(n, m)| (n.as_str(), m.kl_curve.as_slice(), Some(m.k)))
            .collect();
        let path = dir.join(format!("{robot}_kl_curve.svg"));
        let mut svg = Vec::new();
        write_kl_curve_svg(
            &mut svg,
            &curves,
            &format!("{robot}: KL(KDE || GMM) against the number of components"),
        )?;
        write_file(&path, &svg, &inputs)?;
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}
