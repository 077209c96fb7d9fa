//! Subcommands of the `stride` program. Each lives in its own file with a clap `Args` struct and a `run`.
use clap::{Parser, Subcommand};

pub mod batch;
pub mod bench;
pub mod com;
pub mod cwc;
#[cfg(test)]
mod fuzz_tests;
pub mod gait;
pub mod inspect;
pub mod learn;
pub mod mpc;
pub mod options;
pub mod output;
pub mod schema;
pub mod solve;
pub mod suite;
pub mod view;

/// A command that ran to its end with a result that is a failure (a solve that did not converge, an
/// MPC run that lost balance): exit code 1. Every other error (invalid command line or input, an
/// output that could not be written) is exit code 2, as clap's own usage errors are.
#[derive(Debug)]
pub struct Failure(pub String);

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Failure {}

/// The exit code of an error from [`run`]: 1 for a [`Failure`], 2 for anything else.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    if e.downcast_ref::<Failure>().is_some() {
        1
    } else {
        2
    }
}

/// stride: multi-contact locomotion by optimal control.
///
/// Exit codes: 0 success; 1 the command ran and its result is a failure (a solve that did not
/// converge, an MPC run that lost balance); 2 the command could not run (invalid command line or
/// input, an output that could not be written).
#[derive(Debug, Parser)]
#[command(name = "stride", version, about)]
pub struct Cli {
    /// What to do (default: `solve`, i.e. stairs-handrail-15cm on the TALOS-class robot).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Solve many scenarios (a folder of JSON files, a JSONL file or a generated family) on all
    /// cores, one result folder each, resumable, with a summary table; `--shard K/N` for array jobs.
    Batch(batch::BatchArgs),
    /// Solve every bundled scenario in both formulations: thesis Table 4.1 columns.
    Bench(bench::BenchArgs),
    /// Centre of mass of a C3D walking trial by complementary filtering (thesis ch. 2): CSV and SVG.
    Com(com::ComCommandArgs),
    /// Centroidal wrench cone of a contact phase: approximations, containment table, LIPM section SVG.
    Cwc(cwc::CwcArgs),
    /// Write a generated scenario family (random step lengths, stair heights, headings, friction,
    /// robots; seeded) as JSONL, one scenario per line.
    Generate(batch::GenerateArgs),
    /// Curtate-cycloid model of a C3D walking trial's CoM and the gait segmentation (thesis ch. 3).
    Gait(gait::GaitArgs),
    /// Print a robot's mass, CoM and frames as JSON.
    Inspect(inspect::InspectArgs),
    /// Learn CoM occupancy mixtures per end-effector (sampling, EM, KL selection), write JSON and SVGs.
    Learn(learn::LearnArgs),
    /// Receding-horizon control (real-time iterations) of the centroidal model with a push.
    ///
    /// The plan (the full OCP, solved once) is the reference; each 1/intervals-per-second control step
    /// shifts the window, sets the measured state, does one SQP iteration (linearization + one QP)
    /// and applies the first wrench to the plant (the centroidal model plus the push at the CoM). The
    /// window's cost is effort plus plan tracking, with no occupancy term (the plan has it with
    /// --plan-occupancy). Prints the median and worst time per control step and the balance verdict with
    /// its criteria.
    Mpc(mpc::MpcArgs),
    /// Print the JSON Schema of a file format: scenario, problem or solution (docs/schema/).
    Schema(schema::SchemaArgs),
    /// Solve the multi-contact centroidal OCP (thesis eq. 4.20) on a scenario, or re-solve a
    /// `problem.json`.
    Solve(solve::SolveArgs),
    /// Solve the standard optimal-control benchmark problems (ocp::suite) under solver
    /// configurations: table, suite.json, performance profiles (SVG).
    Suite(suite::SuiteArgs),
    /// Write the motion page (motion.html: the result in 3-D, in a browser) of a folder of results.
    View(view::ViewArgs),
    /// Spin on one core until standard input closes (the busy processes of `stride bench --busy`).
    #[command(hide = true)]
    BusyLoop,
}

/// Dispatches a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let command = cli.command.unwrap_or_else(|| {
        use clap::Parser as _;
        // `stride` alone runs the main job with every default.
        #[derive(Parser)]
        struct Default_ {
            #[command(flatten)]
            args: solve::SolveArgs,
        }
        Command::Solve(Default_::parse_from(["stride"]).args)
    });
    match command {
        Command::Batch(a) => batch::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Com(a) => com::run(a),
        Command::Cwc(a) => cwc::run(a),
        Command::Generate(a) => batch::run_generate(a),
        Command::Gait(a) => gait::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Learn(a) => learn::run(a),
        Command::Mpc(a) => mpc::run(a),
        Command::Schema(a) => schema::run(a),
        Command::Solve(a) => solve::run(a),
        Command::Suite(a) => suite::run(a),
        Command::View(a) => view::run(a),
        Command::BusyLoop => bench::busy_loop(),
    }
}
