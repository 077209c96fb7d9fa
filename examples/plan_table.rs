//! What the plans ask of the legs: every bundled scenario on both built-in robot classes and the
//! TALOS URDF of `../shared/robots` (when present), with the thesis's variant (mixtures learned by
//! uniform sampling, the `-Σ log p_i(c)` term, no nominal-height term) and with the defaults
//! (stance-conditioned mixtures, the occupancy barrier, the nominal-height term). For each plan:
//! its SQP iterations (and the QPs the structured interior point handed to Clarabel), the CoM
//! height range over the stance soles against the half-sitting and straight-leg heights, the knee
//! flexion range and the peak static knee torque of a per-node IK
//! (`robotics::locomotion::posture`), the nodes no posture reaches, and the 95 %-region verdict.
//!
//! ```text
//! cargo run --release --example plan_table [-- --control forces] [-- --scenario walk ...]
//! ```
//!
//! The TALOS URDF has no shipped mixtures: the example learns both variants once (20000 samples per
//! end-effector, seed 2026, as `stride learn --urdf ...`) and keeps them in `target/plan_table/`.
use std::io::Write;
use std::path::{Path, PathBuf};

use clap::Parser;
use stride::robotics::centroidal::ControlKind;
use stride::robotics::collision::{CollisionModel, CollisionSettings};
use stride::robotics::locomotion::posture::{PostureSettings, posture_report};
use stride::robotics::locomotion::report::{RegionSettings, occupancy_report};
use stride::robotics::locomotion::{
    BUILTIN_SCENARIOS, LocomotionSettings, Mixtures, OccupancyCostKind, ResolvedProblem, RobotSpec,
    Scenario, mixtures_from_model, solve,
};
use stride::robotics::model::{HumanoidPreset, PackageResolver, RobotModel, RootJoint, Srdf};
use stride::robotics::occupancy::{
    LearnLimits, LearnSettings, OccupancyModel, STANDARD_END_EFFECTORS, SamplingMode,
    SamplingSettings, SelectionSettings, ShippedMixtures, learn_robot,
};

#[derive(Parser)]
struct Args {
    /// Control formulation: wrench or forces.
    #[arg(long, default_value = "wrench")]
    control: String,
    /// Only these scenarios (repeatable).
    #[arg(long = "scenario")]
    scenarios: Vec<String>,
    /// The robots folder (`package://` root of the TALOS URDF).
    #[arg(long, default_value = "../shared/robots")]
    robots: PathBuf,
    /// Override the defaults' nominal-height weight.
    #[arg(long)]
    height_weight: Option<f64>,
    /// Override the defaults' barrier mass.
    #[arg(long)]
    barrier_mass: Option<f64>,
    /// Print why the first unreachable node of a plan is unreachable.
    #[arg(long)]
    why: bool,
}

/// A robot of the table: its model, its centroidal class and its mixtures for both variants.
struct Robot {
    label: String,
    model: RobotModel,
    spec: RobotSpec,
    thesis: Mixtures,
    defaults: Mixtures,
}

fn builtin(preset: HumanoidPreset, spec: RobotSpec) -> anyhow::Result<Robot> {
    let name = spec.name.clone();
    let load = |v| -> anyhow::Result<Mixtures> {
        Ok(mixtures_from_model(&OccupancyModel::builtin_variant(
            &name, v,
        )?))
    };
    Ok(Robot {
        label: format!("{name} class"),
        model: RobotModel::builtin(preset)?,
        thesis: load(ShippedMixtures::Uniform)?,
        defaults: load(ShippedMixtures::Stance)?,
        spec,
    })
}

/// The TALOS URDF and its mixtures (learned into `cache` when absent there).
fn talos_urdf(robots: &Path, cache: &Path) -> anyhow::Result<Option<Robot>> {
    let dir = robots.join("example-robot-data/robots/talos_data");
    let (urdf, srdf) = (
        dir.join("robots/talos_reduced.urdf"),
        dir.join("srdf/talos.srdf"),
    );
    if !urdf.is_file() {
        eprintln!(
            "{} is absent: the TALOS URDF rows are skipped",
            urdf.display()
        );
        return Ok(None);
    }
    let mut model = RobotModel::from_urdf_file(
        &urdf,
        &PackageResolver::new([robots.to_path_buf()]),
        RootJoint::FreeFlyer,
    )?;
    model.apply_srdf(&Srdf::from_file(&srdf)?)?;
    model.add_standard_frame_aliases();
    let spec = RobotSpec::from_urdf_file(&urdf, Some(&srdf), &[], &RobotSpec::talos())?;
    std::fs::create_dir_all(cache)?;
    let learned = |mode: SamplingMode, file: &str| -> anyhow::Result<Mixtures> {
        let path = cache.join(file);
        if let Ok(text) = std::fs::read_to_string(&path) {
            return Ok(mixtures_from_model(&OccupancyModel::from_json_str(&text)?));
        }
        eprintln!(
            "learning the TALOS URDF's mixtures ({mode:?}) into {}",
            path.display()
        );
        let collision = CollisionModel::new(&model, &CollisionSettings::default())?;
        let settings = LearnSettings {
            seed: 2026,
            sampling: SamplingSettings {
                samples: 20_000,
                seed: 2026,
                ..SamplingSettings::default()
            },
            mode,
            selection: SelectionSettings {
                kl_samples: 20_000,
                ..SelectionSettings::default()
            },
            limits: LearnLimits::default(),
        };
        let (occ, _) = learn_robot(
            "talos-urdf",
            &model,
            &collision,
            &STANDARD_END_EFFECTORS,
            &settings,
            &|_| {},
        )?;
        std::fs::write(&path, occ.to_json_string()?)?;
        Ok(mixtures_from_model(&occ))
    };
    let thesis = learned(SamplingMode::Uniform, "talos_urdf_uniform.json")?;
    let defaults = learned(SamplingMode::default(), "talos_urdf.json")?;
    Ok(Some(Robot {
        label: "TALOS URDF".into(),
        model,
        spec,
        thesis,
        defaults,
    }))
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let control: ControlKind = args.control.parse().map_err(anyhow::Error::msg)?;
    let cache = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/plan_table");
    let mut robots = vec![
        builtin(HumanoidPreset::Hrp2, RobotSpec::hrp2())?,
        builtin(HumanoidPreset::Talos, RobotSpec::talos())?,
    ];
    robots.extend(talos_urdf(&args.robots, &cache)?);
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{control:?} control. CoM: height over the stance soles (half-sitting / straight legs); knees and peak static knee torque from a per-node IK (against the reference posture standing on one foot)."
    )?;
    writeln!(
        out,
        "| scenario | robot | variant | SQP it | time (s) | CoM over soles (m) | hs / straight (m) | max dev. from hs (cm) | knee (deg) | peak knee torque (N m, vs standing) | unreachable nodes | in 95 % regions |"
    )?;
    writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|")?;
    for name in BUILTIN_SCENARIOS
        .iter()
        .filter(|n| args.scenarios.is_empty() || args.scenarios.iter().any(|s| s == *n))
    {
        for robot in &robots {
            let sc = Scenario::builtin(name, Some(robot.spec.clone()))?;
            for (variant, mixtures) in [("thesis", &robot.thesis), ("defaults", &robot.defaults)] {
                let mut settings = LocomotionSettings {
                    control,
                    ..LocomotionSettings::default()
                };
                if variant == "thesis" {
                    settings.occupancy_cost = OccupancyCostKind::LogDensity;
                    settings.w_height = 0.0;
                } else {
                    if let Some(w) = args.height_weight {
                        settings.w_height = w;
                    }
                    if let (Some(m), OccupancyCostKind::Barrier { mass, .. }) =
                        (args.barrier_mass, &mut settings.occupancy_cost)
                    {
                        *mass = m;
                    }
                }
                let p = ResolvedProblem::new(&sc, &settings, Some(mixtures))?;
                let s = solve(&p, None)?;
                let post = posture_report(&robot.model, &p, &s, &PostureSettings::default())?;
                let region = occupancy_report(&p, &s, mixtures, &RegionSettings::default())?;
                let inside: usize = region.effectors.iter().map(|e| e.inside).sum();
                let nodes: usize = region.effectors.iter().map(|e| e.nodes).sum();
                let hs = robot.spec.com_height;
                let dev = (hs - post.com_height[0]).max(post.com_height[1] - hs);
                writeln!(
                    out,
                    "| {name} | {} | {variant} | {}{} | {:.3} | {:.3}-{:.3} | {:.3} / {} | {:.1} | {:.0}-{:.0} | {:.0} ({:+.0} %) | {}/{} | {}/{} |",
                    robot.label,
                    s.sqp.iterations,
                    match (s.converged(), s.sqp.qp_handoffs) {
                        (false, _) => " (not converged)".to_string(),
                        (true, 0) => String::new(),
                        (true, k) => format!(" ({k} QP to Clarabel)"),
                    },
                    s.sqp.timing.total,
                    post.com_height[0],
                    post.com_height[1],
                    hs,
                    post.straight_leg_height
                        .map_or("-".into(), |h| format!("{h:.3}")),
                    100.0 * dev,
                    post.knee_flexion[0].to_degrees(),
                    post.knee_flexion[1].to_degrees(),
                    post.peak_knee_torque,
                    100.0 * (post.peak_knee_torque / post.reference_knee_torque - 1.0),
                    post.unreachable,
                    post.nodes,
                    inside,
                    nodes,
                )?;
                if args.why
                    && let Some((t, why)) = &post.first_unreachable
                {
                    writeln!(out, "|  | first unreachable node at t = {t:.2} s: {why} |")?;
                }
            }
        }
    }
    Ok(())
}
