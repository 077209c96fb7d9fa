//! `stride solve`: the multi-contact centroidal OCP of thesis eq. 4.20 on a bundled scenario or a JSON
//! scenario file. Prints the SQP iteration log and a thesis Table 4.1-style summary, and writes
//! `solution.json`, `trajectory.csv`, `problem.json`, `checks.json` and the figures to `--out`:
//! `state.svg` (Fig. 4.8), `occupancy.svg` (Fig. 4.9) and `cone_margins.svg`.
//!
//! With `--whole-body` it then follows the plan with the robot's whole body (the second-order
//! hierarchical inverse kinematics of `robotics::wholebody`), prints the tracking report and writes
//! `wholebody.csv`, `wholebody.json` and `wholebody.svg`, and the motion page `motion.html` (the
//! result in 3-D, also when the tracking failed: see `stride view`).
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
use robotics::locomotion::posture::{PostureSettings, posture_report};
use robotics::locomotion::report::{self, Checks, RegionSettings, Summary, occupancy_report};
use robotics::locomotion::{
    LocomotionSettings, LocomotionSolution, Mixtures, ResolvedProblem, mixtures_from_model, solve,
};
use robotics::occupancy::OccupancyModel;
use robotics::wholebody::swing::validate_waypoints_for;
use robotics::wholebody::{WholeBodyInput, follow_plan};

use super::options::{
    LimitArgs, OutArgs, PlanArgs, RobotArgs, ScenarioArgs, ThreadArgs, WholeBodyArgs,
};
use super::output::{Inputs, Outputs, first_non_finite, first_non_finite_csv, write_file};

/// The files `stride solve` writes (a failed solve writes them as `NAME.failed.EXT`).
const RESULT_FILES: [&str; 7] = [
    "solution.json",
    "problem.json",
    "checks.json",
    "trajectory.csv",
    "state.svg",
    "cone_margins.svg",
    "occupancy.svg",
];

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
    /// Size, time and iteration limits.
    #[command(flatten)]
    pub limits: LimitArgs,
    /// The plan's kinematic terms.
    #[command(flatten)]
    pub plan: PlanArgs,
    /// The whole-body stage.
    #[command(flatten)]
    pub whole_body: WholeBodyArgs,
}

/// The files `stride solve --whole-body` adds.
const WHOLE_BODY_FILES: [&str; 4] = [
    "wholebody.csv",
    "wholebody.json",
    "wholebody.svg",
    stride::view::PAGE_NAME,
];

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
    let inputs = Inputs::new(
        [
            args.scenario.file(),
            args.robot.urdf.as_deref(),
            args.robot.srdf.as_deref(),
            args.occupancy.as_deref(),
        ]
        .into_iter()
        .flatten(),
    );
    // Checked before the solve: results never overwrite an input.
    let mut names = RESULT_FILES.to_vec();
    if args.whole_body.whole_body {
        names.extend(WHOLE_BODY_FILES);
    }
    let mut outputs = Outputs::new(&args.out.out, &names, &inputs)?;
    let mut out = std::io::stdout().lock();
    // A `problem.json` written by an earlier solve is re-solved as written (its settings, cones,
    // mixtures and guess); a scenario is resolved with the command's options.
    let (problem, scenario, mixtures) = match args.scenario.file().map(read_problem).transpose()? {
        Some(Some(mut problem)) => {
            writeln!(
                out,
                "note: re-solving `{}` as written: its formulation and settings are used (threads and limits from the command line)",
                args.scenario
                    .file()
                    .map_or(String::new(), |f| f.display().to_string())
            )?;
            args.threads.apply(&mut problem.settings.sqp);
            args.limits
                .apply(&mut problem.settings.limits, &mut problem.settings.sqp)?;
            let mixtures = mixtures_of(&problem);
            (problem, None, mixtures)
        }
        _ => {
            let robot = args.robot.spec()?;
            let scenario = args.scenario.load("stairs-handrail-15cm", robot)?;
            let mixtures = load_mixtures(&args, &scenario)?;
            if mixtures.is_none() && !args.no_occupancy {
                write_learn_note(&mut out, &args, &scenario.robot.name)?;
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
            args.limits.apply(&mut settings.limits, &mut settings.sqp)?;
            args.plan.apply(&mut settings)?;
            let problem = ResolvedProblem::new(&scenario, &settings, mixtures.as_ref())?;
            (problem, Some(scenario), mixtures)
        }
    };
    // The whole-body input is checked before the solve: a bad waypoint should not wait for it.
    let whole_body_input = if args.whole_body.whole_body {
        let class = &problem.robot.name;
        let model = args.robot.kinematic_model(class)?.with_context(|| {
            format!(
                "the scenario's robot `{class}` has no built-in kinematic model: give --urdf FILE for the whole-body motion"
            )
        })?;
        let input = match (&scenario, args.scenario.file()) {
            (Some(sc), Some(path)) => {
                let name = path.display();
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading scenario `{name}`"))?;
                let input = WholeBodyInput::from_scenario_json(&text)
                    .with_context(|| format!("scenario `{name}`"))?;
                validate_waypoints_for(&sc.sequence, &input.swings)
                    .with_context(|| format!("scenario `{name}`"))?;
                input
            }
            _ => WholeBodyInput::default(),
        };
        Some((model, input))
    } else {
        None
    };
    let settings = problem.settings.clone();
    let control_name = match settings.control {
        ControlKind::Wrench => "wrench",
        ControlKind::Forces => "forces",
    };
    let n_int: usize = problem.phases.iter().map(|p| p.intervals).sum();
    writeln!(
        out,
        "stride solve: {} on {} ({:.1} kg, CoM {:.3} m above the soles{}), {} control, {} phases, {} intervals, {:.1} s of motion",
        problem.scenario,
        problem.robot.name,
        problem.robot.mass,
        problem.robot.com_height,
        match &args.robot.urdf {
            Some(p) => format!(", from {}", p.display()),
            None => String::new(),
        },
        control_name,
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
    if let (Some(mix), Some(scenario)) = (mixtures.as_ref().filter(|_| !args.no_compare), &scenario)
    {
        let flipped = LocomotionSettings {
            occupancy: !settings.occupancy,
            ..settings.clone()
        };
        let p2 = ResolvedProblem::new(scenario, &flipped, Some(mix))?;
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
    // What the plans ask of the legs (per-node IK on the robot's model).
    let mut postures = Vec::new();
    if let Some(model) = args.robot.kinematic_model(&runs[0].0.robot.name)? {
        for (p, s) in &runs {
            let r = posture_report(&model, p, s, &PostureSettings::default())?;
            r.write_text(label_of(p), &mut out)?;
            postures.push(serde_json::json!({ "run": label_of(p), "report": r }));
        }
    }
    let (problem, sol) = runs
        .iter()
        .find(|(p, _)| p.settings.occupancy == settings.occupancy)
        .context("the main run is missing")?;
    outputs.stage(
        "solution.json",
        serde_json::to_string_pretty(sol)?.as_bytes(),
    )?;
    outputs.stage(
        "problem.json",
        serde_json::to_string_pretty(problem)?.as_bytes(),
    )?;
    outputs.stage(
        "checks.json",
        serde_json::to_string_pretty(&serde_json::json!({
            "summary": summary,
            "checks": checks,
            "occupancy": reports,
            "postures": postures,
        }))?
        .as_bytes(),
    )?;
    let mut csv = Vec::new();
    report::write_csv(problem, sol, &mut csv)?;
    let csv = String::from_utf8(csv)?;
    outputs.stage("trajectory.csv", csv.as_bytes())?;
    let mut svg = Vec::new();
    figures::write_state_svg(&[(control_name, sol)], problem.robot.mass, &mut svg)?;
    outputs.stage("state.svg", &svg)?;
    let mut svg = Vec::new();
    figures::write_cone_margins_svg(problem, sol, &mut svg)?;
    outputs.stage("cone_margins.svg", &svg)?;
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
        outputs.stage("occupancy.svg", &svg)?;
    }
    // A result with a non-finite number is a failure, whatever the solver's status.
    let non_finite = match first_non_finite(sol)? {
        Some(at) => Some(format!("solution.json: {at}")),
        None => first_non_finite_csv(&csv).map(|at| format!("trajectory.csv: {at}")),
    };
    let dir = outputs.dir().to_path_buf();
    if sol.converged() && non_finite.is_none() {
        let written = outputs.commit()?;
        writeln!(out, "wrote {} to {}", written.join(", "), dir.display())?;
        if let Some((model, input)) = &whole_body_input {
            drop(out);
            whole_body(&args, model, input, problem, sol, &dir, &inputs)?;
        }
        return Ok(());
    }
    if args.whole_body.whole_body {
        writeln!(out, "whole body: skipped (the plan did not converge)")?;
    }
    let written = outputs.commit_failed()?;
    writeln!(
        out,
        "wrote the diagnostics {} to {} (earlier results there are kept)",
        written.join(", "),
        dir.display()
    )?;
    let reason = match non_finite {
        Some(at) => format!(
            "the result holds a non-finite number ({at}): the input's scales overflow (e.g. a mass of {:e} kg)",
            problem.robot.mass
        ),
        None => format!(
            "the OCP did not converge ({:?}): {}",
            sol.sqp.status, sol.sqp.message
        ),
    };
    Err(super::Failure(reason).into())
}

/// The whole-body stage: the motion, its tracking report (printed), `wholebody.csv`, `.json`, `.svg`.
/// Fails (after writing the files) when a task was not followed.
fn whole_body(
    args: &SolveArgs,
    model: &robotics::model::RobotModel,
    input: &WholeBodyInput,
    problem: &ResolvedProblem,
    sol: &LocomotionSolution,
    dir: &std::path::Path,
    inputs: &Inputs,
) -> anyhow::Result<()> {
    let settings = args.whole_body.settings();
    let start = std::time::Instant::now();
    let stride_n = args.whole_body.collision_stride;
    let followed = follow_plan(model, problem, sol, &settings, &input.swings, stride_n)?;
    let elapsed = start.elapsed().as_secs_f64();
    let (wb_model, motion) = (&followed.model, &followed.motion);
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "whole body on {} (nv = {}): {} steps of {:.1} ms in {:.3} s{}",
        wb_model.name,
        wb_model.nv,
        motion.times.len() - 1,
        1e3 * motion.dt,
        elapsed,
        if stride_n > 0 {
            " (with the self-collision check)"
        } else {
            ""
        }
    )?;
    motion.report.write_text(&mut out)?;
    let write =
        |name: &str, f: &dyn Fn(&mut Vec<u8>) -> std::io::Result<()>| -> anyhow::Result<()> {
            let mut buf = Vec::new();
            f(&mut buf)?;
            write_file(&dir.join(name), &buf, inputs)
        };
    write("wholebody.csv", &|w| motion.write_csv(wb_model, w))?;
    write("wholebody.json", &|w| motion.write_json(wb_model, w))?;
    write("wholebody.svg", &|w| {
        motion.write_svg(&settings.thresholds, w)
    })?;
    // The page is written whatever the tracking's verdict: a failed motion is one to look at.
    let (bytes, _) = super::view::write_motion_page(
        &dir.join(stride::view::PAGE_NAME),
        problem,
        sol,
        Some(stride::view::RobotMotion {
            model: wb_model,
            times: &motion.times,
            configurations: &motion.configurations,
            report: Some(&motion.report),
        }),
        inputs,
    )?;
    writeln!(
        out,
        "wrote wholebody.csv, wholebody.json, wholebody.svg, {} ({:.2} MB) to {}",
        stride::view::PAGE_NAME,
        bytes as f64 / 1e6,
        dir.display()
    )?;
    if let Some(f) = motion.report.failures.first() {
        return Err(super::Failure(format!(
            "the whole-body motion does not follow the plan: `{}` from t = {:.3} s (error {:.3e} > {:.1e}, level residual {:.3e}){}",
            f.task,
            f.time,
            f.error,
            f.threshold,
            f.level_residual,
            if motion.report.failures.len() > 1 {
                format!(", and {} more task(s)", motion.report.failures.len() - 1)
            } else {
                String::new()
            }
        ))
        .into());
    }
    if let Some(c) = motion
        .report
        .self_collision
        .as_ref()
        .filter(|c| c.colliding_samples > 0)
    {
        return Err(super::Failure(format!(
            "the whole-body motion self-collides at {} sample(s), first minimum at t = {:.3} s ({} - {})",
            c.colliding_samples, c.time, c.links.0, c.links.1
        ))
        .into());
    }
    Ok(())
}

/// The problem of a `problem.json` file (`None`: the file is not one, e.g. a scenario).
fn read_problem(path: &std::path::Path) -> anyhow::Result<Option<ResolvedProblem>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading `{}`", path.display()))?;
    // A problem file is the one JSON object with a `formulation` field.
    let is_problem = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .is_some_and(|v| v.get("formulation").is_some());
    if !is_problem {
        return Ok(None);
    }
    ResolvedProblem::from_json(&text)
        .map(Some)
        .with_context(|| format!("reading the problem `{}`", path.display()))
}

/// The mixtures of a resolved problem's occupancy terms, by end effector.
fn mixtures_of(problem: &ResolvedProblem) -> Option<Mixtures> {
    let m: Mixtures = problem
        .phases
        .iter()
        .flat_map(|p| &p.occupancy)
        .map(|t| (t.effector.clone(), t.mixture.clone()))
        .collect();
    (!m.is_empty()).then_some(m)
}

/// The mixtures of `--occupancy`, or the shipped ones of a built-in robot. They are loaded even with
/// `--no-occupancy`: the report and Fig. 4.9 evaluate against them.
fn load_mixtures(
    args: &SolveArgs,
    scenario: &robotics::locomotion::Scenario,
) -> anyhow::Result<Option<Mixtures>> {
    Ok(match &args.occupancy {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading occupancy model `{}`", path.display()))?;
            let model = OccupancyModel::from_json_str(&text)
                .with_context(|| format!("parsing occupancy model `{}`", path.display()))?;
            Some(mixtures_from_model(&model))
        }
        // Built-in robots ship their learned mixtures (robotics/data/occupancy, `stride learn`); a URDF
        // robot is not the built-in of the same name, so it needs --occupancy.
        None if args.robot.urdf.is_none() => args.plan.builtin_mixtures(&scenario.robot.name),
        None => None,
    })
}

/// The note of a robot without mixtures: the `stride learn` run that makes them.
fn write_learn_note(out: &mut dyn Write, args: &SolveArgs, robot: &str) -> anyhow::Result<()> {
    let source = match &args.robot.urdf {
        Some(u) => format!(
            "--urdf {}{}",
            u.display(),
            args.robot
                .srdf
                .as_ref()
                .map(|s| format!(" --srdf {}", s.display()))
                .unwrap_or_default()
        ),
        None => "--robot hrp2|talos".into(),
    };
    writeln!(
        out,
        "note: no occupancy model for robot `{robot}`: solving without the occupancy term. Learn one with\n  stride learn {source} --out {robot}-occupancy.json\nand pass it with --occupancy {robot}-occupancy.json"
    )?;
    Ok(())
}
