//! `stride solve`: the multi-contact centroidal OCP of thesis eq. 4.20 on a bundled scenario or a JSON
//! scenario file. Prints the SQP iteration log and a thesis Table 4.1-style summary, and writes
//! `solution.json`, `trajectory.csv`, `problem.json` and `checks.json` to `--out`.
use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use robotics::centroidal::ControlKind;
use robotics::locomotion::report::{self, Checks, Summary};
use robotics::locomotion::{
    BUILTIN_SCENARIOS, LocomotionSettings, Mixtures, ResolvedProblem, RobotSpec, Scenario,
    mixtures_from_model, solve,
};
use robotics::occupancy::OccupancyModel;

/// Arguments of `stride solve`.
#[derive(Debug, Args)]
pub struct SolveArgs {
    /// A bundled scenario (walk, long-steps, stairs-10cm, stairs-handrail-15cm) or a scenario JSON file.
    #[arg(default_value = "stairs-handrail-15cm")]
    pub scenario: String,
    /// Robot class: hrp2 or talos (default: the scenario's own; stairs-handrail-15cm uses talos).
    #[arg(long)]
    pub robot: Option<String>,
    /// Control formulation: wrench (u_c, inner CWC) or forces (u_f, exact friction cones).
    #[arg(long, default_value = "wrench")]
    pub control: String,
    /// Occupancy model JSON (learned mixtures per end effector, `stride learn` output); the built-in
    /// robots use their shipped mixtures when this is not given.
    #[arg(long)]
    pub occupancy: Option<PathBuf>,
    /// Drop the occupancy term -Σ log p_i(c).
    #[arg(long)]
    pub no_occupancy: bool,
    /// Phase durations become decision variables within their bounds (default ±30 %).
    #[arg(long)]
    pub optimize_durations: bool,
    /// Shooting intervals per second of motion.
    #[arg(long)]
    pub intervals_per_second: Option<f64>,
    /// Drop the kinematic boxes of the CoM over the stance feet.
    #[arg(long)]
    pub no_kinematic_box: bool,
    /// Inner CWC factor alpha.
    #[arg(long, default_value_t = 0.3)]
    pub alpha: f64,
    /// Friction coefficient of the floor and treads (bundled scenarios only).
    #[arg(long)]
    pub mu: Option<f64>,
    /// Output directory.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Do not print the iteration log.
    #[arg(long)]
    pub quiet: bool,
}

/// Loads the scenario of the arguments.
pub fn load_scenario(name: &str, robot: Option<&str>, mu: Option<f64>) -> anyhow::Result<Scenario> {
    let robot = robot.map(RobotSpec::builtin).transpose()?;
    if BUILTIN_SCENARIOS.contains(&name) {
        let robot_or = |r: Option<RobotSpec>, d: fn() -> RobotSpec| r.unwrap_or_else(d);
        let mu = mu.unwrap_or(0.7);
        return Ok(match name {
            "stairs-10cm" => Scenario::stairs_10cm(robot_or(robot, RobotSpec::hrp2), mu)?,
            "stairs-handrail-15cm" => {
                Scenario::stairs_handrail_15cm(robot_or(robot, RobotSpec::talos), mu)?
            }
            _ => Scenario::builtin(name, robot)?,
        });
    }
    let text = std::fs::read_to_string(name)
        .with_context(|| format!("reading scenario `{name}` (not a bundled name either)"))?;
    let mut s = Scenario::from_json(&text)?;
    if let Some(r) = robot {
        s.robot = r;
    }
    Ok(s)
}

/// Runs the subcommand.
pub fn run(args: SolveArgs) -> anyhow::Result<()> {
    let control: ControlKind = args.control.parse().map_err(anyhow::Error::msg)?;
    let mut scenario = load_scenario(&args.scenario, args.robot.as_deref(), args.mu)?;
    if let Some(n) = args.intervals_per_second {
        scenario.intervals_per_second = n;
    }
    let mixtures: Option<Mixtures> = match (&args.occupancy, args.no_occupancy) {
        (Some(path), false) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading occupancy model `{}`", path.display()))?;
            let model = OccupancyModel::from_json_str(&text)
                .with_context(|| format!("parsing occupancy model `{}`", path.display()))?;
            Some(mixtures_from_model(&model))
        }
        // Built-in robots ship their learned mixtures (robotics/data/occupancy, `stride learn`).
        (None, false) => match OccupancyModel::builtin(&scenario.robot.name) {
            Ok(model) => Some(mixtures_from_model(&model)),
            Err(_) => None,
        },
        _ => None,
    };
    let mut out = std::io::stdout().lock();
    if mixtures.is_none() && !args.no_occupancy {
        writeln!(
            out,
            "note: no occupancy model for robot `{}` (give --occupancy FILE): solving without the occupancy term",
            scenario.robot.name
        )?;
    }
    let settings = LocomotionSettings {
        control,
        occupancy: mixtures.is_some(),
        optimize_durations: args.optimize_durations,
        kinematic_box: !args.no_kinematic_box,
        alpha: args.alpha,
        ..LocomotionSettings::default()
    };
    let problem = ResolvedProblem::new(&scenario, &settings, mixtures.as_ref())?;
    let n_int: usize = problem.phases.iter().map(|p| p.intervals).sum();
    writeln!(
        out,
        "stride solve: {} on {} ({:.0} kg), {} control, {} phases, {} intervals, {:.1} s of motion",
        scenario.name,
        scenario.robot.name,
        scenario.robot.mass,
        args.control,
        problem.phases.len(),
        n_int,
        problem.duration()
    )?;
    drop(out);
    let log: Option<Box<dyn Write + Send>> = if args.quiet {
        None
    } else {
        Some(Box::new(std::io::stdout()))
    };
    let sol = solve(&problem, log)?;
    let summary = Summary::new(&problem, &sol);
    let checks = Checks::compute(&problem, &sol)?;
    let mut out = std::io::stdout().lock();
    writeln!(out)?;
    writeln!(out, "{}", sol.sqp.message)?;
    summary.write_table(&mut out)?;
    writeln!(
        out,
        "checks: re-integration {:.2e}, cone violation {:.2e}, outside exact CWC {}/{}, terminal rest {:.2e}, box violation {:.2e}",
        checks.reintegration,
        checks.cone_violation,
        checks.exact_cwc_outside,
        checks.nodes,
        checks.terminal_rest,
        checks.box_violation
    )?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating `{}`", args.out.display()))?;
    let write = |name: &str, text: String| -> anyhow::Result<()> {
        let p = args.out.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing `{}`", p.display()))
    };
    write("solution.json", serde_json::to_string_pretty(&sol)?)?;
    write("problem.json", serde_json::to_string_pretty(&problem)?)?;
    write(
        "checks.json",
        serde_json::to_string_pretty(&serde_json::json!({ "summary": summary, "checks": checks }))?,
    )?;
    let mut csv = Vec::new();
    report::write_csv(&problem, &sol, &mut csv)?;
    write("trajectory.csv", String::from_utf8(csv)?)?;
    let mut svg = Vec::new();
    robotics::locomotion::figures::write_state_svg(
        &[(args.control.as_str(), &sol)],
        scenario.robot.mass,
        &mut svg,
    )?;
    write("state.svg", String::from_utf8(svg)?)?;
    writeln!(
        out,
        "wrote solution.json, problem.json, checks.json, trajectory.csv, state.svg to {}",
        args.out.display()
    )?;
    if !sol.converged() {
        bail!(
            "the OCP did not converge ({:?}): {}",
            sol.sqp.status,
            sol.sqp.message
        );
    }
    Ok(())
}
