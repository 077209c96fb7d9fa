//! `stride solve`: the multi-contact centroidal OCP of thesis eq. 4.20 on a bundled scenario or a JSON
//! scenario file. Prints the SQP iteration log and a thesis Table 4.1-style summary, and writes
//! `solution.json`, `trajectory.csv`, `problem.json`, `checks.json` and the figures to `--out`:
//! `state.svg` (Fig. 4.8), `occupancy.svg` (Fig. 4.9) and `cone_margins.svg`.
//!
//! Fig. 4.9 and the occupancy must-show compare the run with and without the occupancy term, so when
//! mixtures are available `stride solve` also solves the other variant (occupancy term flipped,
//! quietly, after the main solve: the timing table is the main solve's alone); `--no-compare` skips it.
use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use robotics::centroidal::ControlKind;
use robotics::locomotion::figures::{self, OccupancyFigure};
use robotics::locomotion::report::{self, Checks, RegionSettings, Summary, occupancy_report};
use robotics::locomotion::{
    LocomotionSettings, LocomotionSolution, Mixtures, ResolvedProblem, mixtures_from_model, solve,
};
use robotics::occupancy::OccupancyModel;

use super::options::{OutArgs, RobotArgs, ScenarioArgs, ThreadArgs};

/// Arguments of `stride solve`.
#[derive(Debug, Args)]
pub struct SolveArgs {
    /// The scenario (default: stairs-handrail-15cm).
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The robot.
    #[command(flatten)]
    pub robot: RobotArgs,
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
    /// Do not solve the comparison variant (occupancy term flipped) used by Fig. 4.9 and the occupancy
    /// report; Fig. 4.9 then shows the main run alone.
    #[arg(long)]
    pub no_compare: bool,
    /// Phase durations become decision variables within their bounds (default ±30 %).
    #[arg(long)]
    pub optimize_durations: bool,
    /// Drop the kinematic boxes of the CoM over the stance feet.
    #[arg(long)]
    pub no_kinematic_box: bool,
    /// Inner CWC factor alpha.
    #[arg(long, default_value_t = 0.3)]
    pub alpha: f64,
    /// Where the results go.
    #[command(flatten)]
    pub out: OutArgs,
    /// Do not print the iteration log.
    #[arg(long)]
    pub quiet: bool,
    /// Threads.
    #[command(flatten)]
    pub threads: ThreadArgs,
}

/// Whether the occupancy term was on, in words.
fn label_of(problem: &ResolvedProblem) -> &'static str {
    if problem.settings.occupancy {
        "with the occupancy term"
    } else {
        "without the occupancy term"
    }
}

/// Runs the subcommand.
pub fn run(args: SolveArgs) -> anyhow::Result<()> {
    let control: ControlKind = args.control.parse().map_err(anyhow::Error::msg)?;
    let robot = args.robot.spec()?;
    let scenario = args.scenario.load("stairs-handrail-15cm", robot)?;
    // The mixtures are loaded even with --no-occupancy: the report and Fig. 4.9 evaluate against them.
    let mixtures: Option<Mixtures> = match &args.occupancy {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading occupancy model `{}`", path.display()))?;
            let model = OccupancyModel::from_json_str(&text)
                .with_context(|| format!("parsing occupancy model `{}`", path.display()))?;
            Some(mixtures_from_model(&model))
        }
        // Built-in robots ship their learned mixtures (robotics/data/occupancy, `stride learn`); a URDF
        // robot is not the built-in of the same name, so it needs --occupancy.
        None if args.robot.urdf.is_none() => OccupancyModel::builtin(&scenario.robot.name)
            .ok()
            .map(|m| mixtures_from_model(&m)),
        None => None,
    };
    let mut out = std::io::stdout().lock();
    if mixtures.is_none() && !args.no_occupancy {
        writeln!(
            out,
            "note: no occupancy model for robot `{}` (give --occupancy FILE): solving without the occupancy term",
            scenario.robot.name
        )?;
    }
    let mut settings = LocomotionSettings {
        control,
        occupancy: mixtures.is_some() && !args.no_occupancy,
        optimize_durations: args.optimize_durations,
        kinematic_box: !args.no_kinematic_box,
        alpha: args.alpha,
        ..LocomotionSettings::default()
    };
    args.threads.apply(&mut settings.sqp);
    let problem = ResolvedProblem::new(&scenario, &settings, mixtures.as_ref())?;
    let n_int: usize = problem.phases.iter().map(|p| p.intervals).sum();
    writeln!(
        out,
        "stride solve: {} on {} ({:.1} kg, CoM {:.3} m above the soles{}), {} control, {} phases, {} intervals, {:.1} s of motion",
        scenario.name,
        scenario.robot.name,
        scenario.robot.mass,
        scenario.robot.com_height,
        match &args.robot.urdf {
            Some(p) => format!(", from {}", p.display()),
            None => String::new(),
        },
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
    // The comparison variant (occupancy term flipped) for Fig. 4.9 and the occupancy report.
    let mut runs: Vec<(ResolvedProblem, LocomotionSolution)> = Vec::new();
    if let Some(mix) = mixtures.as_ref().filter(|_| !args.no_compare) {
        let flipped = LocomotionSettings {
            occupancy: !settings.occupancy,
            ..settings.clone()
        };
        let p2 = ResolvedProblem::new(&scenario, &flipped, Some(mix))?;
        let s2 = solve(&p2, None)?;
        writeln!(
            out,
            "comparison run {}: {:?} in {} iterations ({:.3} s), objective {:.6e}",
            label_of(&p2),
            s2.sqp.status,
            s2.sqp.iterations,
            s2.sqp.timing.total,
            s2.sqp.objective
        )?;
        runs.push((p2, s2));
    }
    runs.insert(0, (problem, sol));
    // With the occupancy term first (black in Fig. 4.9), without second (green).
    runs.sort_by_key(|(p, _)| !p.settings.occupancy);
    let mut reports = Vec::new();
    if let Some(mix) = &mixtures {
        for (p, s) in &runs {
            let r = occupancy_report(p, s, mix, &RegionSettings::default())?;
            r.write_text(label_of(p), &mut out)?;
            reports.push(serde_json::json!({ "run": label_of(p), "report": r }));
        }
    }
    let (problem, sol) = runs
        .iter()
        .find(|(p, _)| p.settings.occupancy == settings.occupancy)
        .context("the main run is missing")?;
    let dir = args.out.create()?;
    let write = |name: &str, text: String| -> anyhow::Result<()> {
        let p = dir.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing `{}`", p.display()))
    };
    write("solution.json", serde_json::to_string_pretty(sol)?)?;
    write("problem.json", serde_json::to_string_pretty(problem)?)?;
    write(
        "checks.json",
        serde_json::to_string_pretty(&serde_json::json!({
            "summary": summary,
            "checks": checks,
            "occupancy": reports,
        }))?,
    )?;
    let mut csv = Vec::new();
    report::write_csv(problem, sol, &mut csv)?;
    write("trajectory.csv", String::from_utf8(csv)?)?;
    let mut svg = Vec::new();
    figures::write_state_svg(
        &[(args.control.as_str(), sol)],
        scenario.robot.mass,
        &mut svg,
    )?;
    write("state.svg", String::from_utf8(svg)?)?;
    let mut svg = Vec::new();
    figures::write_cone_margins_svg(problem, sol, &mut svg)?;
    write("cone_margins.svg", String::from_utf8(svg)?)?;
    let mut written = vec![
        "solution.json",
        "problem.json",
        "checks.json",
        "trajectory.csv",
    ];
    written.extend(["state.svg", "cone_margins.svg"]);
    let fig = OccupancyFigure::default();
    if let Some(mix) = mixtures.as_ref().and_then(|m| m.get(&fig.effector)) {
        let series: Vec<(String, &ResolvedProblem, &LocomotionSolution)> = runs
            .iter()
            .map(|(p, s)| (format!("{} ({:?})", label_of(p), s.sqp.status), p, s))
            .collect();
        let series: Vec<(&str, &ResolvedProblem, &LocomotionSolution)> = series
            .iter()
            .map(|(l, p, s)| (l.as_str(), *p, *s))
            .collect();
        let mut svg = Vec::new();
        figures::write_occupancy_svg(&series, mix, &fig, &mut svg)?;
        write("occupancy.svg", String::from_utf8(svg)?)?;
        written.push("occupancy.svg");
    }
    writeln!(out, "wrote {} to {}", written.join(", "), dir.display())?;
    if !sol.converged() {
        return Err(super::Failure(format!(
            "the OCP did not converge ({:?}): {}",
            sol.sqp.status, sol.sqp.message
        ))
        .into());
    }
    Ok(())
}
