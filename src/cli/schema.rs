//! `stride schema`: the JSON Schema of a file format (scenario, problem, solution), generated from
//! the Rust types that read it; `docs/schema/` holds the same text (a test keeps them equal).
use std::io::Write;

use clap::{Args, ValueEnum};
use robotics::locomotion::{LocomotionSolution, ResolvedProblem, Scenario};

/// The formats.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Format {
    /// A scenario file (`stride solve FILE.json`), docs/scenario.md.
    Scenario,
    /// `problem.json` (`stride solve problem.json` re-solves it), docs/problem.md.
    Problem,
    /// `solution.json`, docs/problem.md.
    Solution,
}

/// Arguments of `stride schema`.
#[derive(Debug, Args)]
pub struct SchemaArgs {
    /// Which format.
    pub format: Format,
}

/// The schema text of a format.
pub fn text(format: Format) -> String {
    match format {
        Format::Scenario => robotics::json::schema::<Scenario>(),
        Format::Problem => robotics::json::schema::<ResolvedProblem>(),
        Format::Solution => robotics::json::schema::<LocomotionSolution>(),
    }
}

/// Runs the subcommand.
pub fn run(args: SchemaArgs) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text(args.format).as_bytes())?;
    Ok(())
}
