//! Subcommands of the `stride` program. Each lives in its own file with a clap `Args` struct and a `run`.
use clap::{Parser, Subcommand};

pub mod cwc;
pub mod inspect;
pub mod solve;

/// stride: multi-contact locomotion by optimal control.
#[derive(Debug, Parser)]
#[command(name = "stride", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Centroidal wrench cone of a contact phase: approximations, containment table, LIPM section SVG.
    Cwc(cwc::CwcArgs),
    /// Print a robot's mass, CoM and frames as JSON.
    Inspect(inspect::InspectArgs),
    /// Solve the multi-contact centroidal OCP (thesis eq. 4.20) on a scenario.
    Solve(solve::SolveArgs),
}

/// Dispatches a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Cwc(a) => cwc::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Solve(a) => solve::run(a),
    }
}
