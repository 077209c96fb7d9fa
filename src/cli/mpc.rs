//! `stride mpc`: receding-horizon control of the centroidal model with real-time iterations on a
//! scenario, the centroidal model as the plant, an optional lateral push. Prints the median and worst time
//! per control step and the balance verdict with its criteria; writes `mpc.csv` and `mpc.json` to `--out`.
use std::io::Write;

use anyhow::Context;
use clap::Args;
use robotics::locomotion::mixtures_from_model;
use robotics::locomotion::mpc::{Mpc, MpcSettings, Push};
use robotics::occupancy::OccupancyModel;

use super::options::{LimitArgs, OutArgs, RobotArgs, ScenarioArgs, ThreadArgs};
use super::output::{Inputs, Outputs, first_non_finite, first_non_finite_csv};

/// Arguments of `stride mpc`.
///
/// The plan (the full OCP of eq. 4.20, solved once) is the reference; each control step shifts a window
/// of `--horizon` seconds, sets the measured state, does one SQP iteration (linearize + one QP)
/// and applies the first wrench. The window's cost is effort plus plan tracking: it has no occupancy term
/// (the plan has it only with `--plan-occupancy`).
#[derive(Debug, Args)]
pub struct MpcArgs {
    /// The scenario (default: walk).
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The scenario, as a named option (the same as the positional argument).
    #[arg(
        long = "scenario",
        value_name = "SCENARIO",
        conflicts_with = "scenario"
    )]
    pub scenario_option: Option<String>,
    /// The robot.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Window length (s), rounded to whole control periods (one shooting interval each).
    #[arg(long, default_value_t = 2.5)]
    pub horizon: f64,
    /// Lateral (+y) push force at the CoM (N); 0 for none.
    #[arg(long, default_value_t = 100.0)]
    pub push_force: f64,
    /// Push start (s).
    #[arg(long, default_value_t = 2.0)]
    pub push_time: f64,
    /// Push duration (s).
    #[arg(long, default_value_t = 0.1)]
    pub push_duration: f64,
    /// Control steps to run (default: the scenario's duration plus 1 s at rest).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Enforce the kinematic boxes of the CoM over the stance feet in the window too (the plan always has
    /// them and the balance verdict checks them; in the window they cost ~1.5-2x per step).
    #[arg(long)]
    pub kinematic_box: bool,
    /// Plan with the occupancy term of the robot's shipped mixtures (the window never has it).
    #[arg(long)]
    pub plan_occupancy: bool,
    /// Where `mpc.csv` (closed-loop trajectory and step times) and `mpc.json` (report) go.
    #[command(flatten)]
    pub out: OutArgs,
    /// Threads of the plan's solve (the window's real-time iterations run on one).
    #[command(flatten)]
    pub threads: ThreadArgs,
    /// Size, time and iteration limits of the plan (`--limit max_intervals=N` also bounds the
    /// window and the control steps).
    #[command(flatten)]
    pub limits: LimitArgs,
}

/// Runs the subcommand.
pub fn run(args: MpcArgs) -> anyhow::Result<()> {
    let robot = args.robot.spec()?;
    let mut which = args.scenario.clone();
    if let Some(s) = &args.scenario_option {
        which.scenario = Some(s.clone());
    }
    let scenario = which.load("walk", robot)?;
    let inputs = Inputs::new(
        [
            which.file(),
            args.robot.urdf.as_deref(),
            args.robot.srdf.as_deref(),
        ]
        .into_iter()
        .flatten(),
    );
    let mut outputs = Outputs::new(&args.out.out, &["mpc.csv", "mpc.json"], &inputs)?;
    let mixtures = if args.plan_occupancy {
        let model = OccupancyModel::builtin(&scenario.robot.name).with_context(|| {
            format!(
                "no shipped occupancy model for robot `{}`",
                scenario.robot.name
            )
        })?;
        Some(mixtures_from_model(&model))
    } else {
        None
    };
    let mut settings = MpcSettings {
        horizon: args.horizon,
        steps: args.steps,
        push: (args.push_force != 0.0)
            .then(|| Push::lateral(args.push_force, args.push_time, args.push_duration)),
        kinematic_box: args.kinematic_box,
        ..MpcSettings::default()
    };
    settings.plan.occupancy = mixtures.is_some();
    args.threads.apply(&mut settings.plan.sqp);
    args.limits
        .apply(&mut settings.plan.limits, &mut settings.plan.sqp)?;
    let mut mpc = Mpc::new(&scenario, &settings, mixtures.as_ref())?;
    let report = mpc.run()?;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "stride mpc: {} on {} ({:.0} kg), {:.1} s of motion, window {:.2} s = {} intervals of {:.3} s, {} control steps",
        scenario.name,
        scenario.robot.name,
        scenario.robot.mass,
        mpc.problem().duration(),
        report.horizon,
        report.window_intervals,
        report.control_period,
        report.step_times.len()
    )?;
    match &report.push {
        Some(p) => writeln!(
            out,
            "push: ({:.1}, {:.1}, {:.1}) N at the CoM for {:.3} s from t = {:.3} s",
            p.force[0], p.force[1], p.force[2], p.duration, p.start
        )?,
        None => writeln!(out, "push: none")?,
    }
    writeln!(
        out,
        "plan: {:?}, {} SQP iterations, {:.3} s; first window: {:?}, {} iterations, {:.2} ms",
        report.plan.status,
        report.plan.iterations,
        report.plan.time,
        report.initial_window.status,
        report.initial_window.iterations,
        report.initial_window.time * 1e3
    )?;
    let qp_its: Vec<u32> = report.trajectory.iter().map(|s| s.qp_iterations).collect();
    let mean_its = qp_its.iter().map(|&v| f64::from(v)).sum::<f64>() / qp_its.len().max(1) as f64;
    writeln!(
        out,
        "time per control step (shift + initial state + RTI + control): median {:.3} ms, worst {:.3} ms ({:.1} QP iterations on average; target median < 5 ms)",
        report.median_step_time * 1e3,
        report.worst_step_time * 1e3,
        mean_its
    )?;
    writeln!(
        out,
        "largest CoM distance from the plan: {:.4} m",
        report.max_plan_deviation
    )?;
    writeln!(out, "balance criteria:")?;
    for c in &report.balance.criteria {
        writeln!(
            out,
            "  {:<52} {:>12.4e}  (limit {:.1e})  {}",
            c.name,
            c.value,
            c.limit,
            if c.ok { "ok" } else { "FAILED" }
        )?;
    }
    writeln!(
        out,
        "balance {}",
        if report.balance.kept { "kept" } else { "LOST" }
    )?;
    let mut csv = Vec::new();
    report.write_csv(&mut csv)?;
    let csv = String::from_utf8(csv)?;
    outputs.stage("mpc.csv", csv.as_bytes())?;
    outputs.stage(
        "mpc.json",
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    let non_finite = match first_non_finite(&report)? {
        Some(at) => Some(format!("mpc.json: {at}")),
        None => first_non_finite_csv(&csv).map(|at| format!("mpc.csv: {at}")),
    };
    let dir = outputs.dir().to_path_buf();
    if let Some(at) = non_finite {
        let written = outputs.commit_failed()?;
        writeln!(
            out,
            "wrote the diagnostics {} to {}",
            written.join(", "),
            dir.display()
        )?;
        return Err(super::Failure(format!(
            "the closed loop holds a non-finite number ({at}): the plant diverged (push {:?} N)",
            report.push.map(|p| p.force)
        ))
        .into());
    }
    let written = outputs.commit()?;
    writeln!(out, "wrote {} to {}", written.join(", "), dir.display())?;
    if !report.balance.kept {
        let failed: Vec<&str> = report
            .balance
            .criteria
            .iter()
            .filter(|c| !c.ok)
            .map(|c| c.name.as_str())
            .collect();
        return Err(super::Failure(format!("balance lost: {}", failed.join("; "))).into());
    }
    Ok(())
}
